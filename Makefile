# The two commands of the README. Each first installs what it needs (scripts/setup.sh).
#   make demo   the main job: the onboard stack's work on every target, with a summary
#   make ci     every test and check (what .ci/run calls)

.PHONY: demo ci setup

demo: setup
	cargo xtask demo

ci: setup
	cargo xtask ci

setup:
	./scripts/setup.sh

#!/usr/bin/env bash
# Installs what untether's builds, checks and emulators need, and says what it
# installs. Idempotent: on a machine that has everything it installs nothing.
#   Debian: binutils (objdump), the i686 cross gcc and libc (links the board's i586
#           binary), qemu-user (runs it), qemu-system-arm (runs the Cortex-M firmware),
#           valgrind (counts the board build's instructions per tick), OpenCV 4.6 with
#           clang and libclang (the host's camera calibration; the `opencv` crate
#           generates its bindings with libclang).
#   Rust:   the toolchain rust-toolchain.toml pins, with rustfmt, clippy and the
#           board's and the microcontrollers' targets.
#   npm:    Foxglove's published message schemas (@foxglove/schemas, pinned), which
#           the recording tests check our foxglove.* messages against; they are
#           written as one JSON file to the cache folder below, outside the clone.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(make binutils gcc-i686-linux-gnu libc6-dev-i386-cross qemu-user qemu-system-arm valgrind
    libopencv-dev clang libclang-dev)
command -v npm >/dev/null 2>&1 || packages+=(nodejs npm)
missing=()
for p in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done
if ((${#missing[@]})); then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    echo "setup: installing Debian packages: ${missing[*]}"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null
else
    echo "setup: Debian packages present: ${packages[*]}"
fi

toolchain=$(sed -n 's/^channel *= *"\(.*\)"/\1/p' rust-toolchain.toml)
if ! rustup toolchain list | grep -q "^$toolchain"; then
    echo "setup: installing Rust $toolchain"
    rustup toolchain install "$toolchain" --profile minimal
fi
installed_components=$(rustup +"$toolchain" component list --installed)
for c in rustfmt clippy; do
    if ! grep -q "^$c" <<<"$installed_components"; then
        echo "setup: adding Rust component $c"
        rustup +"$toolchain" component add "$c"
    fi
done
installed_targets=$(rustup +"$toolchain" target list --installed)
targets=(i586-unknown-linux-gnu thumbv7m-none-eabi thumbv7em-none-eabihf)
for t in "${targets[@]}"; do
    if ! grep -qx "$t" <<<"$installed_targets"; then
        echo "setup: adding Rust target $t"
        rustup +"$toolchain" target add "$t"
    fi
done
echo "setup: Rust $toolchain with rustfmt, clippy and ${targets[*]}"

# Foxglove's JSON Schemas, one object keyed by schema name, for the recording tests.
foxglove_version=2.1.0
cache="${UNTETHER_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/untether}"
schemas="$cache/foxglove-schemas.json"
if [ ! -s "$schemas" ] || [ "$(cat "$schemas.version" 2>/dev/null)" != "$foxglove_version" ]; then
    echo "setup: fetching @foxglove/schemas@$foxglove_version (npm) into $cache"
    mkdir -p "$cache/npm"
    npm install --silent --no-audit --no-fund --prefix "$cache/npm" "@foxglove/schemas@$foxglove_version" >/dev/null
    NODE_PATH="$cache/npm/node_modules" node -e '
        const all = require("@foxglove/schemas/jsonschema");
        const byName = {};
        for (const s of Object.values(all)) byName[s.title] = s;
        require("fs").writeFileSync(process.argv[1], JSON.stringify(byName));
    ' "$schemas.tmp"
    mv "$schemas.tmp" "$schemas"
    echo "$foxglove_version" >"$schemas.version"
fi
echo "setup: Foxglove's schemas $foxglove_version in $schemas"


//! End-to-end tests of untether live in `tests/`: they start the HIL and the onboard
//! stack and talk to them over real sockets, and hold the documentation in docs/ to
//! the code (the protocol's golden vectors).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

//! End-to-end tests of the whole pipeline (DESIGN.md sections 2, 6 and 8): they start the real
//! binaries under the real supervisor on `deploy/sim.toml`, each in its own namespace, run dir
//! and state dir, and observe the run over iceoryx2 (`sim/ground_truth`, `door/estimate`,
//! `health`). The tests live in `tests/`; this library is empty.
//!
//! Run them with `cargo test --workspace` (which builds the binaries first) or, after
//! `cargo build --workspace --bins`, with `cargo test -p e2e`: the binaries are taken from the
//! target folder of the test executable (`target/debug`).
#![forbid(unsafe_code)]

#!/usr/bin/env bash
# The whole test suite, from a fresh clone: unit, property and end-to-end tests.
# Needs only the Rust toolchain; crates come from crates.io on the first run.
set -euo pipefail
cd "$(dirname "$0")/.."
exec cargo test --workspace --locked "$@"

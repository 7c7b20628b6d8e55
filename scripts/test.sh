#!/usr/bin/env bash
# The whole test suite, from a fresh clone: unit, property and end-to-end tests.
# Needs the Rust toolchain; crates come from crates.io on the first run, and scripts/setup.sh
# installs libclang (for the V4L2 bindings) when it is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# The processes under test keep their state (sequence numbers, the door tracker) in a folder
# of this run, removed at the end, instead of the machine's /dev/shm/robot-state.
state=$(mktemp -d)
trap 'rm -rf "$state"' EXIT
ROBOT_STATE_DIR="$state" cargo test --workspace --locked "$@"

#!/usr/bin/env bash
# The main job: builds the workspace (release), runs the whole pipeline against the simulator
# under the supervisor (deploy/sim.toml: robot-sim on paper-room, lidar-stream, motor-command,
# scan-correction, door-relocation, navigator, each its own process over iceoryx2), streams a
# progress log, and ends with the run's summary, also written as JSON. Exit 0 only when the
# robot passed the door and reached the goal beyond it.
#
#   scripts/run-sim.sh [--timeout SECONDS] [--out DIR]
set -euo pipefail
cd "$(dirname "$0")/.."

timeout=180
out=target/sim-run
while [ $# -gt 0 ]; do
  case "$1" in
    --timeout) timeout="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    *) echo "run-sim: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done

echo "== building (release)"
cargo build --release --locked --workspace --bins

bin=target/release
ns="sim-$$"
mkdir -p "$out"
out=$(cd "$out" && pwd)
run=$(mktemp -d)
# A fresh state folder, in memory like the default (libs/runtime/src/state.rs says why).
export ROBOT_STATE_DIR=$(mktemp -d -p /dev/shm robot-state.XXXXXX)

echo "== starting the pipeline: namespace $ns, logs in $out/supervisor.log"
"$bin/supervisor" --manifest deploy/sim.toml --namespace "$ns" --run-dir "$run" \
  > "$out/supervisor.log" 2>&1 &
supervisor=$!
stop() {
  if kill -0 "$supervisor" 2>/dev/null; then
    kill -TERM "$supervisor" 2>/dev/null || true
    wait "$supervisor" 2>/dev/null || true
  fi
  rm -rf "$run" "$ROBOT_STATE_DIR"
}
trap stop EXIT

rc=0
"$bin/robotctl" --namespace "$ns" mission --timeout "$timeout" --json "$out/summary.json" || rc=$?
exit "$rc"

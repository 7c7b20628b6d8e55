#!/usr/bin/env bash
# The main job: builds the workspace (release), runs the whole pipeline against the simulator
# under the supervisor (deploy/sim.toml: robot-sim on paper-room, camera-capture, door-vision,
# lidar-stream, motor-command, scan-correction, door-relocation, navigator, each its own process
# over iceoryx2), streams a progress log, and ends with the run's summary, also written as JSON.
# Exit 0 only when the robot passed the door and reached the goal beyond it.
#
#   scripts/run-sim.sh [--timeout SECONDS] [--out DIR] [--world FILE]
#
# --world runs another world file of deploy/worlds (e.g. exit-behind-0.9.toml, whose door is
# behind the start: the robot searches for it first).
set -euo pipefail
cd "$(dirname "$0")/.."

timeout=180
out=target/sim-run
world=
while [ $# -gt 0 ]; do
  case "$1" in
    --timeout) timeout="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --world) world="$2"; shift 2
      [ -f "$world" ] || { echo "run-sim: no world file $world" >&2; exit 2; } ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    *) echo "run-sim: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done

echo "== building (release)"
scripts/setup.sh
cargo build --release --locked --workspace --bins

. scripts/lib/sim-pipeline.sh
ns="sim-$$"
mkdir -p "$out"
out=$(cd "$out" && pwd)

echo "== starting the pipeline: namespace $ns, logs in $out/supervisor.log"
trap sim_stop EXIT
sim_start "$ns" "$out/supervisor.log" "$world"

rc=0
"$SIM_BIN/robotctl" --namespace "$ns" mission --timeout "$timeout" --json "$out/summary.json" || rc=$?
exit "$rc"

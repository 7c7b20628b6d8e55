#!/usr/bin/env bash
# Runs the main job several times with robot-sim's fault flags and prints one line per mission
# (result, simulated time, the laser's scans, bad frames, lost beams and reconnects, the longest
# gap between motor commands) and the success count: the measurement of the reliability issue.
#
#   scripts/fault-missions.sh [--runs N] [--timeout SECONDS] [--world FILE] -- ROBOT_SIM_ARGS...
#
# e.g. scripts/fault-missions.sh --runs 10 -- --corrupt-rate 0.001
# Mission i runs robot-sim with --seed i (so do not pass --seed). Builds the release binaries
# first. Exit 0 only if every mission succeeded.
set -euo pipefail
cd "$(dirname "$0")/.."

runs=10
timeout=180
world=
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs="$2"; shift 2 ;;
    --timeout) timeout="$2"; shift 2 ;;
    --world) world="$2"; shift 2 ;;
    --) shift; break ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "fault-missions: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
SIM_ROBOT_ARGS="$*"
export SIM_ROBOT_ARGS

scripts/setup.sh
cargo build --release --locked --workspace --bins
. scripts/lib/sim-pipeline.sh
out=$(mktemp -d)
trap 'sim_stop; rm -rf "$out"' EXIT

echo "== $runs missions, robot-sim $SIM_ROBOT_ARGS"
ok=0
for i in $(seq 1 "$runs"); do
  ns="faults-$$-$i"
  # A different seed per mission: robot-sim's faults and noise draw from it.
  SIM_ROBOT_ARGS="$* --seed $i" sim_start "$ns" "$out/supervisor-$i.log" "$world"
  rc=0
  "$SIM_BIN/robotctl" --namespace "$ns" mission --timeout "$timeout" --json "$out/summary-$i.json" \
    > "$out/mission-$i.log" 2>&1 || rc=$?
  sim_stop
  [ "$rc" = 0 ] && ok=$((ok + 1))
  python3 - "$out/summary-$i.json" "$i" <<'PY'
import json, sys
try:
    s = json.load(open(sys.argv[1]))
except (OSError, ValueError):
    print(f"mission {sys.argv[2]:>2}: no summary"); sys.exit(0)
lidar = s.get("counters", {}).get("lidar-stream", {})
gap = s.get("max_command_gap_ms")
gap = "-" if gap is None else f"{gap:.0f} ms"
why = "" if s["success"] else f"  ({s['reason']})"
result = "SUCCESS" if s["success"] else "FAILURE"
print(f"mission {sys.argv[2]:>2}: {result} {s['time_s']:6.1f} s"
      f"  scans {lidar.get('scans', 0):4}  bad frames {lidar.get('bad_frames', 0):4}"
      f"  lost beams {lidar.get('lost_beams', 0):7}  reconnects {lidar.get('reconnects', 0):3}"
      f"  longest command gap {gap}{why}")
PY
done
echo "== $ok of $runs missions succeeded (robot-sim $SIM_ROBOT_ARGS)"
[ "$ok" = "$runs" ]

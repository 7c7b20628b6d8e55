#!/usr/bin/env bash
# One supervised mission through every fault at once: 1e-3 of the line bytes corrupted and
# 1e-3 lost on both devices, 1 % of the base's status packets nonsense, the laser unplugged for
# 1.5 s and the base for 1 s (its odometry restarting at 0 on the reconnection), and a SIGKILL
# of every pipeline process in turn. Ends with the mission summary, which lists every fault
# counter each process saw (summed over its restarts). Exit 0 only on SUCCESS.
#
#   scripts/fault-soak.sh [--timeout SECONDS] [--seed N]
set -euo pipefail
cd "$(dirname "$0")/.."

timeout=240
seed=1
while [ $# -gt 0 ]; do
  case "$1" in
    --timeout) timeout="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "fault-soak: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done

scripts/setup.sh
cargo build --release --locked --workspace --bins
. scripts/lib/sim-pipeline.sh
SIM_ROBOT_ARGS="--seed $seed --corrupt-rate 0.001 --drop-rate 0.001 --nonsense-sip-rate 0.01
  --unplug lidar@12+1.5 --unplug base@24+1 --base-resets-odometry"
export SIM_ROBOT_ARGS
ns="soak-$$"
log=$(mktemp)
killer=
trap '[ -z "$killer" ] || kill "$killer" 2>/dev/null || true; sim_stop; rm -f "$log"' EXIT

echo "== fault soak: robot-sim $SIM_ROBOT_ARGS; a SIGKILL of every process from t = 6 s"
sim_start "$ns" "$log"
sim_wait_loop "$ns"
# One SIGKILL every 3 s, each process once, while the mission runs.
(
  sleep 6
  for p in camera-capture door-vision lidar-stream scan-correction door-relocation navigator \
           motor-command; do
    pid=$(pgrep -f "$SIM_BIN/$p .*--namespace $ns( |\$)" | head -1 || true)
    if [ -n "$pid" ]; then
      kill -KILL "$pid" && echo "fault-soak: SIGKILL $p (pid $pid)"
    else
      echo "fault-soak: no $p to kill"
    fi
    sleep 3
  done
) &
killer=$!
rc=0
"$SIM_BIN/robotctl" --namespace "$ns" mission --timeout "$timeout" || rc=$?
echo "== supervisor restarts"
grep -E "process ended|hung" "$log" | sed 's/^/  /' || true
exit "$rc"

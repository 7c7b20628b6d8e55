#!/usr/bin/env bash
# Kills one pipeline process with SIGKILL again and again during main-job missions and prints
# the longest gap between two motor commands of each mission: the measure of "a restart
# resumes within one cycle". Four kills per mission, 12 s apart (the supervisor gives a
# process up after 5 restarts in 60 s), missions until KILLS kills.
#
#   scripts/restart-gaps.sh PROCESS [KILLS]     e.g. scripts/restart-gaps.sh navigator 20
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
  ""|-h|--help) sed -n '2,7p' "$0"; exit 0 ;;
esac
process=$1
kills=${2:-20}

scripts/setup.sh
cargo build --release --locked --workspace --bins
. scripts/lib/sim-pipeline.sh
out=$(mktemp -d)
killer=
trap '[ -z "$killer" ] || kill "$killer" 2>/dev/null || true; sim_stop; rm -rf "$out"' EXIT

done_kills=0
mission=0
while [ "$done_kills" -lt "$kills" ]; do
  mission=$((mission + 1))
  ns="gaps-$$-$mission"
  sim_start "$ns" "$out/supervisor-$mission.log"
  sim_wait_loop "$ns"
  n=$(( kills - done_kills < 4 ? kills - done_kills : 4 ))
  (
    for _ in $(seq 1 "$n"); do
      sleep 12
      pid=$(pgrep -f "$SIM_BIN/$process .*--namespace $ns( |\$)" | head -1 || true)
      [ -n "$pid" ] && kill -KILL "$pid"
    done
  ) &
  killer=$!
  rc=0
  "$SIM_BIN/robotctl" --namespace "$ns" mission --timeout 180 --json "$out/summary.json" \
    > "$out/mission.log" 2>&1 || rc=$?
  wait "$killer" 2>/dev/null || true
  killer=
  sim_stop
  done_kills=$((done_kills + n))
  restarts=$(grep -c "process ended.*process=$process\|process=$process.*process ended" \
    "$out/supervisor-$mission.log" || true)
  python3 - "$out/summary.json" "$mission" "$n" "$restarts" "$rc" <<'PY'
import json, sys
path, mission, kills, restarts, rc = sys.argv[1:]
try:
    s = json.load(open(path))
except (OSError, ValueError):
    print(f"mission {mission}: no summary (exit {rc})"); sys.exit(0)
gap = s.get("max_command_gap_ms")
gap = "-" if gap is None else f"{gap:.0f} ms"
result = "SUCCESS" if s["success"] else f"FAILURE ({s['reason']})"
print(f"mission {mission}: {kills} kills ({restarts} restarts logged), longest command gap {gap}, {result}")
PY
done

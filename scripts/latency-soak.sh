#!/usr/bin/env bash
# The control loop's latency over a long run (issue #9, "Targets"): runs the simulated pipeline
# (deploy/sim.toml, release build) and profiles it with `robotctl latency` for the whole window:
# per-stage and chain percentiles, period jitter, missed deadlines. With --load, CPU 0 (the one
# the loop is not pinned to) is kept busy meanwhile: stress-ng --cpu 1 if installed, else a
# shell busy loop. Prints the report and writes it as JSON (and a Perfetto trace) into DIR.
#
#   scripts/latency-soak.sh [--duration SECONDS] [--load] [--out DIR]
set -euo pipefail
cd "$(dirname "$0")/.."

duration=600
load=false
out=target/latency-soak
while [ $# -gt 0 ]; do
  case "$1" in
    --duration) duration="$2"; shift 2 ;;
    --load) load=true; shift ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "latency-soak: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done

scripts/setup.sh
cargo build --release --locked --workspace --bins
. scripts/lib/sim-pipeline.sh
ns="soak-$$"
mkdir -p "$out"
out=$(cd "$out" && pwd)
loader=
stop() {
  if [ -n "$loader" ]; then kill "$loader" 2>/dev/null || true; wait "$loader" 2>/dev/null || true; fi
  sim_stop
}
trap stop EXIT
sim_start "$ns" "$out/supervisor.log"
sim_wait_loop "$ns"

if $load; then
  if command -v stress-ng > /dev/null; then
    echo "== load: stress-ng --cpu 1 on CPU 0"
    taskset -c 0 stress-ng --cpu 1 --timeout "$((duration + 10))s" > /dev/null 2>&1 &
  else
    echo "== load: a busy loop on CPU 0 (stress-ng is not installed)"
    taskset -c 0 bash -c 'while :; do :; done' &
  fi
  loader=$!
fi
"$SIM_BIN/robotctl" --namespace "$ns" latency --duration "$duration" \
  --json "$out/latency.json" --perfetto "$out/latency.perfetto.json"
# The door-relocation stop line says what its state saves cost (they run in its loop).
sim_stop
grep -a "door-relocation stopped" "$out/supervisor.log" | sed 's/\x1b\[[0-9;]*m//g' | tail -1 || true

#!/usr/bin/env bash
# The control loop's latency as subscribers are added (issue #9, "Scale"): runs the simulated
# pipeline (deploy/sim.toml, release build) and measures the chain with `robotctl latency` with
# 0, 2 and 5 extra subscribers on every topic (`robotctl echo --quiet`, which takes and validates
# every sample), in one run, the blocks interleaved (0 2 5 0 2 5 ...) so the machine's noise
# hits all three alike. Prints one table and writes each block's JSON into the output folder.
#
#   scripts/latency-scale.sh [--duration SECONDS_PER_BLOCK] [--rounds N] [--out DIR]
set -euo pipefail
cd "$(dirname "$0")/.."

duration=20
rounds=2
out=target/latency-scale
while [ $# -gt 0 ]; do
  case "$1" in
    --duration) duration="$2"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "latency-scale: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done

scripts/setup.sh
cargo build --release --locked --workspace --bins
. scripts/lib/sim-pipeline.sh
bin=$SIM_BIN
ns="scale-$$"
mkdir -p "$out"
out=$(cd "$out" && pwd)
extra=()
stop_extra() {
  for p in "${extra[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${extra[@]}"; do wait "$p" 2>/dev/null || true; done
  extra=()
}
stop() {
  stop_extra
  sim_stop
}
trap stop EXIT
sim_start "$ns" "$out/supervisor.log"
sim_wait_loop "$ns"
# Every topic the pipeline has opened (`robotctl list` prints NS/TOPIC PUBLISHERS SUBSCRIBERS).
topics=$("$bin/robotctl" --namespace "$ns" list | awk -v p="$ns/" 'NR > 1 && $2 != "-" { sub(p, "", $1); print $1 }')

for round in $(seq 1 "$rounds"); do
  for n in 0 2 5; do
    for t in $topics; do
      for _ in $(seq 1 "$n"); do
        "$bin/robotctl" --namespace "$ns" echo "$t" --quiet >/dev/null 2>&1 &
        extra+=("$!")
      done
    done
    sleep 1
    echo "== round $round: $n extra subscribers on each of $(echo "$topics" | wc -w) topics"
    "$bin/robotctl" --namespace "$ns" latency --duration "$duration" \
      --json "$out/latency-$n-$round.json" >/dev/null
    stop_extra
  done
done

echo
echo "| extra subscribers per topic | chain samples | p50 (us) | p90 (us) | p99 (us) | p99.9 (us) | max (us) |"
echo "|---|---|---|---|---|---|---|"
for n in 0 2 5; do
  jq -s --arg n "$n" '
    def r: . * 10 | round / 10;
    [ .[] | .rows[] | select(.kind == "chain" and (.name | endswith("motor-command written"))) ] as $c
    | "| \($n) | \($c | map(.count) | add) | \($c | map(.p50_us) | sort | .[length/2|floor] | r) | \($c | map(.p90_us) | max | r) | \($c | map(.p99_us) | max | r) | \($c | map(.p999_us) | max | r) | \($c | map(.max_us) | max | r) |"
  ' -r "$out"/latency-"$n"-*.json
done
echo
echo "(per-block medians and worst blocks over $rounds rounds of ${duration} s; JSON in $out)"

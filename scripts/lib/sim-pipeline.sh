# The simulated pipeline for the scripts that run it (run-sim.sh, latency-*.sh); sourced, from
# the repository root, after `cargo build --release`.
#
#   sim_start NS LOG [WORLD]
#                      starts `supervisor --manifest deploy/sim.toml` (release build) in
#                      namespace NS with a fresh run folder and state folder, output to LOG;
#                      with WORLD, robot-sim runs that world file instead of paper-room (a copy
#                      of the manifest beside deploy/config as the world's [mission] sets it,
#                      `robotctl mission-config`, and a link to deploy/worlds); with
#                      SIM_ROBOT_ARGS set (e.g. "--corrupt-rate 0.001"), robot-sim gets those
#                      arguments too (a copy of the manifest beside links to deploy/config and
#                      deploy/worlds)
#   sim_wait_loop NS   waits until the base applies commands: the control loop runs
#   sim_stop           stops it (SIGTERM, the supervisor stops the motors first) and removes the
#                      folders; call it from the script's EXIT trap
#
# Sets SIM_BIN (the release binaries) and SIM_SUPERVISOR (its pid).

SIM_BIN=target/release
SIM_SUPERVISOR=

sim_start() {
  SIM_RUN=$(mktemp -d)
  # A fresh state folder, in memory like the default (libs/runtime/src/state.rs says why).
  ROBOT_STATE_DIR=$(mktemp -d -p /dev/shm robot-state.XXXXXX)
  export ROBOT_STATE_DIR
  local manifest=deploy/sim.toml
  if [ -n "${3:-}" ]; then
    local world
    world=$(cd "$(dirname "$3")" && pwd)/$(basename "$3")
    mkdir -p "$SIM_RUN/manifest"
    "$SIM_BIN/robotctl" mission-config --world "$world" --out "$SIM_RUN/manifest/config" >&2 || return 1
    ln -s "$PWD/deploy/worlds" "$SIM_RUN/manifest/worlds"
    sed "s|{manifest_dir}/worlds/paper-room.toml|$world|" deploy/sim.toml > "$SIM_RUN/manifest/sim.toml"
    grep -q "$world" "$SIM_RUN/manifest/sim.toml" || { echo "sim.toml names no paper-room world to replace" >&2; return 1; }
    manifest=$SIM_RUN/manifest/sim.toml
  fi
  if [ -n "${SIM_ROBOT_ARGS:-}" ]; then
    local extra="" a
    for a in $SIM_ROBOT_ARGS; do extra="$extra\"$a\", "; done
    local dir
    dir=$(cd "$(dirname "$manifest")" && pwd)
    mkdir -p "$SIM_RUN/faulty"
    [ -e "$dir/config" ] && ln -sfn "$dir/config" "$SIM_RUN/faulty/config"
    [ -e "$dir/worlds" ] && ln -sfn "$dir/worlds" "$SIM_RUN/faulty/worlds"
    # robot-sim's is the first argument list that ends with the namespace.
    sed "0,/\"--namespace\", \"{namespace}\"]/s//$extra\"--namespace\", \"{namespace}\"]/" \
      "$manifest" > "$SIM_RUN/faulty/sim.toml"
    grep -qF "$extra" "$SIM_RUN/faulty/sim.toml" || { echo "no robot-sim argument list to extend" >&2; return 1; }
    manifest=$SIM_RUN/faulty/sim.toml
  fi
  "$SIM_BIN/supervisor" --manifest "$manifest" --namespace "$1" --run-dir "$SIM_RUN" \
    > "$2" 2>&1 &
  SIM_SUPERVISOR=$!
}

sim_wait_loop() {
  # The topic exists once motor-command has started; echo waits for its first sample.
  for _ in $(seq 1 60); do
    "$SIM_BIN/robotctl" --namespace "$1" echo motor/applied --count 1 --quiet --timeout 60 \
      > /dev/null 2>&1 && return 0
    kill -0 "$SIM_SUPERVISOR" 2>/dev/null || { echo "the pipeline stopped" >&2; return 1; }
    sleep 1
  done
  echo "no motor command applied within a minute" >&2
  return 1
}

sim_stop() {
  if [ -n "$SIM_SUPERVISOR" ] && kill -0 "$SIM_SUPERVISOR" 2>/dev/null; then
    kill -TERM "$SIM_SUPERVISOR" 2>/dev/null || true
    wait "$SIM_SUPERVISOR" 2>/dev/null || true
  fi
  rm -rf "${SIM_RUN:-}" "${ROBOT_STATE_DIR:-}"
}

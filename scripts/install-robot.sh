#!/usr/bin/env bash
# Installs the robot pipeline on the robot (Debian 12 with systemd), from a release build:
#   cargo build --release && sudo scripts/install-robot.sh [--dry-run] [--base-usb VID:PID]
#                                                          [--camera-usb VID:PID]
#
# - binaries of deploy/robot.toml (and supervisor, robotctl) from target/release into /usr/local/bin
# - the units of deploy/systemd/ into /etc/systemd/system, then daemon-reload and enable robot.target
# - deploy/tmpfiles/robot.conf into /etc/tmpfiles.d: /tmp/iceoryx2, owned by robot, created now
#   and at boot (the sandboxed units may write it, not create it); deploy/modules-load/robot.conf
#   into /etc/modules-load.d: the device drivers, loaded before the units start
# - deploy/config/*.toml into /etc/robot/config (existing files are kept: they may be tuned on the
#   robot; the shipped version is written next to them as NAME.toml.dist)
# - the system user `robot` (group robot, supplementary group dialout for the serial ports)
# - each binary's man page and bash, zsh and fish completions under /usr/local/share
# - deploy/udev/*.rules into /etc/udev/rules.d (the robot group may write /dev/cpu_dma_latency,
#   the wake-up latency request of the manifest's realtime settings; the laser and the base get
#   their stable names /dev/robot/lidar and /dev/robot/base by USB id, the base's adapter
#   0403:6001 unless --base-usb gives its VID:PID; the frame grabber /dev/robot/camera, the
#   only capture device unless --camera-usb gives its VID:PID), then applied
#
# Kept configs that the new binaries refuse (`--check-config`) stop it before anything changes.
# Idempotent: running it again changes only what differs. --dry-run prints every action instead.
# It does not start anything: `systemctl start robot.target` does.
set -euo pipefail

DRY_RUN=0
BASE_USB=
CAMERA_USB=
usb_ids() {
    [[ "${2:-}" =~ ^[0-9a-f]{4}:[0-9a-f]{4}$ ]] || {
        echo "install-robot.sh: $1 wants VID:PID in lowercase hex, e.g. 067b:2303" >&2
        exit 2
    }
}
while [ $# -gt 0 ]; do
    case "$1" in
        --dry-run) DRY_RUN=1; shift ;;
        --base-usb) usb_ids "$1" "${2:-}"; BASE_USB="$2"; shift 2 ;;
        --camera-usb) usb_ids "$1" "${2:-}"; CAMERA_USB="$2"; shift 2 ;;
        -h|--help) sed -n '2,23p' "$0"; exit 0 ;;
        *) echo "install-robot.sh: unknown argument $1 (try --help)" >&2; exit 2 ;;
    esac
done

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
RELEASE="${CARGO_TARGET_DIR:-$ROOT/target}/release"
BIN_DIR=/usr/local/bin
UNIT_DIR=/etc/systemd/system
CONFIG_DIR=/etc/robot/config

run() {
    if [ "$DRY_RUN" = 1 ]; then
        echo "would run: $*"
    else
        echo "+ $*"
        "$@"
    fi
}

# Installs $1 as $2 (mode 0644) unless they are the same; succeeds only when it installed. A
# failed install stops the script (set -e does not act inside a function called by `if`).
install_changed() {
    if [ -e "$2" ] && cmp -s "$1" "$2"; then
        echo "$2 is up to date"
        return 1
    fi
    run install -m 0644 "$1" "$2" || { echo "install-robot.sh: installing $2 failed" >&2; exit 1; }
}

# Scratch files (generated man pages and completions, rules with local ids), removed at exit.
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

# The process names of the manifest (`name = "..."` of its [[process]] entries).
PROCESSES=$(sed -n 's/^name *= *"\([a-z0-9_-]*\)".*/\1/p' "$ROOT/deploy/robot.toml")
BINARIES="$PROCESSES supervisor robotctl"

if [ "$DRY_RUN" = 0 ] && [ "$(id -u)" != 0 ]; then
    echo "install-robot.sh: run as root (or with --dry-run)" >&2
    exit 1
fi

missing=0
for b in $BINARIES; do
    if [ ! -x "$RELEASE/$b" ]; then
        echo "install-robot.sh: $RELEASE/$b is missing: run cargo build --release first" >&2
        missing=1
    fi
done
[ "$missing" = 0 ] || [ "$DRY_RUN" = 1 ] || exit 1

# Configs kept from an earlier install must still be accepted by the new binaries (a key may have
# gone: the laser mount is scan-correction's only). Checked before anything is changed.
refused=0
for b in $PROCESSES; do
    args=()
    [ -e "$CONFIG_DIR/$b.toml" ] && args+=(--config "$CONFIG_DIR/$b.toml")
    # door-vision also reads the camera rig.
    [ "$b" = door-vision ] && [ -e "$CONFIG_DIR/cameras.toml" ] \
        && args+=(--cameras "$CONFIG_DIR/cameras.toml")
    if [ -x "$RELEASE/$b" ] && [ ${#args[@]} -gt 0 ] \
        && ! err=$("$RELEASE/$b" "${args[@]}" --check-config 2>&1 >/dev/null); then
        echo "install-robot.sh: the new $b refuses its kept config (${args[*]}): $err" >&2
        echo "  compare it with the shipped one in $ROOT/deploy/config/, mend it, then run this again" >&2
        refused=1
    fi
done
[ "$refused" = 0 ] || exit 1

# The user: one for every robot process, so they share iceoryx2's /tmp/iceoryx2 and /dev/shm.
if getent passwd robot >/dev/null; then
    echo "user robot exists"
    if ! id -nG robot | tr ' ' '\n' | grep -qx dialout; then
        run usermod -a -G dialout robot
    fi
else
    run useradd --system --user-group --groups dialout --home-dir /var/lib/robot \
        --no-create-home --shell /usr/sbin/nologin robot
fi

# Binaries: install only those that differ.
for b in $BINARIES; do
    if [ -e "$BIN_DIR/$b" ] && cmp -s "$RELEASE/$b" "$BIN_DIR/$b"; then
        echo "$BIN_DIR/$b is up to date"
    else
        run install -m 0755 "$RELEASE/$b" "$BIN_DIR/$b"
    fi
done

# Man pages and shell completions, written by the new binaries themselves (--print-man,
# --print-completions SHELL): where man, bash-completion, zsh and fish look for local ones.
for b in $BINARIES; do
    [ -x "$RELEASE/$b" ] || continue
    "$RELEASE/$b" --print-man > "$scratch/$b.1"
    "$RELEASE/$b" --print-completions bash > "$scratch/$b.bash"
    "$RELEASE/$b" --print-completions zsh > "$scratch/_$b"
    "$RELEASE/$b" --print-completions fish > "$scratch/$b.fish"
    for pair in "$b.1:/usr/local/share/man/man1/$b.1" \
                "$b.bash:/usr/local/share/bash-completion/completions/$b" \
                "_$b:/usr/local/share/zsh/site-functions/_$b" \
                "$b.fish:/usr/local/share/fish/vendor_completions.d/$b.fish"; do
        dest="${pair#*:}"
        [ -d "$(dirname "$dest")" ] || run install -d -m 0755 "$(dirname "$dest")"
        install_changed "$scratch/${pair%%:*}" "$dest" || true
    done
done

# Configs: never overwrite a file tuned on the robot.
run install -d -m 0755 /etc/robot "$CONFIG_DIR"
for c in "$ROOT"/deploy/config/*.toml; do
    name=$(basename "$c")
    if [ ! -e "$CONFIG_DIR/$name" ]; then
        run install -m 0644 "$c" "$CONFIG_DIR/$name"
    elif ! cmp -s "$c" "$CONFIG_DIR/$name"; then
        echo "$CONFIG_DIR/$name differs from the shipped one: kept; shipped version in $name.dist"
        run install -m 0644 "$c" "$CONFIG_DIR/$name.dist"
    else
        echo "$CONFIG_DIR/$name is up to date"
    fi
done

# udev rules: applied now, so the units' first start finds the devices' access as it will be.
rules=0
for r in "$ROOT"/deploy/udev/*.rules; do
    src="$r"
    if [ -n "$BASE_USB" ] && grep -q 'SYMLINK+="robot/base"' "$r"; then
        # The base's rule with the adapter's ids instead of the shipped ones.
        src="$scratch/$(basename "$r")"
        sed "/SYMLINK+=\"robot\/base\"/ s/ATTRS{idVendor}==\"[0-9a-f]*\", ATTRS{idProduct}==\"[0-9a-f]*\"/ATTRS{idVendor}==\"${BASE_USB%%:*}\", ATTRS{idProduct}==\"${BASE_USB##*:}\"/" "$r" > "$src"
        grep -q "idVendor}==\"${BASE_USB%%:*}\", ATTRS{idProduct}==\"${BASE_USB##*:}\", SYMLINK+=\"robot/base\"" "$src" || {
            echo "install-robot.sh: could not set the base's ids in $(basename "$r")" >&2
            exit 1
        }
    fi
    if [ -n "$CAMERA_USB" ] && grep -q 'SYMLINK+="robot/camera"' "$src"; then
        # The grabber's rule narrowed to its ids.
        narrowed="$scratch/camera-$(basename "$r")"
        sed "/SYMLINK+=\"robot\/camera\"/ s/ENV{ID_V4L_CAPABILITIES}==\"\*:capture:\*\"/&, ATTRS{idVendor}==\"${CAMERA_USB%%:*}\", ATTRS{idProduct}==\"${CAMERA_USB##*:}\"/" "$src" > "$narrowed"
        grep -q "idVendor}==\"${CAMERA_USB%%:*}\", ATTRS{idProduct}==\"${CAMERA_USB##*:}\", SYMLINK+=\"robot/camera\"" "$narrowed" || {
            echo "install-robot.sh: could not set the camera's ids in $(basename "$r")" >&2
            exit 1
        }
        src="$narrowed"
    fi
    if install_changed "$src" "/etc/udev/rules.d/$(basename "$r")"; then
        rules=1
    fi
done
if [ "$rules" = 1 ]; then
    run udevadm control --reload
    run udevadm trigger --action=change --sysname-match=cpu_dma_latency
    run udevadm trigger --action=add --subsystem-match=tty
    run udevadm trigger --action=add --subsystem-match=video4linux
fi

# iceoryx2's folder, which the sandboxed units may write but not create: now (also when it was
# removed since) and at every boot.
install_changed "$ROOT/deploy/tmpfiles/robot.conf" /etc/tmpfiles.d/robot.conf || true
run systemd-tmpfiles --create /etc/tmpfiles.d/robot.conf

# The device drivers, loaded before the units start (their DeviceAllow= classes need them).
if install_changed "$ROOT/deploy/modules-load/robot.conf" /etc/modules-load.d/robot.conf; then
    run systemctl restart systemd-modules-load.service
fi

# Units.
changed=0
for u in "$ROOT"/deploy/systemd/*.service "$ROOT"/deploy/systemd/robot.target; do
    if install_changed "$u" "$UNIT_DIR/$(basename "$u")"; then
        changed=1
    fi
done
if [ "$changed" = 1 ]; then
    run systemctl daemon-reload
fi
for u in "$ROOT"/deploy/systemd/*.service; do
    run systemctl enable "$(basename "$u")"
done
run systemctl enable robot.target
if [ "$DRY_RUN" = 1 ]; then
    echo "dry run: nothing was changed"
else
    echo "installed; start with: systemctl start robot.target"
fi

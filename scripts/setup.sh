#!/usr/bin/env bash
# What the build needs beyond the Rust toolchain and a C compiler, installed when missing:
# libclang and the kernel's V4L2 header, from which the `v4l` crate generates its bindings at
# build time (camera-capture --source v4l2:...). Run by scripts/test.sh, scripts/run-sim.sh and
# .ci/run; harmless to run again. On Debian or Ubuntu it installs `libclang-dev` and
# `linux-libc-dev` with apt-get (as root, or through sudo); elsewhere it says what to install.
set -euo pipefail

have_libclang() {
  if [ -n "${LIBCLANG_PATH:-}" ]; then
    return 0
  fi
  # bindgen needs the library and clang's own headers (stddef.h) beside it.
  compgen -G "/usr/lib/llvm-*/lib/libclang*.so*" >/dev/null \
    && compgen -G "/usr/lib/llvm-*/lib/clang/*/include/stddef.h" >/dev/null && return 0
  compgen -G "/usr/lib*/libclang*.so*" >/dev/null \
    && compgen -G "/usr/lib*/clang/*/include/stddef.h" >/dev/null && return 0
  return 1
}

have_all() {
  have_libclang && [ -f /usr/include/linux/videodev2.h ]
}

if have_all; then
  exit 0
fi
missing="libclang or the kernel's linux/videodev2.h"

packages=(libclang-dev linux-libc-dev)
if command -v apt-get >/dev/null; then
  if [ "$(id -u)" -eq 0 ]; then
    as_root=()
  elif command -v sudo >/dev/null; then
    # -n: fail at once rather than wait for a password no one may type (CI)
    as_root=(sudo -n)
  else
    echo "setup.sh: $missing is missing; as root run: apt-get install ${packages[*]}" >&2
    exit 1
  fi
  echo "setup.sh: installing ${packages[*]} (libclang for the V4L2 bindings)" >&2
  # The package lists of a fresh machine may be missing or stale: update once if the install
  # cannot find the packages.
  "${as_root[@]}" apt-get install -y -q --no-install-recommends "${packages[@]}" >/dev/null \
    || { "${as_root[@]}" apt-get update -q >/dev/null \
         && "${as_root[@]}" apt-get install -y -q --no-install-recommends "${packages[@]}" >/dev/null; }
  have_all || { echo "setup.sh: $missing still not found after installing ${packages[*]}" >&2; exit 1; }
else
  echo "setup.sh: $missing is missing: install your distribution's libclang and kernel header" \
       "packages (Fedora: clang-devel kernel-headers; Arch: clang linux-api-headers) or set" \
       "LIBCLANG_PATH" >&2
  exit 1
fi

#!/usr/bin/env bash
# Installs the Debian packages tipforge needs when they are missing.
#   scripts/system-deps.sh run    what `make run` needs (open3d's libusb-1.0)
#   scripts/system-deps.sh test   plus what the test suite drives (admesh, prusa-slicer, chromium)
# As root it installs with apt-get; otherwise it prints the command to run and stops.
set -euo pipefail
need=()
have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }
have_lib libusb-1.0.so.0 || need+=(libusb-1.0-0)
if [ "${1:-run}" = test ]; then
  command -v admesh >/dev/null || need+=(admesh)
  command -v prusa-slicer >/dev/null || need+=(prusa-slicer)
  command -v chromium >/dev/null || need+=(chromium)
fi
[ ${#need[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ]; then
  echo "tipforge needs Debian packages: ${need[*]}" >&2
  echo "install them with:  sudo apt-get install -y --no-install-recommends ${need[*]}" >&2
  exit 1
fi
echo "installing Debian packages: ${need[*]}"
export DEBIAN_FRONTEND=noninteractive
# apt and debconf talk on stderr even when quiet ("debconf: delaying package configuration"):
# their output is shown only when the install fails
log=$(mktemp)
trap 'rm -f "$log"' EXIT
if ! { apt-get update -qq && apt-get install -y -qq --no-install-recommends "${need[@]}"; } \
    >"$log" 2>&1; then
  cat "$log" >&2
  echo "tipforge: installing ${need[*]} failed (apt-get's output above)" >&2
  exit 1
fi

#!/usr/bin/env bash
# Installs the Debian 12 packages gfm builds against (needs root or sudo). Safe to re-run:
# does nothing when every package is already there. `install-deps.sh fuzz` adds what
# scripts/fuzz.sh needs.
set -euo pipefail
PACKAGES=(g++ cmake ninja-build pkg-config libeigen3-dev libspectra-dev libcgal-dev libflann-dev
          libopenmesh-dev libcli11-dev nlohmann-json3-dev libgtest-dev libopenmpi-dev openmpi-bin)
# "fuzz" (scripts/fuzz.sh): clang with libFuzzer and the sanitizer runtimes, and clang's OpenMP.
if [ "${1:-}" = "fuzz" ]; then PACKAGES+=(clang libclang-rt-14-dev libomp-14-dev); fi
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "installing: ${missing[*]}" >&2
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null

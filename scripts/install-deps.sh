#!/usr/bin/env bash
# Installs the Debian 12 packages gfm builds against (needs root or sudo). Safe to re-run:
# does nothing when every package is already there. The Python packages are for the module
# gfm (-DGFM_PYTHON=ON, docs/python.md) and its tests. Extras, any of them: `fuzz` adds what
# scripts/fuzz.sh and the sanitizer build need, `format` adds clang-format-14 (scripts/format.sh).
set -euo pipefail
PACKAGES=(g++ cmake ninja-build pkg-config dpkg-dev libeigen3-dev libspectra-dev libcgal-dev libflann-dev
          libopenmesh-dev libcli11-dev nlohmann-json3-dev libgtest-dev libopenmpi-dev openmpi-bin
          python3-dev pybind11-dev python3-pybind11 python3-numpy python3-pytest)
# "fuzz" (scripts/fuzz.sh): clang with libFuzzer and the sanitizer runtimes, and clang's OpenMP.
for extra in "$@"; do
  case "$extra" in
    fuzz) PACKAGES+=(clang libclang-rt-14-dev libomp-14-dev) ;;
    format) PACKAGES+=(clang-format-14) ;;
    *) echo "install-deps.sh: unknown extra '$extra' (fuzz, format)" >&2; exit 2 ;;
  esac
done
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

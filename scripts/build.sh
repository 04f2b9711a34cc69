#!/usr/bin/env bash
# Installs the dependencies and builds gfm into build/ (Release). Extra arguments go to cmake;
# GFM_TARGETS (space-separated) limits the build to those targets.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
# shellcheck disable=SC2086
cmake --build build ${GFM_TARGETS:+--target $GFM_TARGETS}

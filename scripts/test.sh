#!/usr/bin/env bash
# Installs the dependencies, builds, and runs the default test suite (ctest label "fast").
# In CI (CI=true) warnings are errors.
set -euo pipefail
cd "$(dirname "$0")/.."
extra=()
if [ "${CI:-}" = "true" ]; then extra+=(-DGFM_WERROR=ON); fi
bash scripts/build.sh "${extra[@]}"
cd build
ctest --output-on-failure -L fast -j 2 --timeout 600

#!/usr/bin/env bash
# Installs the dependencies, builds, and runs the default test suite (ctest label "fast").
# In CI (CI=true) warnings are errors.
set -euo pipefail
# Spinning OpenMP threads collapse on a shared or loaded machine (bench/README.md).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
cd "$(dirname "$0")/.."
extra=()
if [ "${CI:-}" = "true" ]; then extra+=(-DGFM_WERROR=ON); fi
bash scripts/build.sh "${extra[@]}"
cd build
ctest --output-on-failure -L fast -j 2 --timeout 600

#!/usr/bin/env bash
# Configures and builds build-fuzz/: clang with AddressSanitizer, UndefinedBehaviorSanitizer
# (any undefined behaviour stops the program) and libFuzzer's coverage instrumentation, -O1
# without NDEBUG, so that Eigen's and the library's assertions stay on. One sanitized compile
# of the library serves both the libFuzzer harnesses (scripts/fuzz.sh) and the sanitized test
# suite (scripts/sanitize.sh); the coverage counters cost the tests a little speed and change
# nothing else. On x86-64 the build is for x86-64-v2 (SSE4.2, no AVX, no FMA), the level no
# other build of CI runs at: the suite then also passes with another compiler and another
# vector width. In CI (CI=true) its warnings are errors, as in the GCC builds.
# Usage: scripts/asan-build.sh [TARGET...] (all targets by default).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh fuzz
options=(-DGFM_WERROR=OFF)
if [ "${CI:-}" = "true" ]; then options=(-DGFM_WERROR=ON); fi
if [ "$(uname -m)" = "x86_64" ]; then options+=(-DGFM_MARCH=x86-64-v2); fi
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1" "${options[@]}" -DGFM_FUZZ=ON -DGFM_BUILD_TESTS=ON >/dev/null
args=()
if [ $# -gt 0 ]; then args+=(--target "$@"); fi
if [ -n "${GFM_JOBS:-}" ]; then args+=(-j "$GFM_JOBS"); fi
cmake --build build-fuzz "${args[@]}"

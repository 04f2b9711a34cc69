#!/usr/bin/env bash
# Installs the dependencies, builds, and runs the default test suite (ctest label "fast").
# In CI (CI=true) every C++ file must be formatted (scripts/format.sh --check), warnings are
# errors, and more builds guard the instruction sets: x86-64-v2
# (SSE4.2, no AVX), which runs on every x86-64 CPU in use and whose test suite is run too,
# and whichever of x86-64-v3 (AVX2) and x86-64-v4 (AVX-512) the native build does not stand
# for, compiled with -Werror but not run (the CPU may not have it). A warning that only one
# instruction set shows thus fails CI on every machine. Then the default suite runs under
# ASan+UBSan (scripts/sanitize.sh, clang, build-fuzz/), and every libFuzzer harness of
# tests/fuzz runs for 30 s in that build (scripts/fuzz.sh; GFM_CI_FUZZ_SECONDS).
set -euo pipefail
# Spinning OpenMP threads collapse on a shared or loaded machine (bench/README.md).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
cd "$(dirname "$0")/.."
extra=()
if [ "${CI:-}" = "true" ]; then
  # Every C++ file is as .clang-format has it (scripts/format.sh formats them).
  echo "== clang-format: every C++ file formatted =="
  bash scripts/format.sh --check
  extra+=(-DGFM_WERROR=ON -DGFM_BUILD_BENCH=ON)
fi
bash scripts/build.sh "${extra[@]}"
(cd build && ctest --output-on-failure -L fast -j 2 --timeout 600)
if [ "${CI:-}" = "true" ]; then
  # The native build (benchmarks included) stands for the machine's own level: an AVX-512
  # machine's native code has the x86-64-v4 instructions (and more), any other x86-64 machine
  # of today's has x86-64-v3's. Eigen picks its kernels by those instruction sets, which is
  # where the level-only warnings come from. The level the native build does not stand for is
  # compiled here (both on a machine without AVX2), so that every level's kernels are
  # compiled on every machine.
  native="$(echo | "${CXX:-c++}" -march=native -dM -E - 2>/dev/null || true)"
  if grep -q '__AVX512F__' <<<"$native"; then levels=(x86-64-v2 x86-64-v3)
  elif grep -q '__AVX2__' <<<"$native"; then levels=(x86-64-v2 x86-64-v4)
  else levels=(x86-64-v2 x86-64-v3 x86-64-v4); fi
  for level in "${levels[@]}"; do
    echo "== -march=$level: compiling the whole tree with -Werror =="
    # Tests are listed when ctest runs, not after linking: a v4 test binary cannot run here.
    cmake -S . -B "build-$level" -G Ninja -DCMAKE_BUILD_TYPE=Release -DGFM_WERROR=ON -DGFM_MARCH="$level" \
      -DGFM_BUILD_BENCH=ON -DCMAKE_GTEST_DISCOVER_TESTS_DISCOVERY_MODE=PRE_TEST >/dev/null
    cmake --build "build-$level" >/dev/null || { cmake --build "build-$level"; exit 1; }
  done
  echo "== -march=x86-64-v2: the default test suite =="
  (cd build-x86-64-v2 && ctest --output-on-failure -L fast -j 2 --timeout 600)
  # The default suite under AddressSanitizer and UndefinedBehaviorSanitizer (clang, -O1,
  # build-fuzz/), then every libFuzzer harness of tests/fuzz for a short run in the same build.
  echo "== ASan+UBSan (clang): the default test suite =="
  bash scripts/sanitize.sh
  echo "== libFuzzer harnesses: ${GFM_CI_FUZZ_SECONDS:-30} s each, two at a time =="
  bash scripts/fuzz.sh "${GFM_CI_FUZZ_SECONDS:-30}"
fi

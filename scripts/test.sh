#!/usr/bin/env bash
# Installs the dependencies, builds, and runs the default test suite (ctest label "fast").
# In CI (CI=true) every C++ file must be formatted (scripts/format.sh --check), warnings are
# errors, benchmarks are built too (natively), the installed package builds and runs the C++
# example (scripts/check-install.sh), the Debian packages install and run
# (scripts/check-deb.sh), and the x86-64 levels in use are covered: the native build stands
# for the machine's own level (x86-64-v3, AVX2, or x86-64-v4, AVX-512); the other of those two
# is compiled with GCC and -Werror but not run (the CPU may not have it), so that a warning only
# one AVX level shows fails CI on every machine; and the default suite
# (less the learned-quality tests) runs again under ASan+UBSan in a clang build for x86-64-v2
# with -Werror (SSE4.2, no AVX: scripts/sanitize.sh, build-fuzz/), so that it also passes with
# another compiler, another vector width and no fused multiply-adds. GCC does not compile
# x86-64-v2 in CI. Every libFuzzer harness of tests/fuzz then runs for 30 s in that build
# (scripts/fuzz.sh; GFM_CI_FUZZ_SECONDS).
set -euo pipefail
# Spinning OpenMP threads collapse on a shared or loaded machine (bench/README.md).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
cd "$(dirname "$0")/.."
# Each step's wall time, printed at the end of the run (and when a step fails).
steps=()
run_start=$SECONDS
step() {  # step NAME COMMAND...: runs COMMAND, keeps NAME's time
  local name="$1" t0=$SECONDS
  shift
  "$@" || { steps+=("$(printf '%6d s  %s (failed)' $((SECONDS - t0)) "$name")"); report; exit 1; }
  steps+=("$(printf '%6d s  %s' $((SECONDS - t0)) "$name")")
}
report() {
  echo "== time by step =="
  printf '%s\n' "${steps[@]}"
  printf '%6d s  in all\n' $((SECONDS - run_start))
}
extra=()
if [ "${CI:-}" = "true" ]; then
  # Every C++ file is as .clang-format has it (scripts/format.sh formats them), and every
  # include follows the library's layers (scripts/check-layers.sh).
  echo "== clang-format: every C++ file formatted =="
  step "clang-format check" bash scripts/format.sh --check
  echo "== the layers: no include goes upwards =="
  step "layers check" bash scripts/check-layers.sh
  extra+=(-DGFM_WERROR=ON -DGFM_BUILD_BENCH=ON)
fi
# The Python module (python/, docs/python.md) is built with the rest when the system's
# interpreter has pybind11, numpy and pytest (install-deps.sh installs them); its pytest suite
# is one test of the same ctest run (Python.Pytest, label fast).
bash scripts/install-deps.sh
if /usr/bin/python3 -c 'import pybind11, numpy, pytest' 2>/dev/null; then
  extra+=(-DGFM_PYTHON=ON -DPython_EXECUTABLE=/usr/bin/python3)
fi
step "native build" bash scripts/build.sh "${extra[@]}"
step "native suite" bash -c 'cd build && ctest --output-on-failure -L fast -j 2 --timeout 600'
if [ "${CI:-}" = "true" ]; then
  # The installed package as a user's project meets it (find_package(gfm), examples/cpp).
  echo "== the installed package: examples/cpp built against it and run =="
  step "install check" bash scripts/check-install.sh build
  # The Debian packages of that build, installed with apt and run, then removed.
  echo "== the Debian packages: cpack -G DEB, apt-get install, the tools and examples/cpp from /usr =="
  step "Debian package check" bash scripts/check-deb.sh build
fi
if [ "${CI:-}" = "true" ]; then
  # The native build (benchmarks included) stands for the machine's own level: an AVX-512
  # machine's native code has the x86-64-v4 instructions (and more), any other x86-64 machine
  # of today's has x86-64-v3's. Eigen picks its kernels by those instruction sets, which is
  # where the level-only warnings come from. The level the native build does not stand for is
  # compiled here (both on a machine without AVX2): library, tools and tests (the benchmarks
  # only in the native build). x86-64-v2 is the sanitized build's level (scripts/asan-build.sh).
  native="$(echo | "${CXX:-c++}" -march=native -dM -E - 2>/dev/null || true)"
  if grep -q '__AVX512F__' <<<"$native"; then levels=(x86-64-v3)
  elif grep -q '__AVX2__' <<<"$native"; then levels=(x86-64-v4)
  else levels=(x86-64-v3 x86-64-v4); fi
  for level in "${levels[@]}"; do
    echo "== -march=$level: compiling the library, the tools and the tests with -Werror =="
    # Tests are listed when ctest runs, not after linking: a v4 test binary cannot run here.
    cmake -S . -B "build-$level" -G Ninja -DCMAKE_BUILD_TYPE=Release -DGFM_WERROR=ON -DGFM_MARCH="$level" \
      -DCMAKE_GTEST_DISCOVER_TESTS_DISCOVERY_MODE=PRE_TEST >/dev/null
    step "-march=$level build" bash -c "cmake --build build-$level >/dev/null || { cmake --build build-$level; exit 1; }"
  done
  # The default suite under AddressSanitizer and UndefinedBehaviorSanitizer (clang, -O1,
  # x86-64-v2, build-fuzz/), then every libFuzzer harness of tests/fuzz for a short run in the
  # same build.
  echo "== ASan+UBSan (clang, -march=x86-64-v2): the default test suite =="
  step "ASan+UBSan build and suite" bash scripts/sanitize.sh
  echo "== libFuzzer harnesses: ${GFM_CI_FUZZ_SECONDS:-30} s each, two at a time =="
  step "libFuzzer runs" bash scripts/fuzz.sh "${GFM_CI_FUZZ_SECONDS:-30}"
fi
report

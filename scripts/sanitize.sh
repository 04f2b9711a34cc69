#!/usr/bin/env bash
# The default test suite (ctest label "fast") under AddressSanitizer and
# UndefinedBehaviorSanitizer, in the clang build scripts/asan-build.sh makes (build-fuzz/,
# shared with the libFuzzer harnesses). Undefined behaviour stops its program and fails the
# test; so does a leak, except for the memory Open MPI keeps until exit
# (tests/sanitize/lsan.supp). Extra arguments go to ctest. Usage: scripts/sanitize.sh [ARGS...]
set -euo pipefail
cd "$(dirname "$0")/.."
# Spinning OpenMP threads collapse on a shared or loaded machine (bench/README.md).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
bash scripts/asan-build.sh
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1}"
export LSAN_OPTIONS="${LSAN_OPTIONS:-suppressions=$PWD/tests/sanitize/lsan.supp:print_suppressions=0}"
# Left out: the two learned-quality tests (tests/match/test_learned_quality.cpp). They train a
# model for about 400 steps, which the sanitizers slow from minutes to about an hour, and what
# they check is the quality of what is learned; the training code they run is run under the
# sanitizers by the TrainApp, MpiApp and GeomFmaps tests.
(cd build-fuzz && ctest --output-on-failure -L fast -E 'LearnedQuality' -j 2 --timeout 900 "$@")

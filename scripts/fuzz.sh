#!/usr/bin/env bash
# Builds the libFuzzer harnesses of tests/fuzz (clang, ASan+UBSan, build-fuzz/, made by
# scripts/asan-build.sh) and runs each for SECONDS (default 30), two at a time.
# Usage: scripts/fuzz.sh [SECONDS [HARNESS...]]
# Harnesses: mesh correspondence model_file config (all by default). Each run starts from the
# seeds (tests/fuzz/corpus/NAME and the binary ones fuzz_seeds writes) and from the corpus
# earlier runs left in build-fuzz/corpus/NAME; a finding lands in build-fuzz/artifacts/ and
# the script exits 1 after printing its log. tests/fuzz/README.md has the figures.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-30}"
shift || true
harnesses=("$@")
if [ ${#harnesses[@]} -eq 0 ]; then harnesses=(mesh correspondence model_file config); fi
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
B=build-fuzz
targets=(fuzz_seeds)
for h in "${harnesses[@]}"; do targets+=("fuzz_$h"); done
bash scripts/asan-build.sh "${targets[@]}"
"$B/tests/fuzz/fuzz_seeds" "$B/seeds" >/dev/null
mkdir -p "$B/artifacts" "$B/logs"

max_len() {
  case "$1" in
    config) echo 16384 ;;
    *) echo 65536 ;;
  esac
}

run() {
  local h="$1" tmp
  tmp="$(mktemp -d /dev/shm/gfm-fuzz-XXXXXX 2>/dev/null || mktemp -d)"
  mkdir -p "$B/corpus/$h"
  local seeds=(tests/fuzz/corpus/"$h")
  if [ -d "$B/seeds/$h" ]; then seeds+=("$B/seeds/$h"); fi
  [ -d "${seeds[0]}" ] || seeds=("${seeds[@]:1}")
  local rc=0
  GFM_FUZZ_TMPDIR="$tmp" ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1}" \
    "$B/tests/fuzz/fuzz_$h" -max_total_time="$seconds" -max_len="$(max_len "$h")" -rss_limit_mb=2048 -timeout=10 \
    -print_final_stats=1 -artifact_prefix="$B/artifacts/$h-" "$B/corpus/$h" "${seeds[@]}" >"$B/logs/$h.log" 2>&1 || rc=$?
  rm -rf "$tmp"
  return "$rc"
}

summary() {
  local h="$1" log="$B/logs/$1.log"
  local execs rate cov ft
  execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)"
  rate="$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)"
  cov="$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2 || true)"
  ft="$(grep -o 'ft: [0-9]*' "$log" | tail -1 | cut -d' ' -f2 || true)"
  echo "fuzz_$h: ${seconds} s, ${execs:-?} executions, ${rate:-?} exec/s, cov ${cov:-?}, ft ${ft:-?}"
}

failed=0
for ((i = 0; i < ${#harnesses[@]}; i += 2)); do
  pids=()
  names=()
  for h in "${harnesses[@]:i:2}"; do
    run "$h" &
    pids+=($!)
    names+=("$h")
  done
  for j in "${!pids[@]}"; do
    if wait "${pids[$j]}"; then
      summary "${names[$j]}"
    else
      echo "== fuzz_${names[$j]} found a problem (log: $B/logs/${names[$j]}.log) ==" >&2
      tail -60 "$B/logs/${names[$j]}.log" >&2
      failed=1
    fi
  done
done
exit "$failed"

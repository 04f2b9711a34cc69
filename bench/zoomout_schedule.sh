#!/usr/bin/env bash
# Accuracy per second of ZoomOut schedules on FAUST_r test pairs: for each schedule, matches
# the first N_PAIRS of the 190 test pairs (in order: same-subject and cross-subject pairs
# mixed) and scores them with gfm-eval (exact geodesics, cached).
#
#   bench/zoomout_schedule.sh /path/to/FAUST_r [N_PAIRS] [SCHEDULE ...]
set -euo pipefail
ROOT=${1:?usage: bench/zoomout_schedule.sh FAUST_R_ROOT [N_PAIRS] [SCHEDULE ...]}
N=${2:-30}
shift $(( $# >= 2 ? 2 : 1 ))
SCHEDULES=("$@")
[ ${#SCHEDULES[@]} -gt 0 ] || SCHEDULES=(none 30:100:1 30:100:2 30:100:5 30:100:10 20:100:1 30:60:1 30:150:2)
cd "$(dirname "$0")/.."
[ -x build/gfm-match ] || bash scripts/build.sh
OUT=bench/out/zoomout_schedule
export GFM_CACHE_DIR="${GFM_CACHE_DIR:-bench/out/cache}"
mapfile -t TEST < "$ROOT/splits/test.txt"
pairs=()
for ((i = 0; i < ${#TEST[@]}; i++)); do
  for ((j = i + 1; j < ${#TEST[@]}; j++)); do pairs+=("${TEST[$i]} ${TEST[$j]}"); done
done
# Spread the subset over the list so that it holds both kinds of pairs.
stride=$(( ${#pairs[@]} / N )); [ "$stride" -ge 1 ] || stride=1
printf '%-12s %8s %12s %14s\n' schedule pairs "s per pair" "error x100"
for s in "${SCHEDULES[@]}"; do
  dir="$OUT/${s//:/-}"
  rm -rf "$dir"; mkdir -p "$dir"
  opts=()
  if [ "$s" = none ]; then opts+=(--no-zoomout); else opts+=(--zoomout "$s"); fi
  t0=$(date +%s.%N); n=0
  for ((p = 0; p < ${#pairs[@]} && n < N; p += stride)); do
    read -r a b <<< "${pairs[$p]}"
    ./build/gfm-match "$ROOT/off/$a.off" "$ROOT/off/$b.off" "$dir/${a}_${b}.map" -q "${opts[@]}"
    n=$((n + 1))
  done
  t1=$(date +%s.%N)
  err=$(./build/gfm-eval dataset --root "$ROOT" --maps "$dir" -q | tail -n 1 | sed -E 's/.*x100: ([0-9.]+).*/\1/')
  awk -v s="$s" -v n="$n" -v a="$t0" -v b="$t1" -v e="$err" 'BEGIN { printf "%-12s %8d %12.2f %14s\n", s, n, (b - a) / n, e }'
done

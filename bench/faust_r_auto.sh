#!/usr/bin/env bash
# The automatic (learning-free) pipeline over the paper's FAUST_r test pairs: all 190
# unordered pairs of tr_reg_080..099, matched with gfm-match and scored with gfm-eval,
# printing the table line next to the paper's ZoomOut row (6.1).
#
#   bench/faust_r_auto.sh /path/to/FAUST_r [OUT_DIR] [extra gfm-match options...]
#
# Bases are cached in $GFM_CACHE_DIR (default OUT_DIR/cache); geodesic data in the same
# cache, so a second run skips both. Times each stage.
set -euo pipefail
# Spinning OpenMP threads collapse on a shared or loaded machine (bench/README.md).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
ROOT=${1:?usage: bench/faust_r_auto.sh FAUST_R_ROOT [OUT_DIR] [gfm-match options]}
OUT=${2:-bench/out/faust_r_auto}
shift $(( $# >= 2 ? 2 : 1 ))
cd "$(dirname "$0")/.."
[ -x build/gfm-match ] || bash scripts/build.sh
export GFM_CACHE_DIR="${GFM_CACHE_DIR:-$OUT/cache}"
mkdir -p "$OUT/maps"
mapfile -t TEST < "$ROOT/splits/test.txt"
start=$(date +%s.%N)
n=0
for ((i = 0; i < ${#TEST[@]}; i++)); do
  for ((j = i + 1; j < ${#TEST[@]}; j++)); do
    a=${TEST[$i]}; b=${TEST[$j]}
    ./build/gfm-match "$ROOT/off/$a.off" "$ROOT/off/$b.off" "$OUT/maps/${a}_${b}.map" -q "$@"
    n=$((n + 1))
    printf '\rmatched %d pairs' "$n" >&2
  done
done
echo >&2
matched=$(date +%s.%N)
./build/gfm-eval dataset --root "$ROOT" --maps "$OUT/maps" --split test \
  --json "$OUT/eval.json" --csv "$OUT/curve.csv" --svg "$OUT/curve.svg" --label "gfm auto" | tail -n 1
done_t=$(date +%s.%N)
awk -v n="$n" -v s="$start" -v m="$matched" -v d="$done_t" 'BEGIN {
  printf "pairs: %d; matching %.1f s, evaluation %.1f s, total %.1f s (paper, ZoomOut row: 6.1)\n", n, m - s, d - m, d - s }'

#!/usr/bin/env bash
# The automatic (learning-free) pipeline over FAUST_r: matched with gfm-match (batch mode) and
# scored with gfm-eval, printing the table line next to the paper's ZoomOut row (6.1).
#
#   [PAIRS=test|val] bench/faust_r_auto.sh /path/to/FAUST_r [OUT_DIR] [extra gfm-match options...]
#
# PAIRS=test (default): the paper's 190 test pairs, all unordered pairs of tr_reg_080..099.
# PAIRS=val: the 190 unordered pairs of tr_reg_060..079, training shapes (two people, like the
# test split), on which the pipeline's options are chosen; the test pairs are not looked at.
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
case ${PAIRS:-test} in
  test) mapfile -t SHAPES < "$ROOT/splits/test.txt" ;;
  val) SHAPES=(); for i in $(seq 60 79); do SHAPES+=("tr_reg_0$i"); done ;;
  *) echo "PAIRS must be test or val" >&2; exit 2 ;;
esac
maps="$OUT/maps-${PAIRS:-test}"
mkdir -p "$maps"
pairs="$OUT/pairs-${PAIRS:-test}.txt"
: > "$pairs"
for ((i = 0; i < ${#SHAPES[@]}; i++)); do
  for ((j = i + 1; j < ${#SHAPES[@]}; j++)); do echo "${SHAPES[$i]} ${SHAPES[$j]}" >> "$pairs"; done
done
n=$(wc -l < "$pairs")
start=$(date +%s.%N)
./build/gfm-match --dataset "$ROOT" --pairs "$pairs" --out-dir "$maps" -q "$@"
matched=$(date +%s.%N)
./build/gfm-eval dataset --root "$ROOT" --maps "$maps" \
  --json "$maps.json" --csv "$maps.csv" --svg "$maps.svg" --label "gfm auto" | tail -n 1
done_t=$(date +%s.%N)
awk -v n="$n" -v s="$start" -v m="$matched" -v d="$done_t" 'BEGIN {
  printf "pairs: %d; matching %.1f s, evaluation %.1f s, total %.1f s (paper, ZoomOut row: 6.1)\n", n, m - s, d - m, d - s }'

#!/usr/bin/env bash
# The accuracy cost of sampled ZoomOut on FAUST_r, where the exact variant is the reference:
# the same N_PAIRS test pairs (spread over the 190, same- and cross-subject) matched with the
# default pipeline and each --zoomout-samples value (0 = exact), scored with gfm-eval (exact
# geodesics, cached). Prints, per value: pairs, s per pair (matching, bases cached), the mean
# geodesic error x100 and its symmetry-tolerant variant.
#
#   bench/zoomout_samples.sh /path/to/FAUST_r [N_PAIRS] [SAMPLES ...]   (default: 32 pairs; 0 1000 3000)
set -euo pipefail
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
ROOT=${1:?usage: bench/zoomout_samples.sh FAUST_R_ROOT [N_PAIRS] [SAMPLES ...]}
N=${2:-32}
shift $(( $# >= 2 ? 2 : 1 ))
SAMPLES=("$@")
[ ${#SAMPLES[@]} -gt 0 ] || SAMPLES=(0 1000 3000)
cd "$(dirname "$0")/.."
[ -x build/gfm-match ] || bash scripts/build.sh
OUT=bench/out/zoomout_samples
export GFM_CACHE_DIR="${GFM_CACHE_DIR:-bench/out/cache}"
mkdir -p "$OUT"
mapfile -t TEST < "$ROOT/splits/test.txt"
all=()
for ((i = 0; i < ${#TEST[@]}; i++)); do
  for ((j = i + 1; j < ${#TEST[@]}; j++)); do all+=("${TEST[$i]} ${TEST[$j]}"); done
done
stride=$(( ${#all[@]} / N )); [ "$stride" -ge 1 ] || stride=1
pairs="$OUT/pairs.txt"
: > "$pairs"
for ((p = 0, n = 0; p < ${#all[@]} && n < N; p += stride, n++)); do echo "${all[$p]}" >> "$pairs"; done
n=$(wc -l < "$pairs")
# Bases first, so that no row's time includes computing them.
./build/gfm-match --dataset "$ROOT" --pairs "$pairs" --out-dir "$OUT" --no-zoomout -q
printf '%-8s %6s %12s %12s %12s\n' samples pairs "s per pair" "error x100" "sym x100"
for s in "${SAMPLES[@]}"; do
  dir="$OUT/samples-$s"
  rm -rf "$dir"; mkdir -p "$dir"
  t0=$(date +%s.%N)
  ./build/gfm-match --dataset "$ROOT" --pairs "$pairs" --out-dir "$dir" --zoomout-samples "$s" -q
  t1=$(date +%s.%N)
  line=$(./build/gfm-eval dataset --root "$ROOT" --maps "$dir" --json "$dir.json" -q | tail -n 1)
  err=$(sed -E 's/.*x100: ([0-9.]+) .*/\1/' <<< "$line")
  sym=$(sed -E 's/.*symmetric: ([0-9.n/a]+)\).*/\1/' <<< "$line")
  awk -v s="$s" -v n="$n" -v a="$t0" -v b="$t1" -v e="$err" -v y="$sym" \
    'BEGIN { printf "%-8s %6d %12.2f %12s %12s\n", s, n, (b - a) / n, e, y }'
done

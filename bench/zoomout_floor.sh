#!/usr/bin/env bash
# ZoomOut from the ground-truth functional map on the test pairs of a FAUST_r-style dataset:
# the error a network would get if it predicted C_gt exactly. For each unordered test pair
# A < B it scores four sets of maps with gfm-eval (exact geodesics):
#   A -> B measured on B, and B -> A measured on A (the authors' direction);
#   each as the point map of C_gt at k0 ("none") and after ZoomOut (the schedule).
#
#   bench/zoomout_floor.sh FAUST_R_ROOT [SCHEDULE] [MASS]      (defaults 30:100:1 lumped)
set -euo pipefail
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
ROOT=${1:?usage: bench/zoomout_floor.sh FAUST_R_ROOT [SCHEDULE] [MASS]}
SCHEDULE=${2:-30:100:1}
MASS=${3:-lumped}
cd "$(dirname "$0")/.."
root=$(pwd)
build="$root/build-bench"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DGFM_BUILD_BENCH=ON -DGFM_BUILD_TESTS=OFF >/dev/null
cmake --build "$build" --target bench_zoomout_gt gfm-eval >/dev/null
CACHE=${GFM_CACHE_DIR:-$HOME/.cache/gfm}
OUT="$root/bench/out/zoomout_floor"
printf '%-9s %-8s %12s %12s\n' direction refine "error x100" "symmetric"
for dir in forward reverse; do
  for z in none zoomout; do
    maps="$OUT/${MASS}-${SCHEDULE//:/-}-$dir-$z"
    rm -rf "$maps"
    opts=(--out "$maps" --mass "$MASS" --cache "$CACHE" --zoomout "$SCHEDULE")
    [ $dir = reverse ] && opts+=(--reverse)
    [ $z = none ] && opts+=(--no-zoomout)
    "$build/bench/bench_zoomout_gt" "$ROOT" "${opts[@]}" 2>/dev/null
    line=$("$build/gfm-eval" dataset --root "$ROOT" --maps "$maps" --split test -q --cache-dir "$CACHE" | tail -n 1)
    err=$(sed -E 's/.*x100: ([0-9.]+) .*/\1/' <<< "$line")
    sym=$(sed -E 's/.*symmetric: ([0-9.]+)\).*/\1/' <<< "$line")
    label=$([ $dir = forward ] && echo "A->B" || echo "B->A")
    printf '%-9s %-8s %12s %12s\n' "$label" "$z" "$err" "$sym"
  done
done

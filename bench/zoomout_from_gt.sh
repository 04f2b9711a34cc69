#!/usr/bin/env bash
# ZoomOut from the ground-truth functional map on the test pairs of a FAUST_r-style dataset
# (bench_zoomout_gt): what a network that predicted the ground truth exactly would start from.
# For each unordered test pair A < B it scores four sets of maps with gfm-eval (exact geodesics):
#   A -> B measured on B, and B -> A measured on A (the authors' direction);
#   each as the point map of the ground-truth map at k0 ("none") and after ZoomOut.
#
#   bench/zoomout_from_gt.sh FAUST_R_ROOT [SCHEDULE] [MASS]      (defaults 30:100:1 lumped)
set -euo pipefail
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
ROOT=$(realpath "${1:?usage: bench/zoomout_from_gt.sh FAUST_R_ROOT [SCHEDULE] [MASS]}")
SCHEDULE=${2:-30:100:1}
MASS=${3:-lumped}
cd "$(dirname "$0")/.."
root=$(pwd)
build="$root/build-bench"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DGFM_BUILD_BENCH=ON -DGFM_BUILD_TESTS=OFF >/dev/null
cmake --build "$build" --target bench_zoomout_gt gfm-eval >/dev/null
CACHE=${GFM_CACHE_DIR:-$HOME/.cache/gfm}
OUT="$root/bench/out/zoomout_from_gt"
mkdir -p "$OUT"
printf '%-9s %-8s %12s %12s\n' direction refine "error x100" "symmetric"
for dir in forward reverse; do
  for z in none zoomout; do
    name="${MASS}-${SCHEDULE//:/-}-$dir-$z"
    maps="$OUT/$name"
    rm -rf "$maps"
    opts=(--out "$maps" --mass "$MASS" --cache "$CACHE" --zoomout "$SCHEDULE")
    [ $dir = reverse ] && opts+=(--reverse)
    [ $z = none ] && opts+=(--no-zoomout)
    if ! "$build/bench/bench_zoomout_gt" "$ROOT" "${opts[@]}" 2> "$OUT/$name.log"; then
      cat "$OUT/$name.log" >&2
      exit 1
    fi
    "$build/gfm-eval" dataset --root "$ROOT" --maps "$maps" --split test -q --cache-dir "$CACHE" \
      --json "$OUT/$name.json" > /dev/null
    label=$([ $dir = forward ] && echo "A->B" || echo "B->A")
    python3 - "$label" "$z" "$OUT/$name.json" <<'PY'
import json, sys
label, z, path = sys.argv[1:]
j = json.load(open(path))
print(f"{label:9} {z:8} {j['mean_x100']:12.3f} {j['mean_sym_x100']:12.3f}")
PY
  done
done

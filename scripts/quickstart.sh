#!/usr/bin/env bash
# The main job on data the project makes itself: installs the dependencies, builds gfm,
# generates a small family of deformed, independently re-meshed shapes with ground truth
# (gfm-synth), matches every test pair with the automatic pipeline (gfm-match), and scores
# the maps against the ground truth (gfm-eval), with and without ZoomOut.
set -euo pipefail
cd "$(dirname "$0")/.."
GFM_TARGETS="gfm-synth gfm-match gfm-eval" bash scripts/build.sh
DATA=data/generated/synth
MAPS=data/generated/maps
export GFM_CACHE_DIR="${GFM_CACHE_DIR:-data/generated/cache}"
if [ ! -f "$DATA/splits/test.txt" ]; then
  ./build/gfm-synth "$DATA" --shapes 12 --test 4 --seed 1
fi
mapfile -t TEST < "$DATA/splits/test.txt"
for variant in zoomout plain; do
  mkdir -p "$MAPS/$variant"
  opts=()
  [ "$variant" = plain ] && opts+=(--no-zoomout)
  for ((i = 0; i < ${#TEST[@]}; i++)); do
    for ((j = i + 1; j < ${#TEST[@]}; j++)); do
      a=${TEST[$i]}; b=${TEST[$j]}
      ./build/gfm-match "$DATA/off/$a.off" "$DATA/off/$b.off" "$MAPS/$variant/${a}_${b}.map" -q "${opts[@]}"
    done
  done
done
echo
echo "== automatic pipeline on the synthetic test pairs (mean geodesic error x100) =="
for variant in plain zoomout; do
  echo "-- $variant"
  ./build/gfm-eval dataset --root "$DATA" --maps "$MAPS/$variant" --split test -q \
    --json "$MAPS/$variant.json" --svg "$MAPS/$variant.svg" --label "$variant" | tail -n 1
done

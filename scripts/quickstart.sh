#!/usr/bin/env bash
# The main job on data the project makes itself: installs the dependencies, builds gfm,
# generates a family of deformed, independently re-meshed shapes with ground truth
# (gfm-synth), trains a small GeomFmaps model on its training split for a few minutes
# (gfm-train), matches every test pair with the learned model and with the automatic
# pipeline (gfm-match, batch mode), and scores all of them (gfm-eval), with and without
# ZoomOut. Environment: GFM_QS_SHAPES (32), GFM_QS_TEST (8), GFM_QS_EPOCHS (20).
set -euo pipefail
# Spinning OpenMP threads collapse on a shared or loaded machine (bench/README.md).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
cd "$(dirname "$0")/.."
GFM_TARGETS="gfm-synth gfm-match gfm-eval gfm-train" bash scripts/build.sh
SHAPES=${GFM_QS_SHAPES:-32}
NTEST=${GFM_QS_TEST:-8}
EPOCHS=${GFM_QS_EPOCHS:-20}
DATA=data/generated/synth-$SHAPES
OUT=data/generated/quickstart
export GFM_CACHE_DIR="${GFM_CACHE_DIR:-data/generated/cache}"
if [ ! -f "$DATA/splits/test.txt" ]; then
  ./build/gfm-synth "$DATA" --shapes "$SHAPES" --test "$NTEST" --seed 1 -q
fi
mkdir -p "$OUT"

echo "== training on the $((SHAPES - NTEST)) training shapes ($EPOCHS epochs) =="
./build/gfm-train --dataset "$DATA" --output "$OUT/model" --epochs "$EPOCHS" --val-pairs 0 \
  --cache-dir "$GFM_CACHE_DIR"

match() {  # match VARIANT [gfm-match options...]: every test pair into $OUT/maps/VARIANT
  local variant=$1
  shift
  mkdir -p "$OUT/maps/$variant"
  ./build/gfm-match --dataset "$DATA" --split test --out-dir "$OUT/maps/$variant" -q "$@"
}
match learned --model "$OUT/model/model.gfm" --no-zoomout
match learned+zoomout --model "$OUT/model/model.gfm"
match automatic --no-zoomout
match automatic+zoomout

echo
echo "== synthetic test pairs: mean geodesic error x100 (exact geodesics, unit-area target) =="
for variant in learned learned+zoomout automatic automatic+zoomout; do
  printf '%-18s ' "$variant"
  ./build/gfm-eval dataset --root "$DATA" --maps "$OUT/maps/$variant" --split test -q \
    --json "$OUT/$variant.json" --csv "$OUT/$variant.csv" --label "$variant" | tail -n 1
done
./build/gfm-eval dataset --root "$DATA" --maps "$OUT/maps/learned+zoomout" --split test -q \
  --label learned+zoomout --svg "$OUT/curves.svg" \
  --compare learned="$OUT/learned.csv" --compare automatic+zoomout="$OUT/automatic+zoomout.csv" >/dev/null
echo "cumulative curves: $OUT/curves.svg"

#!/usr/bin/env bash
# Training without ground truth on the rotated quickstart family (gfm-synth --pose any): each
# configuration is trained by gfm-train on a copy of the family without corres/, then its maps
# of the family's test pairs are scored against the ground truth, beside the automatic
# pipeline's: from the layer's map with ZoomOut (the headline) and without, and from the
# features' nearest neighbours with ZoomOut (gfm-match --extract features). Each line also
# gives the last step's bijectivity and orthogonality terms (both directions summed): at
# 2(k - 1) the layer's map has collapsed to the constant function's e0 e0^T (docs/method.md).
#
#   bench/unsupervised_synth.sh OUT_DIR [FAMILY_SEED] [TRAINING_SEED]
#
# FAMILY_SEED 2 (the default) is the validation family the --loss unsupervised preset was
# chosen on; 1 is the family of tests/match/test_learned_quality.cpp. CONFIGS (one per line,
# NAME then gfm-train options) overrides the list below.
set -euo pipefail
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
OUT=${1:?usage: bench/unsupervised_synth.sh OUT_DIR [FAMILY_SEED] [TRAINING_SEED]}
FAMILY_SEED=${2:-2}
SEED=${3:-1}
cd "$(dirname "$0")/.."
[ -x build/gfm-train ] && [ -x build/gfm-match ] && [ -x build/gfm-eval ] && [ -x build/gfm-synth ] || bash scripts/build.sh
B=$PWD/build
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
cache="$OUT/cache"
fam="$OUT/family-$FAMILY_SEED"
if [ ! -d "$fam" ]; then
  "$B/gfm-synth" "$fam" --shapes 16 --test 4 --pose any --bend 1.5 --twist 1.2 --seed "$FAMILY_SEED" -q
fi
nogt="$fam-without-corres"
if [ ! -d "$nogt" ]; then
  mkdir -p "$nogt"
  cp -r "$fam/off" "$fam/splits" "$nogt/"
fi
net="--backbone diffusionnet --diffusion-width 32 --input-features 32 --epochs 12"
CONFIGS=${CONFIGS:-"structural --loss unsupervised --w-coupling 0 --orient 0 $net
c1-s500 --loss unsupervised --w-coupling 1 --coupling-samples 500 $net
c3-s500 --loss unsupervised --w-coupling 3 --coupling-samples 500 $net
c3-s200 --loss unsupervised --w-coupling 3 $net
c10-s200 --loss unsupervised $net
c30-s200 --loss unsupervised --w-coupling 30 $net
c10-alone --loss unsupervised --w-bijectivity 0 --w-orthogonality 0 $net"}

score() {  # score MAPS: the mean and the worst pair, x100
  "$B/gfm-eval" dataset --root "$fam" --maps "$1" --split test --threads 1 -q --cache-dir "$cache" \
    --json "$1.json" > /dev/null
  python3 - "$1.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
print(f"{j['mean_x100']:.2f} {max(p['mean_x100'] for p in j['pairs']):.2f}")
PY
}

auto="$OUT/f$FAMILY_SEED-automatic"
if [ ! -f "$auto.json" ]; then
  mkdir -p "$auto"
  "$B/gfm-match" --dataset "$fam" --split test --out-dir "$auto" --cache-dir "$cache" --threads 1 -q
fi
echo "family $FAMILY_SEED, automatic pipeline: mean worst = $(score "$auto")"
while read -r name opts; do
  [ -z "$name" ] && continue
  run="$OUT/f$FAMILY_SEED-s$SEED-$name"
  rm -rf "$run" "$run.maps"
  mkdir -p "$run.maps"
  start=$(date +%s)
  # shellcheck disable=SC2086
  "$B/gfm-train" --dataset "$nogt" --output "$run" --cache-dir "$cache" --val-pairs 0 --threads 1 -q \
    --seed "$SEED" $opts
  end=$(date +%s)
  "$B/gfm-match" --dataset "$fam" --split test --out-dir "$run.maps" --model "$run/model.gfm" \
    --cache-dir "$cache" --threads 1 -q
  mkdir -p "$run.plain" "$run.features"
  "$B/gfm-match" --dataset "$fam" --split test --out-dir "$run.plain" --model "$run/model.gfm" \
    --cache-dir "$cache" --threads 1 -q --no-zoomout
  "$B/gfm-match" --dataset "$fam" --split test --out-dir "$run.features" --model "$run/model.gfm" \
    --cache-dir "$cache" --threads 1 -q --extract features
  terms=$(tail -n 1 "$run/log.jsonl" | python3 -c "
import json, sys
t = json.load(sys.stdin).get('loss_terms', {})
print(' '.join(f'{k} {v:.2f}' for k, v in sorted(t.items()) if k in ('bijectivity', 'orthogonality')))")
  echo "family $FAMILY_SEED, seed $SEED, $name ($opts): mean worst = $(score "$run.maps"), without ZoomOut" \
    "$(score "$run.plain"), features + ZoomOut $(score "$run.features"); last step: $terms;" \
    "training $((end - start)) s"
done <<< "$CONFIGS"

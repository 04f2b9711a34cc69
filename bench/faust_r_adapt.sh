#!/usr/bin/env bash
# Adaptation to each pair (gfm-match --adapt N) of a trained model on FAUST_r: for each N, the
# pairs are matched with ZoomOut (and without, PLAIN=1) and scored with exact geodesics; the
# matching time per pair includes the N steps.
#
#   bench/faust_r_adapt.sh FAUST_R_ROOT MODEL OUT_DIR [N ...]
#
# N defaults to "0 5 10 20". PAIRS: a file of "SOURCE TARGET" names (the default: the 190 test
# pairs). Choose N on held-out training shapes: a model from `VAL=holdout
# bench/faust_r_train.sh` with PAIRS=OUT/pairs-holdout.txt (its 45 pairs of tr_reg_070-079),
# never on the test pairs. LR (default 1e-4) is --adapt-lr, THREADS (default 2) gfm-match's
# --threads, EXTRACT (default fmap) its --extract. The script takes any dataset in the FAUST_r
# layout (a gfm-synth family too).
set -euo pipefail
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
ROOT=${1:?usage: bench/faust_r_adapt.sh FAUST_R_ROOT MODEL OUT_DIR [N ...]}
MODEL=${2:?usage: bench/faust_r_adapt.sh FAUST_R_ROOT MODEL OUT_DIR [N ...]}
OUT=${3:?usage: bench/faust_r_adapt.sh FAUST_R_ROOT MODEL OUT_DIR [N ...]}
shift 3
STEPS=("$@")
[ ${#STEPS[@]} -eq 0 ] && STEPS=(0 5 10 20)
cd "$(dirname "$0")/.."
[ -x build/gfm-match ] && [ -x build/gfm-eval ] || bash scripts/build.sh
export GFM_CACHE_DIR="${GFM_CACHE_DIR:-$OUT/cache}"
mkdir -p "$OUT"
set_opts=(--split test)
eval_opts=(--split test)
if [ -n "${PAIRS:-}" ]; then
  set_opts=(--pairs "$PAIRS")
  eval_opts=()  # the maps in the folder: those of the list
fi
modes=(zoomout)
[ "${PLAIN:-0}" = 1 ] && modes=(plain zoomout)
for n in "${STEPS[@]}"; do
  for z in "${modes[@]}"; do
    maps="$OUT/adapt-$n-$z"
    rm -rf "$maps"
    mkdir -p "$maps"
    zo=()
    [ "$z" = plain ] && zo=(--no-zoomout)
    t0=$(date +%s)
    ./build/gfm-match --dataset "$ROOT" "${set_opts[@]}" --out-dir "$maps" --model "$MODEL" --adapt "$n" \
      --adapt-lr "${LR:-1e-4}" --extract "${EXTRACT:-fmap}" --threads "${THREADS:-2}" -q "${zo[@]}"
    t1=$(date +%s)
    count=$(find "$maps" -name '*.map' | wc -l)
    printf 'adapt %-3s %-8s ' "$n" "$z"
    ./build/gfm-eval dataset --root "$ROOT" --maps "$maps" "${eval_opts[@]}" -q --label "adapt $n $z" \
      --json "$maps.json" | tail -n 1
    echo "adapt $n $z: $count pairs, matching $((t1 - t0)) s ($(( (t1 - t0) / (count > 0 ? count : 1) )) s a pair)," \
      "load average $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$OUT/times.txt"
  done
done

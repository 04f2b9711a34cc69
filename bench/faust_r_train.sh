#!/usr/bin/env bash
# Reproduction of the paper's FAUST_r result (Table 1): trains GeomFmaps on tr_reg_000-079,
# matches the 190 test pairs (all unordered pairs of tr_reg_080-099) with the model, without
# and with ZoomOut, and scores them with exact geodesics.
#
#   bench/faust_r_train.sh FAUST_R_ROOT [OUT_DIR] [extra gfm-train options...]
#
# Also (VARIANTS, space-separated; default "regularized"):
#   old        the same training with the old (FMNet) layer, lambda = 0 (the supplement's ablation)
#   orig       training on FAUST_orig (one connectivity for all shapes, identity ground truth;
#              FAUST_ORIG=/path/to/FAUST_orig), tested on FAUST_r's test pairs
# Validation (VAL; default "none"):
#   holdout    tr_reg_070-079 are held out of training and validated on (10 of their pairs):
#              the runs that choose hyperparameters. The model is then scored on all 45 pairs
#              of tr_reg_070-079, without and with ZoomOut; the test split is not looked at
#   none       train on all of tr_reg_000-079, no validation: the runs of the final table
#   test       train on all 80 and watch 10 test pairs as it goes (does not change the weights)
# Training curves of all variants: OUT_DIR/training.svg (bench/plot_training.py).
# LAUNCH runs the training under a launcher, e.g. LAUNCH="mpirun --oversubscribe -np 2" (with
# --threads 1 after the folder) for data-parallel training over two ranks (split at white
# space: no quoted arguments).
set -euo pipefail
# Spinning OpenMP threads collapse on a shared or loaded machine (bench/README.md).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
ROOT=${1:?usage: bench/faust_r_train.sh FAUST_R_ROOT [OUT_DIR] [gfm-train options]}
OUT=${2:-bench/out/faust_r_train}
shift $(( $# >= 2 ? 2 : 1 ))
cd "$(dirname "$0")/.."
[ -x build/gfm-train ] && [ -x build/gfm-match ] && [ -x build/gfm-eval ] || bash scripts/build.sh
export GFM_CACHE_DIR="${GFM_CACHE_DIR:-$OUT/cache}"
VARIANTS=${VARIANTS:-regularized}
case ${VAL:-none} in
  holdout) val=(--val-holdout 10 --val-pairs 10) ;;
  none) val=(--val-pairs 0) ;;
  test) val=(--val-split test --val-pairs 10) ;;
  *) echo "VAL must be holdout, none or test" >&2; exit 2 ;;
esac
mkdir -p "$OUT"
# What the models are scored on: the 190 test pairs, or with VAL=holdout the 45 pairs of the
# held-out training shapes.
eval_set=(--split test)
match_set=(--split test)
if [ "${VAL:-none}" = holdout ]; then
  # The last 10 names of the split, as gfm-train reads it (names separated by any white space).
  mapfile -t held < <(tr -s '[:space:]' '\n' < "$ROOT/splits/train.txt" | sed '/^$/d' | tail -n 10)
  : > "$OUT/pairs-holdout.txt"
  for ((i = 0; i < ${#held[@]}; i++)); do
    for ((j = i + 1; j < ${#held[@]}; j++)); do echo "${held[$i]} ${held[$j]}" >> "$OUT/pairs-holdout.txt"; done
  done
  match_set=(--pairs "$OUT/pairs-holdout.txt")
  eval_set=()
fi
for v in $VARIANTS; do
  run="$OUT/$v"
  opts=(--dataset "$ROOT" --output "$run" "${val[@]}" --cache-dir "$GFM_CACHE_DIR")
  case $v in
    regularized) ;;
    old) opts+=(--lambda 0) ;;
    orig) [ "${VAL:-none}" = holdout ] && { echo "the orig variant trains on all 80 shapes: not with VAL=holdout" >&2; exit 2; }
          opts=(--dataset "${FAUST_ORIG:?set FAUST_ORIG for the orig variant}" --output "$run" --ground-truth identity
                --val-pairs 0 --cache-dir "$GFM_CACHE_DIR") ;;
    *) echo "unknown variant $v" >&2; exit 2 ;;
  esac
  resume=(--overwrite)  # no checkpoint: start again, over whatever an interrupted run left
  [ -f "$run/checkpoint.gfm" ] && [ ! -f "$run/model.gfm" ] && resume=(--resume)
  if [ ! -f "$run/model.gfm" ]; then
    t0=$(date +%s)
    read -r -a launch <<< "${LAUNCH:-}"
    OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
      "${launch[@]}" ./build/gfm-train "${opts[@]}" "${resume[@]}" "$@"
    echo "$v: training $(( $(date +%s) - t0 )) s" | tee -a "$OUT/times.txt"
  fi
  for z in plain zoomout; do
    maps="$run/maps-$z"
    mkdir -p "$maps"
    zo=()
    [ $z = plain ] && zo=(--no-zoomout)
    t0=$(date +%s)
    rm -f "$maps"/*.map
    ./build/gfm-match --dataset "$ROOT" "${match_set[@]}" --out-dir "$maps" --model "$run/model.gfm" -q "${zo[@]}"
    t1=$(date +%s)
    printf '%-12s %-8s ' "$v" "$z"
    ./build/gfm-eval dataset --root "$ROOT" --maps "$maps" "${eval_set[@]}" -q --label "$v $z" \
      --json "$run/eval-$z.json" --csv "$run/curve-$z.csv" | tail -n 1
    echo "$v $z: matching $(find "$maps" -name '*.map' | wc -l) pairs $((t1 - t0)) s, scoring $(( $(date +%s) - t1 )) s" >> "$OUT/times.txt"
  done
done
logs=()
for v in $VARIANTS; do logs+=("$v=$OUT/$v/log.jsonl"); done
python3 bench/plot_training.py "$OUT/training.svg" "${logs[@]}" || true
echo "paper (Table 1, FAUST_r): GeomFmaps 3.1, GeomFmaps + ZoomOut 1.9"

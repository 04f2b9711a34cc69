#!/usr/bin/env bash
# GeomFmaps off its training set: a harder split of FAUST_r, with people and poses that
# training never sees. FAUST_r's shape tr_reg_0SP is subject S in pose P (10 x 10), and pose
# P is the same pose for every subject, so:
#
#   training    subjects 0-6, poses 0-6 (49 shapes)
#   validation  subject 7, poses 0-6 (7 shapes, its 21 unordered pairs): a person training
#               does not see, held out of the split's training shapes (--val-holdout), for
#               choosing; the test shapes are not looked at
#   test        subjects 8-9, poses 7-9 (6 shapes, 15 unordered pairs): unseen people in
#               unseen poses; also reported on the standard 190 test pairs (subjects 8-9,
#               every pose: unseen people, seen and unseen poses)
#
#   bench/faust_r_hard.sh FAUST_R_ROOT [OUT_DIR] [extra gfm-train options...]
#
# VARIANTS (space-separated; default "base"): each trains one model and scores it, without
# and with ZoomOut 30:100:1, direct and symmetry-tolerant errors side by side.
#   base        the default training (rotations about y)
#   aniso       the authors' anisotropic scaling, 0.9-1.1 per axis (--scale-jitter 0.1)
#   allrot      rotations about every axis (--rotate-all)
#   orient      the orientation-preserving term in the layer (--orient 1)
#   remesh      two re-meshed copies of every training shape, at 0.8-1.25 times its mean
#               edge (--remesh-copies 2); each step takes a shape or one of its copies
#   auto        no training: the automatic pipeline (WKS, orientation term, ZoomOut 20:80:1)
#   auto0       the same without the orientation term (--orient 0)
# Every variant is scored on three pair sets (SETS, default "val hard people"): val, the 21
# validation pairs (the choices are made there), hard and people, the two test sets.
# Trained variants are matched twice: batch norm with each shape's statistics and with the
# population's stored in the model (BN, default "shape population"; gfm-match --batch-norm).
# SEED (default 1) seeds the training; extra gfm-train options need OUT_DIR given, and are not
# part of a run folder's name (use another OUT_DIR for another set). results.txt gathers every
# line printed, rerun or not. The split is made in OUT_DIR/dataset, a folder of
# links to FAUST_R_ROOT's meshes and ground truth with the split files of its own.
set -euo pipefail
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
ROOT=${1:?usage: bench/faust_r_hard.sh FAUST_R_ROOT [OUT_DIR] [gfm-train options]}
ROOT=$(cd "$ROOT" && pwd)
OUT=${2:-$(dirname "$0")/out/faust_r_hard}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
shift $(( $# >= 2 ? 2 : 1 ))
cd "$(dirname "$0")/.."
[ -x build/gfm-train ] && [ -x build/gfm-match ] && [ -x build/gfm-eval ] || bash scripts/build.sh
export GFM_CACHE_DIR="${GFM_CACHE_DIR:-$OUT/cache}"
SEED=${SEED:-1}
THREADS=${THREADS:-2}

data="$OUT/dataset"
mkdir -p "$data/splits"
ln -sfn "$ROOT/off" "$data/off"
ln -sfn "$ROOT/corres" "$data/corres"
: > "$data/splits/train.txt"
for s in 0 1 2 3 4 5 6 7; do  # subject 7 last: --val-holdout 7 takes its seven poses
  for p in 0 1 2 3 4 5 6; do echo "tr_reg_0$s$p" >> "$data/splits/train.txt"; done
done
: > "$data/splits/test.txt"
for s in 8 9; do for p in 7 8 9; do echo "tr_reg_0$s$p" >> "$data/splits/test.txt"; done; done
# The two test sets as pair lists (each unordered pair A < B, matched A -> B).
pairs_of() {  # names... -> "A B" lines
  local names=("$@") i j
  for ((i = 0; i < ${#names[@]}; i++)); do
    for ((j = i + 1; j < ${#names[@]}; j++)); do echo "${names[$i]} ${names[$j]}"; done
  done
}
mapfile -t hard < "$data/splits/test.txt"
mapfile -t people < <(tr -d '\r' < "$ROOT/splits/test.txt")
pairs_of "${hard[@]}" > "$OUT/pairs-hard.txt"
mapfile -t val < <(tail -n 7 "$data/splits/train.txt")
pairs_of "${val[@]}" > "$OUT/pairs-val.txt"
pairs_of "${people[@]}" > "$OUT/pairs-people.txt"

score() {  # maps-folder label json
  ./build/gfm-eval dataset --root "$data" --maps "$1" -q --label "$2" --json "$3" --threads "$THREADS" |
    tail -n 1
}

mkdir -p "$OUT"
for v in ${VARIANTS:-base}; do
  run="$OUT/$v-seed$SEED"
  model=()
  case $v in
    base) opts=() ;;
    aniso) opts=(--scale-jitter 0.1) ;;
    allrot) opts=(--rotate-all) ;;
    orient) opts=(--orient 1) ;;
    remesh) opts=(--remesh-copies 2) ;;
    auto) run="$OUT/$v"; opts=() ;;
    auto0) run="$OUT/$v"; opts=() ;;
    *) echo "unknown variant $v" >&2; exit 2 ;;
  esac
  mkdir -p "$run"
  case $v in
    auto*) ;;
    *)
      if [ ! -f "$run/model.gfm" ]; then
        resume=(--overwrite)
        [ -f "$run/checkpoint.gfm" ] && resume=(--resume)
        t0=$(date +%s)
        ./build/gfm-train --dataset "$data" --output "$run" --val-holdout 7 --val-pairs 21 \
          --cache-dir "$GFM_CACHE_DIR" --seed "$SEED" --threads "$THREADS" -q "${resume[@]}" "${opts[@]}" "$@"
        echo "$v seed $SEED: training $(( $(date +%s) - t0 )) s" | tee -a "$OUT/times.txt"
      fi
      model=(--model "$run/model.gfm")
      ;;
  esac
  match=(--dataset "$data" -q --threads "$THREADS" "${model[@]}")
  [ "$v" = auto0 ] && match+=(--orient 0)
  bns=(none)
  [ ${#model[@]} -gt 0 ] && read -r -a bns <<< "${BN:-shape population}"
  for bn in "${bns[@]}"; do
    for set in ${SETS:-val hard people}; do
      for z in plain zoomout; do
        maps="$run/maps-$set-$z"
        opt=()
        [ $z = plain ] && opt=(--no-zoomout)
        [ "$bn" != none ] && opt+=(--batch-norm "$bn")
        [ "$bn" = population ] && maps="$maps-population"
        # Maps are kept from an earlier run unless the model is newer than them.
        if [ ! -f "$maps.json" ] || { [ -f "$run/model.gfm" ] && [ "$run/model.gfm" -nt "$maps.json" ]; }; then
          rm -rf "$maps" && mkdir -p "$maps"
          ./build/gfm-match "${match[@]}" --pairs "$OUT/pairs-$set.txt" --out-dir "$maps" "${opt[@]}"
          score "$maps" "$v $set $z" "$maps.json" > /dev/null
        fi
        python3 - "$maps.json" "$v" "$SEED" "$set" "$z" "$bn" <<'EOF' | tee -a "$OUT/results.txt"
import json, sys
j = json.load(open(sys.argv[1]))
m, s = j["mean_x100"], j["mean_sym_x100"]
bn = "" if sys.argv[6] == "none" else f"bn {sys.argv[6]:10s} "
print(f"{sys.argv[2]:8s} seed {sys.argv[3]}  {sys.argv[4]:6s} {sys.argv[5]:8s} {bn}direct {m:6.2f}  symmetry-tolerant {s:6.2f}")
EOF
      done
    done
  done
  if [ -f "$run/log.jsonl" ]; then  # the validation error (x100) after every epoch
    python3 - "$run/log.jsonl" "$v" "$SEED" <<'EOF' | tee -a "$OUT/results.txt"
import json, sys
lines = [json.loads(l) for l in open(sys.argv[1]) if '"val_error' in l]
vals = [100 * j["val_error"] for j in lines if "val_error" in j]
pop = [100 * j["val_error_population"] for j in lines if "val_error_population" in j]
print(f"{sys.argv[2]:8s} seed {sys.argv[3]}  validation (subject 7) by epoch: " + " ".join(f"{v:.3f}" for v in vals) +
      (f"; with population statistics {pop[-1]:.3f}" if pop else ""))
EOF
  fi
done

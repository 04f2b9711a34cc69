#!/usr/bin/env bash
# The other direction of FAUST_r's 190 test pairs with a trained model: for each unordered
# pair A < B, bench/faust_r_train.sh matches A -> B and measures on B; this script matches
# B -> A and measures on A (the authors' code measured that way: T_21 on the source). It
# prints both directions and their mean over the 380 ordered pairs.
#
#   bench/faust_r_reverse.sh FAUST_R_ROOT RUN_DIR
#
# RUN_DIR is a run folder of bench/faust_r_train.sh: model.gfm, and the forward maps in
# maps-plain/ and maps-zoomout/ (scored again here, quickly once the geodesics are cached).
set -euo pipefail
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
ROOT=${1:?usage: bench/faust_r_reverse.sh FAUST_R_ROOT RUN_DIR}
RUN=${2:?usage: bench/faust_r_reverse.sh FAUST_R_ROOT RUN_DIR}
cd "$(dirname "$0")/.."
[ -x build/gfm-match ] && [ -x build/gfm-eval ] || bash scripts/build.sh
[ -f "$RUN/model.gfm" ] || { echo "$RUN/model.gfm: no such file" >&2; exit 2; }
CACHE=${GFM_CACHE_DIR:-$HOME/.cache/gfm}
pairs="$RUN/reverse-pairs.txt"
mapfile -t names < "$ROOT/splits/test.txt"
: > "$pairs"
for ((i = 0; i < ${#names[@]}; ++i)); do
  for ((j = i + 1; j < ${#names[@]}; ++j)); do echo "${names[j]} ${names[i]}" >> "$pairs"; done
done
for z in plain zoomout; do
  maps="$RUN/maps-$z-reverse"
  mkdir -p "$maps"
  zo=()
  [ $z = plain ] && zo=(--no-zoomout)
  ./build/gfm-match --dataset "$ROOT" --pairs "$pairs" --out-dir "$maps" --model "$RUN/model.gfm" \
    --cache-dir "$CACHE" -q "${zo[@]}"
  for d in forward reverse; do
    m="$RUN/maps-$z"
    [ $d = reverse ] && m="$maps"
    ./build/gfm-eval dataset --root "$ROOT" --maps "$m" --split test -q --cache-dir "$CACHE" \
      --json "$RUN/eval-$z-$d.json" > /dev/null
  done
  python3 - "$z" "$RUN/eval-$z-forward.json" "$RUN/eval-$z-reverse.json" <<'EOF'
import json, sys
z, fwd, rev = sys.argv[1], json.load(open(sys.argv[2])), json.load(open(sys.argv[3]))
def mean(j, key):
    return j["mean_x100"] if key == "direct" else j["mean_sym_x100"]
for key in ("direct", "symmetric"):
    a, b = mean(fwd, key), mean(rev, key)
    print(f"{z:8} {key:9}  A->B {a:.3f}  B->A {b:.3f}  both {(a + b) / 2:.3f}")
EOF
done

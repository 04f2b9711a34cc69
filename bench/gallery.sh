#!/usr/bin/env bash
# Pictures of maps on shapes without ground truth: colour transfer (gfm-match --colors: the
# target coloured by position, each source vertex by the colour of its match) rendered with
# bench/render_colors.py.
#   docs/gallery_shrec19.png  SHREC19_r 2 -> 20 (two people of very different build, facing
#                             opposite ways): target, source with the model, source with the
#                             automatic pipeline; front row and back row.
#   docs/gallery_smal.png     SMAL_r pairs with the automatic pipeline (no model is trained on
#                             animals here): each target and its source.
#
#   bench/gallery.sh MODEL SHREC19_R_ROOT SMAL_R_ROOT [OUT_DIR]     (OUT_DIR defaults to docs)
#
# MODEL: a FAUST_r model of bench/faust_r_train.sh (RUN/regularized/model.gfm). Needs
# bench/.venv (bench/setup_venv.sh) for numpy.
set -euo pipefail
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
usage="usage: bench/gallery.sh MODEL SHREC19_R_ROOT SMAL_R_ROOT [OUT_DIR]"
MODEL=$(realpath "${1:?$usage}")
SHREC=$(realpath "${2:?$usage}")
SMAL=$(realpath "${3:?$usage}")
OUT=$(realpath -m "${4:-$(dirname "$0")/../docs}")
cd "$(dirname "$0")/.."
[ -x build/gfm-match ] || bash scripts/build.sh
PY=bench/.venv/bin/python
[ -x "$PY" ] || bash bench/setup_venv.sh
WORK=bench/out/gallery
mkdir -p "$WORK" "$OUT"
CACHE=${GFM_CACHE_DIR:-$HOME/.cache/gfm}
match() {  # SOURCE TARGET PREFIX [gfm-match options]
  local s=$1 t=$2 p=$3
  shift 3
  ./build/gfm-match "$s" "$t" "$WORK/$p.map" --colors "$WORK/$p" --cache-dir "$CACHE" -q "$@"
}

match "$SHREC/obj/2.obj" "$SHREC/obj/20.obj" shrec_model --model "$MODEL"
match "$SHREC/obj/2.obj" "$SHREC/obj/20.obj" shrec_auto
"$PY" bench/render_colors.py "$OUT/gallery_shrec19.png" --height 250 --columns 3 --azimuth 0,180,180,180,0,0 \
  "$WORK/shrec_model.target.ply" "$WORK/shrec_model.source.ply" "$WORK/shrec_auto.source.ply" \
  "$WORK/shrec_model.target.ply" "$WORK/shrec_model.source.ply" "$WORK/shrec_auto.source.ply"

meshes=()
for pair in "1 2" "1 30"; do
  read -r a b <<< "$pair"
  match "$SMAL/obj/$a.obj" "$SMAL/obj/$b.obj" "smal_${a}_$b"
  meshes+=("$WORK/smal_${a}_$b.target.ply" "$WORK/smal_${a}_$b.source.ply")
done
"$PY" bench/render_colors.py "$OUT/gallery_smal.png" --height 220 --columns 2 --up=-y --azimuth 30 --elevation 15 \
  "${meshes[@]}"

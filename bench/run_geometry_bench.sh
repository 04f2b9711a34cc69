#!/usr/bin/env bash
# Geometry-core benchmarks of gfm side by side with the Python peers (pyFM / scipy), in one run.
#
#   bench/run_geometry_bench.sh            # ROUNDS=3 interleaved rounds, both meshes, k = 30,100,200
#   ROUNDS=5 SKIP_BIG=1 bench/run_geometry_bench.sh
#
# 1. builds bench_eigs and bench_zoomout in build-bench (-DGFM_BUILD_BENCH=ON), sets up bench/.venv;
# 2. makes the ~110k-vertex mesh (FAUST_orig tr_reg_000, midpoint-subdivided twice) under bench/out/;
# 3. exports W, the mass and the ZoomOut inputs once, then runs ROUNDS rounds, each timing gfm and the
#    Python peer one after the other (the order alternates per round) for every benchmark;
# 4. prints medians, ratios (pyFM / gfm) and agreement; the table also goes to bench/out/summary.md.
# Environment: ROUNDS, KS (k list), SKIP_BIG, BUILD (build folder), DATA (the shared data folder).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(dirname "$here")"
build="${BUILD:-$root/build-bench}"
data="${DATA:-$root/../shared/data}"
out="$here/out"
rounds="${ROUNDS:-3}"
ks="${KS:-30,100,200}"
faust_r="$data/FAUST_r"
mkdir -p "$out"

echo "== build ($build)" >&2
cmake -S "$root" -B "$build" -G Ninja -DGFM_BUILD_BENCH=ON -DGFM_BUILD_TESTS=OFF >/dev/null
cmake --build "$build" --target bench_eigs bench_zoomout >/dev/null
bash "$here/setup_venv.sh"
py="$here/.venv/bin/python"
peers="$here/bench_peers.py"
eigs="$build/bench/bench_eigs"
zoom="$build/bench/bench_zoomout"

meshes=("tr_reg_080:$faust_r/off/tr_reg_080.off")
if [[ "${SKIP_BIG:-0}" != 1 ]]; then
  big="$out/tr_reg_000_sub2.off"
  if [[ ! -s "$big" ]]; then
    echo "== making $big" >&2
    "$eigs" "$data/FAUST_orig/off/tr_reg_000.off" --subdivide 2 --write-mesh "$big" --reps 0
  fi
  meshes+=("tr_reg_000_sub2:$big")
fi

echo "== export" >&2
for m in "${meshes[@]}"; do
  "$eigs" "${m#*:}" --out "$out/eigs/${m%%:*}" --export --reps 0
done
zdir="$out/zoomout"
"$zoom" "$faust_r/off/tr_reg_080.off" "$faust_r/off/tr_reg_081.off" --out "$zdir" --export --cache "$out/cache" \
  >/dev/null

results="$out/results-$(date +%Y%m%d-%H%M%S).jsonl"
echo "== $rounds rounds -> $results" >&2
gfm_eigs() { "$eigs" "${1#*:}" --k "$ks" --out "$out/eigs/${1%%:*}"; }
py_eigs() { "$py" "$peers" eigs "$out/eigs/${1%%:*}" --k "$ks"; }
gfm_zoom() { "$zoom" "$faust_r/off/tr_reg_080.off" "$faust_r/off/tr_reg_081.off" --out "$zdir" --cache "$out/cache"; }
py_zoom() { "$py" "$peers" zoomout "$zdir" --n-jobs 2; }
for ((r = 1; r <= rounds; ++r)); do
  echo "-- round $r/$rounds" >&2
  for m in "${meshes[@]}"; do
    if ((r % 2)); then gfm_eigs "$m"; py_eigs "$m"; else py_eigs "$m"; gfm_eigs "$m"; fi >>"$results"
  done
  if ((r % 2)); then gfm_zoom; py_zoom; else py_zoom; gfm_zoom; fi >>"$results"
done

dirs=""
for m in "${meshes[@]}"; do dirs+="${dirs:+,}$out/eigs/${m%%:*}"; done
{
  echo "gfm geometry benchmarks, $(date -u +%Y-%m-%d), $(nproc) cores, $(. /etc/os-release && echo "$PRETTY_NAME"), $rounds rounds"
  echo
  "$py" "$peers" summary "$results" --eigs-dirs "$dirs" --zoomout-dir "$zdir" \
    --vts1 "$faust_r/corres/tr_reg_080.vts" --vts2 "$faust_r/corres/tr_reg_081.vts"
} | tee "$out/summary.md"

#!/usr/bin/env bash
# One run of the whole matching pipeline, gfm or pyFM, as one JSON line on stdout.
#
#   bench/bench_match.sh gfm  SOURCE TARGET OUT.map [NAME]   # BUILD=build-bench folder with gfm-match
#   bench/bench_match.sh pyFM SOURCE TARGET OUT.map [NAME]   # bench/.venv + bench_peers.py match
#
# gfm: `gfm-match SOURCE TARGET OUT.map --no-cache --zoomout 30:100:1 --orient 0 -q` (pyFM's schedule, not
#      gfm's default 20:80:1, and no orientation term, which pyFM's pipeline here does not use either; read,
#      normalize, two eigen-solves k = 100, WKS, functional map k = 30, ZoomOut 30:100:1, write);
#      seconds = wall time of the whole process.
# pyFM: bench_peers.py match (same steps with pyFM's API); seconds = measured inside Python, from loading
#      the meshes to writing the map (interpreter start and imports excluded).
# Both: peak_rss_kb = "Maximum resident set size" of /usr/bin/time -v (the whole process).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(dirname "$here")"
build="${BUILD:-$root/build-bench}"
py="$here/.venv/bin/python"
impl=${1:?usage: bench_match.sh gfm|pyFM SOURCE TARGET OUT.map [NAME]}
src=${2:?} tgt=${3:?} map=${4:?}
name=${5:-$(basename "${src%.*}")-$(basename "${tgt%.*}")}
tv=$(mktemp)
trap 'rm -f "$tv"' EXIT
case "$impl" in
  gfm)
    t0=$(date +%s.%N)
    /usr/bin/time -v -o "$tv" "$build/gfm-match" "$src" "$tgt" "$map" --no-cache --zoomout 30:100:1 --orient 0 -q
    t1=$(date +%s.%N)
    rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$tv")
    n1=$(wc -l <"$map")
    n2=$(awk '/^[[:space:]]*(#|$)/ {next} {if (!h) {h = 1; if ($1 ~ /OFF$/ && NF > 1) {print $2; exit} if ($1 ~ /OFF$/) next}
              print $1; exit}' "$tgt")
    echo "{\"bench\": \"match\", \"impl\": \"gfm\", \"pair\": \"$name\", \"n1\": $n1, \"n2\": ${n2:-0}, \"k\": 30," \
      "\"k_store\": 100, \"schedule\": \"30:100:1\", \"seconds\": $(awk "BEGIN {print $t1 - $t0}")," \
      "\"peak_rss_kb\": $rss}"
    ;;
  pyFM)
    line=$(/usr/bin/time -v -o "$tv" "$py" "$here/bench_peers.py" match "$src" "$tgt" "$map" --n-jobs 2 --name "$name")
    rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$tv")
    # the process peak from /usr/bin/time replaces Python's own VmHWM reading (they agree: one process)
    "$py" -c 'import json, sys; r = json.loads(sys.argv[1]); r["vmhwm_kb"] = r["peak_rss_kb"]; '\
'r["peak_rss_kb"] = int(sys.argv[2]); print(json.dumps(r))' "$line" "$rss"
    ;;
  *)
    echo "bench_match.sh: unknown implementation '$impl' (gfm or pyFM)" >&2
    exit 2
    ;;
esac

#!/usr/bin/env bash
# Fails on an include that goes against the library's layers. The layers, lowest first, are
# the list GFM_LAYERS of CMakeLists.txt (README.md, "Layout"). A file of layer L (in
# include/gfm/L/, src/L/ or tests/L/) may include the headers of L and of the layers before it:
# "gfm/X/..." (a public header) or "X/..." (a header private to src/), in quotes or angle
# brackets, also as "../X/...". Anything else of a later layer is reported as FILE:LINE with the
# two layers, and the script exits with 1. The tests of the tools (tests/apps/) and the fuzz
# harnesses (tests/fuzz/) stand above every layer. Not checked: what the shared test helpers at
# the top of tests/ include (test_util.h makes shapes with spectral/ for tests of every layer).
# Usage: scripts/check-layers.sh [ROOT] (default: the repository this script is in).
set -euo pipefail
root="${1:-$(dirname "$0")/..}"
cd "$root"
layers="$(sed -n 's/^set(GFM_LAYERS \(.*\))$/\1/p' CMakeLists.txt)"
if [ -z "$layers" ]; then
  echo "check-layers: no set(GFM_LAYERS ...) line in $PWD/CMakeLists.txt" >&2
  exit 2
fi
awk -v layers="$layers" '
  BEGIN {
    n = split(layers, name, " ")
    for (i = 1; i <= n; ++i) rank[name[i]] = i
  }
  FNR == 1 {
    # The layer of this file: the folder after include/gfm/, src/ or tests/.
    path = FILENAME
    sub(/^\.\//, "", path)
    split(path, part, "/")
    own = (part[1] == "include") ? part[3] : part[2]
    if (!(own in rank)) {
      printf "%s: in a folder that is not a layer (%s)\n", path, layers
      bad = 1
      nextfile
    }
  }
  /^[ \t]*#[ \t]*include[ \t]*["<]/ {
    target = $0
    sub(/^[^"<]*["<]/, "", target)
    sub(/[">].*$/, "", target)
    shown = target
    while (target ~ /^\.\.?\//) sub(/^\.\.?\//, "", target)  # "../X/..." from a sibling folder
    sub(/^gfm\//, "", target)
    split(target, t, "/")
    if (t[1] in rank && rank[t[1]] > rank[own]) {
      printf "%s:%d: includes \"%s\", of layer %s/, above %s/ (layers, lowest first: %s)\n", path, FNR, shown, t[1], own, layers
      bad = 1
    }
  }
  END { exit bad }
' $(find include/gfm src tests -mindepth 2 -type f \( -name '*.h' -o -name '*.cpp' \) \
      -not -path 'tests/apps/*' -not -path 'tests/fuzz/*' -not -path 'tests/sanitize/*' | sort) || {
  echo "check-layers: includes against the layers (see above)" >&2
  exit 1
}
echo "check-layers: every include of include/gfm/, src/ and tests/ follows the layers ($layers)"

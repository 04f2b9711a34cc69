#!/usr/bin/env bash
# scripts/check-layers.sh passes on the tree as it is, and fails, naming the file and line, on
# a copy of the tree with an upward include planted: a public header (src/fmaps/ including
# pointcloud/), a header private to src/ (spectral/ including eval/), a test (tests/mesh/
# including nn/), a relative path (fmaps/ including ../match/) and angle brackets (nn/
# including <gfm/train/...>). Usage: tests/scripts/test_check_layers.sh ROOT
set -euo pipefail
root="$(cd "$1" && pwd)"
check="$root/scripts/check-layers.sh"
bash "$check" "$root" >/dev/null || { echo "FAIL: the checker refuses the tree itself" >&2; exit 1; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
plant() {  # plant FILE INCLUDE EXPECTED: the copy with INCLUDE as FILE's first line must fail naming FILE:1
  rm -rf "$work/tree" && mkdir "$work/tree"
  cp -r "$root/CMakeLists.txt" "$root/include" "$root/src" "$root/tests" "$work/tree/"
  sed -i "1i #include \"$2\"" "$work/tree/$1"
  if out="$(bash "$check" "$work/tree" 2>&1)"; then
    echo "FAIL: the checker passes $1 including $2" >&2
    exit 1
  fi
  grep -qF "$1:1: includes \"$2\", of layer $3/" <<<"$out" || { echo "FAIL: unexpected report: $out" >&2; exit 1; }
}
plant src/fmaps/zoomout.cpp gfm/pointcloud/pyramid.h pointcloud
plant src/spectral/eigs.cpp eval/geodesic_local.h eval
plant tests/mesh/test_mesh.cpp gfm/nn/layers.h nn
plant src/fmaps/fmap.cpp ../match/pipeline.cpp match
# In angle brackets.
rm -rf "$work/tree" && mkdir "$work/tree"
cp -r "$root/CMakeLists.txt" "$root/include" "$root/src" "$root/tests" "$work/tree/"
sed -i '1i #include <gfm/train/trainer.h>' "$work/tree/include/gfm/nn/layers.h"
out="$(bash "$check" "$work/tree" 2>&1)" && { echo "FAIL: the checker passes an upward include in angle brackets" >&2; exit 1; }
grep -qF 'include/gfm/nn/layers.h:1: includes "gfm/train/trainer.h", of layer train/' <<<"$out" ||
  { echo "FAIL: unexpected report: $out" >&2; exit 1; }
# A downward include still passes.
rm -rf "$work/tree" && mkdir "$work/tree"
cp -r "$root/CMakeLists.txt" "$root/include" "$root/src" "$root/tests" "$work/tree/"
sed -i '1i #include "gfm/util/error.h"' "$work/tree/src/match/pipeline.cpp"
bash "$check" "$work/tree" >/dev/null || { echo "FAIL: a downward include is refused" >&2; exit 1; }
echo "check-layers: passes on the tree, fails on each planted upward include"

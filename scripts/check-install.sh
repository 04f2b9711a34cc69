#!/usr/bin/env bash
# Checks the installed package the way a user meets it: installs the build BUILD_DIR into a
# temporary prefix, builds the downstream example examples/cpp against it (find_package(gfm),
# gfm::gfm), makes two small shapes with the installed gfm-synth and matches them with the
# example, which must exit with 0 and write one target vertex per source vertex. It also fails
# when the installed CMake files carry the project's own compile flags (warnings, -march, the
# GCC 12 header, sanitizers) or paths into the source or build tree.
# Usage: scripts/check-install.sh BUILD_DIR (a configured and built tree). CMAKE_GENERATOR and
# CMAKE_CXX_COMPILER_LAUNCHER (e.g. ccache) apply to the example's build as to any.
set -euo pipefail
if [ $# -ne 1 ] || [ ! -f "$1/CMakeCache.txt" ]; then
  echo "usage: scripts/check-install.sh BUILD_DIR (a configured and built tree)" >&2
  exit 2
fi
build="$(cd "$1" && pwd)"
root="$(cd "$(dirname "$0")/.." && pwd)"
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
tmp="$(mktemp -d "${TMPDIR:-/tmp}/gfm-check-install.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
prefix="$tmp/prefix"

fail() {
  echo "check-install: $*" >&2
  exit 1
}

echo "== installing $build into a temporary prefix =="
cmake --install "$build" --prefix "$prefix" >"$tmp/install.log" || { cat "$tmp/install.log"; fail "install failed"; }
cmake_dir="$(dirname "$(find "$prefix" -name gfmConfig.cmake | head -n 1)")"
[ -f "$cmake_dir/gfmTargets.cmake" ] || fail "no gfmConfig.cmake and gfmTargets.cmake under $prefix"
for tool in gfm-match gfm-eval gfm-synth gfm-train; do
  [ -x "$prefix/bin/$tool" ] || fail "$prefix/bin/$tool is not installed"
done
# What the targets pass on to consumers: none of the project's own flags, no path outside
# the prefix that only the machine that built it has.
leaks="$(grep -hoE -- '-W(all|extra|error|pedantic|shadow)|-march=[^ ;">]*|gcc12_intrinsics|-fsanitize[^ ;">]*' \
  "$cmake_dir"/*.cmake | sort -u || true)"
[ -z "$leaks" ] || fail "the installed targets pass on the project's flags: $(echo "$leaks" | tr '\n' ' ')"
if grep -lF -e "$root/" -e "$build/" "$cmake_dir"/*.cmake; then
  fail "the installed CMake files above name the source or build tree"
fi

echo "== building examples/cpp against it =="
cmake -S "$root/examples/cpp" -B "$tmp/example" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$prefix" \
  >"$tmp/configure.log" 2>&1 || { cat "$tmp/configure.log"; fail "configuring the example failed"; }
cmake --build "$tmp/example" >"$tmp/build.log" 2>&1 || { cat "$tmp/build.log"; fail "building the example failed"; }

echo "== matching two synthetic shapes with it =="
"$prefix/bin/gfm-synth" "$tmp/synth" --shapes 2 --test 1 --levels 3 --edge-length 0.08 --samples 200 -q
source_mesh="$tmp/synth/off/synth_000.off"
target_mesh="$tmp/synth/off/synth_001.off"
"$tmp/example/match_two" "$source_mesh" "$target_mesh" "$tmp/map.txt" || fail "match_two exited with $?"
# The vertex counts of an OFF file: the first line that is not the keyword, a comment or empty.
vertices() { awk '!/^[[:space:]]*(#|$)/ && !/^[[:space:]]*[A-Za-z]*OFF[[:space:]]*$/ { print $1; exit }' "$1"; }
nv_source="$(vertices "$source_mesh")"
nv_target="$(vertices "$target_mesh")"
lines="$(wc -l <"$tmp/map.txt")"
[ "$lines" -eq "$nv_source" ] || fail "the map has $lines lines, the source $nv_source vertices"
awk -v n="$nv_target" '!/^[0-9]+$/ || $1 >= n { bad = 1 } END { exit bad }' "$tmp/map.txt" ||
  fail "the map has an entry that is not a vertex of the target (0..$((nv_target - 1)))"
echo "check-install: the installed package builds and runs a downstream program ($lines map entries)"

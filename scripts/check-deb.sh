#!/usr/bin/env bash
# Checks the Debian packages the way a user meets them: `cpack -G DEB` in the build BUILD_DIR
# makes gfm (the tools) and libgfm-dev (headers, static libraries, CMake package); both are
# installed with apt, which must find every dependency they declare; the installed gfm-match
# prints its help and matches two shapes made by the installed gfm-synth, and examples/cpp
# builds against the system's find_package(gfm) and matches them too. The packages are
# removed again at the end unless they were installed before the check (then it refuses).
# Needs root or sudo. Usage: scripts/check-deb.sh BUILD_DIR (a configured and built tree).
set -euo pipefail
if [ $# -ne 1 ] || [ ! -f "$1/CPackConfig.cmake" ]; then
  echo "usage: scripts/check-deb.sh BUILD_DIR (a configured and built tree)" >&2
  exit 2
fi
build="$(cd "$1" && pwd)"
root="$(cd "$(dirname "$0")/.." && pwd)"
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
fail() {
  echo "check-deb: $*" >&2
  exit 1
}
for p in gfm libgfm-dev; do
  if dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    fail "the package $p is already installed: remove it first (apt-get remove $p), this check installs its own"
  fi
done
tmp="$(mktemp -d "${TMPDIR:-/tmp}/gfm-check-deb.XXXXXX")"
installed=0
cleanup() {
  if [ "$installed" = 1 ]; then
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get remove -y -qq gfm libgfm-dev >/dev/null || true
  fi
  rm -rf "$tmp"
}
trap cleanup EXIT

echo "== cpack -G DEB =="
(cd "$build" && cpack -G DEB -B "$tmp/packages" >"$tmp/cpack.log" 2>&1) || { cat "$tmp/cpack.log"; fail "cpack failed"; }
tools_deb="$(find "$tmp/packages" -maxdepth 1 -name 'gfm_*.deb' | head -n 1)"
dev_deb="$(find "$tmp/packages" -maxdepth 1 -name 'libgfm-dev_*.deb' | head -n 1)"
[ -n "$tools_deb" ] && [ -n "$dev_deb" ] || fail "cpack made no gfm_*.deb and libgfm-dev_*.deb (see $tmp/cpack.log)"
# The tools' shared libraries were found (dpkg-shlibdeps): OpenMesh's is one of them.
depends="$(dpkg-deb -f "$tools_deb" Depends)"
grep -q 'libopenmesh' <<<"$depends" || fail "gfm's Depends lacks the tools' shared libraries: '$depends'"
echo "gfm: Depends: $depends"
echo "libgfm-dev: Depends: $(dpkg-deb -f "$dev_deb" Depends)"

echo "== apt-get install of both =="
installed=1
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "$tools_deb" "$dev_deb" >"$tmp/apt.log" 2>&1 ||
  { cat "$tmp/apt.log"; fail "apt-get could not install the packages"; }
for tool in gfm-match gfm-eval gfm-synth gfm-train; do
  [ "$(dpkg-query -S "/usr/bin/$tool" 2>/dev/null | cut -d: -f1)" = gfm ] || fail "/usr/bin/$tool is not gfm's"
done
/usr/bin/gfm-match --help >/dev/null || fail "gfm-match --help exited with $?"

echo "== matching two synthetic shapes with the installed tools =="
/usr/bin/gfm-synth "$tmp/synth" --shapes 2 --test 1 --levels 3 --edge-length 0.08 --samples 200 -q
source_mesh="$tmp/synth/off/synth_000.off"
target_mesh="$tmp/synth/off/synth_001.off"
/usr/bin/gfm-match "$source_mesh" "$target_mesh" "$tmp/map.txt" --cache-dir "$tmp/cache" -q ||
  fail "gfm-match exited with $?"
vertices() { awk '!/^[[:space:]]*(#|$)/ && !/^[[:space:]]*[A-Za-z]*OFF[[:space:]]*$/ { print $1; exit }' "$1"; }
nv_source="$(vertices "$source_mesh")"
lines="$(wc -l <"$tmp/map.txt")"
[ "$lines" -eq "$nv_source" ] || fail "the map has $lines lines, the source $nv_source vertices"

echo "== examples/cpp against the system's find_package(gfm) =="
cmake -S "$root/examples/cpp" -B "$tmp/example" -DCMAKE_BUILD_TYPE=Release >"$tmp/configure.log" 2>&1 ||
  { cat "$tmp/configure.log"; fail "configuring the example against /usr failed"; }
grep -q "/usr/lib/.*cmake/gfm" "$tmp/example/CMakeCache.txt" || fail "the example did not find /usr's gfm package"
cmake --build "$tmp/example" >"$tmp/build.log" 2>&1 || { cat "$tmp/build.log"; fail "building the example failed"; }
"$tmp/example/match_two" "$source_mesh" "$target_mesh" "$tmp/map2.txt" || fail "match_two exited with $?"
cmp -s "$tmp/map.txt" "$tmp/map2.txt" || fail "the example's map differs from gfm-match's"
echo "check-deb: gfm and libgfm-dev install with their dependencies, and their tools and library match two shapes"

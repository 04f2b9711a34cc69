#!/usr/bin/env bash
# Formats the project's C++ files (git ls-files *.cpp *.h) with clang-format-14 and the
# repository's .clang-format. With --check nothing is changed: the script lists each file that
# is not formatted and fails (CI). Usage: scripts/format.sh [--check]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh format
mapfile -t files < <(git ls-files '*.cpp' '*.h')
if [ "${1:-}" = "--check" ]; then
  clang-format-14 --dry-run --Werror "${files[@]}"
else
  clang-format-14 -i "${files[@]}"
fi

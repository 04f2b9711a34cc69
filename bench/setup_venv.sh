#!/usr/bin/env bash
# Creates bench/.venv (git-ignored) with the Python peers of the geometry benchmarks:
# numpy, scipy and pyFM (PyPI package "pyfmaps", imported as pyFM). Python is used by the
# benchmarks only; the toolkit never depends on it. Re-running is cheap (skips what is there).
#   bench/setup_venv.sh --torch   also installs PyTorch (CPU) for bench/torch_kpfcnn.py: the CPU wheel
#                                 index first, the default index (whose wheel also runs on a CPU) if
#                                 that one cannot be reached.
set -euo pipefail
with_torch=0
for a in "$@"; do
  case "$a" in
    --torch) with_torch=1 ;;
    *) echo "setup_venv: unknown option $a" >&2; exit 2 ;;
  esac
done
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv"
py="${PYTHON:-python3}"
if [[ ! -x "$venv/bin/python" ]]; then
  echo "setup_venv: creating $venv" >&2
  "$py" -m venv "$venv"
fi
if ! "$venv/bin/python" -c 'import numpy, scipy, pyFM.mesh, pyFM.refine' 2>/dev/null; then
  echo "setup_venv: installing numpy scipy pyfmaps" >&2
  "$venv/bin/python" -m pip install --quiet --upgrade pip >/dev/null 2>&1 || true
  "$venv/bin/python" -m pip install --quiet numpy scipy pyfmaps
fi
"$venv/bin/python" - <<'PY'
import numpy, scipy, importlib.metadata as md
print(f"setup_venv: numpy {numpy.__version__}, scipy {scipy.__version__}, pyfmaps {md.version('pyfmaps')}")
PY
if ((with_torch)) && ! "$venv/bin/python" -c 'import torch' 2>/dev/null; then
  echo "setup_venv: installing torch (CPU)" >&2
  "$venv/bin/python" -m pip install --quiet torch --index-url https://download.pytorch.org/whl/cpu ||
    "$venv/bin/python" -m pip install --quiet torch
fi
if ((with_torch)); then
  "$venv/bin/python" -c 'import torch; print(f"setup_venv: torch {torch.__version__}")'
fi

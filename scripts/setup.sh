#!/usr/bin/env bash
# Sets up a fresh machine (Python 3.11+, pip and a Rust toolchain present): a virtual environment
# in .venv with cimkit built from this checkout and installed (not editable, as a user gets it).
#   scripts/setup.sh        cimkit alone: every planner, the simulator, the evaluation, the report
#   scripts/setup.sh dev    also the development extras (PyTorch, PyG, Gymnasium, PettingZoo,
#                           pytest, ruff, mypy): training and the test suite
set -euo pipefail
cd "$(dirname "$0")/.."
EXTRAS=${1:-}
# The maturin build backend runs the maturin binary from PATH.
export PATH="$PWD/.venv/bin:$PATH"
PY=${PYTHON:-$(command -v python3.11 || command -v python3)}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet "maturin>=1.5,<2"
# --no-build-isolation reuses the maturin above; the Rust build is incremental in target/.
.venv/bin/python -m pip install --quiet --no-build-isolation ".${EXTRAS:+[$EXTRAS]}"
echo "cimkit $(.venv/bin/cimkit --version | cut -d' ' -f2) installed in .venv${EXTRAS:+ with [$EXTRAS]}"

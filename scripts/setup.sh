#!/usr/bin/env bash
# Sets up a fresh machine (Python 3.11+, pip and a Rust toolchain present): a virtual environment
# in .venv with cimkit built from this checkout and installed (not editable, as a user gets it).
#   scripts/setup.sh        cimkit alone: every planner, the simulator, the evaluation, the report
#   scripts/setup.sh dev    also the development extras (PyTorch, PyG, Gymnasium, PettingZoo,
#                           SUMO, pytest, ruff, mypy): training and the test suite
# Packages are installed with uv (from PyPI, into .venv): it installs the 3 GB of PyTorch's
# wheels in seconds from its cache (~/.cache/uv) and in about 20 s without, where pip takes
# about two minutes (docs/benchmarks.md).
set -euo pipefail
cd "$(dirname "$0")/.."
EXTRAS=${1:-}
# The maturin build backend runs the maturin binary from PATH.
export PATH="$PWD/.venv/bin:$PATH"
PY=${PYTHON:-$(command -v python3.11 || command -v python3)}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet "uv>=0.5"
uv() { .venv/bin/uv pip "$@" --quiet --python .venv/bin/python; }
uv install "maturin>=1.5,<2"
# --no-build-isolation reuses the maturin above; cimkit itself is always built afresh from this
# checkout (--refresh-package: uv would otherwise reuse its cached wheel), incrementally in target/
# (or $CARGO_TARGET_DIR).
uv install --no-build-isolation --refresh-package cimkit --reinstall-package cimkit ".${EXTRAS:+[$EXTRAS]}"
echo "cimkit $(.venv/bin/cimkit --version | cut -d' ' -f2) installed in .venv${EXTRAS:+ with [$EXTRAS]}"

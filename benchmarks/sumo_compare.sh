#!/usr/bin/env bash
# Sets up .venv-sumo (cimkit + SUMO 1.28 from PyPI, about 250 MB) and runs the SUMO comparison.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-$(command -v python3.11 || command -v python3)}
[ -x .venv-sumo/bin/python ] || "$PY" -m venv .venv-sumo
export PATH="$PWD/.venv-sumo/bin:$PATH"
.venv-sumo/bin/pip install --quiet "maturin>=1.5,<2" eclipse-sumo==1.28.0 libsumo==1.28.0
.venv-sumo/bin/pip install --quiet --no-build-isolation .
export SUMO_HOME=$(.venv-sumo/bin/python -c "import sumo; print(sumo.SUMO_HOME)")
export PATH="$SUMO_HOME/bin:$PATH" SUMO_VERSION=1.28.0
.venv-sumo/bin/python benchmarks/sumo_compare.py "$@"

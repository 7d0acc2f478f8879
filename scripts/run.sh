#!/usr/bin/env bash
# The main job on the built-in default (the Ulm-Lehr junction): set up, then write the results
# to results/. Later issues grow this into the paper's evaluation and report.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
mkdir -p results
.venv/bin/cimkit map info
.venv/bin/cimkit map info --json > results/ulm-lehr-map.json
.venv/bin/cimkit map show -o results/ulm-lehr-map.png
echo "results in results/: ulm-lehr-map.json, ulm-lehr-map.png"

#!/usr/bin/env bash
# The main job on the built-in default (the Ulm-Lehr junction): set up, then write to results/
# the map report and example runs of the paper's scenarios (pictures, trajectories, an
# animation of the pilot-site maneuver). Later issues grow this into the paper's evaluation.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
mkdir -p results
cimkit=.venv/bin/cimkit
$cimkit map info
$cimkit map info --json > results/ulm-lehr-map.json
$cimkit map show -o results/ulm-lehr-map.png
$cimkit scenarios list --json > results/scenarios.json
echo "scenario set: $(.venv/bin/python -c 'import json; d = json.load(open("results/scenarios.json")); print(d["version"], len(d["scenarios"]), "scenarios")')"
$cimkit simulate --scenario pilot-site --traffic full --animate -o results/pilot-site-nc
for traffic in hdv full mixed; do
  $cimkit simulate --scenario rand-045 --traffic "$traffic" -o "results/rand-045-$traffic"
done
echo "results in results/: map report, scenario set, runs (run.png, run.gif, trajectories.parquet)"

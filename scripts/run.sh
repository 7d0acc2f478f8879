#!/usr/bin/env bash
# The main job on the built-in default (the Ulm-Lehr junction): set up, then write to results/
# the map report, the paper's evaluation of every planner that exists on all 480 scenarios
# (results/evaluation/report.md with the figures 5/6 panels and tables II/III), and example runs
# (pictures, trajectories, an animation of the pilot-site maneuver).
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
$cimkit evaluate -o results/evaluation --planner none opt rl
$cimkit study pilot-site -o results/pilot-site
$cimkit report results/evaluation --pilot results/pilot-site/pilot.json
$cimkit simulate --scenario pilot-site --traffic full --animate -o results/pilot-site-nc
$cimkit simulate --scenario pilot-site --traffic full --planner opt --animate -o results/pilot-site-opt
$cimkit simulate --scenario pilot-site --traffic full --planner rl --animate -o results/pilot-site-rl
for traffic in hdv full mixed; do
  $cimkit simulate --scenario rand-045 --traffic "$traffic" -o "results/rand-045-$traffic"
done
echo "results in results/: evaluation/report.md, map report, scenario set, example runs (run.png, run.gif)"

#!/usr/bin/env bash
# The main job on the built-in default (the Ulm-Lehr junction): set up, then write to results/
# the map report, the paper's evaluation of every planner that exists on all 480 scenarios
# (results/evaluation/report.md with the figures 5/6 panels and tables II/III), and example runs
# (pictures, trajectories, an animation of the pilot-site maneuver, and a replay.html of each
# that the report links).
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
$cimkit simulate --scenario pilot-site --traffic full --animate --replay -o results/pilot-site-nc
$cimkit simulate --scenario pilot-site --traffic full --planner opt --animate --replay -o results/pilot-site-opt
$cimkit simulate --scenario pilot-site --traffic full --planner rl --animate --replay -o results/pilot-site-rl
for traffic in hdv full mixed; do
  $cimkit simulate --scenario rand-045 --traffic "$traffic" --replay -o "results/rand-045-$traffic"
done
replays=()
for run in pilot-site-nc pilot-site-opt pilot-site-rl rand-045-hdv rand-045-full rand-045-mixed; do
  replays+=(--replay "results/$run/replay.html")
done
$cimkit report results/evaluation --pilot results/pilot-site/pilot.json "${replays[@]}"
echo "results in results/: evaluation/report.md, map report, scenario set, example runs (run.png, run.gif, replay.html)"

#!/usr/bin/env bash
# The paper's evaluation in SUMO beside cimkit's own simulator: sets up .venv with the sumo extra
# (eclipse-sumo and libsumo 1.28), runs the grid (480 scenarios x HDV, fully automated, mixed x
# NC, opt, rl) in both and writes results/sumo/report.md with the two side by side, and the
# pilot-site maneuver in SUMO with each planner. The main job's results/evaluation is reused
# when it is there (its evaluation resumes).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh sumo
cimkit=.venv/bin/cimkit
$cimkit evaluate -o results/evaluation --planner none opt rl
$cimkit evaluate -o results/sumo --simulator sumo --planner none opt rl
$cimkit study pilot-site -o results/pilot-site
$cimkit report results/evaluation -o results/sumo --sumo results/sumo --pilot results/pilot-site/pilot.json
for planner in none opt rl; do
  $cimkit sumo --scenario pilot-site --planner "$planner" -o "results/sumo-pilot-site-$planner"
done
echo "results in results/sumo/: report.md (cimkit and SUMO side by side), results.parquet; pilot site: results/sumo-pilot-site-*/"

"""How much the stop rows depend on what counts as a stop (docs/evaluation.md). The paper counts
"stopped vehicles" without saying below which speed a vehicle stands; cimkit's `STOP_SPEED` is
0.5 m/s, our assumption. This runs again, with NC, opt and rl, every scenario of an evaluation's
rows where either planner deviates from NC's crossing order (the set the paper's stop figures
cover) and gives at several thresholds the stop rows of the fidelity table
(`cimkit.report.fidelity.claims`), with their shares of stopped vehicles.

    .venv/bin/python studies/stop_threshold.py RESULTS [--traffic full mixed] [--workers 2]

RESULTS: a folder of the main job (`cimkit evaluate --planner none opt rl`).
"""

from __future__ import annotations

import argparse
import copy
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from cimkit import Map, simulation
from cimkit import scenarios as S
from cimkit.metrics import STOP_SPEED, efficiency
from cimkit.planners import make_planner
from cimkit.report.fidelity import claims

THRESHOLDS = (0.1, 0.25, STOP_SPEED, 1.0, 2.0)
"""[m/s] below which a vehicle counts as stopped."""
PLANNERS = ("none", "opt", "rl")


def lowest_speeds(task: tuple[str, str, str]) -> dict[int, float]:
    """Each vehicle's lowest speed over its segment in one run [m/s]."""
    traffic, planner, scenario_id = task
    m = Map.builtin()
    r = simulation.simulate(S.by_id(scenario_id), traffic, m, make_planner(planner, m))
    return {e.vehicle: e.min_speed for e in efficiency(r, m)}


def is_stop_row(says: str) -> bool:
    """The fidelity rows that count stopped vehicles of the planners' runs (pure HDV traffic's is
    not run again)."""
    return "stop" in says and not says.startswith("pure HDV")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path)
    ap.add_argument("--traffic", nargs="+", default=["full", "mixed"])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    path = args.results / "results.parquet" if args.results.is_dir() else args.results
    rows: list[dict[str, Any]] = pq.read_table(path).to_pylist()
    by_key = {(r["traffic"], r["planner"], r["scenario"]): r for r in rows}
    tasks = []
    for traffic in args.traffic:
        ids = sorted(s for t, p, s in by_key if t == traffic and p == "none")
        nc = {s: by_key[(traffic, "none", s)]["order"] for s in ids}
        deviating = [s for s in ids if any(by_key[(traffic, p, s)]["order"] != nc[s] for p in PLANNERS[1:])]
        tasks += [(traffic, p, s) for p in PLANNERS for s in deviating]
        print(f"{traffic}: {len(deviating)} scenarios where a planner deviates")
    with ProcessPoolExecutor(args.workers) as pool:
        speeds = dict(zip(tasks, pool.map(lowest_speeds, tasks, chunksize=8), strict=True))
    for x in THRESHOLDS:
        # The stop rows' scenarios are those where a planner deviates: their runs, run again,
        # say who stood below x; the rest of the rows are the evaluation's.
        at_x = copy.deepcopy(rows)
        for r in at_x:
            lowest = speeds.get((r["traffic"], r["planner"], r["scenario"]))
            if lowest is not None:
                r["stopped"] = [lowest[v] < x for v in r["vehicle"]]
        print(f"below {x:.2f} m/s:")
        for c in claims(at_x):
            if is_stop_row(c.says):
                print(f"  {c.section} | {c.says} | {c.ours} | {'yes' if c.holds else 'no'}")


if __name__ == "__main__":
    main()

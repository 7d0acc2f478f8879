"""How much the stop rows depend on what counts as a stop (docs/evaluation.md). The paper counts
"stopped vehicles" without saying below which speed a vehicle stands; cimkit's `STOP_SPEED` is
0.5 m/s, our assumption. This runs again, with NC, opt and rl, every scenario of an evaluation's
rows where either planner deviates from NC's crossing order (the set the paper's stop figures
cover) and gives the share of stopped vehicles per road at several thresholds, with the stop
rows of the fidelity table at each.

    .venv/bin/python studies/stop_threshold.py RESULTS [--traffic full mixed] [--workers 2]

RESULTS: a folder of the main job (`cimkit evaluate --planner none opt rl`).
"""

from __future__ import annotations

import argparse
import collections
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from cimkit import Map, simulation
from cimkit import scenarios as S
from cimkit.metrics import STOP_SPEED, efficiency
from cimkit.planners import make_planner

THRESHOLDS = (0.1, 0.25, STOP_SPEED, 1.0, 2.0)
"""[m/s] below which a vehicle counts as stopped."""
PLANNERS = ("none", "opt", "rl")


def lowest_speeds(task: tuple[str, str, str]) -> list[tuple[str, float]]:
    """(road, lowest speed over its segment) of every vehicle of one run."""
    traffic, planner, scenario_id = task
    m = Map.builtin()
    r = simulation.simulate(S.by_id(scenario_id), traffic, m, make_planner(planner, m))
    return [(e.road, e.min_speed) for e in efficiency(r, m)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path)
    ap.add_argument("--traffic", nargs="+", default=["full", "mixed"])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    path = args.results / "results.parquet" if args.results.is_dir() else args.results
    order = {(r["traffic"], r["planner"], r["scenario"]): r["order"] for r in pq.read_table(path).to_pylist()}
    for traffic in args.traffic:
        ids = sorted(s for t, p, s in order if t == traffic and p == "none")
        nc = {s: order[(traffic, "none", s)] for s in ids}
        deviating = [s for s in ids if any(order[(traffic, p, s)] != nc[s] for p in PLANNERS[1:])]
        tasks = [(traffic, p, s) for p in PLANNERS for s in deviating]
        with ProcessPoolExecutor(args.workers) as pool:
            runs = list(pool.map(lowest_speeds, tasks, chunksize=8))
        speeds: dict[tuple[str, str], list[float]] = collections.defaultdict(list)
        for (_, planner, _), vehicles in zip(tasks, runs, strict=True):
            for road, v in vehicles:
                speeds[(planner, road)].append(v)
        print(f"{traffic}: {len(deviating)} scenarios where a planner deviates; stopped vehicles")
        print("  below [m/s] | " + " | ".join(f"{p} minor / major" for p in PLANNERS) + " | rows")
        for x in THRESHOLDS:
            share = {k: 100 * float(np.mean(np.array(v) < x)) for k, v in speeds.items()}
            cells = [f"{share[(p, 'minor')]:.0f} / {share[(p, 'major')]:.0f} %" for p in PLANNERS]
            base, opt, rl = (share[(p, "minor")] for p in PLANNERS)
            yes = {True: "yes", False: "no"}
            if traffic == "full":
                most = opt < base / 2 and rl < base / 2
                major = max(share[("opt", "major")], share[("rl", "major")]) <= share[("none", "major")]
                rows = f"most minor-road stops gone {yes[most]}, major <= NC {yes[major]}"
            else:
                rows = f"Opt < NC {yes[opt < base]}, Opt < RL {yes[opt < rl]}"
            print(f"  {x:.2f} | " + " | ".join(cells) + f" | {rows}")


if __name__ == "__main__":
    main()

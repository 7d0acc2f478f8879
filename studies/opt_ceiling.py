"""Whether the changes opt turns down would have paid in the simulator (issue 23's mixed ceiling,
docs/evaluation.md): every scenario where opt keeps NC's crossing order in an evaluation's rows,
run again with `OptPlanner(always_change=True)` (an experiment, not the paper's planner: each
cycle takes the most efficient valid change of the prediction, however much the prediction says
it costs). Per scenario where that changes the crossing order: the simulator's change of the
scenario's total duration (all vehicles over their evaluation segments) against NC's run, the
prediction's verdict checked against the simulator's; beside it the same for the scenarios opt
reorders itself (from the rows).

    .venv/bin/python studies/opt_ceiling.py RESULTS [--traffic mixed] [--workers 2] [-v]

RESULTS: a folder of `cimkit evaluate --planner none opt` (or of the main job).
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from cimkit import Map, simulation
from cimkit import scenarios as S
from cimkit.metrics import efficiency, efficiency_columns
from cimkit.planners.opt import OptPlanner


def total_change(run: dict[str, Any], nc: dict[str, Any]) -> float:
    """Sum over the vehicles of both runs of their duration change against NC [s]."""
    base = dict(zip(nc["vehicle"], nc["duration"], strict=True))
    return float(sum(d - base[v] for v, d in zip(run["vehicle"], run["duration"], strict=True) if v in base))


def minor_stops(run: dict[str, Any]) -> int:
    return sum(s for s, road in zip(run["stopped"], run["road"], strict=True) if road == "minor")


def forced(task: tuple[str, str]) -> dict[str, Any]:
    """One scenario with every cycle taking its best valid change: its rows as the evaluation's."""
    traffic, scenario_id = task
    m = Map.builtin()
    r = simulation.simulate(S.by_id(scenario_id), traffic, m, OptPlanner(m, always_change=True))
    return {"scenario": scenario_id, **efficiency_columns(efficiency(r, m)), "collisions": len(r.collisions)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path)
    ap.add_argument("--traffic", default="mixed", choices=("full", "mixed"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-v", "--verbose", action="store_true", help="one line per scenario")
    args = ap.parse_args()
    path = args.results / "results.parquet" if args.results.is_dir() else args.results
    table = pq.read_table(path).to_pylist()
    rows = {(r["planner"], r["scenario"]): r for r in table if r["traffic"] == args.traffic}
    ids = sorted(s for p, s in rows if p == "none")
    kept = [s for s in ids if rows[("opt", s)]["order"] == rows[("none", s)]["order"]]
    reordered = [s for s in ids if s not in kept]
    with ProcessPoolExecutor(args.workers) as pool:
        runs = list(pool.map(forced, [(args.traffic, s) for s in kept], chunksize=4))
    changed = [r for r in runs if r["order"] != rows[("none", r["scenario"])]["order"]]
    own = [total_change(rows[("opt", s)], rows[("none", s)]) for s in reordered]
    deltas = [total_change(r, rows[("none", r["scenario"])]) for r in changed]
    if args.verbose:
        for r, d in zip(changed, deltas, strict=True):
            nc = rows[("none", r["scenario"])]
            stops = f"minor-road stops {minor_stops(nc)} -> {minor_stops(r)}"
            print(f"  {r['scenario']}: total {d:+.2f} s, {stops}, collisions {r['collisions']}")
    print(f"{args.traffic}: opt reorders {len(reordered)} of {len(ids)}; its total against NC there:")
    print(f"  a median {np.median(own):+.2f} s, shorter in {sum(d < 0 for d in own)}")
    print(f"keeps NC's order in {len(kept)}; the best valid change every cycle reorders {len(changed)}:")
    if deltas:
        gained = [d for d in deltas if d < 0]
        print(f"  total against NC a median {np.median(deltas):+.2f} s; shorter in {len(gained)}", end="")
        print(f" (a median {np.median(gained):+.2f} s)" if gained else "", end="")
        print(f", longer or equal in {len(deltas) - len(gained)}")
        n_nc = sum(minor_stops(rows[("none", r["scenario"])]) for r in changed)
        print(f"  minor-road stops {n_nc} (NC) -> {sum(minor_stops(r) for r in changed)}")
    print(f"  collisions: {sum(r['collisions'] for r in runs)}")


if __name__ == "__main__":
    main()

"""Co-simulation speed: the same scenarios run in cimkit's simulator and in SUMO co-simulation
(`cimkit.sumo`), interleaved in one process on one core, per planner; prints runs/s of each and
the ratio (cimkit's simulator over SUMO co-simulation).

    .venv/bin/python benchmarks/cosim_speed.py [--scenarios 48] [--traffic mixed]
"""

from __future__ import annotations

import argparse
import time

from cimkit import Map, scenarios, simulation
from cimkit.planners import make_planner
from cimkit.sumo.cosim import Cosimulation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", type=int, default=48, help="every k-th of the 480, this many")
    ap.add_argument("--traffic", default="mixed")
    args = ap.parse_args()
    m = Map.builtin()
    cosim = Cosimulation(m)
    every = max(1, 480 // args.scenarios)
    picked = scenarios.paper_set()[::every][: args.scenarios]
    for planner_name in ("none", "opt", "rl"):
        spent = {"cimkit": 0.0, "sumo": 0.0}
        for sc in picked:  # interleaved: both see the same machine load
            for sim in ("cimkit", "sumo"):
                planner = make_planner(planner_name, m)
                started = time.perf_counter()
                if sim == "cimkit":
                    simulation.simulate(sc, args.traffic, m, planner)
                else:
                    cosim.run(sc, args.traffic, planner)
                spent[sim] += time.perf_counter() - started
        n = len(picked)
        print(
            f"{args.traffic:>5} {planner_name:>4}: {n} runs, cimkit {n / spent['cimkit']:6.1f} runs/s,"
            f" SUMO co-simulation {n / spent['sumo']:6.1f} runs/s:"
            f" cimkit {spent['sumo'] / spent['cimkit']:.1f}x"
        )


if __name__ == "__main__":
    main()

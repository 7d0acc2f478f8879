"""Simulates all 480 paper scenarios per traffic mode (NC CAVs, fully automated and mixed, and
pure HDV traffic) and prints scenarios per second, with and without recording trajectories.
With `--planner opt`, the optimization-based planner runs in the loop (at 5 Hz) and the time of
each of its planning cycles is reported as well.

    .venv/bin/python benchmarks/scenarios.py
    .venv/bin/python benchmarks/scenarios.py --planner opt --traffic full mixed
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cimkit import Map, edge
from cimkit import scenarios as S
from cimkit import simulation as sim
from cimkit.planners.opt import OptPlanner


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--traffic", nargs="+", default=["full", "mixed", "hdv"])
    ap.add_argument("--planner", choices=["none", "opt"], default="none")
    args = ap.parse_args()
    m = Map.builtin()
    scenarios = S.paper_set()
    print(
        f"{'traffic':<8} {'record':<7} {'scenarios':>9} {'seconds':>8} {'scenarios/s':>12}"
        f" {'vehicle-steps/s':>16}"
    )
    for traffic in args.traffic:
        for record in (False, True):
            cfg = sim.SimConfig(record=record)
            cycles: list[float] = []
            started = time.perf_counter()
            steps = 0
            for s in scenarios:
                planner = edge.Recorder(OptPlanner(m)) if args.planner == "opt" and traffic != "hdv" else None
                r = sim.simulate(s, traffic, m, planner=planner, config=cfg)
                cycles += [c.seconds for c in planner.cycles] if planner else []
                assert r.outcome == "completed" and not r.collisions, s.id
                steps += len(r.record["t"]) if record else 0
            dt = time.perf_counter() - started
            rate = f"{steps / dt:,.0f}" if record else "-"
            print(
                f"{traffic:<8} {'yes' if record else 'no':<7} {len(scenarios):>9} {dt:>8.2f}"
                f" {len(scenarios) / dt:>12.1f} {rate:>16}"
            )
            if cycles:
                c = np.array(cycles) * 1e3
                print(
                    f"         opt: {len(c)} cycles, p50 {np.percentile(c, 50):.2f} ms, "
                    f"p99 {np.percentile(c, 99):.2f} ms, max {c.max():.1f} ms"
                )


if __name__ == "__main__":
    main()

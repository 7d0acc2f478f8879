"""Simulates all 480 paper scenarios per traffic mode (NC CAVs, fully automated and mixed, and
pure HDV traffic) and prints scenarios per second, with and without recording trajectories.

    .venv/bin/python benchmarks/scenarios.py
"""

from __future__ import annotations

import argparse
import time

from cimkit import Map
from cimkit import scenarios as S
from cimkit import simulation as sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--traffic", nargs="+", default=["full", "mixed", "hdv"])
    args = ap.parse_args()
    m = Map.builtin()
    scenarios = S.paper_set()
    print(f"{'traffic':<8} {'record':<7} {'scenarios':>9} {'seconds':>8} {'scenarios/s':>12} {'vehicle-steps/s':>16}")
    for traffic in args.traffic:
        for record in (False, True):
            cfg = sim.SimConfig(record=record)
            started = time.perf_counter()
            steps = 0
            for s in scenarios:
                r = sim.simulate(s, traffic, m, config=cfg)
                assert r.outcome == "completed" and not r.collisions, s.id
                steps += len(r.record["t"]) if record else 0
            dt = time.perf_counter() - started
            rate = f"{steps / dt:,.0f}" if record else "-"
            print(f"{traffic:<8} {'yes' if record else 'no':<7} {len(scenarios):>9} {dt:>8.2f} {len(scenarios) / dt:>12.1f} {rate:>16}")


if __name__ == "__main__":
    main()

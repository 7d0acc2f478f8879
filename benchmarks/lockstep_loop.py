"""The planner loop before the perception layer against this one, in one process, alternating:
every fourth paper scenario fully automated with opt (120 runs), the old loop monkeypatched in
(docs/benchmarks.md).

    .venv/bin/python benchmarks/lockstep_loop.py
"""

from __future__ import annotations

import time
from typing import Any

from cimkit import scenarios, simulation
from cimkit.edge import EnvironmentModel
from cimkit.map import Map
from cimkit.planners import PlannerOptions, opened_planner


def loop_before(
    world: Any, planner: Any, config: simulation.SimConfig, seed: int, cycles: list[dict[str, Any]]
) -> dict[str, float]:
    """The lock-step loop as it was before the perception layer (commit b512772); it keeps no
    cycles."""
    t_next = 0.0
    while world.run_until(t_next) == "running":
        em = EnvironmentModel.from_snapshot(world.snapshot())
        started = time.perf_counter()
        maneuvers = planner.plan(em)
        compute = time.perf_counter() - started
        latency = planner.latency + (compute if config.measured_latency else 0.0)
        world.submit_maneuvers([m.to_core() for m in maneuvers], extra_latency=latency)
        t_next += planner.period
    return {}


def main() -> None:
    m = Map.builtin()
    runs = scenarios.paper_set()[::4]
    now = simulation._run_lockstep
    for name, loop in (("now", now), ("before", loop_before)) * 2:  # the first pair warms up
        simulation._run_lockstep = loop
        started = time.perf_counter()
        with opened_planner("opt", m, PlannerOptions()) as planner:
            for s in runs:
                simulation.simulate(s, "full", m, planner)
        print(f"{name}: {time.perf_counter() - started:.2f} s for {len(runs)} runs")


if __name__ == "__main__":
    main()

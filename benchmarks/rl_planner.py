"""One planning run of the RL planner (`cimkit.planners.rl.RlPlanner.plan`) with 8 vehicles:
the environment model placed on the map, the policy (in the core) driving the CAVs of the core's
rollout within the shield, the maneuvers derived: one call into the core. The scene: the first
moment of a paper scenario with 8 vehicles, fully automated.

    .venv/bin/python benchmarks/rl_planner.py [policy.safetensors]
"""

import sys
import time

import numpy as np

import cimkit
from cimkit import edge
from cimkit import scenarios as S
from cimkit import simulation as sim
from cimkit.planners.rl import RlPlanner


def main() -> None:
    m = cimkit.Map.builtin("ulm-lehr")
    sc = next(s for s in S.paper_set() if len(s.vehicles) == 8)
    policy = sys.argv[1] if len(sys.argv) > 1 else None
    captured = edge.Recorder(RlPlanner(m, policy=policy))
    sim.simulate(sc, "full", m, planner=captured, config=sim.SimConfig(t_max=2.5))
    em = captured.cycles[0].em  # the first planning run: every vehicle still before the junction
    planner = RlPlanner(m, policy=policy)
    planner.plan(em)  # warm-up
    times, steps = [], []
    for _ in range(200):
        started = time.perf_counter()
        planner.plan(em)
        times.append(time.perf_counter() - started)
        steps.append(planner.runs[-1]["steps"])
    t = np.array(times) * 1e3
    print(
        f"{sc.id}: {len(em.id)} vehicles, {int(np.median(steps))} rollout steps of 0.1 s: "
        f"p50 {np.median(t):.2f} ms, p90 {np.percentile(t, 90):.2f} ms, max {t.max():.2f} ms "
        f"({1e3 * np.median(t) / np.median(steps):.0f} us per step)"
    )


if __name__ == "__main__":
    main()

"""What the planner tests share: when vehicles crossed, and a steady-demand run to its end."""

import numpy as np

from cimkit import simulation as sim


def entry_and_exit(r: sim.SimResult, ulm_lehr) -> dict[int, tuple[float, float]]:
    """When each vehicle entered the intersection and when it was 15 m past its exit [s]."""
    out = {}
    for v in r.vehicles:
        d = r.of(v)
        exit_s = ulm_lehr.route(r.route_of(v)).exit_s + 15.0
        out[v] = (float(np.interp(0.0, d["s"], d["t"])), float(np.interp(exit_s, d["s"], d["t"])))
    return out


def steady_demand_completes(ulm_lehr, scenario_id: str, planner) -> None:
    """A fully automated `demand-<veh/h>-<seed>` run with `planner` ends with every vehicle
    through and no collision (no circle of waits left it standing)."""
    from cimkit.demand import Demand, demand_scenario, run_config

    demand = Demand()
    scenario = demand_scenario(ulm_lehr, demand, scenario_id)
    config = run_config(sim.SimConfig(), demand)
    r = sim.simulate(scenario, "full", ulm_lehr, planner=planner, config=config)
    assert r.outcome == "completed" and not r.collisions, (scenario_id, r.outcome)

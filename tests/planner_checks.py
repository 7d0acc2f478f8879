"""What the planner tests share: when vehicles crossed."""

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

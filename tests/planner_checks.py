"""What the planner tests share: when vehicles crossed, and a planner that keeps what it sent."""

from typing import Any

import numpy as np

from cimkit import edge
from cimkit import simulation as sim


def entry_and_exit(r: sim.SimResult, ulm_lehr) -> dict[int, tuple[float, float]]:
    """When each vehicle entered the intersection and when it was 15 m past its exit [s]."""
    out = {}
    for v in r.vehicles:
        d = r.of(v)
        exit_s = ulm_lehr.route(r.route_of(v)).exit_s + 15.0
        out[v] = (float(np.interp(0.0, d["s"], d["t"])), float(np.interp(exit_s, d["s"], d["t"])))
    return out


class Watching:
    """Mixed into a planner class: keeps every maneuver it sends (`sent`)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.sent: list[edge.Maneuver] = []

    def plan(self, em: edge.EnvironmentModel) -> list[edge.Maneuver]:
        out = super().plan(em)  # type: ignore[misc]
        self.sent.extend(out)
        return out

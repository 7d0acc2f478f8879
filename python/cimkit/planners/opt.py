"""The optimization-based planner in the loop: each cycle (5 Hz) hands the environment model to
the core's planner, which associates it with the map, searches priority assignments (at most
100 candidates, each a 15 s prediction with the driver model) and derives the maneuvers.
"""

from __future__ import annotations

from typing import Any

from cimkit import _core
from cimkit.map import Map
from cimkit.planners.base import EnvironmentModel, Maneuver, PlannerBase

PERIOD = _core.OPT_PERIOD
"""[s] the paper's 5 Hz (the core's, which the service's sites run on too)."""
LATENCY = _core.OPT_LATENCY
"""[s] fixed planning latency: above the cycle's measured p99 (docs/benchmarks.md)."""


class OptPlanner(PlannerBase):
    name = "opt"

    def __init__(
        self,
        map_: Map,
        model: _core.DriverModel | None = None,
        period: float = PERIOD,
        latency: float = LATENCY,
        max_candidates: int = 100,
        margin: float = 0.0,
        closure: bool = True,
        always_change: bool = False,
    ) -> None:
        """`margin` [s]: the safety margin kept between a prioritized CAV leaving a conflict zone
        and the CAV it goes before entering it (the paper's planner: 0, a PET of 0 s).
        `always_change`: an experiment, not the paper's planner: each cycle takes the most
        efficient valid change of the prediction however much it costs (`studies/opt_ceiling.py`)."""
        self.period, self.latency, self.margin = period, latency, margin
        self._core = _core.OptPlanner(
            map_._inner, model, max_candidates, margin=margin, closure=closure, always_change=always_change
        )
        self.cycles: list[dict[str, Any]] = []
        """What each cycle did: candidates built (and whether the limit left some out), valid ones,
        the chosen assignments (ids)."""

    def plan(self, em: EnvironmentModel) -> list[Maneuver]:
        out = self._core.plan(em.arrays(), em.t)
        cycle = self._core.last_cycle
        self.cycles.append(
            {k: cycle[k] for k in ("t", "vehicles", "candidates", "capped", "valid", "chosen", "efficiency")}
        )
        return [Maneuver.from_core(m) for m in out]

    def stats(self) -> dict[str, Any]:
        """Cycles run, how many of them chose at least one assignment, and how many had more
        candidates than the limit of 100 let in."""
        return {
            "cycles": len(self.cycles),
            "cooperative": sum(bool(c["chosen"]) for c in self.cycles),
            "capped": sum(c["capped"] for c in self.cycles),
        }

"""Cooperative planners for the simulator's planner slot, by name:

- `none`: no planner, non-cooperative (NC) CAVs;
- `opt` (`planners.opt`): the optimization-based planner, priority assignment search over
  scene predictions with the learned driver model (the paper's section III-C);
- `rl` (`planners.rl`): the RL-based planner, a rollout driven by the trained graph policy
  (section III-D; the trained policy ships).

The interface every planner meets is `planners.base.Planner`. Planner modules load on first use.
"""

from __future__ import annotations

from collections.abc import Callable

from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.planners.base import Planner


def _opt(map_: Map) -> Planner:
    from cimkit.planners.opt import OptPlanner

    return OptPlanner(map_)


def _rl(map_: Map) -> Planner:
    from cimkit.planners.rl import RlPlanner

    return RlPlanner(map_)


PLANNERS: dict[str, Callable[[Map], Planner] | None] = {"none": None, "opt": _opt, "rl": _rl}
"""Planner factories by name (`none`: NC CAVs, no planner)."""


def make_planner(name: str, map_: Map) -> Planner | None:
    """The planner of this name on `map_` (None for `none`)."""
    if name not in PLANNERS:
        raise CimkitError(f"unknown planner '{name}' (available: {', '.join(sorted(PLANNERS))})")
    factory = PLANNERS[name]
    return factory(map_) if factory else None


__all__ = ["PLANNERS", "Planner", "make_planner"]

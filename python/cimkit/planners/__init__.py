"""Cooperative planners for the simulator's planner slot, by name:

- `none`: no planner, non-cooperative (NC) CAVs;
- `opt` (`planners.opt`): the optimization-based planner, priority assignment search over
  scene predictions with the learned driver model (the paper's section III-C);
- `rl` (`planners.rl`): the RL-based planner, a rollout driven by the trained graph policy
  (section III-D; the trained policy ships);
- `remote`: whichever planner an edge service (`cimkit serve`) runs, over the network;
- `clients`: every CAV as its own vehicle-side client of a real-time service site, the HDVs as
  its perception (`cimkit.edge.fleet`; on the real-time clock only).

The interface every planner meets is `planners.base.Planner`. Planner modules load on first use.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator

from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.planners.base import Planner


def _opt(map_: Map, margin: float = 0.0) -> Planner:
    from cimkit.planners.opt import OptPlanner

    return OptPlanner(map_, margin=margin)


def _rl(map_: Map) -> Planner:
    from cimkit.planners.rl import RlPlanner

    return RlPlanner(map_)


ENDPOINT_VARIABLE, SITE_VARIABLE = "CIMKIT_EDGE_ENDPOINT", "CIMKIT_EDGE_SITE"
"""Environment variables naming the edge service `remote` talks to (set by `--endpoint`, `--site`)."""


def _endpoint(planner: str) -> tuple[str, int]:
    endpoint = os.environ.get(ENDPOINT_VARIABLE)
    if not endpoint:
        raise CimkitError(
            f"the {planner} planner needs the service's endpoint: --endpoint or ${ENDPOINT_VARIABLE}"
        )
    return endpoint, int(os.environ.get(SITE_VARIABLE, "1"))


def _remote(map_: Map) -> Planner:
    from cimkit.edge.transport import RemotePlanner

    return RemotePlanner(map_, *_endpoint("remote"))


def _clients(map_: Map) -> Planner:
    from cimkit.edge.fleet import ClientFleet

    return ClientFleet(map_, *_endpoint("clients"))


PLANNERS: dict[str, Callable[..., Planner] | None] = {
    "none": None,
    "opt": _opt,
    "rl": _rl,
    "remote": _remote,
    "clients": _clients,
}
"""Planner factories by name (`none`: NC CAVs, no planner; `remote`: an edge service's over
zenoh, `cimkit.edge.transport`)."""


def make_planner(name: str, map_: Map, margin: float = 0.0) -> Planner | None:
    """The planner of this name on `map_` (None for `none`); `margin` [s] is the `opt` planner's
    safety margin (`planners.opt.OptPlanner`)."""
    if name not in PLANNERS:
        raise CimkitError(f"unknown planner '{name}' (available: {', '.join(sorted(PLANNERS))})")
    factory = PLANNERS[name]
    if factory is None:
        return None
    if name == "opt":
        return factory(map_, margin=margin)
    if margin:
        raise CimkitError(f"a safety margin applies to the opt planner, not to {name}")
    return factory(map_)


@contextlib.contextmanager
def opened_planner(name: str, map_: Map, margin: float = 0.0) -> Iterator[Planner | None]:
    """`make_planner`, closed when done: a planner on the network holds sessions that would
    otherwise keep the process from exiting."""
    planner = make_planner(name, map_, margin)
    try:
        yield planner
    finally:
        close = getattr(planner, "close", None)
        if close is not None:
            close()


__all__ = ["PLANNERS", "Planner", "make_planner", "opened_planner"]

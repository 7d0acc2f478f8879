"""Cooperative planners for the simulator's planner slot, by name:

- `none`: no planner, non-cooperative (NC) CAVs;
- `opt` (`planners.opt`): the optimization-based planner, priority assignment search over
  scene predictions with the learned driver model (the paper's section III-C);
- `rl` (`planners.rl`): the RL-based planner, a rollout driven by the trained graph policy
  (section III-D; the trained policy ships);
- `remote`: whichever planner an edge service (`cimkit serve`) runs, over the network
  (`cimkit.service.remote`);
- `clients`: every CAV as its own vehicle-side client of a real-time service site, the HDVs as
  its perception (`cimkit.service.fleet`; on the real-time clock only).

The interface every planner meets is `cimkit.edge.Planner`. What a planner needs besides the
map comes as arguments (`PlannerOptions`): the CLI passes its flags, nothing travels through
the environment. Planner modules load on first use.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.planners.base import Planner

CLASS_WEIGHTED = "class-weighted"
"""`PlannerOptions.driver_model`'s name for the driver model shipped until 2026-12-18."""


@dataclass(frozen=True)
class PlannerOptions:
    """What a planner by name may take besides the map."""

    margin: float = 0.0
    """[s] the `opt` planner's safety margin (`planners.opt.OptPlanner`; the paper's: 0)."""
    policy: str | Path | None = None
    """The `rl` planner's `policy.safetensors` (None: $CIMKIT_RL_POLICY, else the shipped one)."""
    endpoint: str | None = None
    """The edge service's zenoh endpoint, for `remote` and `clients`."""
    site: int = 1
    """The service's site id, for `remote` and `clients`."""
    driver_model: str | Path | None = None
    """The learned driver model `opt` and `rl` predict with: a `driver-model.json`, or
    `class-weighted` for the one cimkit shipped until 2026-12-18 (its MLP_gap trained with the
    classes weighed equally; kept for the ablation). None: the shipped one."""
    closure: bool = True
    """`opt`: candidates also with the closures of their changes (False: one assignment per
    change, cimkit's search until 2026-12-18)."""
    v2x: str = "cimkit"
    """`remote`: what the simulator sends the service: `cimkit` (its own module) or `etsi`
    (CPMs for the HDVs, CAMs and cimkit statuses for the CAVs)."""


def _driver_model(o: PlannerOptions) -> Any:
    """The driver model the options name (None: the core's shipped one)."""
    from cimkit import _core
    from cimkit.driver_model import load

    if o.driver_model == CLASS_WEIGHTED:
        return _core.DriverModel.class_weighted()
    return load(str(o.driver_model)) if o.driver_model else None


def _opt(map_: Map, o: PlannerOptions) -> Planner:
    from cimkit.planners.opt import OptPlanner

    return OptPlanner(map_, model=_driver_model(o), margin=o.margin, closure=o.closure)


def _rl(map_: Map, o: PlannerOptions) -> Planner:
    from cimkit.planners.rl import RlPlanner

    return RlPlanner(map_, policy=o.policy, model=_driver_model(o))


def _endpoint(planner: str, o: PlannerOptions) -> str:
    if not o.endpoint:
        raise CimkitError(f"the {planner} planner needs the service's endpoint (--endpoint)")
    return o.endpoint


def _remote(map_: Map, o: PlannerOptions) -> Planner:
    from cimkit.service.remote import RemotePlanner

    return RemotePlanner(map_, _endpoint("remote", o), o.site, v2x=o.v2x)


def _clients(map_: Map, o: PlannerOptions) -> Planner:
    from cimkit.service.fleet import ClientFleet

    return ClientFleet(map_, _endpoint("clients", o), o.site)


PLANNERS: dict[str, Callable[[Map, PlannerOptions], Planner] | None] = {
    "none": None,
    "opt": _opt,
    "rl": _rl,
    "remote": _remote,
    "clients": _clients,
}
"""Planner factories by name (`none`: NC CAVs, no planner)."""


def make_planner(name: str, map_: Map, options: PlannerOptions | None = None) -> Planner | None:
    """The planner of this name on `map_` (None for `none`), with `options` (a safety margin
    only for `opt`, an endpoint for `remote` and `clients`)."""
    if name not in PLANNERS:
        raise CimkitError(f"unknown planner '{name}' (available: {', '.join(sorted(PLANNERS))})")
    o = options or PlannerOptions()
    factory = PLANNERS[name]
    if factory is None:
        return None
    if o.margin and name != "opt":
        raise CimkitError(f"a safety margin applies to the opt planner, not to {name}")
    if o.v2x != "cimkit" and name != "remote":
        raise CimkitError(f"--v2x {o.v2x} applies to the remote planner, not to {name}")
    return factory(map_, o)


@contextlib.contextmanager
def opened_planner(name: str, map_: Map, options: PlannerOptions | None = None) -> Iterator[Planner | None]:
    """`make_planner`, closed when done: a planner on the network holds sessions that would
    otherwise keep the process from exiting."""
    planner = make_planner(name, map_, options)
    try:
        yield planner
    finally:
        if planner is not None:
            planner.close()


__all__ = ["PLANNERS", "Planner", "PlannerOptions", "make_planner", "opened_planner"]

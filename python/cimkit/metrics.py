"""Efficiency and criticality metrics of runs (the paper's section V).

Efficiency, per vehicle, over its evaluation segment from `SEGMENT_BEFORE` metres before its
route's intersection entry to `SEGMENT_AFTER` metres after the intersection exit: the time to
traverse it (maneuver duration), whether it stopped inside it (speed below `STOP_SPEED`), its
road type (major or minor, by its approach) and its average speed. Per scenario: the crossing
order (order of entering the intersection).

Criticality (computed in the Rust core), on the vehicles' evaluation segments as the paper's
(each vehicle's trajectory clipped to its segment): the lowest two-dimensional TTC over all
vehicle pairs and steps, the highest DRAC (others braking at 3.4 m/s^2 to a stop), the lowest PET over pairs
of vehicles sharing a conflict zone. Over scenarios: the median m and the share p of critical
scenarios (TTC < 1.5 s, DRAC > 3.4 m/s^2, PET < 1 s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from cimkit import _core

# One definition each, the core's: a vehicle slower than STOP_SPEED (0.5 m/s) counts as stopped;
# the critical levels TTC 1.5 s, DRAC 3.4 m/s^2, PET 1.0 s; TTC_OVERLAPPING is what `ttc_2d`
# returns for boxes that already overlap.
from cimkit._core import (
    DRAC_CRITICAL,
    PET_CRITICAL,
    SEGMENT_AFTER,
    SEGMENT_BEFORE,
    STOP_SPEED,
    TTC_CRITICAL,
    TTC_OVERLAPPING,
)
from cimkit.map import Map, Route
from cimkit.simulation import SimResult

if TYPE_CHECKING:
    from cimkit._core import Criticality


FloatArray = npt.NDArray[np.float64]


def ttc_2d(
    x_i: npt.ArrayLike,
    y_i: npt.ArrayLike,
    vx_i: npt.ArrayLike,
    vy_i: npt.ArrayLike,
    hx_i: npt.ArrayLike,
    hy_i: npt.ArrayLike,
    length_i: npt.ArrayLike,
    width_i: npt.ArrayLike,
    x_j: npt.ArrayLike,
    y_j: npt.ArrayLike,
    vx_j: npt.ArrayLike,
    vy_j: npt.ArrayLike,
    hx_j: npt.ArrayLike,
    hy_j: npt.ArrayLike,
    length_j: npt.ArrayLike,
    width_j: npt.ArrayLike,
) -> FloatArray:
    """Two-dimensional time-to-collision [s] of box pairs at constant velocity (Jiao et al. 2023),
    with the reference tool's column names: position [m], velocity [m/s], heading direction
    (hx, hy), length and width [m] of each box. Returns infinity where the boxes never meet and
    `TTC_OVERLAPPING` (-1) where they already overlap. Scalars broadcast against arrays."""
    cols = np.broadcast_arrays(
        *(
            np.asarray(c, dtype=np.float64)
            for c in (
                x_i,
                y_i,
                vx_i,
                vy_i,
                hx_i,
                hy_i,
                length_i,
                width_i,
                x_j,
                y_j,
                vx_j,
                vy_j,
                hx_j,
                hy_j,
                length_j,
                width_j,
            )
        )
    )
    shape = cols[0].shape
    flat = [np.ascontiguousarray(c).ravel() for c in cols]
    out: FloatArray = _core.ttc_2d(*flat).reshape(shape)
    return out


@dataclass(frozen=True)
class VehicleEfficiency:
    vehicle: int
    route: str
    road: str
    """`major` or `minor`, by the vehicle's approach."""
    kind: str
    duration: float
    """Time to traverse the evaluation segment [s]."""
    stopped: bool
    """Whether `min_speed` is below `STOP_SPEED`."""
    min_speed: float
    """Its lowest speed over the segment [m/s]: a stop by another threshold (studies/stop_threshold.py)."""
    avg_speed: float
    """[m/s]"""
    t_entry: float
    """When it entered the intersection [s]."""


def on_segment(s: FloatArray, route: Route) -> npt.NDArray[np.bool_]:
    """Which of a vehicle's arc lengths along `route` lie on its evaluation segment."""
    mask: npt.NDArray[np.bool_] = (s >= route.entry_s - SEGMENT_BEFORE) & (s <= route.exit_s + SEGMENT_AFTER)
    return mask


def efficiency(result: SimResult, map_: Map) -> list[VehicleEfficiency]:
    """Per-vehicle efficiency over the evaluation segment (vehicles that never covered it whole
    are left out: they cannot be compared)."""
    ranks = {a["id"]: a["rank"] for a in map_.info()["arms"]}
    out = []
    for v in result.vehicles:
        d = result.of(v)
        route = result.routes[int(d["route"][0])]
        r = map_.route(route)
        start, end = r.entry_s - SEGMENT_BEFORE, r.exit_s + SEGMENT_AFTER
        s, t = d["s"], d["t"]
        if s[0] > start or s[-1] < end:
            continue
        t0, t1, te = (float(np.interp(x, s, t)) for x in (start, end, r.entry_s))
        min_speed = float(d["speed"][on_segment(s, r)].min())
        out.append(
            VehicleEfficiency(
                vehicle=v,
                route=route,
                road=ranks[r.from_arm],
                kind="cav" if d["is_cav"][0] else "hdv",
                duration=t1 - t0,
                stopped=min_speed < STOP_SPEED,
                min_speed=min_speed,
                avg_speed=(end - start) / (t1 - t0),
                t_entry=te,
            )
        )
    return out


def crossing_order(effs: Sequence[VehicleEfficiency]) -> tuple[int, ...]:
    """Vehicle ids in the order they entered the intersection."""
    return tuple(e.vehicle for e in sorted(effs, key=lambda e: (e.t_entry, e.vehicle)))


def efficiency_columns(effs: Sequence[VehicleEfficiency]) -> dict[str, list[Any]]:
    """A run's crossing order and its vehicles' efficiency, one list per field in the vehicles'
    order: the columns of an evaluation row (`cimkit.evaluation`, studies/opt_ceiling.py)."""
    return {
        "order": list(crossing_order(effs)),
        "vehicle": [e.vehicle for e in effs],
        "route": [e.route for e in effs],
        "road": [e.road for e in effs],
        "kind": [e.kind for e in effs],
        "duration": [e.duration for e in effs],
        "stopped": [e.stopped for e in effs],
        "avg_speed": [e.avg_speed for e in effs],
    }


CRITICALITY_WINDOWS = ("segments", "run")
"""Where criticality is measured: the vehicles' evaluation segments (the paper's, the default) or
every step of the run."""


def criticality(result: SimResult, map_: Map, window: str = CRITICALITY_WINDOWS[0]) -> Criticality:
    """Most critical TTC [s], DRAC [m/s^2] and PET [s] of a run, and every PET measured: on the
    vehicles' evaluation segments, the paper's (`window="run"`: over every step of the run)."""
    return _core.criticality(map_._inner, result.record, window)


def median_and_share(values: Sequence[float], threshold: float, critical_below: bool) -> tuple[float, float]:
    """Median over scenarios and the share [%] of critical ones. Infinite values (never on a
    collision course, no shared zone) count as not critical."""
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return float("nan"), float("nan")
    crit = a < threshold if critical_below else a > threshold
    return float(np.median(a)), 100.0 * float(np.mean(crit))


__all__ = [
    "CRITICALITY_WINDOWS",
    "DRAC_CRITICAL",
    "PET_CRITICAL",
    "SEGMENT_AFTER",
    "SEGMENT_BEFORE",
    "STOP_SPEED",
    "TTC_CRITICAL",
    "TTC_OVERLAPPING",
    "VehicleEfficiency",
    "criticality",
    "crossing_order",
    "efficiency",
    "efficiency_columns",
    "median_and_share",
    "on_segment",
    "ttc_2d",
]

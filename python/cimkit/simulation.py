"""Running scenarios in the Rust world: traffic modes, results, and the planner slot.

A run is deterministic: the same scenario, traffic mode, map and seed give identical records.
Route arc length s is 0 at the intersection entry; times in seconds, speeds in m/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from cimkit import _core
from cimkit.map import Map
from cimkit.scenarios import Scenario, Traffic, VehicleKind


@dataclass
class SimResult:
    """One run: the record (one array per field, one row per vehicle and step) and its events."""

    scenario: str
    traffic: str
    planner: str
    outcome: str
    """`completed` (every vehicle left) or `timeout`."""
    t_end: float
    record: dict[str, npt.NDArray[Any]]
    events: list[tuple[float, int, str, int | None, str]]
    routes: list[str] = field(default_factory=list)

    @property
    def collisions(self) -> list[tuple[float, int, int]]:
        return [(t, a, b) for t, a, kind, b, _ in self.events if kind == "collision" and b is not None]

    @property
    def vehicles(self) -> list[int]:
        return sorted({int(v) for v in self.record["id"]})

    def of(self, vehicle: int) -> dict[str, npt.NDArray[Any]]:
        """The record rows of one vehicle."""
        m = self.record["id"] == vehicle
        return {k: v[m] for k, v in self.record.items()}


def spawn_arrays(scenario: Scenario, map_: Map) -> dict[str, npt.NDArray[Any]]:
    index = {r: i for i, r in enumerate(map_.route_ids)}
    vs = scenario.vehicles
    return {
        "id": np.array([v.id for v in vs], dtype=np.uint32),
        "route": np.array([index[v.route] for v in vs], dtype=np.uint32),
        "s": np.array([v.s for v in vs], dtype=np.float64),
        "speed": np.array([v.speed for v in vs], dtype=np.float64),
        "is_cav": np.array([v.kind is VehicleKind.CAV for v in vs], dtype=bool),
        "t_spawn": np.zeros(len(vs), dtype=np.float64),
    }


def simulate(
    scenario: Scenario,
    traffic: Traffic | str = Traffic.FULL,
    map_: Map | None = None,
    t_max: float = 120.0,
    record: bool = True,
) -> SimResult:
    """Runs a scenario without a cooperative planner (`hdv` traffic, or non-cooperative CAVs)."""
    map_ = map_ or Map.builtin()
    sc = scenario.with_traffic(traffic)
    out = _core.simulate(map_._inner, spawn_arrays(sc, map_), seed=sc.seed, t_max=t_max, record=record)
    planner = "none" if Traffic(traffic) is Traffic.HDV else "nc"
    return SimResult(sc.id, Traffic(traffic).value, planner, out["outcome"], out["t"], out["record"], out["events"], map_.route_ids)

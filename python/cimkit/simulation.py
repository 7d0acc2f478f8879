"""Running scenarios in the Rust world: traffic modes, the planner slot, results on disk.

A run is deterministic: the same scenario, traffic mode, map, planner and configuration give
identical records (unless `measured_latency` adds the planner's wall-clock time, as the paper's
real-time simulation does). Route arc length s is 0 at the intersection entry; seconds, m/s.

Planners plug in through `Planner`: every `period` seconds the loop hands the planner the
environment model an edge server would hold (`EnvironmentModel`: HDV routes unknown), and the
maneuvers it returns reach their CAVs after `latency` plus the communication latency.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from cimkit import __version__, _core
from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.scenarios import SCENARIO_SET_VERSION, Scenario, Traffic, VehicleKind

DT = 0.05
"""The simulation step [s]."""


@dataclass(frozen=True)
class SimConfig:
    t_max: float = 120.0
    """Simulated time after which a run counts as a timeout [s]."""
    comm_latency: float = 0.015
    """Planner to CAV link [s] (the pilot site's 5G)."""
    measured_latency: bool = False
    """Add the planner's measured compute time to its latency (non-deterministic)."""
    record: bool = True

    def __post_init__(self) -> None:
        if not (self.t_max > 0 and self.comm_latency >= 0):
            raise CimkitError(f"invalid simulation config: {self}")


@dataclass(frozen=True)
class Waypoint:
    """mu = (p, t_min, t_max, preceding, following): cross route arc length `s` in [t_min, t_max]."""

    s: float
    t_min: float
    t_max: float
    preceding: int | None = None
    following: int | None = None


@dataclass(frozen=True)
class Maneuver:
    """At most two waypoints; none withdraws the CAV's maneuver of this id."""

    vehicle: int
    maneuver_id: int
    update_id: int
    waypoints: tuple[Waypoint, ...]

    @classmethod
    def from_core(
        cls, m: tuple[int, int, int, list[tuple[float, float, float, int | None, int | None]]]
    ) -> Maneuver:
        """From the core's tuple: (vehicle, maneuver_id, update_id, waypoints as
        (s, t_min, t_max, preceding, following))."""
        vehicle, maneuver_id, update_id, wps = m
        return cls(vehicle, maneuver_id, update_id, tuple(Waypoint(*w) for w in wps))


@dataclass(frozen=True)
class EnvironmentModel:
    """What the edge server sees at time `t`, one array per field. `route` is the route index for
    CAVs (they share their route) and -1 for HDVs (unknown)."""

    t: float
    id: npt.NDArray[np.uint32]
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    heading: npt.NDArray[np.float64]
    speed: npt.NDArray[np.float64]
    accel: npt.NDArray[np.float64]
    length: npt.NDArray[np.float64]
    width: npt.NDArray[np.float64]
    is_cav: npt.NDArray[np.bool_]
    route: npt.NDArray[np.int64]
    s: npt.NDArray[np.float64]

    def arrays(self) -> dict[str, npt.NDArray[Any]]:
        """The fields the core's planners take (route as int64, -1 for HDVs)."""
        fields = ("id", "x", "y", "heading", "speed", "length", "is_cav")
        return {k: getattr(self, k) for k in fields} | {"route": np.ascontiguousarray(self.route, np.int64)}

    @classmethod
    def from_snapshot(cls, snap: dict[str, Any]) -> EnvironmentModel:
        route = np.where(snap["is_cav"], snap["route"].astype(np.int64), -1)
        fields = {
            k: snap[k]
            for k in ("id", "x", "y", "heading", "speed", "accel", "length", "width", "is_cav", "s")
        }
        return cls(t=float(snap["t"]), route=route, **fields)


class Planner(Protocol):
    """A cooperative planner in the loop."""

    name: str
    period: float
    """[s] between planning runs."""
    latency: float
    """Fixed planning latency [s] added before maneuvers are sent."""

    def plan(self, em: EnvironmentModel) -> list[Maneuver]: ...


def _opt(map_: Map) -> Planner:
    from cimkit.planners.opt import OptPlanner

    return OptPlanner(map_)


def _rl(map_: Map) -> Planner:
    from cimkit.planners.rl import RlPlanner

    return RlPlanner(map_)


PLANNERS: dict[str, Callable[[Map], Planner] | None] = {"none": None, "opt": _opt, "rl": _rl}
"""Planner factories by name; `none` means non-cooperative (NC) CAVs, `opt` the
optimization-based planner (`cimkit.planners.opt`), `rl` the RL-based one (`cimkit.planners.rl`)."""


@dataclass
class SimResult:
    """One run: the record (one row per vehicle and step) and its events."""

    scenario: str
    traffic: str
    planner: str
    outcome: str
    """`completed` (every vehicle left) or `timeout`."""
    t_end: float
    record: dict[str, npt.NDArray[Any]]
    events: list[tuple[float, int, str, int | None, str]]
    routes: list[str] = field(default_factory=list)
    config: dict[str, Any] = field(default_factory=dict)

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

    def route_of(self, vehicle: int) -> str:
        return self.routes[int(self.of(vehicle)["route"][0])]

    def table(self) -> Any:
        """The record as a pyarrow Table (route and kind as strings)."""
        import pyarrow as pa

        r = self.record
        return pa.table(
            {
                "t": r["t"],
                "vehicle": r["id"],
                "x": r["x"],
                "y": r["y"],
                "heading": r["heading"],
                "speed": r["speed"],
                "accel": r["accel"],
                "route": np.asarray(self.routes, dtype=object)[r["route"]],
                "s": r["s"],
                "kind": np.where(r["is_cav"], "cav", "hdv"),
            }
        )

    def save(self, directory: str | Path) -> Path:
        """Writes trajectories.parquet, events.json and run.json (resolved configuration)."""
        import pyarrow.parquet as pq

        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        pq.write_table(self.table(), d / "trajectories.parquet")
        events = [{"t": t, "vehicle": v, "kind": k, "other": o, "detail": x} for t, v, k, o, x in self.events]
        (d / "events.json").write_text(json.dumps(events, indent=1))
        meta = {
            "scenario": self.scenario,
            "traffic": self.traffic,
            "planner": self.planner,
            "outcome": self.outcome,
            "t_end": self.t_end,
            "routes": self.routes,
            "config": self.config,
            "cimkit": __version__,
            "scenario_set": SCENARIO_SET_VERSION,
        }
        (d / "run.json").write_text(json.dumps(meta, indent=2))
        return d

    @classmethod
    def load(cls, directory: str | Path) -> SimResult:
        import pyarrow.parquet as pq

        d = Path(directory)
        try:
            meta = json.loads((d / "run.json").read_text())
            t = pq.read_table(d / "trajectories.parquet").to_pydict()
            events = json.loads((d / "events.json").read_text())
        except (OSError, ValueError, KeyError) as e:
            raise CimkitError(f"{d}: not a readable simulation result: {e}") from None
        index = {r: i for i, r in enumerate(meta["routes"])}
        record = {
            "t": np.array(t["t"]),
            "id": np.array(t["vehicle"], dtype=np.uint32),
            "x": np.array(t["x"]),
            "y": np.array(t["y"]),
            "heading": np.array(t["heading"]),
            "speed": np.array(t["speed"]),
            "accel": np.array(t["accel"]),
            "route": np.array([index[r] for r in t["route"]], dtype=np.uint32),
            "s": np.array(t["s"]),
            "is_cav": np.array([k == "cav" for k in t["kind"]]),
        }
        ev = [(e["t"], e["vehicle"], e["kind"], e["other"], e["detail"]) for e in events]
        return cls(
            meta["scenario"],
            meta["traffic"],
            meta["planner"],
            meta["outcome"],
            meta["t_end"],
            record,
            ev,
            meta["routes"],
            meta["config"],
        )


def spawn_arrays(scenario: Scenario, map_: Map) -> dict[str, npt.NDArray[Any]]:
    index = {r: i for i, r in enumerate(map_.route_ids)}
    vs = scenario.vehicles
    return {
        "id": np.array([v.id for v in vs], dtype=np.uint32),
        "route": np.array([index[v.route] for v in vs], dtype=np.uint32),
        "s": np.array([v.s for v in vs], dtype=np.float64),
        "speed": np.array([v.speed for v in vs], dtype=np.float64),
        "is_cav": np.array([v.kind is VehicleKind.CAV for v in vs], dtype=bool),
        "t_spawn": np.array([v.t_spawn for v in vs], dtype=np.float64),
    }


def _to_core(m: Maneuver) -> tuple[int, int, int, list[tuple[float, float, float, int | None, int | None]]]:
    return (
        m.vehicle,
        m.maneuver_id,
        m.update_id,
        [(w.s, w.t_min, w.t_max, w.preceding, w.following) for w in m.waypoints],
    )


def simulate(
    scenario: Scenario,
    traffic: Traffic | str = Traffic.FULL,
    map_: Map | None = None,
    planner: Planner | None = None,
    config: SimConfig | None = None,
) -> SimResult:
    """Runs one scenario. Without a planner, CAVs are non-cooperative (NC)."""
    map_ = map_ or Map.builtin()
    config = config or SimConfig()
    mode = Traffic(traffic)
    sc = scenario.with_traffic(mode)
    spawn = spawn_arrays(sc, map_)
    if planner is None:
        out = _core.simulate(map_._inner, spawn, sc.seed, config.t_max, config.comm_latency, config.record)
        name = "none"
    else:
        world = _core.World(map_._inner, spawn, sc.seed, config.t_max, config.comm_latency, config.record)
        t_next = 0.0
        while world.run_until(t_next) == "running":
            em = EnvironmentModel.from_snapshot(world.snapshot())
            started = time.perf_counter()
            maneuvers = planner.plan(em)
            compute = time.perf_counter() - started
            latency = planner.latency + (compute if config.measured_latency else 0.0)
            world.submit_maneuvers([_to_core(m) for m in maneuvers], extra_latency=latency)
            t_next += planner.period
        out = world.result()
        name = planner.name
    resolved = {**asdict(config), "seed": sc.seed, "map": map_.name}
    return SimResult(
        sc.id,
        mode.value,
        name,
        out["outcome"],
        out["t"],
        out["record"],
        out["events"],
        map_.route_ids,
        resolved,
    )

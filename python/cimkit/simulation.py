"""Running scenarios in the Rust world: traffic modes, the planner slot, results on disk.

A run is deterministic: the same scenario, traffic mode, map, planner and configuration give
identical records (unless `measured_latency` adds the planner's wall-clock time, as the paper's
real-time simulation does). Route arc length s is 0 at the intersection entry; seconds, m/s.

Planners plug in through `cimkit.edge.Planner`: every `period` seconds the loop hands
the planner the environment model an edge server would hold (`cimkit.edge.EnvironmentModel`:
HDV routes unknown), and the maneuvers it returns reach their CAVs after `latency` plus the
communication latency. Planners by name are in `cimkit.planners`.
"""

from __future__ import annotations

import json
import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from cimkit import __version__, _core
from cimkit.edge import EnvironmentModel
from cimkit.errors import CimkitError, ConfigError
from cimkit.map import Map
from cimkit.perception import Perception, PerceptionError
from cimkit.scenarios import SCENARIO_SET_VERSION, Scenario, Traffic, VehicleKind, check_traffic

if TYPE_CHECKING:
    from collections.abc import Iterable

    from cimkit._core import Record, SpawnArrays
    from cimkit.edge import Planner
    from cimkit.edge.maneuver import Maneuver

DT = _core.SIM_STEP
"""The simulation step [s] (the core's)."""


def _core_default(name: str) -> Any:
    """A field whose default is the core's (`_core.SIM_DEFAULTS`), read when a config is made:
    the one definition every config, the CLI and the binding share."""
    return field(default_factory=lambda: _core.SIM_DEFAULTS[name])  # type: ignore[literal-required]


@dataclass(frozen=True)
class SimConfig:
    """The settings of one run. The times a run may set default to the core's and are checked
    by it (`_core.check_sim_config`); SUMO's and the evaluation's configs compose this one."""

    t_max: float = _core_default("t_max")
    """Simulated time after which a run counts as a timeout [s]."""
    comm_latency: float = _core_default("comm_latency")
    """Planner to CAV link [s] (the pilot site's 5G)."""
    measured_latency: bool = False
    """Add the planner's measured compute time to its latency (non-deterministic)."""
    record: bool = True
    realtime: float | None = None
    """Pace the run to the wall clock, as the paper's framework runs (1.0: a 50 ms step takes
    50 ms; 4.0: four times as fast), the planner beside it: a cycle's maneuvers apply when the
    planner answers, so the latency is the measured one (in simulated time at this pace) plus
    the link's, and a planner slower than its period skips cycles. None: lock-step (the planner's
    stated latency in simulated time; deterministic)."""
    follow_time: float = _core_default("follow_time")
    """[s] a CAV keeps after a vehicle its maneuver says to let go first has left their zone:
    the planner's plan alone (0.0: the paper's opt "assumes a PET of 0 s to be sufficiently
    safe"), or its own safety time on top of the planner's window (1.0); docs/evaluation.md
    measures both."""
    arrival_gap: float = _core_default("arrival_gap")
    """[s] a CAV goes before a prioritized vehicle only if that one would reach their zone this
    long after it (uulm-mrm/tpl's gap rule; an accepted gap is given up below 3 s while it can
    still stop); 0 takes any gap its 1 s safety time allows. docs/evaluation.md measures both."""
    human_driver: str = _core_default("human_driver")
    """How the simulated human drivers decide at the junction (`_core.HUMAN_DRIVERS`): `predictive`,
    the paper's kind (the most progressing motion that keeps its margin to what it predicts of
    the others, every step), or `gap-acceptance` (HCM critical gaps)."""
    human_margin: float = _core_default("human_margin")
    """[s] the predictive drivers' mean margin to the others' predicted occupancy of a conflict
    zone (log-normal per driver, CV 0.3): our assumption, docs/evaluation.md measures it."""
    perception_noise: float = 0.0
    """[m] the environment model's position error along each vehicle's heading (standard deviation;
    `cimkit.perception`)."""
    perception_latency: float = 0.0
    """[s] the environment model's age when a cycle plans on it."""
    message_loss: float = 0.0
    """Probability that a vehicle's update or a maneuver is lost."""

    def __post_init__(self) -> None:
        _core.check_sim_config(
            self.t_max,
            self.comm_latency,
            self.follow_time,
            self.arrival_gap,
            self.human_driver,
            self.human_margin,
        )
        if self.realtime is not None and not (math.isfinite(self.realtime) and self.realtime > 0):
            raise ConfigError(
                f"realtime pace must be a finite factor > 0 (1.0 is the wall clock), not {self.realtime}"
            )
        if not self.perception.perfect and self.realtime is not None:
            raise ConfigError("perception errors are simulated in lock-step runs, not with realtime")

    @property
    def perception(self) -> PerceptionError:
        return PerceptionError(self.perception_noise, self.perception_latency, self.message_loss)

    def core_settings(self) -> dict[str, Any]:
        """The keyword arguments of `_core.World` / `_core.simulate` this config sets."""
        return {
            "t_max": self.t_max,
            "comm_latency": self.comm_latency,
            "record": self.record,
            "follow_time": self.follow_time,
            "arrival_gap": self.arrival_gap,
            "human_driver": self.human_driver,
            "human_margin": self.human_margin,
        }


@dataclass
class SimResult:
    """One run: the record (one row per vehicle and step) and its events."""

    scenario: str
    traffic: str
    planner: str
    outcome: str
    """`completed` (every vehicle left) or `timeout`."""
    t_end: float
    record: Record
    events: list[tuple[float, int, str, int | None, str]]
    routes: list[str] = field(default_factory=list)
    config: dict[str, Any] = field(default_factory=dict)
    cycles: list[dict[str, Any]] = field(default_factory=list)
    """The planner's cycles, in order: when each planned (`t` [s]) and the maneuvers it sent
    (`vehicle`, `waypoints` as [s, t_min, t_max, preceding, following]); empty without a
    planner."""

    @property
    def collisions(self) -> list[tuple[float, int, int]]:
        return [(t, a, b) for t, a, kind, b, _ in self.events if kind == "collision" and b is not None]

    @property
    def vehicles(self) -> list[int]:
        return sorted({int(v) for v in self.record["id"]})

    def of(self, vehicle: int) -> Record:
        """The record rows of one vehicle."""
        m = self.record["id"] == vehicle
        return cast("Record", {k: np.asarray(v)[m] for k, v in self.record.items()})

    def route_of(self, vehicle: int) -> str:
        return self.routes[int(self.of(vehicle)["route"][0])]

    def reached(self, vehicle: int, s: float) -> float:
        """When the vehicle first reached arc length `s` on its route [s] (infinity: never)."""
        d = self.of(vehicle)
        k = int(np.argmax(d["s"] >= s))
        return float(d["t"][k]) if d["s"][k] >= s else math.inf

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
                "length": r["length"],
                "width": r["width"],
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
        if self.cycles:
            (d / "cycles.json").write_text(json.dumps(self.cycles))
        return d

    @classmethod
    def load(cls, directory: str | Path) -> SimResult:
        import pyarrow.parquet as pq

        d = Path(directory)
        try:
            meta = json.loads((d / "run.json").read_text())
            t = pq.read_table(d / "trajectories.parquet").to_pydict()
            events = json.loads((d / "events.json").read_text())
            cycles = json.loads((d / "cycles.json").read_text()) if (d / "cycles.json").exists() else []
        except (OSError, ValueError, KeyError) as e:
            raise CimkitError(f"{d}: not a readable simulation result: {e}") from None
        index = {r: i for i, r in enumerate(meta["routes"])}
        record: Record = {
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
            "length": np.array(t["length"]),
            "width": np.array(t["width"]),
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
            cycles,
        )


def spawn_arrays(scenario: Scenario, map_: Map) -> SpawnArrays:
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


def cycle_record(t: float, maneuvers: Iterable[Maneuver]) -> dict[str, Any]:
    """One planner cycle as `SimResult.cycles` keeps it."""
    return {
        "t": round(t, 6),
        "maneuvers": [
            {
                "vehicle": m.vehicle,
                "waypoints": [[w.s, w.t_min, w.t_max, w.preceding, w.following] for w in m.waypoints],
            }
            for m in maneuvers
        ],
    }


def _run_lockstep(
    world: _core.World, planner: Planner, config: SimConfig, seed: int, cycles: list[dict[str, Any]]
) -> dict[str, float]:
    """The world waits for each cycle's answer; the planner's latency applies in simulated time.
    With a perception error, each cycle plans on the world as perceived (`cimkit.perception`):
    the snapshot it needs is taken `perception_latency` before the cycle."""
    view = Perception(config.perception, seed)
    late = config.perception_latency
    cycle, t_next = 0, 0.0
    while True:
        while late and cycle * planner.period - late <= t_next + 1e-9:
            world.run_until(max(cycle * planner.period - late, 0.0))
            view.observe(world.snapshot())
            cycle += 1
        if world.run_until(t_next) != "running":
            break
        if not late:
            view.observe(world.snapshot())
        em = view.model(t_next)
        started = time.perf_counter()
        maneuvers = view.deliver(planner.plan(em))
        compute = time.perf_counter() - started
        cycles.append(cycle_record(t_next, maneuvers))
        latency = planner.latency + (compute if config.measured_latency else 0.0)
        world.submit_maneuvers([m.to_core() for m in maneuvers], extra_latency=latency)
        t_next += planner.period
    return {}


class PacedCycles:
    """The planner on the real-time clock: the world steps on the wall clock (`pace` times as
    fast) while the planner works beside it in a thread. Each period a cycle starts on the world
    as it is then, unless the last one is still out (skipped, counted); its maneuvers go out in
    the step its answer arrives. Call `poll` before and `wait` after each world step."""

    def __init__(self, planner: Planner, pace: float, cycles: list[dict[str, Any]] | None = None) -> None:
        self.planner, self.pace = planner, pace
        self.cycles = cycles if cycles is not None else []
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="planner")
        self._pending: tuple[float, Future[list[Any]]] | None = None
        self._started = time.perf_counter()
        self._t_next = 0.0
        self.latencies: list[float] = []
        self.skipped = 0
        self.behind = 0.0

    def poll(self, world: _core.World) -> None:
        if self._pending is not None and self._pending[1].done():
            maneuvers = self._pending[1].result()
            world.submit_maneuvers([m.to_core() for m in maneuvers], extra_latency=0.0)
            self.cycles.append(cycle_record(self._pending[0], maneuvers))
            self.latencies.append(world.t - self._pending[0])
            self._pending = None
        if world.t >= self._t_next - 1e-9:
            if self._pending is None:
                em = EnvironmentModel.from_snapshot(world.snapshot())
                self._pending = (world.t, self._pool.submit(self.planner.plan, em))
            else:
                self.skipped += 1
            self._t_next += self.planner.period

    def wait(self, world: _core.World) -> None:
        ahead = self._started + world.t / self.pace - time.perf_counter()
        if ahead > 0:
            time.sleep(ahead)
        else:
            self.behind = max(self.behind, -ahead * self.pace)

    def close(self) -> dict[str, float]:
        """Stops the planner thread; what the clock measured: cycles, latencies [s of simulated
        time], how far the world fell behind the clock [s]."""
        self._pool.shutdown(wait=True)
        lat = np.array(self.latencies) if self.latencies else np.array([np.nan])
        return {
            "pace": self.pace,
            "cycles": len(self.latencies),
            "skipped_cycles": self.skipped,
            "latency_p50": float(np.median(lat)),
            "latency_max": float(np.max(lat)),
            "behind_max": self.behind,
        }


def check_clock(planner: Planner | None, realtime: float | None) -> None:
    """A planner that lives on the wall clock (vehicle clients of a real-time service) runs only
    in real time."""
    if planner is not None and planner.wall_clock and realtime != 1.0:
        raise CimkitError(f"planner {planner.name} runs on the wall clock: use realtime = 1.0 (--realtime)")


def _run_paced(
    world: _core.World, planner: Planner, pace: float, cycles: list[dict[str, Any]]
) -> dict[str, float]:
    clock = PacedCycles(planner, pace, cycles)
    try:
        while world.outcome == "running":
            clock.poll(world)
            world.run_until(world.t + DT)
            clock.wait(world)
    finally:
        stats = clock.close()
    return stats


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
    mode = check_traffic(traffic)
    sc = scenario.with_traffic(mode)
    spawn = spawn_arrays(sc, map_)
    check_clock(planner, config.realtime)
    setup = (map_._inner, spawn, sc.seed)
    cycles: list[dict[str, Any]] = []
    if planner is None:
        out = _core.simulate(*setup, **config.core_settings())
        name = "none"
    else:
        world = _core.World(*setup, **config.core_settings())
        clock = (
            _run_paced(world, planner, config.realtime, cycles)
            if config.realtime
            else _run_lockstep(world, planner, config, sc.seed, cycles)
        )
        out = world.result()
        name = planner.name
    resolved = {**asdict(config), "seed": sc.seed, "map": map_.name}
    if planner is not None and config.realtime:
        resolved["clock"] = clock
    return SimResult(
        sc.id,
        mode,
        name,
        out["outcome"],
        out["t"],
        out["record"],
        out["events"],
        map_.route_ids,
        resolved,
        cycles,
    )

"""Co-simulation: SUMO runs the traffic, cimkit drives the CAVs and plans.

Every 50 ms step, both ways through libsumo:
1. SUMO's state of every vehicle (its front position, angle, speed, acceleration) goes into a
   cimkit world as each vehicle's pose (`World.sync`). HDVs there are driven externally: SUMO's
   car-following and junction models move them; cimkit only sees them.
2. Every planner period the environment model is taken from that world, that is from SUMO's
   state, and the planner's maneuvers (in process, or `remote` through the edge service) reach
   the CAVs after the planner's latency plus the link's, as in `cimkit.simulation`. On the
   real-time clock (`SumoConfig.sim.realtime`) the planner works beside the running
   co-simulation; with `clients` every SUMO CAV is its own vehicle-side client of a real-time service.
3. The world's CAVs plan and move one step (the CAV trajectory planner that honours maneuvers,
   path tracking, dead time); each CAV's new speed is commanded to SUMO (`setSpeed`, speed mode
   0: SUMO applies it as is, collision detection stays on), and SUMO steps.

The record of a run is SUMO's trajectories (what SUMO's FCD output holds, every step); the
collisions and teleports are SUMO's. SUMO's SSM device (TTC, DRAC, PET by SUMO's definitions)
runs on every vehicle, next to cimkit's metrics on the same trajectories.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cimkit import _core
from cimkit.edge import EnvironmentModel
from cimkit.errors import CimkitError, ConfigError
from cimkit.map import Map
from cimkit.metrics import criticality
from cimkit.scenarios import Scenario, Traffic, VehicleKind, check_traffic
from cimkit.simulation import DT, PacedCycles, SimConfig, SimResult, check_clock, cycle_record, spawn_arrays
from cimkit.sumo.install import libsumo, sumo_binary
from cimkit.sumo.network import SumoNetwork, export_network
from cimkit.sumo.routes import write_routes

if TYPE_CHECKING:
    from cimkit.edge import Planner

SSM_THRESHOLDS = {"TTC": 10.0, "DRAC": 0.0, "PET": 10.0}
"""SSM logs a conflict once a measure passes its threshold: loose ones, so that each run's most
critical values are in the output (TTC and PET below 10 s, any DRAC above 0)."""
SSM_RANGE = 100.0
"""How far SSM looks for other vehicles [m]."""

_RECORD_FIELDS = ("t", "id", "x", "y", "heading", "speed", "accel", "route", "s", "is_cav", "length", "width")


@dataclass(frozen=True)
class SumoConfig:
    sim: SimConfig = field(default_factory=SimConfig)
    """The run's settings, as in cimkit's simulator: the timeout, the link, the CAV times and the
    real-time pace (`realtime`: the planner beside the running co-simulation; 1.0 for vehicle
    clients of a real-time service)."""
    ssm: bool = True
    """Run SUMO's SSM device on every vehicle."""


@dataclass
class SumoRun:
    """One co-simulated run: the result (SUMO's trajectories, SUMO's collisions) and SUMO's own
    surrogate safety measures and bookkeeping."""

    result: SimResult
    ssm: dict[str, float]
    """SUMO SSM's most critical values: `ttc_min` [s], `drac_max` [m/s^2], `pet_min` [s]
    (inf, 0 and inf where SSM logged none)."""
    teleports: int
    seconds: float
    """Wall-clock time of the run [s]."""
    files: dict[str, str] = field(default_factory=dict)
    ssm_pets: dict[tuple[int, int], float] = field(default_factory=dict)
    """SSM's PET per pair of vehicles (lower id first) [s]; SSM computes PET at crossings only."""

    def crossing_pets(self, m: Map) -> list[tuple[int, int, float, float]]:
        """(vehicle, vehicle, cimkit's PET, SSM's PET) for every pair that crossed paths and
        both measured: the one measure the two define alike, pair by pair."""
        kind = {frozenset(c.routes): c.kind for c in m.conflicts}
        r, out = self.result, []
        for a, b, pet in criticality(r, m)["pets"]:
            pair = (min(a, b), max(a, b))
            if kind.get(frozenset((r.route_of(a), r.route_of(b)))) == "crossing" and pair in self.ssm_pets:
                out.append((*pair, pet, self.ssm_pets[pair]))
        return out


def _heading(angle_deg: float) -> float:
    """SUMO's angle (degrees clockwise from north) as cimkit's heading (radians from east)."""
    return math.remainder(math.radians(90.0 - angle_deg), 2.0 * math.pi)


CLEARANCE = 0.5
"""Room a standing CAV must leave beside an HDV's path for that HDV to pass it [m]."""


class _WaitingCavs:
    """SUMO's drivers keep clear of a vehicle that ignores the right of way (a CAV: its speed is
    cimkit's, SUMO's junction model does not hold it) and of anyone already inside the junction,
    also while it stands still waiting for them; cimkit's CAVs wait for those with the right of
    way, at the stop line or inside the junction before a conflict zone. Left alone both would
    wait for ever. A driver sees a car standing still clear of its path, so each SUMO HDV
    ignores (`junctionModel.ignoreIDs`) the CAVs that stand still (below the stop speed), must
    give it the right of way by the map's rules, and have every corner at least `CLEARANCE`
    beside the HDV's path (its route's centerline plus half its width), on one side, until they
    move; SUMO's collision detection stays on."""

    def __init__(self, m: Map) -> None:
        self.map = m
        self.routes = m.route_ids
        self.yields_to = {(c.yielding, c.priority) for c in m.conflicts}
        """(route, route it gives way to) by the map's right of way."""
        self.conflicting = {frozenset(c.routes) for c in m.conflicts}
        self.ignoring: dict[int, str] = {}

    def _may_ignore(self, cav_route: str, hdv_route: str) -> bool:
        pair = frozenset((cav_route, hdv_route))
        return pair not in self.conflicting or (cav_route, hdv_route) in self.yields_to

    def _clear_of(self, snap: Any, k: int, route: str) -> bool:
        """Whether vehicle k's box lies beside `route`'s path, on one side."""
        h, half_l, half_w = snap["heading"][k], 0.5 * snap["length"][k], 0.5 * snap["width"][k]
        c, s = math.cos(h), math.sin(h)
        dx = np.array([1, 1, -1, -1]) * half_l
        dy = np.array([1, -1, 1, -1]) * half_w
        try:
            off = self.map.project_on_route(
                route, snap["x"][k] + dx * c - dy * s, snap["y"][k] + dx * s + dy * c
            )["offset"]
        except _core.QueryError:  # a corner 10 m from the path: the box (5.4 m across) is clear of it
            return True
        need = 0.5 * _core.HDV_SIZE[1] + CLEARANCE
        return bool(np.all(off > need) or np.all(off < -need))

    def update(self, ls: Any, snap: Any) -> None:
        route = [self.routes[r] for r in snap["route"]]
        waiting = [k for k in range(len(route)) if snap["is_cav"][k] and snap["speed"][k] < _core.STOP_SPEED]
        for k in range(len(route)):
            if snap["is_cav"][k]:
                continue
            ids = " ".join(
                str(snap["id"][j])
                for j in waiting
                if self._may_ignore(route[j], route[k]) and self._clear_of(snap, j, route[k])
            )
            hdv = int(snap["id"][k])
            if self.ignoring.get(hdv, "") != ids:
                ls.vehicle.setParameter(str(hdv), "junctionModel.ignoreIDs", ids)
                self.ignoring[hdv] = ids


def _value(el: ET.Element | None) -> float | None:
    value = None if el is None else el.get("value")
    return None if value in (None, "NA", "") else float(value)


def read_ssm(path: Path) -> tuple[dict[str, float], dict[tuple[int, int], float]]:
    """An SSM output file, read once: the most critical TTC, DRAC and PET, and the lowest PET per
    pair of vehicles (lower id first)."""
    extremes = {"ttc_min": math.inf, "drac_max": 0.0, "pet_min": math.inf}
    pets: dict[tuple[int, int], float] = {}
    if not path.exists():
        return extremes, pets
    for conflict in ET.parse(path).getroot().iter("conflict"):
        for tag, key, better in (
            ("minTTC", "ttc_min", min),
            ("maxDRAC", "drac_max", max),
            ("PET", "pet_min", min),
        ):
            value = _value(conflict.find(tag))
            if value is not None:
                extremes[key] = better(extremes[key], value)
        pet = _value(conflict.find("PET"))
        if pet is not None:
            a, b = int(conflict.get("ego", -1)), int(conflict.get("foe", -1))
            pair = (min(a, b), max(a, b))
            pets[pair] = min(pet, pets.get(pair, math.inf))
    return extremes, pets


def parse_ssm(path: Path) -> dict[str, float]:
    """The most critical TTC, DRAC and PET in an SSM output file."""
    return read_ssm(path)[0]


class Cosimulation:
    """SUMO and cimkit on one map: the network is exported once, runs reuse it (one SUMO run at a
    time per process: libsumo holds one simulation)."""

    def __init__(self, m: Map | None = None, workdir: str | Path | None = None) -> None:
        self.map = m or Map.builtin()
        self._tmp = None if workdir else tempfile.TemporaryDirectory(prefix="cimkit-sumo-")
        self.workdir = Path(workdir) if workdir else Path(self._tmp.name)  # type: ignore[union-attr]
        self.network: SumoNetwork = export_network(self.map, self.workdir)
        os.environ.setdefault("LIBSUMO_AS_TRACI", "quiet")  # its pyarrow version note: none of ours
        self._ls = libsumo()
        self._sumo = sumo_binary("sumo")

    def run(
        self,
        scenario: Scenario,
        traffic: Traffic | str = Traffic.FULL,
        planner: Planner | None = None,
        config: SumoConfig | None = None,
    ) -> SumoRun:
        """Runs one scenario in SUMO; without a planner, CAVs are non-cooperative (NC)."""
        config = config or SumoConfig()
        mode = check_traffic(traffic)
        if not config.sim.perception.perfect:
            raise ConfigError("perception errors are simulated in cimkit's simulator, not in co-simulation")
        sc = scenario.with_traffic(mode)
        stem = self.workdir / f"{sc.id}-{mode}-{planner.name if planner else 'none'}"
        routes = write_routes(sc, self.map, self.network, stem.with_suffix(".rou.xml"))
        ssm_file = stem.with_suffix(".ssm.xml")
        started = time.perf_counter()
        self._start(routes, ssm_file, config, sc.seed)
        try:
            result, teleports = self._loop(sc, mode, planner, config)
        finally:
            self._ls.close()  # writes the SSM output
        ssm, pets = read_ssm(ssm_file) if config.ssm else ({}, {})
        files = {"routes": str(routes), "net": str(self.network.net), "ssm": str(ssm_file)}
        if self._tmp is not None:  # a scratch folder: an evaluation's thousands of runs leave nothing
            routes.unlink()
            ssm_file.unlink(missing_ok=True)
            files = {"net": str(self.network.net)}
        return SumoRun(result, ssm, teleports, time.perf_counter() - started, files, pets)

    def _start(self, routes: Path, ssm_file: Path, config: SumoConfig, seed: int) -> None:
        """Starts SUMO on the routes; its random numbers (its drivers' speed factors) come from
        the scenario's seed."""
        cmd = [
            self._sumo,
            *("-n", str(self.network.net), "-r", str(routes)),
            *("--step-length", f"{DT}", "--step-method.ballistic", "true"),
            *("--collision.action", "warn", "--collision.check-junctions", "true"),
            *("--seed", str(seed), "--no-step-log", "true", "--no-warnings", "true"),
        ]
        if config.ssm:
            thresholds = " ".join(f"{v:g}" for v in SSM_THRESHOLDS.values())
            cmd += [
                *("--device.ssm.probability", "1", "--device.ssm.measures", " ".join(SSM_THRESHOLDS)),
                *("--device.ssm.thresholds", thresholds, "--device.ssm.range", f"{SSM_RANGE:g}"),
                *("--device.ssm.file", str(ssm_file), "--device.ssm.trajectories", "false"),
            ]
        self._ls.start(cmd)

    def _loop(
        self, sc: Scenario, mode: str, planner: Planner | None, config: SumoConfig
    ) -> tuple[SimResult, int]:
        import traci.constants as tc

        ls, m = self._ls, self.map
        variables = [tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_SPEED, tc.VAR_ACCELERATION]
        world = _core.World(
            m._inner, spawn_arrays(sc, m), sc.seed, **{**config.sim.core_settings(), "record": False}
        )
        world.enter_externally()  # later entries enter the world when SUMO inserts them
        kinds = {v.id: v.kind for v in sc.vehicles}
        length = {
            v.id: (_core.CAV_SIZE if v.kind is VehicleKind.CAV else _core.HDV_SIZE)[0] for v in sc.vehicles
        }
        ls.simulationStep()  # SUMO inserts the vehicles: its state now is the world's at t = 0
        first = {v.id for v in sc.vehicles if v.t_spawn <= 0}
        inserted = {int(v) for v in ls.vehicle.getIDList()} & first  # later ones: see the loop
        missing = sorted(first - inserted)
        if missing:
            raise CimkitError(f"scenario {sc.id}: SUMO could not insert vehicles {missing} at their start")

        def enter(vid: int) -> None:
            ls.vehicle.subscribe(str(vid), variables)
            if kinds[vid] is VehicleKind.CAV:
                ls.vehicle.setSpeedMode(str(vid), 0)  # cimkit's speed, as commanded
            else:
                world.drive_externally(vid)

        for vid in inserted:
            enter(vid)
        rows: dict[str, list[Any]] = {k: [] for k in _RECORD_FIELDS}
        sumo_events: list[tuple[float, int, str, int | None, str]] = []
        teleports, t_next = 0, 0.0
        cycles: list[dict[str, Any]] = []
        check_clock(planner, config.sim.realtime)
        clock = (
            PacedCycles(planner, config.sim.realtime, cycles)
            if planner is not None and config.sim.realtime
            else None
        )
        colliding: set[tuple[int, int]] = set()
        in_world = set(inserted)
        waiting = _WaitingCavs(m)
        while True:
            for v in ls.simulation.getDepartedIDList():  # later entries, when SUMO found room
                if int(v) not in in_world and int(v) not in first:
                    world.insert(int(v))
                    enter(int(v))
                    in_world.add(int(v))
            for vid in ls.simulation.getArrivedIDList():
                if int(vid) in in_world:
                    world.remove_vehicle(int(vid))
                    in_world.discard(int(vid))
            state = ls.vehicle.getAllSubscriptionResults()
            ids = [int(v) for v in state if int(v) in in_world]
            if ids:
                sv = [state[str(i)] for i in ids]
                head = np.array([_heading(s[tc.VAR_ANGLE]) for s in sv])
                half = np.array([0.5 * length[i] for i in ids])
                front = np.array([s[tc.VAR_POSITION] for s in sv])
                world.sync(
                    {
                        "id": np.array(ids, dtype=np.uint32),
                        "x": front[:, 0] - half * np.cos(head),
                        "y": front[:, 1] - half * np.sin(head),
                        "heading": head,
                        "speed": np.array([max(0.0, s[tc.VAR_SPEED]) for s in sv]),
                        "accel": np.array([s[tc.VAR_ACCELERATION] for s in sv]),
                    }
                )
            snap = world.snapshot()
            waiting.update(ls, snap)
            for k in _RECORD_FIELDS:
                rows[k].append(np.full(len(snap["id"]), world.t) if k == "t" else snap[k])  # type: ignore[literal-required]
            t = world.t
            touching = set()
            for c in ls.simulation.getCollisions():  # reported every step the two overlap
                pair = (min(int(c.collider), int(c.victim)), max(int(c.collider), int(c.victim)))
                touching.add(pair)
                if pair not in colliding:  # one event per contact, as cimkit's world counts
                    sumo_events.append((t, pair[0], "collision", pair[1], f"sumo {c.type}"))
            colliding = touching
            teleports += len(ls.simulation.getStartingTeleportIDList())
            if world.outcome != "running" or (
                len(snap["id"]) == 0 and ls.simulation.getMinExpectedNumber() == 0
            ):
                break
            if clock is not None:
                clock.poll(world)
            elif planner is not None and t >= t_next - 1e-9:
                em = EnvironmentModel.from_snapshot(snap)
                maneuvers = planner.plan(em)
                world.submit_maneuvers([mv.to_core() for mv in maneuvers], extra_latency=planner.latency)
                cycles.append(cycle_record(t, maneuvers))
                t_next += planner.period
            world.run_until(t + DT)
            after = world.snapshot()
            for vid, speed, cav in zip(after["id"], after["speed"], after["is_cav"], strict=True):
                if cav:
                    ls.vehicle.setSpeed(str(vid), float(speed))
            gone = in_world - {int(v) for v in after["id"]}
            for vid in gone:  # past the world's end of its route: SUMO drives it out
                ls.vehicle.setSpeed(str(vid), -1.0)
                ls.vehicle.unsubscribe(str(vid))
            in_world -= gone
            ls.simulationStep()
            if clock is not None:
                clock.wait(world)
        out = world.result()
        record = {k: np.concatenate(v) if v else np.array([]) for k, v in rows.items()}
        events = [e for e in out["events"] if e[2] != "collision"] + sumo_events
        events.sort(key=lambda e: e[0])
        outcome = "completed" if len(world.snapshot()["id"]) == 0 else "timeout"
        resolved = {
            **asdict(config.sim),
            "ssm": config.ssm,
            "simulator": "sumo",
            "seed": sc.seed,
            "map": m.name,
        }
        if clock is not None:
            resolved["clock"] = clock.close()
        return (
            SimResult(
                sc.id,
                mode,
                planner.name if planner else "none",
                outcome,
                out["t"],
                record,  # type: ignore[arg-type]
                events,
                m.route_ids,
                resolved,
                cycles,
            ),
            teleports,
        )

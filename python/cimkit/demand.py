"""Continuous traffic: vehicles entering over time from a steady demand, and what it costs them.

The paper's scenarios start every vehicle at t = 0. Here arrivals are Poisson per approach arm
(`Demand.arm_shares` of the junction's volume, equal by default), each arrival's route drawn by
`Demand.route_shares` (equal within the arm by default), arriving over `Demand.duration` seconds;
the traffic mode decides which are CAVs, as for any scenario (`cav-N` for N % of them). A
scenario id `demand-<V>-<seed>` names V vehicles per hour entering the junction, all arms
together, and a seed: any worker rebuilds the same arrivals from the id and the `Demand`.

A vehicle enters `SPAWN_BEFORE` metres before the junction at `SPAWN_SPEED` (the RL training
environment's spawn), or later when a queue reaches back there: the world holds it until its start
is free, and that wait counts as delay. What is measured, per vehicle arriving after the warm-up
(our choices, the HCM's control delay adapted to a simulator: docs/studies.md):

- delay: its time from its scheduled arrival to the junction's exit, less the time the same kind
  of vehicle takes on the same route alone (`free_flow_times`), so a human driver's slow approach
  to the minor road is not counted as delay;
- stopped: it stood (speed below `STOP_SPEED`) between its start and the exit;
- served: it left the junction before the run ended; one that did not (the run ends
  `Demand.drain` seconds after the last arrival) is counted with the delay it had by then;
- throughput: exits per hour between the warm-up and the last arrival;
- conflicts: the measured vehicles in a pair at a conflict zone with a PET under 1 s;
- standstill: when every vehicle stopped for good, if the run ended `STANDSTILL` seconds or more
  after that (a gridlock: vehicles in the junction each yielding to another).
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from cimkit.errors import ScenarioError
from cimkit.map import Map
from cimkit.metrics import PET_CRITICAL, STOP_SPEED, criticality
from cimkit.scenarios import SCENARIO_SET_VERSION, Scenario, SlotLayout, VehicleKind, VehicleSpawn, approaches

if TYPE_CHECKING:
    from cimkit.simulation import SimConfig, SimResult

DEMAND_PREFIX = "demand-"
SPAWN_BEFORE = 120.0
"""[m] where arriving vehicles start before the intersection entry (or at their route's start
where the approach is shorter)."""
SPAWN_SPEED = SlotLayout().initial_speed
"""[m/s] their speed there: the paper's initial speed."""
DEMAND_VOLUMES = (300.0, 600.0, 900.0, 1200.0, 1500.0)
"""[veh/h entering the junction] the demand study's volumes (`cimkit study demand`)."""
DEMAND_SEEDS = 3
"""Runs per volume at the studies' default size."""
PENETRATION_SHARES = tuple(range(0, 101, 10))
"""[% CAVs] the penetration study's shares."""
PENETRATION_VOLUME = 600.0
"""[veh/h] the steady demand the penetration study also runs (below every planner's capacity in
the demand study)."""
STANDSTILL = 30.0
"""[s] a run whose vehicles all stood this long at its end ended in a standstill."""


@dataclass(frozen=True)
class Demand:
    """The shape of continuous traffic; the volume and the seed come with the scenario id."""

    duration: float = 300.0
    """[s] arrivals over [0, duration]."""
    warmup: float = 60.0
    """[s] vehicles arriving before this are traffic, not measured."""
    drain: float = 120.0
    """[s] the run goes on this long after the last arrival (or ends when every vehicle left)."""
    arm_shares: dict[str, float] = field(default_factory=dict)
    """Share of the volume per approach arm (normalized); empty: equal."""
    route_shares: dict[str, float] = field(default_factory=dict)
    """Weight of each route among its arm's (normalized per arm); empty: equal."""

    def __post_init__(self) -> None:
        if not (0 <= self.warmup < self.duration and self.drain >= 0 and math.isfinite(self.duration)):
            raise ScenarioError(f"demand needs 0 <= warmup < duration and drain >= 0, finite: {self}")
        for name, shares in (("arm", self.arm_shares), ("route", self.route_shares)):
            bad = {k: v for k, v in shares.items() if not (math.isfinite(v) and v >= 0)}
            if bad:
                raise ScenarioError(f"{name} shares must be finite and >= 0: {bad}")

    @property
    def t_max(self) -> float:
        return self.duration + self.drain

    def scenario_id(self, volume: float, seed: int) -> str:
        return f"{DEMAND_PREFIX}{volume:g}-{seed}"


def is_demand(scenario_id: str) -> bool:
    return scenario_id.startswith(DEMAND_PREFIX)


def parse_id(scenario_id: str) -> tuple[float, int]:
    """(volume [veh/h], seed) of a `demand-<V>-<seed>` id."""
    try:
        volume, seed = scenario_id.removeprefix(DEMAND_PREFIX).rsplit("-", 1)
        v, k = float(volume), int(seed)
    except ValueError:
        raise ScenarioError(f"'{scenario_id}' is not demand-<veh/h>-<seed>") from None
    if not (is_demand(scenario_id) and math.isfinite(v) and v > 0 and k >= 0):
        raise ScenarioError(f"'{scenario_id}': the volume must be > 0 veh/h and the seed >= 0")
    return v, k


def _shares(names: list[str], given: dict[str, float], what: str) -> list[float]:
    unknown = sorted(set(given) - set(names))
    if unknown:
        raise ScenarioError(f"unknown {what} {', '.join(unknown)} (known: {', '.join(names)})")
    w = [given.get(n, 0.0 if given else 1.0) for n in names]
    if sum(w) <= 0:
        raise ScenarioError(f"the {what} shares {given} leave no traffic")
    return [x / sum(w) for x in w]


def demand_scenario(map_: Map, demand: Demand, scenario_id: str) -> Scenario:
    """The arrivals a `demand-<V>-<seed>` id names, on `map_`."""
    volume, seed = parse_id(scenario_id)
    arms = approaches(map_)
    unknown = sorted(set(demand.route_shares) - set(map_.route_ids))
    if unknown:
        raise ScenarioError(f"unknown route(s) {', '.join(unknown)} (known: {', '.join(map_.route_ids)})")
    rng = random.Random(f"{SCENARIO_SET_VERSION}/demand/{map_.name}/{volume:g}/{seed}")
    arrivals: list[tuple[float, str]] = []
    for arm, share in zip(arms, _shares(list(arms), demand.arm_shares, "arm"), strict=True):
        routes = arms[arm]
        given = {r: w for r, w in demand.route_shares.items() if r in routes}
        weights = _shares(routes, given, f"route of arm {arm}")
        rate = volume * share / 3600.0
        t = rng.expovariate(rate) if rate > 0 else math.inf
        while t <= demand.duration:
            arrivals.append((t, rng.choices(routes, weights)[0]))
            t += rng.expovariate(rate)
    arrivals.sort()
    vehicles = tuple(
        VehicleSpawn(i, route, 0, _spawn_s(map_, route), SPAWN_SPEED, VehicleKind.CAV, t)
        for i, (t, route) in enumerate(arrivals)
    )
    meta = {"volume": volume, "duration": demand.duration, "warmup": demand.warmup}
    return Scenario(scenario_id, vehicles, seed=seed, meta=meta)


def _spawn_s(map_: Map, route: str) -> float:
    return max(map_.route(route).s_min + 5.0, -SPAWN_BEFORE)


def run_config(sim: SimConfig, demand: Demand) -> SimConfig:
    """The run's settings for continuous traffic: it lasts until the drain ends."""
    return replace(sim, t_max=demand.t_max)


def free_flow_times(map_: Map, run: Callable[[Scenario, str], SimResult]) -> dict[tuple[str, str], float]:
    """[s] from the start to the junction's exit of a vehicle alone, per (route, kind), each run
    by `run(scenario, traffic)` (in the simulator the runs it compares with are made in)."""
    out = {}
    for route in map_.route_ids:
        for kind in VehicleKind:
            alone = Scenario("alone", (VehicleSpawn(0, route, 0, _spawn_s(map_, route), SPAWN_SPEED, kind),))
            r = run(alone, "hdv" if kind is VehicleKind.HDV else "full")
            out[route, kind.value] = r.reached(0, map_.route(route).exit_s)
    return out


def demand_metrics(
    result: SimResult, scenario: Scenario, map_: Map, free_flow: dict[tuple[str, str], float]
) -> dict[str, Any]:
    """The row columns of a continuous-traffic run (see the module's text)."""
    warmup, duration = scenario.meta["warmup"], scenario.meta["duration"]
    ranks = {a["id"]: a["rank"] for a in map_.info()["arms"]}
    spawned = {int(v) for v in result.record["id"]}
    measured = [v for v in scenario.vehicles if v.t_spawn >= warmup]
    out: dict[str, list[Any]] = {k: [] for k in ("vehicle", "kind", "road", "delay", "stopped", "served")}
    exit_at = {
        v.id: result.reached(v.id, map_.route(v.route).exit_s) for v in scenario.vehicles if v.id in spawned
    }
    for v in measured:
        kind = v.kind.value
        t_exit = exit_at.get(v.id, math.inf)
        served = math.isfinite(t_exit)
        delay = (t_exit if served else result.t_end) - v.t_spawn - free_flow[v.route, kind]
        stopped = False
        if v.id in spawned:
            d = result.of(v.id)
            before = d["s"] <= map_.route(v.route).exit_s
            stopped = bool((d["speed"][before] < STOP_SPEED).any())
        road = ranks[map_.route(v.route).from_arm]
        for k, x in zip(out, (v.id, kind, road, delay, stopped, served), strict=True):
            out[k].append(x)
    ids = set(out["vehicle"])
    crit = criticality(result, map_, "run")
    critical = {v for a, b, p in crit["pets"] if p < PET_CRITICAL for v in (a, b) if v in ids}
    window = [t for t in exit_at.values() if warmup <= t <= duration]
    rec = result.record
    moving = rec["t"][rec["speed"] >= STOP_SPEED]
    since = float(moving.max()) if moving.size else 0.0
    return {
        **{f"flow_{k}": v for k, v in out.items()},
        "throughput": 3600.0 * len(window) / (duration - warmup),
        "pet_critical": len(critical),
        "standstill": since if result.t_end - since >= STANDSTILL and len(rec["t"]) else None,
        "ttc_min": crit["ttc_min"],
        "drac_max": crit["drac_max"],
        "pet_min": crit["pet_min"],
    }

"""The paper's scenario set (section IV-D): who starts where, on which route, HDV or CAV.

Scenarios are versioned data: `SCENARIO_SET_VERSION` changes whenever a generated scenario would
change. Vehicles start at slots on their approach, the first `first_slot` metres before the
intersection entry and the next every `slot_spacing` metres, filled from the junction outwards,
all at the same initial speed.

- 280 enumerated scenarios: per approach nothing, one vehicle (either route) or two (front and
  back slot, each either route), keeping the combinations with at least one conflicting pair of
  vehicles from different approaches (342 non-empty combinations, 280 of them conflicting).
- 200 random scenarios (seeded): 1-4 vehicles per approach, random routes, at most 8 vehicles in
  all, at least one conflicting pair (our choice: a scenario without one has nothing to plan).
- Traffic modes: `hdv` (all human), `full` (all CAVs), `mixed` (50 % CAVs: vehicles shuffled
  with a per-scenario seed, the first half CAVs, the second HDVs, the odd one drawn at random).
- `pilot-site`: the real-world maneuver of section VI, CAVs nu_1 E->W, nu_2 W->E, nu_3 N->E
  (nu_3 `PILOT_NU_3_BEHIND` further out).

Any other map gets the same kind of set by the same rules (`paper_set(map_)`): where its
enumeration holds more than the paper's `ENUMERATED_COUNT` (a four-way junction with three
routes per approach has 28,561 combinations), a seeded sample of that many, in enumeration order
(our choice: the set keeps the paper's size); an approach too short for a slot takes fewer
vehicles.
"""

from __future__ import annotations

import itertools
import json
import math
import random
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field, replace
from enum import StrEnum
from typing import Any

from cimkit._core import SPAWN_MARGIN
from cimkit.errors import ScenarioError
from cimkit.map import DEFAULT_MAP, Map

SCENARIO_SET_VERSION = "paper-v1"


class VehicleKind(StrEnum):
    HDV = "hdv"
    CAV = "cav"


class Traffic(StrEnum):
    HDV = "hdv"
    FULL = "full"
    MIXED = "mixed"


PENETRATION_PREFIX = "cav-"
"""Traffic modes at any CAV share: `cav-30` is 30 % CAVs (`cimkit study penetration`)."""


def check_traffic(traffic: Traffic | str) -> str:
    """The traffic mode's name: `hdv`, `full`, `mixed` (the paper's) or `cav-N` (N % CAVs,
    0 <= N <= 100)."""
    t = str(traffic.value if isinstance(traffic, Traffic) else traffic)
    if t in Traffic.__members__.values():
        return t
    share = t.removeprefix(PENETRATION_PREFIX)
    if t.startswith(PENETRATION_PREFIX) and share.isdigit() and 0 <= int(share) <= 100:
        return t
    known = ", ".join(m.value for m in Traffic)
    raise ScenarioError(f"unknown traffic mode '{t}' ({known}, or cav-N for N % CAVs, 0 <= N <= 100)")


def penetration(percent: int) -> str:
    """The traffic mode with `percent` % CAVs."""
    return check_traffic(f"{PENETRATION_PREFIX}{percent}")


@dataclass(frozen=True)
class SlotLayout:
    """Where vehicles start on each approach [m before the intersection entry], and how fast."""

    first_slot: float = 65.0
    slot_spacing: float = 15.0
    initial_speed: float = 8.0
    """[m/s]"""

    def __post_init__(self) -> None:
        if not (self.first_slot > 0 and self.slot_spacing > 0 and self.initial_speed >= 0):
            raise ScenarioError(f"slot layout needs first_slot, slot_spacing > 0 and speed >= 0: {self}")

    def s(self, slot: int) -> float:
        """Route arc length of a slot (0 at the intersection entry) [m]."""
        return -(self.first_slot + slot * self.slot_spacing)


@dataclass(frozen=True)
class VehicleSpawn:
    id: int
    route: str
    slot: int
    """0 is closest to the junction."""
    s: float
    """Initial route arc length [m] (0 at the intersection entry)."""
    speed: float
    """[m/s]"""
    kind: VehicleKind = VehicleKind.CAV
    t_spawn: float = 0.0
    """When it enters the world [s]; it waits until its start is free (room to stop behind the
    vehicle ahead)."""


@dataclass(frozen=True)
class Scenario:
    id: str
    """`enum-NNN`, `rand-NNN` or `pilot-site`."""
    vehicles: tuple[VehicleSpawn, ...]
    seed: int = 0
    """Seeds the mixed-traffic split and anything random in the run."""
    version: str = SCENARIO_SET_VERSION
    meta: dict[str, Any] = field(default_factory=dict, compare=False)

    def with_traffic(self, traffic: Traffic | str) -> Scenario:
        """The same scenario with vehicle kinds set for a traffic mode."""
        name = check_traffic(traffic)
        n = len(self.vehicles)
        if name.startswith(PENETRATION_PREFIX):
            kinds = self._penetration(int(name.removeprefix(PENETRATION_PREFIX)) / 100.0)
            return replace(
                self, vehicles=tuple(replace(v, kind=k) for v, k in zip(self.vehicles, kinds, strict=True))
            )
        t = Traffic(name)
        if t is not Traffic.MIXED:
            kind = VehicleKind.HDV if t is Traffic.HDV else VehicleKind.CAV
            kinds = [kind] * n
        else:
            rng = random.Random(f"{self.version}/{self.id}/mixed/{self.seed}")
            order = list(range(n))
            rng.shuffle(order)
            kinds = [VehicleKind.HDV] * n
            for i in order[: n // 2]:
                kinds[i] = VehicleKind.CAV
            if n % 2:
                kinds[order[-1]] = rng.choice([VehicleKind.CAV, VehicleKind.HDV])
        return replace(
            self, vehicles=tuple(replace(v, kind=k) for v, k in zip(self.vehicles, kinds, strict=True))
        )

    def _penetration(self, share: float) -> list[VehicleKind]:
        """Kinds at a CAV share: the vehicles in one shuffled order per scenario, the first
        share x n CAVs (the fraction left over by a coin weighed by it). The order and the coin
        are the same at every share, so a higher share only turns more vehicles into CAVs."""
        rng = random.Random(f"{self.version}/{self.id}/penetration/{self.seed}")
        n = len(self.vehicles)
        order = list(range(n))
        rng.shuffle(order)
        coin = rng.random()
        whole = math.floor(share * n + 1e-9)
        count = whole + (1 if coin < share * n - whole - 1e-9 else 0)
        kinds = [VehicleKind.HDV] * n
        for i in order[:count]:
            kinds[i] = VehicleKind.CAV
        return kinds

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for v in d["vehicles"]:
            v["kind"] = v["kind"].value
        return d


def approaches(map_: Map) -> dict[str, list[str]]:
    """Routes per approach arm, in map order."""
    out: dict[str, list[str]] = {}
    for r in map_.routes:
        out.setdefault(r.from_arm, []).append(r.id)
    return out


ENUMERATED_COUNT = 280
"""The paper's enumerated scenarios on its T-junction; a map with more combinations is sampled."""


def slots_on(map_: Map, routes: Iterable[str], layout: SlotLayout) -> int:
    """How many slots fit on every one of `routes` (a start needs room behind it)."""
    first = max(map_.route(r).s_min for r in routes) + SPAWN_MARGIN
    n = 0
    while layout.s(n) >= first:
        n += 1
    return n


def _conflicting_pairs(map_: Map) -> set[frozenset[str]]:
    return {frozenset(c.routes) for c in map_.conflicts}


def has_conflict(routes: Iterable[str], conflicts: set[frozenset[str]]) -> bool:
    rs = list(routes)
    return any(frozenset((a, b)) in conflicts for a, b in itertools.combinations(rs, 2))


def _spawns(per_approach: Iterable[tuple[str, ...]], layout: SlotLayout) -> tuple[VehicleSpawn, ...]:
    vehicles: list[VehicleSpawn] = []
    for routes in per_approach:
        for slot, route in enumerate(routes):
            vehicles.append(VehicleSpawn(len(vehicles), route, slot, layout.s(slot), layout.initial_speed))
    return tuple(vehicles)


def enumerated(
    map_: Map | None = None, layout: SlotLayout | None = None, count: int = ENUMERATED_COUNT
) -> list[Scenario]:
    """All combinations of nothing, one or two vehicles per approach with a conflicting pair
    (a seeded sample of `count` where there are more)."""
    map_ = map_ or Map.builtin()
    layout = layout or SlotLayout()
    arms = approaches(map_)
    conflicts = _conflicting_pairs(map_)
    options = {
        arm: [
            (),
            *(p for k in (1, 2) if k <= slots_on(map_, rs, layout) for p in itertools.product(rs, repeat=k)),
        ]
        for arm, rs in arms.items()
    }
    combos = [
        combo
        for combo in itertools.product(*options.values())
        if has_conflict([r for per in combo for r in per], conflicts)
    ]
    if len(combos) > count:
        keep = sorted(
            random.Random(f"{SCENARIO_SET_VERSION}/enumerated/{map_.name}").sample(range(len(combos)), count)
        )
        combos = [combos[k] for k in keep]
    return [Scenario(f"enum-{k:03d}", _spawns(c, layout), seed=k) for k, c in enumerate(combos)]


def random_set(
    count: int = 200,
    seed: int = 2024,
    map_: Map | None = None,
    layout: SlotLayout | None = None,
    max_per_approach: int = 4,
    max_vehicles: int = 8,
) -> list[Scenario]:
    """Seeded random scenarios: up to `max_per_approach` per approach, `max_vehicles` in all."""
    if count < 0 or max_per_approach < 1 or max_vehicles < 2:
        raise ScenarioError("count >= 0, max_per_approach >= 1 and max_vehicles >= 2 are required")
    map_ = map_ or Map.builtin()
    layout = layout or SlotLayout()
    arms = approaches(map_)
    conflicts = _conflicting_pairs(map_)
    rng = random.Random(f"{SCENARIO_SET_VERSION}/random/{seed}")
    room = [min(max_per_approach, slots_on(map_, rs, layout)) for rs in arms.values()]
    if sum(room) < 2:
        raise ScenarioError(f"map {map_.name}: its approaches have room for {sum(room)} vehicle(s) in all")
    out: list[Scenario] = []
    while len(out) < count:
        counts = [rng.randint(0, k) for k in room]
        if not 2 <= sum(counts) <= max_vehicles:
            continue
        combo = [tuple(rng.choice(rs) for _ in range(k)) for rs, k in zip(arms.values(), counts, strict=True)]
        if not has_conflict([r for per in combo for r in per], conflicts):
            continue
        out.append(Scenario(f"rand-{len(out):03d}", _spawns(combo, layout), seed=10_000 + len(out)))
    return out


def paper_set(map_: Map | None = None, layout: SlotLayout | None = None) -> list[Scenario]:
    """The paper's 480 scenarios: 280 enumerated, then 200 random."""
    map_ = map_ or Map.builtin()
    return enumerated(map_, layout) + random_set(map_=map_, layout=layout)


PILOT_NU_3_BEHIND = 10.0
"""[m] nu_3 starts this much further out than nu_1 and nu_2. The paper shows the start only as a
picture; its words fix the timing: nu_3 "possibly slows down while approaching" and "should not
be required to stop" when it waives its right of way, so it arrives a little after the other
two, and by the priority rules those two "might" stop for it, so its lead stays below the 5 s
gap a CAV needs to go first (`SimConfig.arrival_gap`). 10 m is 1.2 s at 8 m/s; docs/evaluation.md
measures 0 to 30 m."""


def pilot_site(variation: int | None = None, layout: SlotLayout | None = None) -> Scenario:
    """The real-world maneuver (section VI): nu_1 E->W, nu_2 W->E, nu_3 N->E, all CAVs.

    `variation` (a seed) shifts each start by up to +-5 m and its speed by up to +-1 m/s, as the
    real drives differed in initial timing and speed; None gives the nominal start.
    """
    layout = layout or SlotLayout()
    rng = random.Random(f"{SCENARIO_SET_VERSION}/pilot/{variation}") if variation is not None else None
    vehicles = []
    for i, (route, behind) in enumerate((("E_to_W", 0.0), ("W_to_E", 0.0), ("N_to_E", PILOT_NU_3_BEHIND))):
        ds = rng.uniform(-5.0, 5.0) if rng else 0.0
        dv = rng.uniform(-1.0, 1.0) if rng else 0.0
        vehicles.append(VehicleSpawn(i, route, 0, layout.s(0) - behind + ds, layout.initial_speed + dv))
    name = "pilot-site" if variation is None else f"pilot-site-{variation}"
    return Scenario(
        name, tuple(vehicles), seed=variation or 0, meta={"nu": {"nu_1": 0, "nu_2": 1, "nu_3": 2}}
    )


def by_id(scenario_id: str, map_: Map | None = None) -> Scenario:
    """A scenario of the paper's kind of set on `map_` (default: the paper's, on Ulm-Lehr), or,
    on Ulm-Lehr, the pilot-site maneuver, by id."""
    on_default = map_ is None or map_.name == DEFAULT_MAP
    if on_default and scenario_id == "pilot-site":
        return pilot_site()
    if on_default and scenario_id.startswith("pilot-site-"):
        try:
            return pilot_site(int(scenario_id.removeprefix("pilot-site-")))
        except ValueError:
            pass
    found = paper_set(map_)
    for s in found:
        if s.id == scenario_id:
            return s
    pilot = ", pilot-site[-N]" if on_default else ""
    n_enum = sum(1 for s in found if s.id.startswith("enum-"))
    n_rand = len(found) - n_enum
    raise ScenarioError(
        f"unknown scenario '{scenario_id}' (enum-000..enum-{n_enum - 1:03d},"
        f" rand-000..rand-{n_rand - 1:03d}{pilot})"
    )


def iter_json(scenarios: Iterable[Scenario]) -> Iterator[str]:
    for s in scenarios:
        yield json.dumps(s.to_dict())

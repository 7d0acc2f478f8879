"""Scenario files (`cimkit-scenario`, version 1): one scenario as JSON, validated on load.

```json
{"format": "cimkit-scenario", "version": 1, "id": "my-case", "map": "ulm-lehr", "seed": 3,
 "vehicles": [{"id": 0, "route": "W_to_N", "s": -65.0, "speed": 8.0, "kind": "cav"},
              {"id": 1, "route": "N_to_E", "slot": 1, "speed": 8.0, "kind": "hdv"}]}
```

`map` is a built-in map name or a map file, relative to the scenario file (default: the built-in
Ulm-Lehr junction); a map given at load time (`--map`) takes its place.

A vehicle gives either its start `s` [m before (negative) the intersection entry] or a `slot`
(0 is 65 m before the entry, then every 15 m). `kind` is `cav` or `hdv` (default `cav`; a traffic
mode given at run time overrides it). `t_spawn` [s] (default 0) lets a vehicle enter later; it
waits while its start is occupied.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from cimkit._core import MAX_SPAWN_SPEED, SPAWN_MARGIN
from cimkit.errors import ScenarioError
from cimkit.map import DEFAULT_MAP, Map
from cimkit.scenarios import Scenario, SlotLayout, VehicleKind, VehicleSpawn

FORMAT = "cimkit-scenario"
VERSION = 1
KNOWN_FIELDS = {"id", "route", "s", "slot", "speed", "kind", "t_spawn"}


def _vehicle(raw: Any, k: int, map_: Map, layout: SlotLayout) -> VehicleSpawn:
    where = f"vehicle {k}"
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected an object")
    unknown = set(raw) - KNOWN_FIELDS
    if unknown:
        raise ScenarioError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}")
    vid = raw.get("id", k)
    if not isinstance(vid, int) or vid < 0:
        raise ScenarioError(f"{where}: id must be a non-negative integer")
    where = f"vehicle {vid}"
    route = raw.get("route")
    if route not in map_.route_ids:
        raise ScenarioError(
            f"{where}: unknown route {route!r} (map {map_.name} has {', '.join(map_.route_ids)})"
        )
    if ("s" in raw) == ("slot" in raw):
        raise ScenarioError(f"{where}: give exactly one of 's' and 'slot'")
    slot = raw.get("slot", -1)
    if "slot" in raw and (not isinstance(slot, int) or slot < 0):
        raise ScenarioError(f"{where}: slot must be a non-negative integer")
    try:
        s = float(raw["s"]) if "s" in raw else layout.s(slot)
        speed = float(raw.get("speed", layout.initial_speed))
        t_spawn = float(raw.get("t_spawn", 0.0))
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}: s, speed and t_spawn must be numbers") from None
    if not (math.isfinite(s) and math.isfinite(speed) and math.isfinite(t_spawn)):
        raise ScenarioError(f"{where}: s, speed and t_spawn must be finite numbers")
    if t_spawn < 0:
        raise ScenarioError(f"{where}: t_spawn must be >= 0 s, got {t_spawn}")
    if not 0 <= speed <= MAX_SPAWN_SPEED:
        raise ScenarioError(
            f"{where}: speed {speed} m/s is outside the plausible range [0, {MAX_SPAWN_SPEED:g}] m/s"
        )
    r = map_.route(route)
    first, last = r.s_min + SPAWN_MARGIN, r.exit_s
    if slot >= 0 and s < first:
        raise ScenarioError(
            f"{where}: slot {slot} (s = {s} m) lies before the start of route {route}, which begins "
            f"{-r.s_min:.0f} m before the entry: too many vehicles for the slots of its approach"
        )
    if not first <= s <= last:
        side = "before the start" if s < first else "past the exit"
        raise ScenarioError(
            f"{where}: s = {s} m lies {side} of route {route} (s must be in [{first:.1f}, {last:.1f}] m)"
        )
    kind = raw.get("kind", "cav")
    if kind not in ("cav", "hdv"):
        raise ScenarioError(f"{where}: kind must be 'cav' or 'hdv', got {kind!r}")
    return VehicleSpawn(vid, route, max(slot, 0), s, speed, VehicleKind(kind), t_spawn)


def check_spawns(vehicles: tuple[VehicleSpawn, ...], map_: Map, min_distance: float = 6.0) -> None:
    """Refuses duplicate ids and vehicles that start closer than `min_distance` on one approach."""
    ids = [v.id for v in vehicles]
    if len(set(ids)) != len(ids):
        raise ScenarioError("vehicle ids must be unique")
    first_lane = {r.id: r.lanes[0] for r in map_.routes}
    for i, a in enumerate(vehicles):
        for b in vehicles[i + 1 :]:
            same_lane = (
                first_lane[a.route] == first_lane[b.route] and a.s < 0 and b.s < 0 and a.t_spawn == b.t_spawn
            )
            if same_lane and abs(a.s - b.s) < min_distance:
                gap = abs(a.s - b.s)
                raise ScenarioError(
                    f"vehicles {a.id} and {b.id} overlap: they start {gap:.1f} m apart on one approach"
                )


def _document(text: str, name: str) -> dict[str, Any]:
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as e:
        raise ScenarioError(f"{name}: not valid JSON: {e}") from None
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise ScenarioError(f"{name}: not a {FORMAT} file")
    if raw.get("version") != VERSION:
        raise ScenarioError(
            f"{name}: version {raw.get('version')} is not supported (this cimkit reads {VERSION})"
        )
    return raw


def named_map(raw: dict[str, Any], base: Path | None, name: str = "scenario") -> Map:
    """The map a scenario document names: a built-in name, else a file relative to `base`."""
    spec = raw.get("map", DEFAULT_MAP)
    if not isinstance(spec, str):
        raise ScenarioError(f"{name}: 'map' must be a built-in map name or a map file path")
    if spec in Map.builtin_names():
        return Map.builtin(spec)
    path = Path(spec) if base is None or Path(spec).is_absolute() else base / spec
    return Map.load(path)


def parse(text: str, map_: Map | None = None, name: str = "scenario", base: Path | None = None) -> Scenario:
    """A scenario from a document's text, on `map_` or else on the map the document names (a
    file name relative to `base`)."""
    raw = _document(text, name)
    map_ = map_ or named_map(raw, base, name)
    vehicles = raw.get("vehicles")
    if not isinstance(vehicles, list) or not vehicles:
        raise ScenarioError(f"{name}: 'vehicles' must be a non-empty list")
    try:
        spawns = tuple(_vehicle(v, k, map_, SlotLayout()) for k, v in enumerate(vehicles))
        check_spawns(spawns, map_)
    except ScenarioError as e:
        raise ScenarioError(f"{name}: {e}") from None
    seed = raw.get("seed", 0)
    if not isinstance(seed, int):
        raise ScenarioError(f"{name}: seed must be an integer")
    return Scenario(str(raw.get("id", Path(name).stem)), spawns, seed=seed)


def _read(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except OSError as e:
        raise ScenarioError(f"{p}: cannot read scenario file: {e.strerror}") from None


def load(path: str | Path, map_: Map | None = None) -> Scenario:
    """A scenario file, on `map_` or else on the map it names."""
    return open_with_map(path, map_)[0]


def open_with_map(path: str | Path, map_: Map | None = None) -> tuple[Scenario, Map]:
    """A scenario file and the map it runs on: `map_` if given, else the one the file names."""
    p = Path(path)
    text = _read(p)
    map_ = map_ or named_map(_document(text, str(p)), p.parent, str(p))
    return parse(text, map_, str(p)), map_


def dump(scenario: Scenario, map_name: str = "ulm-lehr") -> str:
    vehicles = [
        {"id": v.id, "route": v.route, "s": v.s, "speed": v.speed, "kind": v.kind.value}
        for v in scenario.vehicles
    ]
    doc = {"format": FORMAT, "version": VERSION, "id": scenario.id, "map": map_name, "seed": scenario.seed}
    return json.dumps({**doc, "vehicles": vehicles}, indent=2)

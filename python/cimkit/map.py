"""Junction maps: load, build, save and query lanes, routes, conflict zones and right of way.

Route coordinates: arc length s [m] along a route, 0 at its intersection entry (its stop line),
negative before it. Positions are in a local east/north frame [m], headings in radians from east.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from cimkit import _core
from cimkit.errors import MapError

if TYPE_CHECKING:
    from cimkit._core import Centerline, LaneProjection, RouteProjection, RouteSamples

DEFAULT_MAP = "ulm-lehr"

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Arm:
    """One arm of a parametric junction."""

    id: str
    angle_deg: float
    """Direction from the centre out along the arm [deg], counter-clockwise from east."""
    rank: Literal["major", "minor"]
    speed_limit: float
    """[m/s]"""
    bend_deg: float = 0.0
    """How far the arm turns after `bend_at` metres, over `bend_length` metres [deg], > 0 left."""
    bend_at: float = 40.0
    bend_length: float = 40.0


@dataclass(frozen=True)
class JunctionParams:
    """A parametric junction: T, four-way or up to six arms, one lane per direction."""

    arms: Sequence[Arm]
    name: str = "generated"
    lane_width: float = 3.5
    """[m]"""
    junction_radius: float = 10.0
    """Distance from the centre where approach lanes end [m]."""
    arm_length: float = 150.0
    """[m]"""

    def to_json(self) -> str:
        return json.dumps({**asdict(self), "arms": [asdict(a) for a in self.arms]})


@dataclass(frozen=True)
class Zone:
    """Where a conflict zone lies on one route: arc lengths [m] of its start and end."""

    route: str
    s: tuple[float, float]


@dataclass(frozen=True)
class Conflict:
    """Two routes that cross or merge, their zones, and who yields by which rule."""

    routes: tuple[str, str]
    kind: Literal["crossing", "merging"]
    zones: tuple[Zone, Zone]
    priority: str
    """The route with the right of way."""
    yielding: str
    rule: str
    """Why (e.g. `minor_yields_to_major`, `left_turn_yields_to_oncoming`)."""

    def zone_on(self, route: str) -> tuple[float, float]:
        """The zone's [start, end] on `route` [m]."""
        for z in self.zones:
            if z.route == route:
                return z.s
        raise _core.QueryError(f"conflict {self.routes} does not involve route '{route}'")

    @classmethod
    def from_info(cls, c: dict[str, Any]) -> Conflict:
        za, zb = (Zone(z["route"], (float(z["s"][0]), float(z["s"][1]))) for z in c["zones"])
        return cls(
            (c["routes"][0], c["routes"][1]), c["kind"], (za, zb), c["priority"], c["yielding"], c["rule"]
        )


@dataclass(frozen=True)
class Route:
    """A route through the junction: its lanes and arc-length coordinates [m] (s = 0 at the
    intersection entry), where the junction ends, its stop line and its speed limits."""

    id: str
    from_arm: str
    to_arm: str
    turn: str
    lanes: tuple[str, ...]
    s_min: float
    s_max: float
    entry_s: float
    exit_s: float
    stop_line_s: float
    speed_limits: tuple[tuple[float, float, float], ...]
    """(from s, to s, limit [m/s]) pieces along the route."""

    @classmethod
    def from_info(cls, r: dict[str, Any]) -> Route:
        limits = tuple((float(a), float(b), float(v)) for a, b, v in r["speed_limits"])
        scalars = {k: float(r[k]) for k in ("s_min", "s_max", "entry_s", "exit_s", "stop_line_s")}
        return cls(
            r["id"], r["from_arm"], r["to_arm"], r["turn"], tuple(r["lanes"]), speed_limits=limits, **scalars
        )


class Map:
    """A junction map. Build with `Map.builtin`, `Map.load`, `Map.from_json` or `Map.junction`."""

    def __init__(self, inner: _core.Map) -> None:
        self._inner = inner
        self._info: dict[str, Any] = json.loads(inner.info_json())
        self.routes: tuple[Route, ...] = tuple(Route.from_info(r) for r in self._info["routes"])
        self.conflicts: tuple[Conflict, ...] = tuple(Conflict.from_info(c) for c in self._info["conflicts"])

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def builtin(cls, name: str = DEFAULT_MAP) -> Map:
        return cls(_core.Map.builtin(name))

    @staticmethod
    def builtin_names() -> list[str]:
        return _core.Map.builtin_names()

    @classmethod
    def from_json(cls, text: str) -> Map:
        return cls(_core.Map.from_json(text))

    @classmethod
    def load(cls, path: str | Path) -> Map:
        """Loads a `cimkit-map` file; problems raise `MapError` naming the file and the fault."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as e:
            raise MapError(f"{p}: cannot read map file: {e.strerror}") from None
        except UnicodeDecodeError:
            raise MapError(f"{p}: map file is not UTF-8 text") from None
        try:
            return cls.from_json(text)
        except MapError as e:
            raise MapError(f"{p}: {e}") from None

    @classmethod
    def open(cls, spec: str | Path) -> Map:
        """A built-in map by name, else a map file by path (what `--map` takes)."""
        return cls.builtin(str(spec)) if str(spec) in cls.builtin_names() else cls.load(spec)

    @classmethod
    def junction(cls, params: JunctionParams) -> Map:
        return cls(_core.Map.junction(params.to_json()))

    @classmethod
    def from_mapem(cls, message: bytes, reference: tuple[float, float, float] | None = None) -> Map:
        """A junction from a MAPEM (TS 103 301, UPER; `cimkit_edge::etsi::mapem` says what is
        read): in a tangent plane at `reference` (latitude, longitude, orientation [deg]), else
        in the WGS84 UTM zone of its reference point (the map's georeference)."""
        return cls.from_json(_core.map_from_mapem(message, reference))

    def to_mapem(self, intersection: int = 1, reference: tuple[float, float, float] | None = None) -> bytes:
        """The junction as a MAPEM of intersection id `intersection`, placed on the earth by the
        map's georeference (or, for a map without one, at `reference`)."""
        return _core.map_to_mapem(self._inner, intersection, reference)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_json() + "\n", encoding="utf-8")

    def to_json(self) -> str:
        return self._inner.to_json()

    # -- summary --------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self._inner.name

    @property
    def georeference(self) -> dict[str, Any] | None:
        """The projected frame of the map's coordinates (`epsg`, `origin_east`, `origin_north`),
        if it has one."""
        g: dict[str, Any] | None = json.loads(self.to_json()).get("georeference")
        return g

    def info(self) -> dict[str, Any]:
        """Arms, lanes, routes (entry, exit, stop line, turn, speed limits), conflicts (pair,
        type, zone on each route, who yields and by which rule) and shared approaches."""
        copy: dict[str, Any] = json.loads(json.dumps(self._info))
        return copy

    @property
    def route_ids(self) -> list[str]:
        return [r.id for r in self.routes]

    @property
    def lane_ids(self) -> list[str]:
        return [lane["id"] for lane in self._info["lanes"]]

    def route(self, route_id: str) -> Route:
        for r in self.routes:
            if r.id == route_id:
                return r
        raise _core.QueryError(
            f"unknown route '{route_id}' (map {self.name} has {', '.join(self.route_ids)})"
        )

    # -- queries --------------------------------------------------------------------------
    def sample_route(self, route_id: str, step: float = 0.5) -> RouteSamples:
        """Route attributes every `step` metres: s, x, y, heading, curvature, speed_limit, widths."""
        return self._inner.sample_route(route_id, step)

    def route_points(self, route_id: str, s: npt.ArrayLike) -> RouteSamples:
        return self._inner.route_points(route_id, np.ascontiguousarray(s, dtype=np.float64).ravel())

    def project(
        self, x: npt.ArrayLike, y: npt.ArrayLike, heading: npt.ArrayLike | None = None
    ) -> LaneProjection:
        """Nearest lane, arc length, signed lateral offset (> 0 left) of world poses."""
        xa = np.ascontiguousarray(x, dtype=np.float64).ravel()
        ya = np.ascontiguousarray(y, dtype=np.float64).ravel()
        ha = (
            np.full_like(xa, np.nan)
            if heading is None
            else np.ascontiguousarray(heading, dtype=np.float64).ravel()
        )
        return self._inner.project(xa, ya, ha)

    def project_on_route(self, route_id: str, x: npt.ArrayLike, y: npt.ArrayLike) -> RouteProjection:
        xa = np.ascontiguousarray(x, dtype=np.float64).ravel()
        ya = np.ascontiguousarray(y, dtype=np.float64).ravel()
        return self._inner.project_on_route(route_id, xa, ya)

    def lane_centerline(self, lane_id: str) -> Centerline:
        return self._inner.lane_centerline(lane_id)

    def __repr__(self) -> str:
        i = self._info
        counts = f"{len(i['lanes'])} lanes, {len(i['routes'])} routes, {len(i['conflicts'])} conflicts"
        return f"Map({self.name!r}: {counts})"

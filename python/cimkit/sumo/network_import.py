"""A cimkit map from one junction of a SUMO network (`.net.xml`, read with sumolib), or of an
OpenStreetMap (`.osm`) or OpenDRIVE (`.xodr`) file that SUMO's `netconvert` turns into one.

What is taken, per connection through the junction that a passenger car may drive (turnarounds
left out): the incoming lane as an approach lane, the connection's internal lanes (joined where
SUMO splits a left turn at an internal junction) as one junction lane, the outgoing lane as an
exit lane, and the three as a route. Approach lanes are followed upstream (straight on where the
road forks) to `APPROACH_LENGTH` metres before the junction, exit lanes downstream to
`EXIT_LENGTH` metres after it: the scenarios' slots need room, and what lies beyond is another
junction that a one-junction map leaves out. Where the network ends sooner (a dead end at its
border), the lane goes on straight. Arms are the roads around the junction: incoming
and outgoing edges leaving the junction within `ARM_ANGLE` of one another. Right of way: the arms
with a major link (SUMO's link state `M`, which netconvert derives from the edges' priorities)
are the major road; a `right_before_left`, `unregulated` or `allway_stop` junction has none.
Speed limits from the lanes (a junction lane: the lower of its approach and exit). A turn that
netconvert draws tighter than a car drives, or that kinks where it joins, is redrawn the way
cimkit draws its own junctions (`_cutbacks`, `_connector`).

Conflicts are then computed from geometry as for any cimkit map and compared with SUMO's foe
matrix and responses (`ImportReport`): a difference is reported, never patched over.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cimkit.errors import MapError
from cimkit.map import Map
from cimkit.sumo.install import sumo_binary
from cimkit.sumo.network import internal_lanes

APPROACH_LENGTH = 150.0
"""[m] of approach lane kept before the junction (the paper's scenarios start vehicles up to
110 m before the entry)."""
EXIT_LENGTH = 100.0
"""[m] of exit lane kept after the junction."""
ARM_ANGLE = 35.0
"""[deg] incoming and outgoing edges whose directions away from the junction differ by less are
one arm (the two sides of one road)."""
FOLLOW_TURN = 30.0
"""[deg] a lane is followed beyond the next junction up- or downstream only where the road goes
on this straight; a bend sharper than that would bring the slots round a corner."""
MIN_TURN_RADIUS = 4.0
"""[m] a junction lane SUMO draws tighter than this is redrawn (OSM junctions are small, and
netconvert's turns in them can have a radius of 1.5 m; the built-in map's tightest is 4.5 m)."""
SMOOTH_RADIUS = 6.0
"""[m] the radius a redrawn turn gets, the lanes around it cut back for the room (a passenger
car's turning circle is about 5-6 m in radius)."""
JOINT_REACH = 3.0
"""[m] over which a lane's heading at a joint is taken (OSM shapes kink at their nodes)."""
JOINT_KINK = 10.0
"""[deg] a larger heading step where SUMO's internal lane meets its approach or exit gets the
turn redrawn."""
MAX_CUTBACK = 12.0
"""[m] the farthest an approach or exit lane is cut back for a redrawn turn."""
MAX_SPACING = 5.0
"""[m] longer straight pieces get points in between."""
POINT_SPACING = 0.5
"""[m] shape points closer than this to the previous one are dropped (a spline through them
would wiggle)."""
ARM_PARAM = "cimkit.arm"
"""The edge parameter in which `cimkit.sumo.network.export_network` names each edge's arm."""
CAR = "passenger"
UNREGULATED = ("right_before_left", "left_before_right", "unregulated", "allway_stop")
SIGNALIZED = ("traffic_light", "traffic_light_unregulated", "traffic_light_right_on_red", "rail_signal")
COMPASS = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")


@dataclass
class ImportReport:
    """What an import took and how its conflicts compare with SUMO's foe matrix."""

    junction: str
    junction_type: str
    origin: tuple[float, float]
    """The SUMO network coordinates of the map's origin (the junction's centre) [m]."""
    routes: dict[str, str] = field(default_factory=dict)
    """cimkit route -> SUMO connection (`from_lane->to_lane`)."""
    only_cimkit: list[tuple[str, str]] = field(default_factory=list)
    """Route pairs cimkit finds in conflict that SUMO's foe matrix does not."""
    only_sumo: list[tuple[str, str]] = field(default_factory=list)
    """Route pairs SUMO marks as foes that cimkit's geometry does not find in conflict."""
    right_of_way: list[str] = field(default_factory=list)
    """Conflicts where SUMO's response disagrees with cimkit's right of way."""
    notes: list[str] = field(default_factory=list)

    @property
    def agrees(self) -> bool:
        return not (self.only_cimkit or self.only_sumo or self.right_of_way)

    def to_dict(self) -> dict[str, Any]:
        return {
            "junction": self.junction,
            "junction_type": self.junction_type,
            "origin": list(self.origin),
            "routes": self.routes,
            "agrees_with_sumo": self.agrees,
            "only_cimkit": [list(p) for p in self.only_cimkit],
            "only_sumo": [list(p) for p in self.only_sumo],
            "right_of_way": self.right_of_way,
            "notes": self.notes,
        }

    def lines(self) -> list[str]:
        out = [f"junction {self.junction} ({self.junction_type}): {len(self.routes)} routes"]
        if self.agrees:
            out.append("conflicts and right of way agree with SUMO's foe matrix")
        for a, b in self.only_cimkit:
            out.append(f"conflict {a} / {b}: found by cimkit's geometry, not a foe in SUMO")
        for a, b in self.only_sumo:
            out.append(f"conflict {a} / {b}: a foe in SUMO, not found by cimkit's geometry")
        out += [f"right of way: {r}" for r in self.right_of_way]
        return out + [f"note: {n}" for n in self.notes]


def convert(source: str | Path, directory: str | Path) -> Path:
    """`source` as a SUMO network: a `.net.xml` as it is, an `.osm` or `.xodr` file through
    netconvert (written into `directory`)."""
    src = Path(source)
    name = src.name.lower()
    if name.endswith((".net.xml", ".net.xml.gz")):
        return src
    kinds = {".osm": "--osm-files", ".osm.xml": "--osm-files", ".xodr": "--opendrive-files"}
    option = next((o for suffix, o in kinds.items() if name.endswith(suffix)), None)
    if option is None:
        raise MapError(
            f"{src}: not a SUMO network (.net.xml), OpenStreetMap (.osm) or OpenDRIVE (.xodr) file"
        )
    if not src.is_file():
        raise MapError(f"{src}: no such file")
    out = Path(directory) / (src.name.split(".")[0] + ".net.xml")
    cmd = [
        sumo_binary("netconvert"),
        option,
        str(src),
        "-o",
        str(out),
        "--no-turnarounds",
        "--junctions.join",  # OSM draws a junction as several nodes; SUMO's clusters join them
        "--output.street-names",  # kept for `list_junctions`
        "--no-warnings",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0 or not out.exists():
        raise MapError(f"netconvert could not read {src}: {done.stderr.strip() or done.stdout.strip()}")
    return out


def _sumolib() -> Any:
    try:
        import sumolib
    except ImportError:
        raise MapError("importing a SUMO network needs sumolib: pip install 'cimkit[sumo]'") from None
    return sumolib


def _car_connections(node: Any) -> list[Any]:
    conns = []
    for c in node.getConnections():
        if c.getDirection() in ("t", "T") or c.getFrom().getFunction() == "internal":
            continue
        if c.getFromLane().allows(CAR) and c.getToLane().allows(CAR):
            conns.append(c)
    return conns


def _junction_arms(node: Any) -> tuple[list[Any], dict[str, tuple[Any, bool]], dict[str, str]]:
    """A junction's car connections, their edges (edge id -> (edge, incoming)) and each edge's
    arm."""
    conns = _car_connections(node)
    edges = {c.getFrom().getID(): (c.getFrom(), True) for c in conns}
    edges.update({c.getTo().getID(): (c.getTo(), False) for c in conns})
    return conns, edges, _arms(edges, tuple(map(float, node.getCoord())))  # type: ignore[arg-type]


def candidates(net: Any) -> list[tuple[Any, int]]:
    """The junctions that an import can take, with their arm counts: three arms or more that
    cars drive, two or more of them into the junction, no signals."""
    out = []
    for node in net.getNodes():
        if node.getType() in SIGNALIZED or node.getType() in ("dead_end", "internal"):
            continue
        conns, _, arm_of = _junction_arms(node)
        into = {arm_of[c.getFrom().getID()] for c in conns}
        if len(set(arm_of.values())) >= 3 and len(into) >= 2:
            out.append((node, len(set(arm_of.values()))))
    return out


def list_junctions(source: str | Path) -> list[dict[str, Any]]:
    """The junctions of a file that `import_network` can take: id, type, arms, street names."""
    net = _read(Path(source))
    rows = []
    for node, arms in candidates(net):
        _, edges, _ = _junction_arms(node)
        streets = sorted({e.getName() for e, _ in edges.values() if e.getName()})
        rows.append({"junction": node.getID(), "type": node.getType(), "arms": arms, "streets": streets})
    return rows


def _pick(net: Any, junction: str | None, source: Path) -> Any:
    if junction is not None:
        if not net.hasNode(junction):
            raise MapError(f"{source}: no junction '{junction}'")
        node = net.getNode(junction)
        if node.getType() in SIGNALIZED:
            raise MapError(
                f"{source}: junction '{junction}' is signalized ({node.getType()}): cimkit manages"
                " unsignalized junctions only"
            )
        if not _car_connections(node):
            raise MapError(f"{source}: junction '{junction}' has no connection a car may drive")
        return node
    found = [n for n, _ in candidates(net)]
    if len(found) != 1:
        listed = ", ".join(n.getID() for n in found[:20]) + (" ..." if len(found) > 20 else "")
        raise MapError(
            f"{source}: {len(found)} unsignalized junctions; pick one with --junction ID"
            + (f" ({listed}; --list shows them all)" if found else "")
        )
    return found[0]


def _dedupe(points: list[Any]) -> list[tuple[float, float]]:
    """Control points for cimkit's spline: none closer than `POINT_SPACING`, none farther than
    `MAX_SPACING` apart (a long straight piece with one point at each end would let the spline
    bulge metres off it, shaped by the tangent of the lane before)."""
    pts = []
    for a, b in zip(points, [*points[1:], None], strict=True):
        pts.append(tuple(map(float, a[:2])))
        if b is not None:
            n = int(math.dist(a[:2], b[:2]) // MAX_SPACING)
            pts += [
                (a[0] + (b[0] - a[0]) * k / (n + 1), a[1] + (b[1] - a[1]) * k / (n + 1))
                for k in range(1, n + 1)
            ]
    out = [pts[0]]
    for p in pts[1:-1]:
        if math.dist(p, out[-1]) >= POINT_SPACING:
            out.append(p)
    if math.dist(pts[-1], out[-1]) < POINT_SPACING and len(out) > 1:
        out.pop()
    out.append(pts[-1])
    return out  # type: ignore[return-value]


def _join(first: list[Any], second: list[Any]) -> list[Any]:
    return [*first, *second[1:]] if first and math.dist(first[-1], second[0]) < 1e-6 else [*first, *second]


def _cut_from_end(points: list[Any], length: float) -> list[Any]:
    """The last `length` metres of a polyline."""
    return _split(points, _length(points) - length)[1]


def _length(points: list[Any]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(points))


def _turn(c: Any, heading: float, ahead: bool) -> float:
    """How far [rad] the lane a connection leads to (or comes from) turns off `heading`, over
    the connection and that lane's first (last) 20 m."""
    shape = list((c.getToLane() if ahead else c.getFromLane()).getShape())
    if ahead:
        a, b = shape[0], (_cut_from_end(shape[::-1], 20.0)[0] if _length(shape) > 20.0 else shape[-1])
    else:
        a, b = (_cut_from_end(shape, 20.0)[0] if _length(shape) > 20.0 else shape[0]), shape[-1]
    h = math.atan2(b[1] - a[1], b[0] - a[0])
    return abs(math.remainder(h - heading, 2 * math.pi))


def _straightest(options: list[Any], heading: float, ahead: bool) -> Any:
    """Of the connections continuing a lane, the one that turns least."""
    return min(options, key=lambda c: _turn(c, heading, ahead))


def _internal_shape(net: Any, conn: Any) -> list[Any]:
    shape: list[Any] = []
    for lane in internal_lanes(net, conn):
        shape = _join(shape, list(net.getLane(lane).getShape()))
    return shape


def _upstream(net: Any, lane: Any, length: float) -> list[Any]:
    """The lane's shape, extended upstream through straight-on connections to `length` metres."""
    shape, seen = list(lane.getShape()), {lane.getID()}
    while _length(shape) < length:
        into = [
            c
            for c in lane.getIncomingConnections()
            if c.getDirection() not in ("t", "T")
            and c.getFromLane().getID() not in seen
            and c.getFromLane().allows(CAR)
            and not c.getFromLane().getID().startswith(":")
        ]
        if not into:
            break
        h = math.atan2(shape[1][1] - shape[0][1], shape[1][0] - shape[0][0])
        c = _straightest(into, h, ahead=False)
        if _turn(c, h, ahead=False) > math.radians(FOLLOW_TURN):
            break
        lane = c.getFromLane()
        seen.add(lane.getID())
        shape = _join(_join(list(lane.getShape()), _internal_shape(net, c)), shape)
    return (
        _cut_from_end(shape, length) if _length(shape) > length else _extended(shape, length, at_start=True)
    )


def _extended(shape: list[Any], length: float, at_start: bool) -> list[Any]:
    """A lane that ends short (the network's edge, a dead end) continued straight to `length`:
    the road goes on beyond the file; the scenarios' slots need the room."""
    missing = length - _length(shape)
    if missing < POINT_SPACING:
        return shape
    (ax, ay), (bx, by) = (shape[1], shape[0]) if at_start else (shape[-2], shape[-1])
    d = math.hypot(bx - ax, by - ay)
    far = (bx + (bx - ax) / d * missing, by + (by - ay) / d * missing)
    return [far, *shape] if at_start else [*shape, far]


def _downstream(net: Any, lane: Any, length: float) -> list[Any]:
    shape, seen = list(lane.getShape()), {lane.getID()}
    while _length(shape) < length:
        out = [c for c in lane.getOutgoing() if c.getDirection() not in ("t", "T")]
        out = [c for c in out if c.getToLane().getID() not in seen and c.getToLane().allows(CAR)]
        if not out:
            break
        h = math.atan2(shape[-1][1] - shape[-2][1], shape[-1][0] - shape[-2][0])
        c = _straightest(out, h, ahead=True)
        if _turn(c, h, ahead=True) > math.radians(FOLLOW_TURN):
            break
        lane = c.getToLane()
        seen.add(lane.getID())
        shape = _join(_join(shape, _internal_shape(net, c)), list(lane.getShape()))
    if _length(shape) > length:
        return _cut_from_end(shape[::-1], length)[::-1]
    return _extended(shape, length, at_start=False)


def _split(points: list[Any], at: float) -> tuple[list[Any], list[Any]]:
    """A polyline cut `at` metres from its start: the piece before and the piece after (both
    hold the cut point)."""
    if at <= 0:
        return [points[0]], points
    walked = 0.0
    for k, (a, b) in enumerate(itertools.pairwise(points)):
        d = math.dist(a, b)
        if walked + d >= at:
            f = (at - walked) / d
            p = (a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f)
            return [*points[: k + 1], p], [p, *points[k + 1 :]]
        walked += d
    return points, [points[-1]]


def _min_radius(points: list[Any]) -> float:
    """The smallest circumradius of three consecutive points [m] (infinity on a straight)."""
    r = math.inf
    for a, b, c in zip(points, points[1:], points[2:], strict=False):
        ab, bc, ca = math.dist(a, b), math.dist(b, c), math.dist(c, a)
        area2 = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
        if area2 > 1e-9:
            r = min(r, ab * bc * ca / (2 * area2))
    return r


def _heading(a: Any, b: Any) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def _arc_radius(approach: list[Any], exit_: list[Any]) -> float:
    """The radius [m] of the circular arc a smooth turn from the approach's end to the exit's
    start would have (its chord and the heading change between them)."""
    turn = abs(
        math.remainder(_end_heading(exit_, at_end=False) - _end_heading(approach, at_end=True), 2 * math.pi)
    )
    if turn < 0.05:
        return math.inf
    return math.dist(approach[-1], exit_[0]) / (2 * math.sin(turn / 2))


def _end_heading(points: list[Any], at_end: bool) -> float:
    """A lane's heading over its last (first) `JOINT_REACH` metres: what a turn must leave on."""
    if at_end:
        a = _cut_from_end(points, JOINT_REACH)[0] if _length(points) > JOINT_REACH else points[0]
        return _heading(a, points[-1])
    b = _cut_from_end(points[::-1], JOINT_REACH)[0] if _length(points) > JOINT_REACH else points[-1]
    return _heading(points[0], b)


def _connector(approach: list[Any], exit_: list[Any]) -> list[Any]:
    """A turn drawn as cimkit draws its own junctions: a cubic Bezier from the approach's end
    to the exit's start along both lanes' headings, its first and last chords short so that
    the tangent the spline shares at each joint stays the lanes'."""
    p, q = approach[-1], exit_[0]
    hp, hq = _end_heading(approach, at_end=True), _end_heading(exit_, at_end=False)
    k = 0.4 * math.dist(p, q)
    c1 = (p[0] + math.cos(hp) * k, p[1] + math.sin(hp) * k)
    c2 = (q[0] - math.cos(hq) * k, q[1] - math.sin(hq) * k)
    out = []
    for t in (0.0, 0.03, 0.25, 0.5, 0.75, 0.97, 1.0):
        u = 1.0 - t
        w = (u**3, 3 * u * u * t, 3 * u * t * t, t**3)
        out.append(tuple(sum(wi * pt[i] for wi, pt in zip(w, (p, c1, c2, q), strict=True)) for i in (0, 1)))
    return out


def _joins_smoothly(approach: list[Any], inner: list[Any], exit_: list[Any]) -> bool:
    """Whether SUMO's internal lane leaves the approach and meets the exit without a kink
    (cimkit's spline takes one tangent at a joint: a kink there becomes a curve of a metre)."""
    pts = _dedupe(inner)
    if len(pts) < 2:
        return False
    steps = (
        _heading(pts[0], pts[1]) - _end_heading(approach, at_end=True),
        _end_heading(exit_, at_end=False) - _heading(pts[-2], pts[-1]),
    )
    return all(abs(math.degrees(math.remainder(d, 2 * math.pi))) < JOINT_KINK for d in steps)


def _cutbacks(conns: list[Any], shapes: dict[Any, tuple[list[Any], list[Any], list[Any]]]) -> dict[Any, Any]:
    """How far [m] each approach lane ends and each exit lane starts farther from the junction so
    that every turn SUMO draws tighter than `MIN_TURN_RADIUS` (or with a kink at a joint) can be
    a curve of `SMOOTH_RADIUS` (at most `MAX_CUTBACK`); `tight` holds those connections."""
    cut: dict[Any, Any] = {"tight": set()}
    for c in conns:
        approach, inner, exit_ = shapes[c]
        if _min_radius(inner) >= MIN_TURN_RADIUS and _joins_smoothly(approach, inner, exit_):
            continue
        cut["tight"].add(c)
        d = 0.0
        while d < MAX_CUTBACK:
            a = _split(approach, _length(approach) - d)[0]
            e = _split(exit_, d)[1]
            if len(a) >= 2 and len(e) >= 2 and _arc_radius(a, e) >= SMOOTH_RADIUS:
                break
            d += 0.5
        for lane in (c.getFromLane().getID(), c.getToLane().getID()):
            cut[lane] = max(cut.get(lane, 0.0), d)
    return cut


def _bearing(shape: list[Any], centre: tuple[float, float], incoming: bool) -> float:
    """Direction from the junction out along an edge [rad], from its point 20 m out (or its far end)."""
    pts = shape[::-1] if incoming else shape
    far = _cut_from_end(pts[::-1], 20.0)[0] if _length(pts) > 20.0 else pts[-1]
    return math.atan2(far[1] - centre[1], far[0] - centre[0])


def _arms(edges: dict[str, tuple[Any, bool]], centre: tuple[float, float]) -> dict[str, str]:
    """SUMO edge -> arm id: the one cimkit's own export gave each edge (`ARM_PARAM`), else a
    compass point (a digit added where two arms share one)."""
    groups: list[tuple[float, list[str]]] = []
    for eid, (edge, incoming) in sorted(edges.items()):
        b = _bearing(list(edge.getShape()), centre, incoming)
        for k, (gb, members) in enumerate(groups):
            if abs(math.degrees(math.remainder(b - gb, 2 * math.pi))) < ARM_ANGLE:
                members.append(eid)
                groups[k] = (gb, members)
                break
        else:
            groups.append((b, [eid]))
    given = [{edges[m][0].getParam(ARM_PARAM, "") for m in members} for _, members in groups]
    named = all(len(g) == 1 and "" not in g for g in given) and len(set().union(*given)) == len(groups)
    names: dict[str, int] = {}
    out = {}
    for b, members in sorted(groups, key=lambda g: g[0] % (2 * math.pi)):
        if named:
            out.update(dict.fromkeys(members, _safe(edges[members[0]][0].getParam(ARM_PARAM))))
            continue
        name = COMPASS[round((b % (2 * math.pi)) / (math.pi / 4)) % 8]
        names[name] = names.get(name, 0) + 1
        arm = name if names[name] == 1 else f"{name}{names[name]}"
        out.update(dict.fromkeys(members, arm))
    return out


def _ranks(node: Any, conns: list[Any], arm_of: dict[str, str]) -> dict[str, str]:
    """Major and minor arms as SUMO decided them: an arm is on the main road when one of its
    connections is a major link (state `M`). An unregulated junction (links `=`) has none."""
    arms = {arm_of[c.getFrom().getID()] for c in conns} | {arm_of[c.getTo().getID()] for c in conns}
    major = {arm_of[c.getFrom().getID()] for c in conns if c.getState() == "M"}
    if node.getType() in UNREGULATED:
        major = set()
    return {a: "major" if a in major else "minor" for a in sorted(arms)}


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", text)


def _georeference(net: Any, centre: tuple[float, float]) -> dict[str, Any] | None:
    proj = net.getLocation().get("projParameter", "") if hasattr(net, "getLocation") else ""
    zone = re.search(r"\+zone=(\d+)", proj)
    if "+proj=utm" not in proj or not zone:
        return None
    dx, dy = net.getLocationOffset()
    epsg = (32700 if "+south" in proj else 32600) + int(zone.group(1))
    return {"epsg": epsg, "origin_east": centre[0] - dx, "origin_north": centre[1] - dy}


def _read(src: Path) -> Any:
    """The SUMO network of `src` (converted by netconvert where it is OSM or OpenDRIVE)."""
    sumolib = _sumolib()
    with tempfile.TemporaryDirectory(prefix="cimkit-import-") as tmp:
        net_file = convert(src, tmp)
        try:
            return sumolib.net.readNet(str(net_file), withInternal=True, withPedestrianConnections=False)
        except Exception as e:  # sumolib raises whatever its XML parser does
            raise MapError(f"{src}: not a readable SUMO network: {e}") from None


def import_network(
    source: str | Path, junction: str | None = None, name: str | None = None
) -> tuple[Map, ImportReport]:
    """One junction of a SUMO network, OSM or OpenDRIVE file as a cimkit map, and how its
    conflicts compare with SUMO's."""
    src = Path(source)
    net = _read(src)
    node = _pick(net, junction, src)
    conns, _, arm_of = _junction_arms(node)
    centre = tuple(map(float, node.getCoord()))
    ranks = _ranks(node, conns, arm_of)
    report = ImportReport(node.getID(), node.getType(), centre)  # type: ignore[arg-type]
    if node.getType() == "allway_stop":
        report.notes.append("an all-way stop: imported with equal ranks (cimkit has no stop signs)")

    def local(points: list[Any]) -> list[list[float]]:
        return [[round(x - centre[0], 3), round(y - centre[1], 3)] for x, y in _dedupe(points)]

    conns = [c for c in conns if arm_of[c.getFrom().getID()] != arm_of[c.getTo().getID()]]  # U-turns
    # an arm's lanes, right to left; one lane per direction keeps the plain `N_in` / `N_out`
    arm_lanes: dict[str, list[str]] = {}
    per_arms: dict[tuple[str, str], int] = {}
    for c in sorted(conns, key=lambda c: (c.getFromLane().getIndex(), c.getToLane().getIndex())):
        for lane, way in ((c.getFromLane(), "in"), (c.getToLane(), "out")):
            listed = arm_lanes.setdefault(f"{arm_of[lane.getEdge().getID()]}_{way}", [])
            if lane.getID() not in listed:
                listed.append(lane.getID())
        key = (arm_of[c.getFrom().getID()], arm_of[c.getTo().getID()])
        per_arms[key] = per_arms.get(key, 0) + 1

    def lane_id(prefix: str, lane: Any) -> str:
        listed = arm_lanes[prefix]
        return prefix if len(listed) == 1 else f"{prefix}_{listed.index(lane.getID())}"

    shapes = {}  # per connection: approach, SUMO's internal lanes, exit
    for c in conns:
        approach, exit_ = (
            _upstream(net, c.getFromLane(), APPROACH_LENGTH),
            _downstream(net, c.getToLane(), EXIT_LENGTH),
        )
        shapes[c] = (approach, [approach[-1], *_internal_shape(net, c)[1:-1], exit_[0]], exit_)
    cut = _cutbacks(conns, shapes)
    lanes: dict[str, dict[str, Any]] = {}
    routes: list[dict[str, Any]] = []
    route_link: dict[str, Any] = {}
    for c in conns:
        a_in, a_out = arm_of[c.getFrom().getID()], arm_of[c.getTo().getID()]
        fl, tl = c.getFromLane(), c.getToLane()
        in_id, out_id = lane_id(f"{a_in}_in", fl), lane_id(f"{a_out}_out", tl)
        # one route per arm pair keeps the plain name; several (multi-lane) get their lanes'
        k_in, k_out = (
            arm_lanes[p].index(lane.getID()) for p, lane in ((f"{a_in}_in", fl), (f"{a_out}_out", tl))
        )
        suffix = "" if per_arms[(a_in, a_out)] == 1 else f"_{k_in}{k_out}"
        rid, jid = f"{a_in}_to_{a_out}{suffix}", f"{a_in}{a_out}{suffix}"
        approach, tail = _split(shapes[c][0], _length(shapes[c][0]) - cut.get(fl.getID(), 0.0))
        head, exit_ = _split(shapes[c][2], cut.get(tl.getID(), 0.0))
        # a turn SUMO draws tighter than a car drives is redrawn: the lanes' own spline between
        # the cut-back ends; every other turn keeps SUMO's shape, lengthened by what was cut
        inner = _connector(approach, exit_) if c in cut["tight"] else _join(_join(tail, shapes[c][1]), head)
        for lid, kind, arm, lane, shape in (
            (in_id, "approach", a_in, fl, approach),
            (out_id, "exit", a_out, tl, exit_),
        ):
            lanes.setdefault(
                lid,
                {
                    "id": lid,
                    "kind": kind,
                    "arm": arm,
                    "speed_limit": lane.getSpeed(),
                    "width_left": lane.getWidth() / 2,
                    "width_right": lane.getWidth() / 2,
                    "points": local(shape),
                },
            )
        lanes[jid] = {
            "id": jid,
            "kind": "junction",
            "speed_limit": min(fl.getSpeed(), tl.getSpeed()),
            "width_left": fl.getWidth() / 2,
            "width_right": fl.getWidth() / 2,
            "points": local(inner),
        }
        routes.append({"id": rid, "lanes": [in_id, jid, out_id]})
        route_link[rid] = c
        report.routes[rid] = f"{fl.getID()}->{tl.getID()}"
    if cut["tight"]:
        redrawn = ", ".join(sorted(r for r, c in route_link.items() if c in cut["tight"]))
        report.notes.append(
            f"SUMO's turn is tighter than {MIN_TURN_RADIUS:g} m or kinks where it joins on {redrawn}:"
            " redrawn as a smooth curve"
            f" (radius >= {SMOOTH_RADIUS:g} m where room allows), the lanes around it cut back by up to"
            f" {max(v for k, v in cut.items() if k != 'tight'):.1f} m"
        )
    if len({r["lanes"][0] for r in routes}) < 2:
        raise MapError(f"{src}: junction '{node.getID()}' has fewer than two approaches a car may take")
    spec = {
        "format": "cimkit-map",
        "version": 1,
        "name": _safe(name or f"{src.name.split('.')[0]}-{node.getID()}"),
        "description": f"junction {node.getID()} of {src.name}, imported by cimkit map import",
        "arms": [{"id": a, "rank": r} for a, r in sorted(ranks.items())],
        "lanes": list(lanes.values()),
        "routes": routes,
    }
    geo = _georeference(net, centre)  # type: ignore[arg-type]
    if geo:
        spec["georeference"] = geo
    m = Map.from_json(json.dumps(spec))
    _compare(m, node, route_link, report)
    return m, report


def _compare(m: Map, node: Any, link: dict[str, Any], report: ImportReport) -> None:
    """Conflicts and right of way against SUMO's foe matrix (`foes`) and responses (`response`)."""
    index = {r: node.getLinkIndex(c) for r, c in link.items()}
    ours = {frozenset(c.routes): c for c in m.conflicts}
    routes = sorted(link)
    for i, a in enumerate(routes):
        for b in routes[i + 1 :]:
            if link[a].getFromLane() == link[b].getFromLane():
                continue  # one lane's routes are leader and follower, not foes (SUMO agrees)
            ia, ib = index[a], index[b]
            foes = ia >= 0 and ib >= 0 and (node.areFoes(ia, ib) or node.areFoes(ib, ia))
            c = ours.get(frozenset((a, b)))
            if c is None and foes:
                report.only_sumo.append((a, b))
            elif c is not None and not foes:
                report.only_cimkit.append((a, b))
            elif c is not None:
                sumo_yields = {r for r, o in ((a, b), (b, a)) if node.forbids(link[o], link[r])}
                if sumo_yields and c.yielding not in sumo_yields:
                    report.right_of_way.append(
                        f"{c.yielding} yields to {c.priority} in cimkit ({c.rule}),"
                        " the other way round in SUMO"
                    )

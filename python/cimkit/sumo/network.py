"""A cimkit map as a SUMO network: one edge per approach and exit lane (its centerline as the
shape), one connection per route whose internal lane takes the route's junction centerline as
its custom shape, priorities from the arms' ranks, the arm's id as the edge parameter `cimkit.arm` (so that an
import finds the arms again), speed limits from the lanes. `netconvert`
builds the junction (its right of way, internal junctions, foe matrix) from that.

`lane_deviation` checks the result: SUMO's lane shapes along every route, projected onto
cimkit's route centerlines.
"""

from __future__ import annotations

import itertools
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.sumo.install import sumo_binary

JUNCTION = "C"
"""The SUMO node id of the junction."""
SHAPE_STEP = 2.0
"""Spacing of the exported shape points [m] (the centerlines are splines: 2 m keeps them within
a few centimetres)."""


@dataclass(frozen=True)
class SumoNetwork:
    """An exported network: the `.net.xml` and, per cimkit route, its SUMO edges."""

    net: Path
    map_name: str
    edges: dict[str, tuple[str, str]]
    """Route id -> (approach edge, exit edge); SUMO picks the internal lane between them."""


def _points(m: Map, lane: str, step: float) -> list[tuple[float, float]]:
    c = m.lane_centerline(lane)
    s = np.asarray(c["s"])
    keep = np.unique(np.concatenate([np.searchsorted(s, np.arange(0.0, s[-1], step)), [len(s) - 1]]))
    return [(float(c["x"][k]), float(c["y"][k])) for k in keep]


def _shape(points: list[tuple[float, float]]) -> str:
    return " ".join(f"{x:.3f},{y:.3f}" for x, y in points)


def export_network(m: Map, directory: str | Path) -> SumoNetwork:
    """Writes `<map>.nod.xml`, `.edg.xml`, `.con.xml` and the `.net.xml` netconvert makes of
    them into `directory`."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    info = m.info()
    rank = {a["id"]: a["rank"] for a in info["arms"]}
    nodes, edges, connections, near_ends = [], [], [], []
    for lane in info["lanes"]:
        if lane["kind"] == "junction":
            continue
        pts = _points(m, lane["id"], SHAPE_STEP)
        far, near = (pts[0], pts[-1]) if lane["kind"] == "approach" else (pts[-1], pts[0])
        near_ends.append(near)
        node = f"{lane['id']}_end"
        nodes.append(f'  <node id="{node}" x="{far[0]:.3f}" y="{far[1]:.3f}" type="dead_end"/>')
        frm, to = (node, JUNCTION) if lane["kind"] == "approach" else (JUNCTION, node)
        priority = 2 if rank[lane["arm"]] == "major" else 1
        edges.append(
            f'  <edge id="{lane["id"]}" from="{frm}" to="{to}" priority="{priority}" numLanes="1"'
            f' speed="{lane["speed_limit"]:.4f}" shape="{_shape(pts)}" spreadType="center">'
            f'<param key="cimkit.arm" value="{lane["arm"]}"/></edge>'
        )
    cx, cy = np.mean(near_ends, axis=0)
    nodes.append(f'  <node id="{JUNCTION}" x="{cx:.3f}" y="{cy:.3f}" type="priority"/>')
    route_edges = {}
    for r in info["routes"]:
        approach, junction, exit_ = r["lanes"]
        route_edges[r["id"]] = (approach, exit_)
        connections.append(
            f'  <connection from="{approach}" to="{exit_}" fromLane="0" toLane="0"'
            f' shape="{_shape(_points(m, junction, 1.0))}"/>'
        )
    stem = d / m.name
    files = {}
    for suffix, tag, body in (
        ("nod", "nodes", nodes),
        ("edg", "edges", edges),
        ("con", "connections", connections),
    ):
        files[suffix] = stem.with_suffix(f".{suffix}.xml")
        files[suffix].write_text(f"<{tag}>\n" + "\n".join(body) + f"\n</{tag}>\n")
    net = stem.with_suffix(".net.xml")
    cmd = [
        sumo_binary("netconvert"),
        *("-n", str(files["nod"]), "-e", str(files["edg"]), "-x", str(files["con"]), "-o", str(net)),
        "--offset.disable-normalization",  # keep cimkit's coordinates
        "--no-turnarounds",
        "--no-warnings",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise CimkitError(f"netconvert failed on map {m.name}: {done.stderr.strip() or done.stdout.strip()}")
    return SumoNetwork(net, m.name, route_edges)


def route_lanes(network: SumoNetwork, route: str) -> list[str]:
    """SUMO's lanes along a cimkit route, in driving order (internal lanes included)."""
    import sumolib

    net = sumolib.net.readNet(str(network.net), withInternal=True)
    approach, exit_ = network.edges[route]
    (conn,) = net.getEdge(approach).getOutgoing()[net.getEdge(exit_)]
    return [f"{approach}_0", *internal_lanes(net, conn), f"{exit_}_0"]


def internal_lanes(net: Any, conn: Any) -> list[str]:
    """A connection's internal lanes in driving order (sumolib objects): one, or two where a left
    turn's is split where it waits (an internal junction)."""
    lanes = []
    via = conn.getViaLaneID()
    while via:
        lanes.append(via)
        after = net.getLane(via).getOutgoing()
        via = after[0].getViaLaneID() if after else ""
    return lanes


def lane_deviation(m: Map, network: SumoNetwork, step: float = 0.25) -> dict[str, float]:
    """Per route, the largest distance [m] of SUMO's lane shapes along it from cimkit's route
    centerline (shapes sampled every `step` metres)."""
    import sumolib

    net = sumolib.net.readNet(str(network.net), withInternal=True)
    out = {}
    for route in network.edges:
        worst = 0.0
        for lane in route_lanes(network, route):
            shape = np.asarray(net.getLane(lane).getShape())
            pts = []
            for a, b in itertools.pairwise(shape):
                n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
                pts.append(a + (b - a) * np.linspace(0.0, 1.0, n, endpoint=False)[:, None])
            p = np.concatenate([*pts, shape[-1:]])
            proj = m.project_on_route(route, p[:, 0], p[:, 1])
            worst = max(worst, float(np.max(np.abs(proj["offset"]))))
        out[route] = worst
    return out

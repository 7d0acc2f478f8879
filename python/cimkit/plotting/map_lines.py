"""A map's features as lines for viewers that draw them themselves (the replay, MCAP)."""

from __future__ import annotations

import math

import numpy as np

from cimkit.map import Map

STOP_LINE_HALF = 1.8
"""[m] either side of the centerline."""


def stop_lines(map_: Map) -> list[tuple[list[float], list[float]]]:
    """One segment (xs, ys) across each approach lane at its stop line."""
    out, seen = [], set()
    for r in map_.routes:
        if r.lanes[0] in seen:
            continue
        seen.add(r.lanes[0])
        p = map_.route_points(r.id, [r.stop_line_s])
        x, y, h = float(p["x"][0]), float(p["y"][0]), float(p["heading"][0])
        d = (-STOP_LINE_HALF, STOP_LINE_HALF)
        out.append(([round(x - math.sin(h) * k, 2) for k in d], [round(y + math.cos(h) * k, 2) for k in d]))
    return out


def zone_lines(map_: Map, points: int = 12) -> list[tuple[str, list[float], list[float]]]:
    """Each conflict zone on each of its routes as (kind, xs, ys) along the route."""
    out: list[tuple[str, list[float], list[float]]] = []
    for c in map_.conflicts:
        for z in c.zones:
            p = map_.route_points(z.route, np.linspace(z.s[0], z.s[1], points))
            out.append((c.kind, np.round(p["x"], 2).tolist(), np.round(p["y"], 2).tolist()))
    return out

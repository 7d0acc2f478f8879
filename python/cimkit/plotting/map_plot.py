"""Draws a junction map: lane corridors, routes, conflict zones, stop lines, entry and exit points."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from cimkit.map import Map
from cimkit.plotting import save_figure

ROUTE_COLORS = [f"C{i}" for i in range(10)]


def _corridor(map_: Map, route: str, s0: float, s1: float, step: float = 0.25) -> np.ndarray:
    """Polygon of the drivable corridor of `route` between arc lengths s0 and s1."""
    s = [*np.arange(s0, s1, step).tolist(), s1]
    p = map_.route_points(route, np.asarray(s))
    nx, ny = -np.sin(p["heading"]), np.cos(p["heading"])
    left = np.c_[p["x"] + nx * p["width_left"], p["y"] + ny * p["width_left"]]
    right = np.c_[p["x"] - nx * p["width_right"], p["y"] - ny * p["width_right"]]
    return np.vstack([left, right[::-1]])


def _draw(ax: Any, map_: Map, zoom: bool) -> None:
    info = map_.info()
    for lane in info["lanes"]:
        line = map_.lane_centerline(lane["id"])
        ax.plot(line["x"], line["y"], color="0.55", lw=0.6, ls=(0, (4, 3)), zorder=1)
    for r in map_.routes:
        poly = _corridor(map_, r.id, r.s_min, r.s_max, step=1.0)
        ax.fill(poly[:, 0], poly[:, 1], color="0.88", lw=0, zorder=0)
    for k, r in enumerate(map_.routes):
        color = ROUTE_COLORS[k % len(ROUTE_COLORS)]
        p = map_.sample_route(r.id, 0.5)
        ax.plot(p["x"], p["y"], color=color, lw=1.4, alpha=0.9, zorder=3, label=f"{r.id} ({r.turn})")
        ends = map_.route_points(r.id, np.array([r.entry_s, r.exit_s]))
        ax.plot(ends["x"][0], ends["y"][0], "o", color=color, ms=5, zorder=5)
        ax.plot(ends["x"][1], ends["y"][1], "s", color=color, ms=4, zorder=5)
    # Stop lines: across the lane at each approach's stop line.
    for r in map_.routes:
        q = map_.route_points(r.id, np.array([r.stop_line_s]))
        h, x, y = q["heading"][0], q["x"][0], q["y"][0]
        nx, ny = -np.sin(h), np.cos(h)
        wl, wr = q["width_left"][0], q["width_right"][0]
        ax.plot([x + nx * wl, x - nx * wr], [y + ny * wl, y - ny * wr], color="k", lw=2.2, zorder=6)
    for n, c in enumerate(map_.conflicts, start=1):
        hatch_color = "tab:red" if c.kind == "crossing" else "tab:orange"
        for z in c.zones:
            poly = _corridor(map_, z.route, z.s[0], z.s[1])
            ax.fill(poly[:, 0], poly[:, 1], color=hatch_color, alpha=0.18, lw=0, zorder=2)
        if zoom:
            # Where the two zones overlap most: the mean of both zone midpoints; labels fan out
            # around it on leader lines, so zones that share the junction centre stay readable.
            mids = [map_.route_points(z.route, np.array([0.5 * (z.s[0] + z.s[1])])) for z in c.zones]
            x = float(np.mean([m["x"][0] for m in mids]))
            y = float(np.mean([m["y"][0] for m in mids]))
            angle = 2 * np.pi * n / max(len(map_.conflicts), 1)
            ax.annotate(
                str(n),
                (x, y),
                xytext=(28 * np.cos(angle), 28 * np.sin(angle)),
                textcoords="offset points",
                fontsize=8,
                ha="center",
                va="center",
                zorder=8,
                bbox={"boxstyle": "circle,pad=0.2", "fc": "white", "ec": hatch_color, "lw": 1},
                arrowprops={"arrowstyle": "-", "color": hatch_color, "lw": 0.8},
            )
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.grid(alpha=0.25)


def conflict_legend(map_: Map) -> list[str]:
    return [
        f"{n}: {c.routes[0]} x {c.routes[1]} ({c.kind}), {c.yielding} yields"
        for n, c in enumerate(map_.conflicts, start=1)
    ]


def plot_map(map_: Map, out: str | Path, zoom_radius: float = 45.0) -> Path:
    """Writes a two-panel PNG: the whole map, and the junction with numbered conflict zones."""
    info = map_.info()
    fig, (ax_all, ax_zoom) = plt.subplots(1, 2, figsize=(15, 7.5), gridspec_kw={"width_ratios": [1, 1.25]})
    _draw(ax_all, map_, zoom=False)
    ax_all.set_title(f"{info['name']}: {len(info['routes'])} routes")
    _draw(ax_zoom, map_, zoom=True)
    entries = np.array(
        [[map_.route_points(r.id, np.array([0.0]))[k][0] for k in ("x", "y")] for r in map_.routes]
    )
    cx, cy = entries.mean(axis=0)
    ax_zoom.set_xlim(cx - zoom_radius, cx + zoom_radius)
    ax_zoom.set_ylim(cy - zoom_radius, cy + zoom_radius)
    ax_zoom.set_title("junction: conflict zones (red crossing, orange merging), stop lines, entry ● / exit ■")
    ax_zoom.legend(loc="upper left", fontsize=7, framealpha=0.9)
    legend = "\n".join(conflict_legend(map_))
    ax_zoom.text(
        0.99,
        0.01,
        legend,
        transform=ax_zoom.transAxes,
        fontsize=7,
        ha="right",
        va="bottom",
        family="monospace",
        bbox={"fc": "white", "alpha": 0.9, "ec": "0.7"},
        zorder=10,
    )
    for a in info["arms"]:
        label = f"{a['id']} ({a['rank']}, {a['speed_limit']:.2f} m/s)"
        r = next(r for r in map_.routes if r.from_arm == a["id"])
        p = map_.route_points(r.id, np.array([max(r.s_min, -25.0)]))
        ax_zoom.annotate(label, (p["x"][0], p["y"][0]), fontsize=8, xytext=(6, 6), textcoords="offset points")
    return save_figure(fig, out, dpi=130)

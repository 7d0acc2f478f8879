"""Pictures of one run: paths coloured by vehicle kind over the map, a time-space diagram per
route, and an animation of the boxes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.patches import Polygon

from cimkit.map import Map
from cimkit.plotting import save_figure
from cimkit.simulation import SimResult

KIND_COLOR = {True: "tab:orange", False: "tab:blue"}
KIND_LABEL = {True: "CAV", False: "HDV"}


def _background(ax: Any, map_: Map) -> None:
    for r in map_.routes:
        p = map_.sample_route(r.id, 1.0)
        ax.plot(p["x"], p["y"], color="0.85", lw=6, solid_capstyle="round", zorder=0)
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")


def _junction_window(ax: Any, result: SimResult, radius: float = 80.0) -> None:
    x, y = result.record["x"], result.record["y"]
    inside = np.abs(result.record["s"]) < 10.0
    if inside.any():
        cx, cy = float(np.median(x[inside])), float(np.median(y[inside]))
        ax.set_xlim(cx - radius, cx + radius)
        ax.set_ylim(cy - radius, cy + radius)


def plot_run(result: SimResult, map_: Map, out: str | Path) -> Path:
    """Left: every vehicle's path, coloured by kind, collisions marked. Right: s over t per route."""
    routes = sorted({result.route_of(v) for v in result.vehicles})
    fig = plt.figure(figsize=(15, 7.5))
    grid = fig.add_gridspec(len(routes), 2, width_ratios=[1.1, 1])
    ax = fig.add_subplot(grid[:, 0])
    _background(ax, map_)
    seen: set[bool] = set()
    for v in result.vehicles:
        d = result.of(v)
        cav = bool(d["is_cav"][0])
        ax.plot(d["x"], d["y"], color=KIND_COLOR[cav], lw=1.6, label=None if cav in seen else KIND_LABEL[cav])
        seen.add(cav)
        ax.annotate(str(v), (d["x"][0], d["y"][0]), fontsize=8)
    for t, a, _ in result.collisions:
        d = result.of(a)
        k = int(np.argmin(np.abs(d["t"] - t)))
        ax.plot(d["x"][k], d["y"][k], "x", color="red", ms=12, mew=3, label="collision")
    _junction_window(ax, result)
    ax.legend(loc="upper left")
    ax.set_title(f"{result.scenario}: {result.traffic} traffic, planner {result.planner}, {result.outcome}")
    first = None
    for k, route in enumerate(routes):
        axr = fig.add_subplot(grid[k, 1], sharex=first)
        first = first or axr
        info = map_.route(route)
        axr.axhspan(info.entry_s, info.exit_s, color="0.9", lw=0)
        for v in result.vehicles:
            if result.route_of(v) != route:
                continue
            d = result.of(v)
            axr.plot(d["t"], d["s"], color=KIND_COLOR[bool(d["is_cav"][0])], lw=1.4)
            axr.annotate(str(v), (d["t"][0], d["s"][0]), fontsize=7)
        axr.set_ylabel(f"{route}\ns [m]", fontsize=8)
        axr.set_ylim(-70 - 15 * 3, info.exit_s + 40)
        axr.grid(alpha=0.3)
        if k == len(routes) - 1:
            axr.set_xlabel("t [s]  (shaded: inside the junction)")
    return save_figure(fig, out, dpi=110)


def box_corners(x: float, y: float, h: float, length: float, width: float) -> np.ndarray:
    """A vehicle's footprint: its four corners (front left first, then round)."""
    f = np.array([np.cos(h), np.sin(h)]) * length / 2
    side = np.array([-np.sin(h), np.cos(h)]) * width / 2
    c = np.array([x, y])
    return np.array([c + f + side, c - f + side, c - f - side, c + f - side])


def animate_run(result: SimResult, map_: Map, out: str | Path, fps: int = 10, every: float = 0.2) -> Path:
    """A GIF of the run (one frame per `every` seconds of simulated time)."""
    r = result.record
    times = np.unique(r["t"])
    frames = times[:: max(1, round(every / 0.05))]
    fig, ax = plt.subplots(figsize=(7, 7))
    _background(ax, map_)
    _junction_window(ax, result, radius=60.0)
    artists: list[Any] = []
    title = ax.set_title("")
    for cav in (True, False):
        ax.plot([], [], "s", color=KIND_COLOR[cav], label=KIND_LABEL[cav])
    ax.legend(loc="upper left")

    def draw(t: float) -> list[Any]:
        for a in artists:
            a.remove()
        artists.clear()
        m = r["t"] == t
        fields = ("x", "y", "heading", "length", "width", "is_cav", "id")
        rows = zip(*(r[f][m] for f in fields), strict=True)  # type: ignore[literal-required]
        for x, y, h, length, width, cav, vid in rows:  # each vehicle's own box, as recorded
            patch = Polygon(
                box_corners(x, y, h, length, width), closed=True, fc=KIND_COLOR[bool(cav)], ec="k", lw=0.6
            )
            ax.add_patch(patch)
            artists.append(patch)
            artists.append(
                ax.annotate(str(vid), (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8)
            )
        title.set_text(f"{result.scenario} ({result.traffic}, planner {result.planner})  t = {t:5.1f} s")
        return [*artists, title]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    anim.save(out, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return out

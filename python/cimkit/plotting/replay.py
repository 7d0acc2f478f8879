"""One run as an interactive replay: a single HTML file that opens offline in any current browser.

Left, the map (lanes, conflict zones, stop lines) with the vehicles as boxes coloured by kind
and, from the planner's latest cycle, its maneuvers: each waypoint where the CAV must cross it
(hover: its time window and whom it passes after and before) and, in the corner, who goes before
whom. Right, linked to the same time: every vehicle's speed and the run's lowest 2-D TTC over
time with each PET measured. A slider and a play button move through the run.

The file carries Plotly (the `plotly` package's own plotly.min.js, gzip-compressed and
base64-encoded, unpacked by the browser's DecompressionStream) and the figure as JSON: 2 MB of
script plus the run, no network needed to open it.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
import math
import shutil
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from cimkit import _core
from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.metrics import criticality
from cimkit.plotting.map_lines import stop_lines, zone_lines
from cimkit.plotting.run_plot import KIND_LABEL, box_corners
from cimkit.simulation import SimResult

KIND_COLOR = {True: "#ff7f0e", False: "#1f77b4"}
"""CAV orange, HDV blue, as in the PNG pictures (`run_plot`)."""
FRAME_STEP = 0.2
"""[s] between frames: the planner's period."""
MAX_FRAMES = 600
"""A longer run gets frames further apart (a 10-minute demand run: one per second)."""
TTC_SHOWN = 10.0
"""[s] TTC above this is left off the plot (not on a collision course soon)."""
VIEW_RADIUS = 70.0
"""[m] of map around the junction shown at first (zoom out for more)."""


@cache
def _plotly_js_packed() -> str:
    """plotly.min.js of the installed `plotly` package, gzip-compressed and base64-encoded."""
    from plotly.offline import get_plotlyjs

    return base64.b64encode(gzip.compress(get_plotlyjs().encode(), compresslevel=9, mtime=0)).decode()


def _map_traces(map_: Map) -> list[dict[str, Any]]:
    traces: list[dict[str, Any]] = []
    for lane in map_.lane_ids:
        c = map_.lane_centerline(lane)
        traces.append(
            {
                "type": "scatter",
                "x": np.round(c["x"][::4], 2).tolist(),
                "y": np.round(c["y"][::4], 2).tolist(),
                "mode": "lines",
                "line": {"color": "#d9d9d9", "width": 9},
                "hoverinfo": "text",
                "text": lane,
                "showlegend": False,
                "xaxis": "x",
                "yaxis": "y",
            }
        )
    for kind, colour in (("crossing", "rgba(214,39,40,0.45)"), ("merging", "rgba(255,127,14,0.45)")):
        xs: list[float | None] = []
        ys: list[float | None] = []
        for _, zx, zy in (z for z in zone_lines(map_) if z[0] == kind):
            xs += [*zx, None]
            ys += [*zy, None]
        traces.append(
            {
                "type": "scatter",
                "x": xs,
                "y": ys,
                "mode": "lines",
                "line": {"color": colour, "width": 7},
                "name": f"{kind} zone",
                "hoverinfo": "name",
                "xaxis": "x",
                "yaxis": "y",
                "legendgroup": "map",
            }
        )
    xs, ys = [], []
    for sx, sy in stop_lines(map_):
        xs += [*sx, None]
        ys += [*sy, None]
    traces.append(
        {
            "type": "scatter",
            "x": xs,
            "y": ys,
            "mode": "lines",
            "line": {"color": "black", "width": 3},
            "name": "stop line",
            "hoverinfo": "name",
            "xaxis": "x",
            "yaxis": "y",
            "legendgroup": "map",
        }
    )
    return traces


def _ttc_series(result: SimResult) -> tuple[np.ndarray, np.ndarray]:
    """The lowest 2-D TTC over all pairs of vehicles at every recorded step [s]."""
    r = result.record
    times = np.unique(r["t"])
    index = np.searchsorted(times, r["t"])
    pairs: list[tuple[int, int, int]] = []
    for step in range(len(times)):
        rows = np.flatnonzero(index == step).tolist()
        pairs += [(step, a, b) for n, a in enumerate(rows) for b in rows[n + 1 :]]
    lowest = np.full(len(times), np.inf)
    if pairs:
        k, a, b = (np.array(col) for col in zip(*pairs, strict=True))
        h, v = r["heading"], r["speed"]

        def side(i: np.ndarray) -> list[np.ndarray]:
            return [
                r["x"][i],
                r["y"][i],
                v[i] * np.cos(h[i]),
                v[i] * np.sin(h[i]),
                np.cos(h[i]),
                np.sin(h[i]),
                r["length"][i],
                r["width"][i],
            ]

        ttc = np.asarray(_core.ttc_2d(*side(a), *side(b)))
        np.minimum.at(lowest, k, ttc)
    return times, lowest


def _pets(result: SimResult, map_: Map, routes: dict[int, str]) -> list[tuple[float, float, str]]:
    """(when the second vehicle entered the shared zone [s], PET [s], what) for every PET."""
    out = []
    for first, second, pet in criticality(result, map_, "run")["pets"]:
        zone = next(
            (
                c.zone_on(routes[second])
                for c in map_.conflicts
                if set(c.routes) == {routes[first], routes[second]}
            ),
            None,
        )
        t = result.reached(second, zone[0]) if zone else math.inf
        if math.isfinite(t) and math.isfinite(pet):
            out.append((t, pet, f"PET {pet:.2f} s: vehicle {second} after {first}"))
    return out


def _order_text(cycle: dict[str, Any] | None) -> str:
    if not cycle:
        return "no maneuver yet"
    pairs: list[str] = []
    for m in cycle["maneuvers"]:
        for _, _, _, before, after in m["waypoints"]:
            for a, b in ((before, m["vehicle"]), (m["vehicle"], after)):
                if a is not None and b is not None and f"{a} before {b}" not in pairs:
                    pairs.append(f"{a} before {b}")
    head = f"planner cycle at {cycle['t']:.1f} s: {len(cycle['maneuvers'])} maneuvers"
    return head + ("<br>" + ", ".join(pairs) if pairs else "")


def _waypoints(cycle: dict[str, Any] | None, routes: dict[int, str], map_: Map) -> dict[str, Any]:
    """The cycle's waypoints of the vehicles in the run (`routes`: each one's route)."""
    xs: list[float] = []
    ys: list[float] = []
    text: list[str] = []
    labels: list[str] = []
    for m in cycle["maneuvers"] if cycle else []:
        if m["vehicle"] not in routes:
            continue
        route = routes[m["vehicle"]]
        for s, t_min, t_max, before, after in m["waypoints"]:
            p = map_.route_points(route, [s])
            xs.append(round(float(p["x"][0]), 2))
            ys.append(round(float(p["y"][0]), 2))
            what = f"vehicle {m['vehicle']}: cross s = {s:.1f} m within [{t_min:.1f}, {t_max:.1f}] s"
            what += f", after {before}" if before is not None else ""
            what += f", before {after}" if after is not None else ""
            text.append(what)
            labels.append(str(m["vehicle"]))
    return {"x": xs, "y": ys, "hovertext": text, "text": labels}


def replay_figure(result: SimResult, map_: Map) -> dict[str, Any]:
    """The replay as a Plotly figure (data, layout, frames)."""
    r = result.record
    vehicles = result.vehicles
    t_end = float(np.max(r["t"])) if len(r["t"]) else 0.0
    step = max(FRAME_STEP, t_end / MAX_FRAMES)
    frame_times = np.round(np.arange(0.0, t_end + 1e-9, step), 3)
    traces = _map_traces(map_)
    n_static = len(traces)
    # vehicles' boxes (one trace each), then the waypoints: what the frames update
    legend_shown: set[bool] = set()
    per_vehicle = {v: result.of(v) for v in vehicles}
    routes = {v: result.routes[int(per_vehicle[v]["route"][0])] for v in vehicles}
    for v in vehicles:
        cav = bool(per_vehicle[v]["is_cav"][0])
        traces.append(
            {
                "type": "scatter",
                "x": [],
                "y": [],
                "mode": "lines",
                "fill": "toself",
                "fillcolor": KIND_COLOR[cav],
                "line": {"color": "black", "width": 1},
                "name": KIND_LABEL[cav],
                "legendgroup": KIND_LABEL[cav],
                "showlegend": cav not in legend_shown,
                "hoverinfo": "text",
                "xaxis": "x",
                "yaxis": "y",
            }
        )
        legend_shown.add(cav)
    traces.append(
        {
            "type": "scatter",
            "x": [],
            "y": [],
            "mode": "text",
            "text": [],
            "showlegend": False,
            "hoverinfo": "skip",
            "textfont": {"size": 11},
            "xaxis": "x",
            "yaxis": "y",
        }
    )
    traces.append(
        {
            "type": "scatter",
            "x": [],
            "y": [],
            "mode": "markers+text",
            "name": "waypoint (latest cycle)",
            "marker": {
                "symbol": "diamond",
                "size": 10,
                "color": "#2ca02c",
                "line": {"color": "black", "width": 1},
            },
            "textposition": "top center",
            "textfont": {"size": 10, "color": "#2ca02c"},
            "hoverinfo": "text",
            "xaxis": "x",
            "yaxis": "y",
        }
    )
    moving = list(range(n_static, len(traces)))
    for v in vehicles:
        d = per_vehicle[v]
        cav = bool(d["is_cav"][0])
        traces.append(
            {
                "type": "scatter",
                "x": np.round(d["t"], 2).tolist(),
                "y": np.round(d["speed"], 2).tolist(),
                "mode": "lines",
                "line": {"color": KIND_COLOR[cav], "width": 1.5},
                "name": f"{v}",
                "showlegend": False,
                "hovertemplate": f"vehicle {v} ({KIND_LABEL[cav]}): %{{y:.1f}} m/s at %{{x:.1f}} s"
                "<extra></extra>",
                "xaxis": "x2",
                "yaxis": "y2",
            }
        )
    t_ttc, ttc = _ttc_series(result)
    shown = np.where(ttc < TTC_SHOWN, np.round(ttc, 3), np.nan)
    traces.append(
        {
            "type": "scatter",
            "x": np.round(t_ttc, 2).tolist(),
            "y": [None if np.isnan(y) else float(y) for y in shown],
            "mode": "lines",
            "line": {"color": "#9467bd"},
            "name": "lowest 2-D TTC",
            "connectgaps": False,
            "xaxis": "x3",
            "yaxis": "y3",
        }
    )
    pets = _pets(result, map_, routes)
    traces.append(
        {
            "type": "scatter",
            "x": [p[0] for p in pets],
            "y": [round(p[1], 3) for p in pets],
            "mode": "markers",
            "marker": {"color": "#d62728", "size": 9, "symbol": "x"},
            "name": "PET",
            "text": [p[2] for p in pets],
            "hoverinfo": "text",
            "xaxis": "x3",
            "yaxis": "y3",
        }
    )
    cycles = sorted(result.cycles, key=lambda c: c["t"])
    cycle_times = np.array([c["t"] for c in cycles])
    frames: list[dict[str, Any]] = []
    for k, t in enumerate(frame_times):
        data: list[dict[str, Any]] = []
        ids: dict[str, list[Any]] = {"x": [], "y": [], "text": []}
        for v in vehicles:
            d = per_vehicle[v]
            i = int(np.searchsorted(d["t"], t - 1e-6))
            if i < len(d["t"]) and abs(d["t"][i] - t) <= step:
                corners = box_corners(d["x"][i], d["y"][i], d["heading"][i], d["length"][i], d["width"][i])
                x, y = (np.round([*corners[:, k], corners[0, k]], 2).tolist() for k in (0, 1))
                label = f"vehicle {v} ({KIND_LABEL[bool(d['is_cav'][0])]}), {d['speed'][i]:.1f} m/s"
                data.append({"x": x, "y": y, "text": label})
                ids["x"].append(round(float(d["x"][i]), 2))
                ids["y"].append(round(float(d["y"][i]) + 3.0, 2))
                ids["text"].append(str(v))
            else:
                data.append({"x": [], "y": [], "text": ""})
        c = int(np.searchsorted(cycle_times, t + 1e-9)) - 1 if len(cycles) else -1
        cycle = cycles[c] if c >= 0 else None
        data.append(ids)
        data.append(_waypoints(cycle, routes, map_))
        cursor = [
            {
                "type": "line",
                "xref": axis,
                "yref": f"{ref} domain",
                "x0": t,
                "x1": t,
                "y0": 0,
                "y1": 1,
                "line": {"color": "grey", "dash": "dot"},
            }
            for axis, ref in (("x2", "y2"), ("x3", "y3"))
        ]
        text = f"t = {t:.1f} s" + (f"<br>{_order_text(cycle)}" if result.planner != "none" else "")
        frames.append(
            {
                "name": f"{k}",
                "data": data,
                "traces": moving,
                "layout": {"shapes": cursor, "annotations": [{**_corner(), "text": text}]},
            }
        )
    centre = _junction_centre(map_)
    label_every = max(1, round(len(frame_times) / 20))  # about 20 labels under the slider
    layout = {
        "title": {
            "yref": "container",
            "y": 0.98,
            "yanchor": "top",
            "text": f"{result.scenario}: {result.traffic} traffic, planner {result.planner}, {result.outcome}"
            f" at {result.t_end:.1f} s, {len(result.collisions)} collisions",
        },
        "xaxis": {
            "domain": [0.0, 0.56],
            "range": [centre[0] - VIEW_RADIUS, centre[0] + VIEW_RADIUS],
            "title": {"text": "x east [m]"},
        },
        "yaxis": {
            "domain": [0.0, 1.0],
            "scaleanchor": "x",
            "scaleratio": 1,
            "range": [centre[1] - VIEW_RADIUS, centre[1] + VIEW_RADIUS],
            "title": {"text": "y north [m]"},
        },
        "xaxis2": {"domain": [0.64, 1.0], "anchor": "y2", "title": {"text": "t [s]"}, "range": [0, t_end]},
        "yaxis2": {"domain": [0.56, 1.0], "anchor": "x2", "title": {"text": "speed [m/s]"}},
        "xaxis3": {"domain": [0.64, 1.0], "anchor": "y3", "title": {"text": "t [s]"}, "matches": "x2"},
        "yaxis3": {
            "domain": [0.0, 0.42],
            "anchor": "x3",
            "title": {"text": "TTC, PET [s]"},
            "range": [0, TTC_SHOWN],
        },
        "legend": {"orientation": "h", "x": 0.0, "y": 1.01, "yanchor": "bottom"},
        "margin": {"t": 110, "b": 110, "l": 60, "r": 20},
        "annotations": [
            {**_corner(), "text": frames[0]["layout"]["annotations"][0]["text"] if frames else ""}
        ],
        "shapes": frames[0]["layout"]["shapes"] if frames else [],
        "updatemenus": [
            {
                "type": "buttons",
                "direction": "left",
                "x": 0.0,
                "y": -0.1,
                "xanchor": "left",
                "yanchor": "top",
                "showactive": False,
                "buttons": [
                    {
                        "label": "play",
                        "method": "animate",
                        "args": [
                            None,
                            {
                                "frame": {"duration": int(1000 * step), "redraw": True},
                                "fromcurrent": True,
                                "transition": {"duration": 0},
                            },
                        ],
                    },
                    {
                        "label": "pause",
                        "method": "animate",
                        "args": [[None], {"frame": {"duration": 0, "redraw": False}, "mode": "immediate"}],
                    },
                ],
            }
        ],
        "sliders": [
            {
                "active": 0,
                "x": 0.12,
                "y": -0.06,
                "len": 0.88,
                "currentvalue": {"visible": False},
                "steps": [
                    {
                        "label": f"{t:.0f} s" if k % label_every == 0 else "",
                        "method": "animate",
                        "args": [
                            [f"{k}"],
                            {
                                "mode": "immediate",
                                "frame": {"duration": 0, "redraw": True},
                                "transition": {"duration": 0},
                            },
                        ],
                    }
                    for k, t in enumerate(frame_times)
                ],
            }
        ],
    }
    if frames:  # the first frame's state is the figure's own
        for trace, state in zip((traces[i] for i in moving), frames[0]["data"], strict=True):
            trace.update(state)
    return {"data": traces, "layout": layout, "frames": frames}


def _corner() -> dict[str, Any]:
    return {
        "xref": "x domain",
        "yref": "y domain",
        "x": 0.01,
        "y": 0.99,
        "xanchor": "left",
        "yanchor": "top",
        "showarrow": False,
        "align": "left",
        "bgcolor": "rgba(255,255,255,0.85)",
        "font": {"size": 12},
    }


def _junction_centre(map_: Map) -> tuple[float, float]:
    pts = [map_.route_points(r.id, [r.entry_s]) for r in map_.routes]
    return float(np.mean([p["x"][0] for p in pts])), float(np.mean([p["y"][0] for p in pts]))


PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>body {{ font-family: sans-serif; margin: 0.5em; }}</style></head>
<body>
<div id="replay" style="width: 100%; height: 94vh;"></div>
<script id="plotly-gz" type="application/octet-stream">{plotly}</script>
<script id="figure" type="application/json">{figure}</script>
<script>
// Plotly comes packed (gzip, base64): unpacked here, so that the file needs no network.
async function unpack(id) {{
  const bytes = Uint8Array.from(atob(document.getElementById(id).textContent), c => c.charCodeAt(0));
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
  return await new Response(stream).text();
}}
// Move to frame k (the slider follows): for scripts and tests.
function replaySeek(k) {{
  const div = document.getElementById("replay");
  Plotly.relayout(div, {{"sliders[0].active": k}});
  return Plotly.animate(div, [String(k)], {{mode: "immediate", frame: {{duration: 0, redraw: true}},
                                           transition: {{duration: 0}}}});
}}
(async () => {{
  const script = document.createElement("script");
  script.text = await unpack("plotly-gz");
  document.head.appendChild(script);
  const figure = JSON.parse(document.getElementById("figure").textContent);
  await Plotly.newPlot("replay", figure.data, figure.layout, {{responsive: true}});
  await Plotly.addFrames("replay", figure.frames);
  document.body.dataset.frames = String(figure.frames.length);
  document.body.dataset.ready = "true";
}})();
</script>
</body></html>
"""


def write_replay(result: SimResult, map_: Map, out: str | Path) -> Path:
    """Writes the replay of `result` on `map_` to `out` (an .html file)."""
    fig = replay_figure(result, map_)
    figure = json.dumps(fig, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    title = html.escape(f"cimkit replay: {result.scenario}, {result.traffic}, {result.planner}")
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(PAGE.format(title=title, plotly=_plotly_js_packed(), figure=figure), encoding="utf-8")
    return path


BROWSERS = ("chromium", "chromium-browser", "google-chrome")
"""Where `browse_replay` looks for a browser (Debian's Chromium first)."""


def find_browser() -> str | None:
    """An installed Chromium, or None."""
    return next((p for p in map(shutil.which, BROWSERS) if p), None)


def browse_replay(
    page: str | Path, screenshot: str | Path, frame: int = 0, browser: str | None = None
) -> dict[str, Any]:
    """Opens a replay in headless Chromium (through Playwright, the `browser` extra) with every
    network request refused, moves to `frame`, and saves a screenshot. Returns what the page
    said (`problems`: console errors and warnings, page errors), its frame count and the
    slider's position."""
    executable = browser or find_browser()
    if executable is None:
        raise CimkitError(f"no Chromium found (looked for {', '.join(BROWSERS)})")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise CimkitError(
            "browsing a replay needs the browser extra: pip install 'cimkit[browser]'"
        ) from None
    problems: list[str] = []
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=executable, args=["--no-sandbox"])
        tab = chromium.new_page(viewport={"width": 1600, "height": 900})
        tab.on(
            "console",
            lambda m: problems.append(f"{m.type}: {m.text}") if m.type in ("error", "warning") else None,
        )
        tab.on("pageerror", lambda e: problems.append(f"page error: {e}"))
        tab.route("**/*", lambda r: r.continue_() if r.request.url.startswith("file:") else r.abort())
        tab.goto(Path(page).resolve().as_uri())
        tab.wait_for_selector("body[data-ready=true]", timeout=60_000)
        tab.evaluate(f"replaySeek({int(frame)})")
        tab.wait_for_timeout(300)
        shown = {
            "frames": int(tab.get_attribute("body", "data-frames") or 0),
            "slider": tab.evaluate("document.getElementById('replay').layout.sliders[0].active"),
        }
        tab.screenshot(path=str(screenshot))
        chromium.close()
    return {"problems": problems, **shown}

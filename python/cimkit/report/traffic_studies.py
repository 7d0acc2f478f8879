"""Studies beyond the paper's grid (docs/studies.md): steady demand, CAV penetration, perception
quality. Each is one or more resumable evaluations (`cimkit.evaluation`) in its folder, read back
into a figure (`<study>.png`) and a table (`<study>.md`); any executor runs them (`--executor ray`
for the larger sizes). Confidence intervals are bootstrapped over the study's units (the seeds
of continuous traffic, the scenarios of the paper's set): 95 %, percentile method.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from cimkit.demand import DEMAND_SEEDS, DEMAND_VOLUMES, PENETRATION_SHARES, PENETRATION_VOLUME, Demand
from cimkit.evaluation import EvalConfig, evaluate
from cimkit.metrics import PET_CRITICAL, median_and_share
from cimkit.perception import PERCEPTION_AXES
from cimkit.report.rows import load_rows
from cimkit.report.studies import figure_page
from cimkit.scenarios import paper_set, penetration
from cimkit.simulation import SimConfig

PLANNERS = ("none", "opt", "rl")
NAMES = {"none": "NC", "opt": "Opt", "rl": "RL"}
COLORS = {"HDV": "tab:gray", "NC": "k", "Opt": "tab:blue", "RL": "tab:orange"}
LOS_F_DELAY = 50.0
"""[s] the HCM's level of service F for two-way stop-controlled approaches: mean control delay
above 50 s. With fewer than `SERVED_SHARE` of the arrivals through, the junction is over capacity."""
SERVED_SHARE = 0.95
BOOTSTRAP = 2000
NO_COLLISION = "No collision in any run."


@dataclass(frozen=True)
class Run:
    """Where and how a study's evaluations run."""

    workers: int | None = None
    executor: str = "local"
    address: str | None = None
    progress: bool = True

    def rows(self, config: EvalConfig, folder: Path) -> list[dict[str, Any]]:
        path = evaluate(config, folder, self.workers, self.executor, self.address, self.progress)
        return load_rows(path)


def bootstrap(values: Sequence[float], seed: int = 0) -> tuple[float, float, float]:
    """Mean and its 95 % confidence interval (percentile bootstrap over the values)."""
    # Sorted: the same values in whatever order the runs finished give the same interval.
    a = np.sort(np.asarray([v for v in values if math.isfinite(v)], dtype=np.float64))
    if a.size == 0:
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, a.size, (BOOTSTRAP, a.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(a.mean()), float(lo), float(hi)


def name(row: dict[str, Any]) -> str:
    return "HDV" if row["traffic"] == "hdv" else NAMES[row["planner"]]


def collision_lines(rows: Iterable[dict[str, Any]], where: str = "") -> list[str]:
    """Every collision, with what reproduces it: the scenario (its seed in its id or the paper's
    set), the traffic mode, the planner, and `where` (the study's setting) before them."""
    out = []
    for r in rows:
        for t, a, b in r.get("collided") or []:
            who = f"{where}{r['scenario']}, {r['traffic']}, {name(r)}"
            out.append(f"- {who}: vehicles {int(a)} and {int(b)} at t = {t:.2f} s")
    return out


def _ci(cell: dict[str, float], key: str) -> str:
    """A cell's mean with its interval: signed for a change, plain for a level."""
    f = "+.2f" if key == "change" else ".1f"
    return f"{cell[key]:{f}} ({cell['lo']:{f}} to {cell['hi']:{f}})"


def standstill_lines(rows: Iterable[dict[str, Any]]) -> list[str]:
    """Every run that ended with all its vehicles standing (`cimkit.demand.STANDSTILL`)."""
    out = [
        f"- {r['scenario']}, {r['traffic']}, {name(r)}: from t = {r['standstill']:.1f} s,"
        f" {r['flow_served'].count(False)} measured vehicles not through"
        for r in rows
        if r.get("standstill") is not None
    ]
    return out or ["No run ended in a standstill."]


def _band(
    ax: Any, x: Sequence[float], stats: Sequence[tuple[float, float, float]], label: str, dashed: bool = False
) -> None:
    """A mean's line with its confidence band, coloured by planner."""
    color = COLORS.get(label.split(" ")[0])
    ls = "--" if dashed or label == "HDV" else "-"
    ax.plot(x, [s[0] for s in stats], "o" + ls, color=color, label=label, ms=4)
    ax.fill_between(x, [s[1] for s in stats], [s[2] for s in stats], color=color, alpha=0.18, lw=0)


# -- steady demand -----------------------------------------------------------------------------


def _mean_delay(row: dict[str, Any]) -> float:
    """A continuous-traffic run's mean delay per measured vehicle [s] (NaN: none measured)."""
    return float(np.mean(row["flow_delay"])) if row["flow_delay"] else math.nan


def _flow(rows: list[dict[str, Any]]) -> dict[str, float]:
    """A (traffic, planner, volume) cell over its seeds."""
    delay = [_mean_delay(r) for r in rows]
    n = sum(len(r["flow_delay"]) for r in rows)
    stopped = sum(sum(r["flow_stopped"]) for r in rows)
    served = sum(sum(r["flow_served"]) for r in rows)
    mean, lo, hi = bootstrap(delay)
    return {
        "delay": mean,
        "lo": lo,
        "hi": hi,
        "throughput": float(np.mean([r["throughput"] for r in rows])),
        "stopped": 100.0 * stopped / max(n, 1),
        "served": served / max(n, 1),
        "critical": 100.0 * sum(r["pet_critical"] for r in rows) / max(n, 1),
        "collisions": float(sum(r["collisions"] for r in rows)),
        "standstills": float(sum(r.get("standstill") is not None for r in rows)),
        "runs": float(len(rows)),
    }


def capacity(volumes: Sequence[float], cells: Sequence[dict[str, float]]) -> str:
    """The highest volume below the first one over capacity (served share or LOS F)."""
    last = None
    for v, c in zip(volumes, cells, strict=True):
        if c["served"] < SERVED_SHARE or c["delay"] > LOS_F_DELAY:
            return f"{last:g}" if last is not None else f"< {v:g}"
        last = v
    return f">= {last:g}"


def demand_study(
    out: str | Path,
    volumes: Sequence[float] = DEMAND_VOLUMES,
    seeds: int = DEMAND_SEEDS,
    traffic: Sequence[str] = ("full", "mixed"),
    planners: Sequence[str] = PLANNERS,
    demand: Demand | None = None,
    sim: SimConfig | None = None,
    run: Run | None = None,
    simulator: str = "cimkit",
) -> Path:
    """Delay, stops, throughput and conflicts per planner against the junction's volume, on
    continuous traffic (`cimkit.demand`), with human traffic beside, in either simulator;
    returns `demand.md`."""
    d, run, demand = Path(out), run or Run(), demand or Demand()
    ids = tuple(demand.scenario_id(v, k) for v in volumes for k in range(seeds))
    config = EvalConfig(
        traffic=("hdv", *traffic),
        planners=tuple(planners),
        scenarios=ids,
        demand=demand,
        sim=sim or SimConfig(),
    )
    rows = run.rows(config, d / "runs")
    volume_of = {demand.scenario_id(v, k): v for v in volumes for k in range(seeds)}
    cells: dict[tuple[str, str], dict[float, list[dict[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r["status"] == "ok":
            cells[r["traffic"], name(r)][volume_of[r["scenario"]]].append(r)
    fig, axes = plt.subplots(2, len(traffic), figsize=(6.5 * len(traffic), 8.4), squeeze=False)
    columns = ["traffic", "planner", "volume [veh/h]", "mean delay [s] (95 % CI)", "stopped [%]"]
    columns += ["throughput [veh/h]", "served [%]", f"in a PET < {PET_CRITICAL:g} s [%]", "collisions"]
    columns += ["runs ending in a standstill"]
    table: list[str] = []
    caps: list[str] = []
    for col, mode in enumerate(traffic):
        top, bottom = axes[0][col], axes[1][col]
        for key in [("hdv", "HDV"), *((mode, NAMES[p]) for p in planners)]:
            stats = [_flow(cells[key][v]) for v in volumes]
            _band(top, volumes, [(s["delay"], s["lo"], s["hi"]) for s in stats], key[1])
            bottom.plot(
                volumes, [s["throughput"] for s in stats], "o-", color=COLORS[key[1]], label=key[1], ms=4
            )
            if key[0] == mode or col == 0:
                caps.append(f"| {key[0]} | {key[1]} | {capacity(volumes, stats)} |")
                for v, s in zip(volumes, stats, strict=True):
                    table.append(
                        f"| {key[0]} | {key[1]} | {v:g} | {_ci(s, 'delay')}"
                        f" | {s['stopped']:.0f} | {s['throughput']:.0f} | {100 * s['served']:.0f}"
                        f" | {s['critical']:.1f} | {s['collisions']:.0f}"
                        f" | {s['standstills']:.0f} of {s['runs']:.0f} |"
                    )
        top.axhline(LOS_F_DELAY, color="tab:red", ls=":", lw=1, label=f"LOS F ({LOS_F_DELAY:g} s)")
        top.set_ylabel("mean delay per vehicle [s]")
        top.set_title(("fully automated" if mode == "full" else f"{mode} traffic") + ", human traffic dashed")
        top.legend(fontsize=8, loc="upper left")
        bottom.plot(volumes, volumes, ":", color="0.6", lw=1, label="demand")
        bottom.set_ylabel("throughput [veh/h]")
        bottom.legend(fontsize=8, loc="upper left")
        for ax in (top, bottom):
            ax.set_xlabel("volume entering the junction [veh/h]")
    fig.suptitle(
        f"steady demand: Poisson arrivals, {demand.duration:g} s after {demand.warmup:g} s warm-up, "
        f"{seeds} seeds per point (bands: 95 % CI over seeds)"
    )
    lines = figure_page(
        fig, d / "demand.png", "Steady demand", "delay and throughput against volume", columns
    )
    lines += [*table, "", "Capacity: the highest volume with at least 95 % of the arrivals served and a mean"]
    lines += [f"delay at most {LOS_F_DELAY:g} s (HCM LOS F).", "", "| traffic | planner | capacity [veh/h] |"]
    lines += ["| --- | --- | --- |", *caps, "", "## Standstills", "", *standstill_lines(rows)]
    lines += ["", "## Collisions", "", *collision_lines(rows), ""]
    md = d / "demand.md"
    md.write_text("\n".join(lines))
    return md


# -- the paper's scenarios, per planner against NC -----------------------------------------------


def _against_nc(rows: list[dict[str, Any]]) -> dict[tuple[str, str], dict[str, float]]:
    """Per (traffic, planner): the mean change of a vehicle's travel time over its evaluation
    segment against NC on the same scenario (95 % CI over scenarios), the share of scenarios with
    a PET under 1 s, collisions. Scenarios with a failed run are left out of their traffic mode."""
    by: dict[str, dict[str, dict[str, dict[str, Any]]]] = defaultdict(lambda: defaultdict(dict))
    failed: dict[str, set[str]] = defaultdict(set)
    for r in rows:
        by[r["traffic"]][r["planner"]][r["scenario"]] = r
        if r["status"] != "ok":
            failed[r["traffic"]].add(r["scenario"])
    out = {}
    for mode, planners in by.items():
        nc = planners.get("none", {})
        for p, runs in planners.items():
            keep = [s for s in runs if s not in failed[mode] and s in nc]
            change = [
                (sum(runs[s]["duration"]) - sum(nc[s]["duration"])) / len(runs[s]["duration"])
                for s in keep
                if runs[s]["duration"] and len(runs[s]["duration"]) == len(nc[s]["duration"])
            ]
            mean, lo, hi = bootstrap(change)
            pets = [runs[s]["pet_min"] for s in keep]
            out[mode, p] = {
                "change": mean,
                "lo": lo,
                "hi": hi,
                "p_pet": median_and_share(pets, PET_CRITICAL, critical_below=True)[1],
                "collisions": float(sum(runs[s]["collisions"] for s in runs)),
                "scenarios": float(len(keep)),
            }
    return out


def _paired_delay(rows: list[dict[str, Any]], mode: str, planner: str) -> dict[str, float]:
    """A planner's mean delay on continuous traffic, and its change against NC on the same
    arrivals (seed by seed: the seeds' demand differs more than the planners do)."""
    runs = {r["scenario"]: r for r in rows if r["traffic"] == mode and r["planner"] == planner}
    nc = {r["scenario"]: r for r in rows if r["traffic"] == mode and r["planner"] == "none"}
    mean = {s: _mean_delay(r) for s, r in runs.items() if r["status"] == "ok" and r["flow_delay"]}
    base = {s: _mean_delay(r) for s, r in nc.items() if r["status"] == "ok" and r["flow_delay"]}
    change, lo, hi = bootstrap([mean[s] - base[s] for s in mean if s in base])
    return {
        "delay": float(np.mean(list(mean.values()))) if mean else math.nan,
        "change": change,
        "lo": lo,
        "hi": hi,
        "collisions": float(sum(r["collisions"] for r in runs.values())),
    }


def penetration_study(
    out: str | Path,
    shares: Sequence[int] = PENETRATION_SHARES,
    planners: Sequence[str] = PLANNERS,
    seeds: int = DEMAND_SEEDS,
    volume: float = PENETRATION_VOLUME,
    scenarios: tuple[str, ...] = (),
    demand: Demand | None = None,
    run: Run | None = None,
) -> Path:
    """Each planner at 0-100 % CAVs, on the paper's scenarios (against NC at the same share) and
    on continuous demand (delay); returns `penetration.md`."""
    d, run, demand = Path(out), run or Run(), demand or Demand()
    modes = tuple(penetration(s) for s in shares)
    paper = run.rows(EvalConfig(traffic=modes, planners=tuple(planners), scenarios=scenarios), d / "paper")
    ids = tuple(demand.scenario_id(volume, k) for k in range(seeds))
    flow = run.rows(
        EvalConfig(traffic=modes, planners=tuple(planners), scenarios=ids, demand=demand), d / "demand"
    )
    against = _against_nc(paper)
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 4.8))
    columns = ["CAVs [%]", "planner", "travel time vs NC [s] (95 % CI)", f"p_PET (< {PET_CRITICAL:g} s) [%]"]
    columns += [f"mean delay at {volume:g} veh/h [s]", "delay vs NC [s] (95 % CI)", "collisions"]
    table = []
    for p in planners:
        label = NAMES[p]
        cells = [against.get((m, p)) for m in modes]
        flows = [_paired_delay(flow, m, p) for m in modes]
        x = [s for s, c in zip(shares, cells, strict=True) if c]
        _band(left, x, [(c["change"], c["lo"], c["hi"]) for c in cells if c], label)
        _band(right, shares, [(f["change"], f["lo"], f["hi"]) for f in flows], label)
        for s, c, f in zip(shares, cells, flows, strict=True):
            if c is None:
                continue
            collisions = c["collisions"] + f["collisions"]
            table.append(
                f"| {s} | {label} | {_ci(c, 'change')} | {c['p_pet']:.1f} | {f['delay']:.1f}"
                f" | {_ci(f, 'change')} | {collisions:.0f} |"
            )
    left.axhline(0.0, color="k", lw=0.6)
    left.set_ylabel("mean travel-time change per vehicle vs NC [s]")
    n = len(scenarios) or len(paper_set())
    left.set_title(f"the paper's {n} scenarios (bands: 95 % CI over scenarios)")
    right.axhline(0.0, color="k", lw=0.6)
    right.set_ylabel("mean delay per vehicle vs NC, same arrivals [s]")
    right.set_title(f"continuous demand, {volume:g} veh/h, {seeds} seeds (bands: 95 % CI over seeds)")
    for ax in (left, right):
        ax.set_xlabel("CAVs [%]")
        ax.legend(fontsize=8)
    fig.suptitle("CAV penetration: each planner from 0 to 100 % CAVs")
    lines = figure_page(fig, d / "penetration.png", "CAV penetration", "penetration curves", columns)
    crashes = collision_lines(paper, "the paper's scenarios: ") + collision_lines(flow, "steady demand: ")
    lines += [*table, "", "## Collisions", "", *(crashes or [NO_COLLISION]), ""]
    md = d / "penetration.md"
    md.write_text("\n".join(lines))
    return md


# -- perception quality --------------------------------------------------------------------------


def perception_study(
    out: str | Path,
    axes: dict[str, tuple[str, tuple[float, ...], str]] | None = None,
    planners: Sequence[str] = ("opt", "rl"),
    traffic: Sequence[str] = ("full", "mixed"),
    scenarios: tuple[str, ...] = (),
    run: Run | None = None,
) -> Path:
    """Each planner with a worse environment model, one axis at a time (`cimkit.perception`),
    against NC on the paper's scenarios; returns `perception.md`."""
    d, run = Path(out), run or Run()
    levels_of: dict[str, tuple[str, tuple[float, ...], str]] = dict(axes or PERCEPTION_AXES)
    base = EvalConfig(traffic=tuple(traffic), planners=("none", *planners), scenarios=scenarios)
    perfect = run.rows(base, d / "perfect")
    nc = [r for r in perfect if r["planner"] == "none"]

    def level(field: str, x: float) -> list[dict[str, Any]]:
        if x == 0:
            return perfect
        config = replace(base, planners=tuple(planners), sim=SimConfig(**{field: x}))  # type: ignore[arg-type]
        return [*nc, *run.rows(config, d / f"{field}-{x:g}")]

    fig, grid = plt.subplots(2, len(levels_of), figsize=(5.2 * len(levels_of), 8), squeeze=False)
    columns = [
        "axis",
        "level",
        "traffic",
        "planner",
        "travel time vs NC [s] (95 % CI)",
        "p_PET [%]",
        "collisions",
    ]
    table, breaks, collisions = [], [], []
    for col, (axis, (field, levels, xlabel)) in enumerate(levels_of.items()):
        results = {x: level(field, x) for x in levels}
        for x, rows in results.items():
            if x != 0:
                collisions += collision_lines([r for r in rows if r["planner"] != "none"], f"{axis} {x:g}: ")
        figures = {x: _against_nc(rows) for x, rows in results.items()}
        for mode in traffic:
            for p in planners:
                cells = [figures[x][mode, p] for x in levels]
                label = f"{NAMES[p]} {mode}"
                stats = [(c["change"], c["lo"], c["hi"]) for c in cells]
                _band(grid[0][col], levels, stats, label, dashed=mode != "full")
                grid[1][col].plot(
                    levels,
                    [c["p_pet"] for c in cells],
                    "o-" if mode == "full" else "s--",
                    color=COLORS[NAMES[p]],
                    label=label,
                    ms=4,
                )
                for x, c in zip(levels, cells, strict=True):
                    table.append(
                        f"| {axis} | {x:g} | {mode} | {NAMES[p]} | {_ci(c, 'change')} | {c['p_pet']:.1f}"
                        f" | {c['collisions']:.0f} |"
                    )
                breaks.append(f"- {axis}, {label}: {_first_break(levels, cells)}")
        grid[0][col].axhline(0.0, color="k", lw=0.6)
        grid[0][col].set_ylabel("travel-time change vs NC [s]")
        grid[1][col].set_ylabel(f"scenarios with a PET < {PET_CRITICAL:g} s [%]")
        for ax in grid[:, col]:
            ax.set_xlabel(xlabel)
            ax.legend(fontsize=7)
    n = len(scenarios) or len(paper_set())
    fig.suptitle(f"perception quality, one axis at a time, on the paper's {n} scenarios (bands: 95 % CI)")
    lines = figure_page(fig, d / "perception.png", "Perception quality", "perception quality", columns)
    lines += [*table, "", "What breaks first (the first level at which it happens):", "", *breaks]
    lines += ["", "## Collisions", "", *(collisions or [NO_COLLISION]), ""]
    md = d / "perception.md"
    md.write_text("\n".join(lines))
    return md


def _first_break(levels: Sequence[float], cells: Sequence[dict[str, float]]) -> str:
    """Where a planner first loses what it had with perfect perception: its gain over NC (the CI
    of its change reaching above 0 where it was below), its criticality (p_PET up by 5 points or
    more), its safety (a collision)."""

    def first(bad: Callable[[dict[str, float]], bool]) -> str:
        return next((f"{x:g}" for x, c in zip(levels, cells, strict=True) if bad(c)), "never")

    lost = first(lambda c: c["hi"] >= 0) if cells[0]["hi"] < 0 else "no gain to lose"
    critical = first(lambda c: c["p_pet"] >= cells[0]["p_pet"] + 5)
    collision = first(lambda c: c["collisions"] > 0)
    return f"gain over NC lost at {lost}; p_PET up by 5 points at {critical}; first collision at {collision}"

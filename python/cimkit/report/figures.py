"""The report's figures and tables: the panels of the paper's figures 5 and 6 and its tables II
and III, ours beside the paper's (PNG figures, Markdown tables), and cimkit's simulator beside
SUMO's.

For fully automated and mixed traffic: (a) crossing order, original (as NC) or deviating, per
planner; (b) maneuver duration relative to NC by road type, over the scenarios where at least
one cooperative planner deviates (all scenarios while no cooperative planner was evaluated);
(c) share of stopped vehicles by road type, with HDV and NC. Criticality over all scenarios.
Scenarios with a failed run in a traffic mode (or in pure HDV traffic) are left out of every
configuration of that mode alike, and counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from cimkit.metrics import DRAC_CRITICAL, PET_CRITICAL, TTC_CRITICAL, median_and_share
from cimkit.plotting import save_figure
from cimkit.report.rows import finite, median, mode_rows, per_vehicle

PAPER_CRITICALITY = {
    # Tables II (fully automated) and III (mixed):
    # m_TTC [s], p_TTC [%], m_DRAC [m/s^2], p_DRAC [%], m_PET [s], p_PET [%]
    "full": {
        "Opt": (5.9, 2.9, 1.7, 12.6, 1.4, 35.1),
        "RL": (4.3, 1.7, 1.0, 2.5, 1.8, 7.3),
        "NC": (4.5, 2.5, 0.6, 1.0, 1.8, 3.8),
    },
    "mixed": {
        "Opt": (3.4, 4.3, 1.3, 12.6, 1.4, 26.7),
        "RL": (3.2, 4.0, 1.3, 5.0, 1.6, 19.6),
        "NC": (3.2, 4.8, 1.3, 8.4, 1.6, 18.5),
    },
}


@dataclass
class Efficiency:
    """The efficiency figures of one traffic mode, as the panels show them."""

    scenarios: list[str]
    """Scenarios with an NC run and no failed run."""
    labels: list[str]
    """Configurations with a crossing order (not HDV), cooperative ones first."""
    coop: list[str]
    deviating: dict[str, set[str]]
    cooperative: set[str]
    """Scenarios where some cooperative planner deviates from NC (all while none was run)."""
    delay: dict[tuple[str, str], list[float]]
    """(configuration, road) -> duration minus NC duration per vehicle over `cooperative` [s]."""
    scenario_delay: dict[str, list[float]]
    """configuration -> the mean of its vehicles' duration minus NC's, per scenario of
    `cooperative` [s]."""
    stopped: dict[tuple[str, str], float]
    """(configuration, road) -> share of stopped vehicles [%]."""


def efficiency_figures(runs: dict[str, dict[str, dict[str, Any]]], excluded: set[str]) -> Efficiency:
    coop = [k for k in runs if k not in ("NC", "HDV")]
    nc = runs.get("NC", {})
    scenarios = sorted(s for s in nc if s not in excluded)
    deviating = {
        k: {s for s in scenarios if s in runs[k] and runs[k][s]["order"] != nc[s]["order"]}
        for k in runs
        if k != "HDV"
    }
    cooperative = set().union(*(deviating[k] for k in coop)) if coop else set(scenarios)
    labels = list(dict.fromkeys(k for k in ("Opt", "RL", *coop, "NC") if k in runs and k != "HDV"))
    delay: dict[tuple[str, str], list[float]] = {}
    scenario_delay: dict[str, list[float]] = {}
    for k in [*coop, "HDV"]:
        if k not in runs:
            continue
        per_scenario: dict[str, list[float]] = {}
        for road in ("major", "minor"):
            rel = []
            for s in sorted(cooperative):
                if s not in runs[k] or s not in nc:
                    continue
                mine, base = per_vehicle(runs[k][s]), per_vehicle(nc[s])
                here = [mine[v][1] - base[v][1] for v in mine if v in base and mine[v][0] == road]
                per_scenario.setdefault(s, []).extend(here)
                rel += here
            delay[k, road] = rel
        scenario_delay[k] = [float(np.mean(d)) for d in per_scenario.values() if d]
    stopped = {}
    for k in (k for k in ("HDV", "NC", *coop) if k in runs):
        for road in ("major", "minor"):
            flags = [
                st
                for s in (cooperative if k != "HDV" or coop else scenarios)
                if s in runs[k]
                for (rd, _, st) in per_vehicle(runs[k][s]).values()
                if rd == road
            ]
            stopped[k, road] = 100.0 * float(np.mean(flags)) if flags else 0.0
    return Efficiency(scenarios, labels, coop, deviating, cooperative, delay, scenario_delay, stopped)


def panels(
    runs: dict[str, dict[str, dict[str, Any]]], excluded: set[str], mode: str, path: Path, where: str = ""
) -> tuple[Path, str]:
    e = efficiency_figures(runs, excluded)
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(16, 4.8))
    # (a) crossing order
    orig = [sum(1 for s in e.scenarios if s in runs[k]) - len(e.deviating[k]) for k in e.labels]
    dev = [len(e.deviating[k]) for k in e.labels]
    a.bar(e.labels, orig, label="original", color="0.7")
    a.bar(e.labels, dev, bottom=orig, label="deviating", color="tab:green")
    a.set_ylabel("scenarios")
    a.set_title("(a) scenario crossing order")
    a.legend()
    # (b) duration relative to NC by road type
    keys = [key for key in e.delay]
    if keys:
        b.boxplot(
            [e.delay[key] or [np.nan] for key in keys], tick_labels=[f"{k}\n{road}" for k, road in keys]
        )
    b.axhline(0.0, color="k", lw=0.8)
    b.set_ylabel("duration - NC duration [s]")
    note = "" if e.coop else " (all scenarios: no cooperative planner yet)"
    b.set_title("(b) maneuver duration relative to NC" + note, fontsize=10)
    # (c) share stopped by road type
    order = list(dict.fromkeys(k for k, _ in e.stopped))
    width = 0.8 / max(len(order), 1)
    for i, k in enumerate(order):
        c.bar(np.arange(2) + i * width, [e.stopped[k, "major"], e.stopped[k, "minor"]], width, label=k)
    c.set_xticks(np.arange(2) + 0.4 - width / 2, ["major road", "minor road"])
    c.set_ylabel("stopped vehicles [%]")
    c.set_title("(c) share of stopped vehicles")
    c.legend()
    title = "fully automated" if mode == "full" else "mixed (50 % CAVs)"
    fig.suptitle(f"{where}{title} traffic: {len(e.scenarios)} scenarios, {len(e.cooperative)} in (b) and (c)")
    out = save_figure(fig, path, dpi=110)
    summary = ", ".join(f"{k} deviates in {len(e.deviating[k])}" for k in e.labels)
    return out, summary


def criticality_figures(rows: list[dict[str, Any]], prefix: str = "") -> list[float]:
    """m_TTC, p_TTC, m_DRAC, p_DRAC, m_PET, p_PET over runs (PET over runs with a shared zone),
    from cimkit's columns or, with `prefix="ssm_"`, from SUMO SSM's."""
    ttc = median_and_share([r[f"{prefix}ttc_min"] for r in rows], TTC_CRITICAL, True)
    drac = median_and_share([r[f"{prefix}drac_max"] for r in rows], DRAC_CRITICAL, False)
    pet = median_and_share(finite(rows, f"{prefix}pet_min"), PET_CRITICAL, True)
    return [*ttc, *drac, *pet]


def criticality_table(runs: dict[str, dict[str, dict[str, Any]]], excluded: set[str], mode: str) -> str:
    lines = [
        "| planner | m_TTC [s] | p_TTC [%] | m_DRAC [m/s²] | p_DRAC [%] | m_PET [s] | p_PET [%] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for k in [k for k in ("Opt", "RL", "NC", "HDV") if k in runs] + [
        k for k in runs if k not in ("Opt", "RL", "NC", "HDV")
    ]:
        ours = criticality_figures([r for s, r in runs[k].items() if s not in excluded])
        paper = PAPER_CRITICALITY[mode].get(k)
        cells = [
            f"{o:.1f}" + (f" ({p:.1f})" if paper else "") for o, p in zip(ours, paper or ours, strict=True)
        ]
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    lines.append("")
    missing = [k for k in ("Opt", "RL") if k not in runs]
    lines.append(
        "Ours, with the paper's value in parentheses. Critical: TTC < 1.5 s, DRAC > 3.4 m/s², PET < 1 s"
        + (f"; not evaluated here: {', '.join(missing)}." if missing else ".")
    )
    return "\n".join(lines)


SSM_DEFINITIONS = (
    (
        "TTC",
        "two-dimensional: the vehicles' boxes extrapolated at constant velocity on straight lines",
        "along the lanes: gap over closing speed when following; at a crossing or merge, only when"
        " both would occupy the conflict point together at their current speeds",
        "differ",
    ),
    (
        "DRAC",
        "the deceleration that avoids a collision if the other vehicle brakes at 3.4 m/s² to a stop",
        "the deceleration that avoids a collision if the other keeps its speed (following: Δv²/2 gap;"
        " crossing: to reach the conflict point after the other has left it)",
        "differ",
    ),
    (
        "PET",
        "time from the first vehicle leaving a shared conflict zone to the second entering it, at"
        " crossings and merges; zones from the vehicle footprint on both routes",
        "the same at crossings only (SSM logs no PET where paths merge); its conflict area from the"
        " lanes' crossing point and the vehicles' widths",
        "same at crossings: compared pair by pair in the last column",
    ),
)
"""(measure, cimkit's definition, SUMO SSM's, whether they are the same)."""


def _both(a: float, b: float, digits: int = 1) -> str:
    return f"{a:.{digits}f} / {b:.{digits}f}"


def side_by_side(rows: list[dict[str, Any]], sumo_rows: list[dict[str, Any]], d: Path) -> list[str]:
    """The comparison of cimkit's simulator with SUMO co-simulation on the same grid."""
    parts = [
        "## cimkit's simulator and SUMO side by side",
        "",
        "The same scenarios, traffic modes and planners; in SUMO, SUMO drives the HDVs (its IDM and"
        " junction model) and cimkit the CAVs (`cimkit.sumo`). Cells read *cimkit / SUMO*; the"
        " metrics of the SUMO column are cimkit's, computed on SUMO's trajectories.",
        "",
        "| simulator | runs | failed | collisions | teleports |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, rs in (("cimkit", rows), ("SUMO", sumo_rows)):
        failed = sum(1 for r in rs if r["status"] != "ok")
        collisions = sum(r.get("collisions") or 0 for r in rs)
        teleports = sum(r.get("teleports") or 0 for r in rs)
        parts.append(f"| {name} | {len(rs)} | {failed} | {collisions} | {teleports} |")
    parts.append("")
    for mode in ("full", "mixed"):
        if mode not in {r["traffic"] for r in rows} or mode not in {r["traffic"] for r in sumo_rows}:
            continue
        (runs, ex), (sruns, sex) = mode_rows(rows, mode), mode_rows(sumo_rows, mode)
        excluded = ex | sex  # left out of both alike
        title = "Fully automated" if mode == "full" else "Mixed"
        parts += [f"### {title} traffic: cimkit / SUMO", ""]
        if "NC" in runs and "NC" in sruns:
            a, _ = panels(runs, excluded, mode, d / f"efficiency-{mode}-cimkit.png", "cimkit: ")
            b, _ = panels(sruns, excluded, mode, d / f"efficiency-{mode}-sumo.png", "SUMO: ")
            parts += [
                "| cimkit | SUMO |",
                "| --- | --- |",
                f"| ![cimkit]({a.name}) | ![SUMO]({b.name}) |",
                "",
            ]
            e, s = efficiency_figures(runs, excluded), efficiency_figures(sruns, excluded)
            parts += [
                "| configuration | deviates from NC [scenarios] | minor-road delay, median [s] |"
                " major-road delay, median [s] | minor road stopped [%] | major road stopped [%] |",
                "| --- | --- | --- | --- | --- | --- |",
            ]
            for k in [k for k in ("Opt", "RL", "NC", "HDV") if k in runs and k in sruns]:
                dev = f"{len(e.deviating[k])} / {len(s.deviating[k])}" if k in e.deviating else "-"
                delay = [
                    _both(median(e.delay[k, road]), median(s.delay[k, road])) if (k, road) in e.delay else "-"
                    for road in ("minor", "major")
                ]
                stops = [_both(e.stopped[k, road], s.stopped[k, road], 0) for road in ("minor", "major")]
                parts.append(f"| {k} | {dev} | {' | '.join(delay)} | {' | '.join(stops)} |")
            parts += [
                "",
                "Delays and stops over the scenarios where a cooperative planner deviates"
                f" ({len(e.cooperative)} / {len(s.cooperative)}); {len(excluded)} scenario(s) with a"
                " failed run in either simulator left out.",
                "",
            ]
        parts += [
            "| configuration | m_TTC [s] | p_TTC [%] | m_DRAC [m/s²] | p_DRAC [%] | m_PET [s] | p_PET [%] |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for k in [k for k in ("Opt", "RL", "NC", "HDV") if k in runs and k in sruns]:
            ours = criticality_figures([r for sc, r in runs[k].items() if sc not in excluded])
            theirs = criticality_figures([r for sc, r in sruns[k].items() if sc not in excluded])
            parts.append(
                f"| {k} | " + " | ".join(_both(a, b) for a, b in zip(ours, theirs, strict=True)) + " |"
            )
        parts += ["", f"#### SUMO SSM and cimkit's metrics on the same SUMO trajectories ({mode})", ""]
        parts += [
            "| configuration | m_TTC [s] | p_TTC [%] | m_DRAC [m/s²] | p_DRAC [%] | m_PET [s] | p_PET [%] |"
            " PET pair by pair at crossings: pairs, median cimkit - SSM [s], correlation |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for k in [k for k in ("Opt", "RL", "NC", "HDV") if k in sruns]:
            ok = [r for sc, r in sruns[k].items() if sc not in excluded]
            ours, ssm = criticality_figures(ok), criticality_figures(ok, "ssm_")
            pairs = np.array([p for r in ok for p in (r.get("crossing_pets") or [])]).reshape(-1, 2)
            agree = (
                f"{len(pairs)}, {np.median(pairs[:, 0] - pairs[:, 1]):+.2f}, {np.corrcoef(pairs.T)[0, 1]:.3f}"
                if len(pairs) > 2
                else f"{len(pairs)}"
            )
            cells = " | ".join(_both(a, b) for a, b in zip(ours, ssm, strict=True))
            parts.append(f"| {k} | {cells} | {agree} |")
        parts.append("")
    parts += [
        "Cells read *cimkit / SSM* in the SSM tables. Definitions:",
        "",
        "| measure | cimkit | SUMO SSM | definitions |",
        "| --- | --- | --- | --- |",
        *(f"| {m} | {ours} | {theirs} | {same} |" for m, ours, theirs, same in SSM_DEFINITIONS),
        "",
    ]
    return parts

"""The evaluation report: the panels of the paper's figures 5 and 6 and its tables II and III,
ours beside the paper's, as Markdown with PNG figures.

For fully automated and mixed traffic: (a) crossing order, original (as NC) or deviating, per
planner; (b) maneuver duration relative to NC by road type, over the scenarios where at least
one cooperative planner deviates (all scenarios while no cooperative planner was evaluated);
(c) share of stopped vehicles by road type, with HDV and NC. Criticality over all scenarios.
Scenarios with a failed run in a traffic mode (or in pure HDV traffic) are left out of every
configuration of that mode alike, and counted.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from cimkit.errors import CimkitError
from cimkit.evaluation import CONFIG, RESULTS
from cimkit.metrics import DRAC_CRITICAL, PET_CRITICAL, TTC_CRITICAL, median_and_share
from cimkit.plotting import save_figure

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
NAMES = {"none": "NC", "opt": "Opt", "rl": "RL"}
REQUIRED = {
    "traffic",
    "planner",
    "scenario",
    "status",
    "order",
    "vehicle",
    "road",
    "duration",
    "stopped",
    "ttc_min",
    "drac_max",
    "pet_min",
}


def load_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a results table (a results.parquet file or the folder holding it)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = Path(path)
    if p.is_dir():
        p = p / RESULTS
    try:
        table = pq.read_table(p)
    except (OSError, pa.ArrowInvalid) as e:
        raise CimkitError(f"{p}: not a readable results table: {e}") from None
    missing = REQUIRED - set(table.column_names)
    if missing:
        raise CimkitError(f"{p}: results table lacks column(s) {', '.join(sorted(missing))}")
    rows: list[dict[str, Any]] = table.to_pylist()
    return rows


def _label(row: dict[str, Any]) -> str:
    return "HDV" if row["traffic"] == "hdv" else NAMES.get(row["planner"], row["planner"])


def _per_vehicle(row: dict[str, Any]) -> dict[int, tuple[str, float, bool]]:
    return {
        v: (road, d, st)
        for v, road, d, st in zip(row["vehicle"], row["road"], row["duration"], row["stopped"], strict=True)
    }


def _mode_rows(
    rows: list[dict[str, Any]], mode: str
) -> tuple[dict[str, dict[str, dict[str, Any]]], set[str]]:
    """Runs of one traffic mode (plus HDV) by configuration label and scenario, and the excluded
    scenarios (a failed run in this mode or in HDV traffic)."""
    runs: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    failed: set[str] = set()
    for r in rows:
        if r["traffic"] not in (mode, "hdv"):
            continue
        if r["status"] != "ok":
            failed.add(r["scenario"])
        runs[_label(r)][r["scenario"]] = r
    return runs, failed


def _panels(
    runs: dict[str, dict[str, dict[str, Any]]], excluded: set[str], mode: str, out: Path
) -> tuple[Path, str]:
    coop = [k for k in runs if k not in ("NC", "HDV")]
    nc = runs.get("NC", {})
    scenarios = sorted(s for s in nc if s not in excluded)
    deviating = {
        k: {s for s in scenarios if s in runs[k] and runs[k][s]["order"] != nc[s]["order"]}
        for k in runs
        if k != "HDV"
    }
    cooperative = set().union(*(deviating[k] for k in coop)) if coop else set(scenarios)
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(16, 4.8))
    # (a) crossing order
    labels = [k for k in ("Opt", "RL", *coop, "NC") if k in runs and k != "HDV"]
    labels = list(dict.fromkeys(labels))
    orig = [sum(1 for s in scenarios if s in runs[k]) - len(deviating[k]) for k in labels]
    dev = [len(deviating[k]) for k in labels]
    a.bar(labels, orig, label="original", color="0.7")
    a.bar(labels, dev, bottom=orig, label="deviating", color="tab:green")
    a.set_ylabel("scenarios")
    a.set_title("(a) scenario crossing order")
    a.legend()
    # (b) duration relative to NC by road type
    data, names = [], []
    for k in [*coop, "HDV"]:
        if k not in runs:
            continue
        for road in ("major", "minor"):
            rel = []
            for s in cooperative:
                if s not in runs[k] or s not in nc:
                    continue
                mine, base = _per_vehicle(runs[k][s]), _per_vehicle(nc[s])
                rel += [mine[v][1] - base[v][1] for v in mine if v in base and mine[v][0] == road]
            data.append(rel or [np.nan])
            names.append(f"{k}\n{road}")
    if data:
        b.boxplot(data, tick_labels=names, showfliers=True)
    b.axhline(0.0, color="k", lw=0.8)
    b.set_ylabel("duration - NC duration [s]")
    note = "" if coop else " (all scenarios: no cooperative planner yet)"
    b.set_title("(b) maneuver duration relative to NC" + note, fontsize=10)
    # (c) share stopped by road type
    order = [k for k in ("HDV", "NC", *coop) if k in runs]
    width = 0.8 / max(len(order), 1)
    for i, k in enumerate(order):
        shares = []
        for road in ("major", "minor"):
            flags = [
                st
                for s in (cooperative if k != "HDV" or coop else scenarios)
                if s in runs[k]
                for (rd, _, st) in _per_vehicle(runs[k][s]).values()
                if rd == road
            ]
            shares.append(100.0 * float(np.mean(flags)) if flags else 0.0)
        c.bar(np.arange(2) + i * width, shares, width, label=k)
    c.set_xticks(np.arange(2) + 0.4 - width / 2, ["major road", "minor road"])
    c.set_ylabel("stopped vehicles [%]")
    c.set_title("(c) share of stopped vehicles")
    c.legend()
    title = "fully automated" if mode == "full" else "mixed (50 % CAVs)"
    fig.suptitle(f"{title} traffic: {len(scenarios)} scenarios, {len(cooperative)} in (b) and (c)")
    path = save_figure(fig, out / f"efficiency-{mode}.png", dpi=110)
    summary = ", ".join(f"{k} deviates in {len(deviating[k])}" for k in labels)
    return path, summary


def _criticality_table(runs: dict[str, dict[str, dict[str, Any]]], excluded: set[str], mode: str) -> str:
    lines = [
        "| planner | m_TTC [s] | p_TTC [%] | m_DRAC [m/s²] | p_DRAC [%] | m_PET [s] | p_PET [%] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for k in [k for k in ("Opt", "RL", "NC", "HDV") if k in runs] + [
        k for k in runs if k not in ("Opt", "RL", "NC", "HDV")
    ]:
        ok = [r for s, r in runs[k].items() if s not in excluded]
        ttc = median_and_share([r["ttc_min"] for r in ok], TTC_CRITICAL, True)
        drac = median_and_share([r["drac_max"] for r in ok], DRAC_CRITICAL, False)
        pet = median_and_share(
            [r["pet_min"] for r in ok if r["pet_min"] is not None and np.isfinite(r["pet_min"])],
            PET_CRITICAL,
            True,
        )
        ours = [*ttc, *drac, *pet]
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


def report(results: str | Path, out: str | Path | None = None) -> Path:
    """Writes report.md and its figures next to the results (or into `out`)."""
    src = Path(results)
    rows = load_rows(src)
    folder = src if src.is_dir() else src.parent
    d = Path(out) if out else folder
    d.mkdir(parents=True, exist_ok=True)
    config = (folder / CONFIG).read_text() if (folder / CONFIG).exists() else "{}"
    parts = [
        "# cimkit evaluation report",
        "",
        f"{len(rows)} runs from `{src}`. Configuration:",
        "",
        "```json",
        config.strip(),
        "```",
        "",
    ]
    for mode in ("full", "mixed"):
        runs, excluded = _mode_rows(rows, mode)
        if mode not in {r["traffic"] for r in rows}:
            continue
        failed = sorted(excluded)
        parts += [f"## {'Fully automated' if mode == 'full' else 'Mixed'} traffic", ""]
        parts.append(
            f"Left out in every configuration: {len(failed)} scenario(s) with a failed run"
            + (f" ({', '.join(failed[:10])}{'...' if len(failed) > 10 else ''})" if failed else "")
            + "."
        )
        parts.append("")
        if "NC" in runs:
            fig, summary = _panels(runs, excluded, mode, d)
            parts += [f"![efficiency, {mode}]({fig.name})", "", f"Crossing order against NC: {summary}.", ""]
        parts += [
            f"### Criticality ({'table II' if mode == 'full' else 'table III'})",
            "",
            _criticality_table(runs, excluded, mode),
            "",
        ]
    path = d / "report.md"
    path.write_text("\n".join(parts))
    return path

"""How much the results depend on where the scenarios start their vehicles (`cimkit study
starts`). The paper's 480 scenarios are "populated starting with the positions closest to the
intersection" and "there are no gaps", but the slots' positions are only a picture (figure 3);
cimkit's 65 m to the first slot and 15 m between slots are an assumption. The study moves the
first slot by -10 to +10 m at the default spacing, and the spacing from 15 to 30 m (every
spacing leaves main-road gaps under the 5 s a CAV needs at 8 m/s, so "there are no gaps" holds)
at the default first slot, each one resumable evaluation of NC, `opt` and `rl` fully automated
and mixed, and plots the deviation share and the minor-road gain against them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from cimkit.evaluation import EvalConfig, evaluate
from cimkit.report.figures import efficiency_figures
from cimkit.report.rows import load_rows, mode_rows
from cimkit.report.studies import figure_page
from cimkit.scenarios import SlotLayout

FIRST_SLOTS = (55.0, 60.0, 65.0, 70.0, 75.0)
"""[m] before the entry: the default 65 m -10 to +10 m."""
SPACINGS = (15.0, 20.0, 25.0, 30.0)
"""[m] between slots: 30 m at 8 m/s is 3.75 s, under the 5 s gap a CAV needs."""
PLANNERS = ("Opt", "RL")


@dataclass(frozen=True)
class Point:
    """One layout's figures: per (traffic, planner) the deviation share [%] and the minor-road
    vehicles' median duration change against NC over the cooperative scenarios [s]."""

    layout: SlotLayout
    deviating: dict[tuple[str, str], float]
    minor_delay: dict[tuple[str, str], float]


def _point(layout: SlotLayout, rows: list[dict[str, Any]]) -> Point:
    deviating, minor = {}, {}
    for mode in ("full", "mixed"):
        runs, excluded = mode_rows(rows, mode)
        e = efficiency_figures(runs, excluded)
        for k in PLANNERS:
            deviating[mode, k] = 100.0 * len(e.deviating.get(k, ())) / max(len(e.scenarios), 1)
            d = e.delay.get((k, "minor"), [])
            minor[mode, k] = float(np.median(d)) if d else float("nan")
    return Point(layout, deviating, minor)


def layouts(first_slots: tuple[float, ...], spacings: tuple[float, ...]) -> list[SlotLayout]:
    """The sweep: each first slot at the default spacing, each spacing at the default first
    slot (the default once)."""
    d = SlotLayout()
    out = [SlotLayout(first_slot=f, slot_spacing=d.slot_spacing) for f in first_slots]
    out += [SlotLayout(first_slot=d.first_slot, slot_spacing=s) for s in spacings]
    return list(dict.fromkeys(out))


def starts_sweep(
    out: str | Path,
    first_slots: tuple[float, ...] = FIRST_SLOTS,
    spacings: tuple[float, ...] = SPACINGS,
    workers: int | None = None,
    progress: bool = True,
    scenarios: tuple[str, ...] = (),
) -> Path:
    """Runs NC, `opt` and `rl` for each layout into `out/first-<f>-spacing-<s>/` (on
    `scenarios`, default the paper's 480), then writes `out/starts.png` and `out/starts.md`;
    returns the Markdown file."""
    d = Path(out)
    points = []
    for layout in layouts(first_slots, spacings):
        cfg = EvalConfig(
            traffic=("full", "mixed"), planners=("none", "opt", "rl"), scenarios=scenarios, starts=layout
        )
        folder = d / f"first-{layout.first_slot:g}-spacing-{layout.slot_spacing:g}"
        points.append(_point(layout, load_rows(evaluate(cfg, folder, workers=workers, progress=progress))))
    default = SlotLayout()
    sweeps = (
        (
            "first_slot",
            "first slot [m before the entry]",
            [p for p in points if p.layout.slot_spacing == default.slot_spacing],
        ),
        (
            "slot_spacing",
            "spacing between slots [m]",
            [p for p in points if p.layout.first_slot == default.first_slot],
        ),
    )
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), sharex="col")
    for col, (attr, label, pts) in enumerate(sweeps):
        x = [getattr(p.layout, attr) for p in pts]
        for mode, style in (("full", "-"), ("mixed", "--")):
            for k, marker in (("Opt", "o"), ("RL", "s")):
                tag = f"{k}, {'fully automated' if mode == 'full' else 'mixed'}"
                axes[0, col].plot(x, [p.deviating[mode, k] for p in pts], marker + style, label=tag)
                axes[1, col].plot(x, [p.minor_delay[mode, k] for p in pts], marker + style, label=tag)
        axes[0, col].axvline(getattr(default, attr), color="0.7", lw=1)
        axes[1, col].axvline(getattr(default, attr), color="0.7", lw=1)
        axes[1, col].axhline(0.0, color="k", lw=0.6)
        axes[1, col].set_xlabel(label)
    axes[0, 0].set_ylabel("scenarios deviating from NC [%]")
    axes[1, 0].set_ylabel("minor-road duration vs NC, median [s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(
        "The scenarios' starts: an assumption, and how much the results depend on it (grey: cimkit's)"
    )
    columns = [
        "first slot [m]",
        "spacing [m]",
        "deviates, full: Opt / RL [%]",
        "deviates, mixed: Opt / RL [%]",
    ]
    columns += ["minor-road change, full: Opt / RL [s]", "minor-road change, mixed: Opt / RL [s]"]
    lines = figure_page(fig, d / "starts.png", "The scenarios' starts", "starts", columns)
    for p in sorted(points, key=lambda p: (p.layout.slot_spacing, p.layout.first_slot)):
        cells = [
            " / ".join(f"{table[mode, k]:{fmt}}" for k in PLANNERS)
            for table, fmt in ((p.deviating, ".0f"), (p.minor_delay, "+.1f"))
            for mode in ("full", "mixed")
        ]
        lines.append(f"| {p.layout.first_slot:g} | {p.layout.slot_spacing:g} | " + " | ".join(cells) + " |")
    md = d / "starts.md"
    md.write_text("\n".join(lines) + "\n")
    return md

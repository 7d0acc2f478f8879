"""Studies over the evaluation grid. `margin_sweep`: the optimization-based planner's safety
margin (the time kept between a prioritized CAV leaving a conflict zone and the CAV it goes
before entering it; the paper's planner assumes a PET of 0 s to be safe and names a margin as
future work) against efficiency and criticality, on the paper's 480 scenarios, fully automated
and mixed. Each margin is one resumable evaluation (`cimkit evaluate --opt-margin`) in its own
folder; the figure and the table come from their results.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from cimkit.evaluation import EvalConfig, evaluate
from cimkit.metrics import DRAC_CRITICAL, PET_CRITICAL
from cimkit.plotting import save_figure
from cimkit.report import _mode_rows, criticality_figures, efficiency_figures, load_rows

MARGINS = (0.0, 0.5, 1.0, 1.5, 2.0)
"""[s] the sweep's margins (the issue's)."""


def _figures(rows: list[dict[str, Any]], mode: str) -> dict[str, float]:
    runs, excluded = _mode_rows(rows, mode)
    e = efficiency_figures(runs, excluded)
    opt = [r for s, r in runs["Opt"].items() if s not in excluded]
    _, _, _, p_drac, m_pet, p_pet = criticality_figures(opt)
    nc_pet = criticality_figures([r for s, r in runs["NC"].items() if s not in excluded])[5]
    delay = e.delay.get(("Opt", "minor"), [])
    return {
        "deviating": 100.0 * len(e.deviating["Opt"]) / max(len(e.scenarios), 1),
        "minor_delay": float(np.median(delay)) if delay else float("nan"),
        "minor_stopped": e.stopped["Opt", "minor"],
        "p_pet": p_pet,
        "p_drac": p_drac,
        "m_pet": m_pet,
        "nc_p_pet": nc_pet,
    }


def margin_sweep(
    out: str | Path,
    margins: tuple[float, ...] = MARGINS,
    workers: int | None = None,
    progress: bool = True,
    scenarios: tuple[str, ...] = (),
) -> Path:
    """Runs NC and `opt` at each margin into `out/margin-<m>/` (on `scenarios`, default the
    paper's 480), then writes `out/margin.png` and `out/margin.md`; returns the Markdown file."""
    d = Path(out)
    table: dict[str, list[dict[str, float]]] = {"full": [], "mixed": []}
    for m in margins:
        cfg = EvalConfig(
            traffic=("full", "mixed"), planners=("none", "opt"), scenarios=scenarios, opt_margin=m
        )
        rows = load_rows(evaluate(cfg, d / f"margin-{m:g}", workers=workers, progress=progress))
        for mode in table:
            table[mode].append(_figures(rows, mode))
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.6), sharey=False)
    for ax, mode in zip(axes, ("full", "mixed"), strict=True):
        t = table[mode]
        ax.plot(
            margins,
            [x["minor_delay"] for x in t],
            "o-",
            color="tab:blue",
            label="minor-road delay vs NC, median",
        )
        ax.set_xlabel("safety margin [s]")
        ax.set_ylabel("delay [s]", color="tab:blue")
        ax.axhline(0.0, color="k", lw=0.6)
        right = ax.twinx()
        right.plot(
            margins, [x["p_pet"] for x in t], "s-", color="tab:red", label=f"p_PET (PET < {PET_CRITICAL:g} s)"
        )
        right.plot(
            margins,
            [x["p_drac"] for x in t],
            "^-",
            color="tab:orange",
            label=f"p_DRAC (> {DRAC_CRITICAL:g} m/s²)",
        )
        right.plot(
            margins,
            [x["deviating"] for x in t],
            "d--",
            color="tab:green",
            label="scenarios deviating from NC",
        )
        right.axhline(t[0]["nc_p_pet"], color="tab:red", ls=":", lw=1, label="NC p_PET")
        right.set_ylabel("share [%]")
        ax.set_title("fully automated" if mode == "full" else "mixed (50 % CAVs)")
        if mode == "full":
            lines = ax.get_legend_handles_labels()
            more = right.get_legend_handles_labels()
            ax.legend(lines[0] + more[0], lines[1] + more[1], fontsize=8, loc="center right")
    fig.suptitle(
        "opt: safety margin around conflict zones against efficiency and criticality (480 scenarios)"
    )
    png = save_figure(fig, d / "margin.png", dpi=110)
    lines = [
        "# opt: safety margin sweep",
        "",
        f"![margin sweep]({png.name})",
        "",
        "| traffic | margin [s] | deviates from NC [%] | minor-road delay vs NC, median [s]"
        " | minor road stopped [%] | m_PET [s] | p_PET [%] | p_DRAC [%] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for mode, t in table.items():
        for m, x in zip(margins, t, strict=True):
            lines.append(
                f"| {mode} | {m:g} | {x['deviating']:.1f} | {x['minor_delay']:.1f} | {x['minor_stopped']:.0f}"
                f" | {x['m_pet']:.2f} | {x['p_pet']:.1f} | {x['p_drac']:.1f} |"
            )
    nc = {mode: t[0]["nc_p_pet"] for mode, t in table.items()}
    lines += ["", f"NC p_PET: fully automated {nc['full']:.1f} %, mixed {nc['mixed']:.1f} %.", ""]
    md = d / "margin.md"
    md.write_text("\n".join(lines))
    return md

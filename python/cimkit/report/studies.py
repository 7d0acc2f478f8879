"""Studies over the evaluation grid. `margin_sweep`: the optimization-based planner's safety
margin (the time kept between a prioritized CAV leaving a conflict zone and the CAV it goes
before entering it; the paper's planner assumes a PET of 0 s to be safe and names a margin as
future work) against efficiency and criticality, on the paper's 480 scenarios, fully automated
and mixed. Each margin is one resumable evaluation (`cimkit evaluate --opt-margin`) in its own
folder; the figure and the table come from their results.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from cimkit.edge import EnvironmentModel, Maneuver, Planner
from cimkit.evaluation import EvalConfig, evaluate
from cimkit.metrics import DRAC_CRITICAL, PET_CRITICAL
from cimkit.planners import PlannerOptions
from cimkit.plotting import save_figure
from cimkit.report.figures import criticality_figures, efficiency_figures
from cimkit.report.rows import load_rows, median, mode_rows
from cimkit.simulation import SimConfig

MARGINS = (0.0, 0.5, 1.0, 1.5, 2.0)
"""[s] the sweep's margins (the issue's)."""


def _figures(rows: list[dict[str, Any]], mode: str) -> dict[str, float]:
    runs, excluded = mode_rows(rows, mode)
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


def figure_page(fig: Any, png: Path, heading: str, alt: str, columns: list[str]) -> list[str]:
    """Saves a study's figure and starts its Markdown page: the heading, the figure, the head of
    its table."""
    saved = save_figure(fig, png, dpi=110)
    head = ["| " + " | ".join(columns) + " |", "| " + " | ".join("---" for _ in columns) + " |"]
    return [f"# {heading}", "", f"![{alt}]({saved.name})", "", *head]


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
            traffic=("full", "mixed"),
            planners=("none", "opt"),
            scenarios=scenarios,
            planner_options=PlannerOptions(margin=m),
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
        for key, style, color, label in (
            ("p_pet", "s-", "tab:red", f"p_PET (PET < {PET_CRITICAL:g} s)"),
            ("p_drac", "^-", "tab:orange", f"p_DRAC (> {DRAC_CRITICAL:g} m/s²)"),
            ("deviating", "d--", "tab:green", "scenarios deviating from NC"),
        ):
            right.plot(margins, [x[key] for x in t], style, color=color, label=label)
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
    columns = ["traffic", "margin [s]", "deviates from NC [%]", "minor-road delay vs NC, median [s]"]
    columns += ["minor road stopped [%]", "m_PET [s]", "p_PET [%]", "p_DRAC [%]"]
    lines = figure_page(fig, d / "margin.png", "opt: safety margin sweep", "margin sweep", columns)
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


PILOT_DRIVES = {"baseline": 5, "opt": 12, "rl": 20}
"""The paper's drives of the pilot-site maneuver: 5 by priority rules, 12 with opt, 20 with rl."""
EM_NOISE = (0.3, 0.02, 0.2)
"""Environment-model noise of the study (sd of position [m], heading [rad], speed [m/s]): our
assumption for an infrastructure track; the paper gives none."""
PAPER_PILOT = {"gain": 7.0, "nu_3_loss": 2.0, "speed_coop": 7.5, "speed_baseline": 5.0}
"""Section VI-B: nu_1 and nu_2 gain roughly 7 s, nu_3 rarely loses more than 2 s; mean speed
about 7.5 m/s cooperative, below 5 m/s by priority rules."""
NU = ("nu_1", "nu_2", "nu_3")
ENGAGE = 75.0
"""[m] before the entry where the study's drives start (the nominal pilot site's 65 m plus the
+-5 m of variation plus room for a car length: every start lies before the 60 m segment)."""


class NoisyEnvironment:
    """A planner that sees the environment model with Gaussian noise, as from real tracking."""

    def __init__(self, planner: Planner, noise: tuple[float, float, float], seed: int) -> None:
        self.planner, self.noise = planner, noise
        self.name, self.period, self.latency = planner.name, planner.period, planner.latency
        self.wall_clock = planner.wall_clock
        self._rng = np.random.default_rng(seed)

    def stats(self) -> dict[str, Any]:
        return self.planner.stats()

    def close(self) -> None:
        self.planner.close()

    def plan(self, em: EnvironmentModel) -> list[Maneuver]:

        pos, heading, speed = self.noise
        n = len(em.id)
        noisy = dataclasses.replace(
            em,
            x=em.x + self._rng.normal(0.0, pos, n),
            y=em.y + self._rng.normal(0.0, pos, n),
            heading=em.heading + self._rng.normal(0.0, heading, n),
            speed=np.maximum(em.speed + self._rng.normal(0.0, speed, n), 0.0),
        )
        return self.planner.plan(noisy)


def pilot_site_study(
    out: str | Path,
    drives: dict[str, int] | None = None,
    noise: tuple[float, float, float] = EM_NOISE,
    sim_config: SimConfig | None = None,
    planner_options: PlannerOptions | None = None,
) -> Path:
    """The pilot-site maneuver driven as often as the paper's real drives, each with its own
    start (`scenarios.pilot_site(k)`: timing +-5 m, speed +-1 m/s, engaged `ENGAGE` m before the
    entry so that every start lies before the evaluation segment), the site's 15 ms link and a
    noisy environment model; a run that does not complete is counted and left out. Writes figure
    8 (duration per vehicle relative to the median baseline) and figure 9 (average speed over all
    CAVs) with the paper's values beside, `pilot.md` and the summary `pilot.json` (what the
    report's fidelity table reads). `sim_config`: the runs' CAV behaviour (its `follow_time` and
    `arrival_gap`; its link, by default the site's 15 ms); `planner_options`: what the planners
    take (`PlannerOptions`, the defaults if None). Returns `pilot.json`."""
    import json

    from cimkit.map import Map
    from cimkit.metrics import efficiency
    from cimkit.planners import make_planner
    from cimkit.scenarios import SlotLayout, pilot_site
    from cimkit.simulation import simulate

    sim = sim_config or SimConfig()
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    m = Map.builtin()
    drives = drives or PILOT_DRIVES
    durations: dict[str, dict[str, list[float]]] = {c: {nu: [] for nu in NU} for c in drives}
    speeds: dict[str, list[float]] = {c: [] for c in drives}
    failed = {c: 0 for c in drives}
    layout = SlotLayout(first_slot=ENGAGE)
    for config, n in drives.items():
        for k in range(1, n + 1):
            sc = pilot_site(k, layout)
            cooperative = None if config == "baseline" else make_planner(config, m, planner_options)
            planner = None if cooperative is None else NoisyEnvironment(cooperative, noise, seed=k)
            r = simulate(sc, "full", m, planner, sim)
            if r.outcome != "completed":
                failed[config] += 1
                continue
            names = {v: nu for nu, v in sc.meta["nu"].items()}
            for e in efficiency(r, m):
                durations[config][names[e.vehicle]].append(e.duration)
                speeds[config].append(e.avg_speed)

    base = {nu: median(durations["baseline"][nu]) for nu in NU}
    fig, (a, b) = plt.subplots(1, 2, figsize=(14, 4.8), gridspec_kw={"width_ratios": [2, 1]})
    configs = list(drives)
    width = 0.8 / len(configs)
    for i, config in enumerate(configs):
        data = [np.array(durations[config][nu]) - base[nu] for nu in NU]
        pos = np.arange(len(NU)) + (i - (len(configs) - 1) / 2) * width
        box = a.boxplot(data, positions=pos, widths=0.8 * width, patch_artist=True, manage_ticks=False)
        for patch in box["boxes"]:
            patch.set_facecolor(f"C{i}")
        a.plot([], [], "s", color=f"C{i}", label=f"{config} ({drives[config]} runs)")
    a.axhline(0.0, color="k", lw=0.8)
    a.plot([-0.4, 1.4], [-PAPER_PILOT["gain"]] * 2, "k--", lw=1, label="paper: nu_1, nu_2 about -7 s")
    a.plot([1.6, 2.4], [PAPER_PILOT["nu_3_loss"]] * 2, "k:", lw=1, label="paper: nu_3 rarely above +2 s")
    a.set_xticks(range(len(NU)), list(NU))
    a.set_ylabel("duration - median baseline duration [s]")
    a.set_title("(fig. 8) maneuver duration per CAV relative to the median baseline")
    a.legend(fontsize=8)
    b.boxplot([speeds[c] for c in configs], tick_labels=configs)
    b.axhline(PAPER_PILOT["speed_coop"], color="k", ls="--", lw=1, label="paper: cooperative about 7.5 m/s")
    b.axhline(PAPER_PILOT["speed_baseline"], color="k", ls=":", lw=1, label="paper: baseline below 5 m/s")
    b.set_ylabel("average speed over the segment [m/s]")
    b.set_title("(fig. 9) average speed over all CAVs")
    b.legend(fontsize=8)
    fig.suptitle(
        f"pilot-site maneuver in simulation: varied starts, 15 ms link, environment-model noise "
        f"(sd {noise[0]:g} m, {noise[1]:g} rad, {noise[2]:g} m/s), CAV follow time "
        f"{sim.follow_time:g} s, arrival gap {sim.arrival_gap:g} s"
    )
    png = save_figure(fig, d / "pilot-site.png", dpi=110)
    summary: dict[str, Any] = {
        "drives": drives,
        "failed": failed,
        "noise": list(noise),
        "follow_time": sim.follow_time,
        "arrival_gap": sim.arrival_gap,
        "baseline_median": base,
        "median_gain": {
            c: {nu: base[nu] - median(durations[c][nu]) for nu in NU} for c in configs if c != "baseline"
        },
        "mean_speed": {c: float(np.mean(speeds[c])) if speeds[c] else float("nan") for c in configs},
    }
    (d / "pilot.json").write_text(json.dumps(summary, indent=2))
    lines = [
        "# The pilot-site maneuver, as the paper drove it (section VI-B)",
        "",
        f"![figures 8 and 9]({png.name})",
        "",
        "| | nu_1 gain [s] | nu_2 gain [s] | nu_3 gain [s] | mean speed [m/s] |",
        "| --- | --- | --- | --- | --- |",
        *(
            f"| {c} | {g['nu_1']:.1f} | {g['nu_2']:.1f} | {g['nu_3']:.1f} | {summary['mean_speed'][c]:.1f} |"
            for c, g in summary["median_gain"].items()
        ),
        f"| baseline | 0 | 0 | 0 | {summary['mean_speed']['baseline']:.1f} |",
        "| paper | about 7 | about 7 | rarely below -2 | about 7.5 (baseline below 5) |",
        "",
        "Gain: median baseline duration minus the configuration's median duration (positive: faster)."
        f" Runs that did not complete, left out: {', '.join(f'{c} {n}' for c, n in failed.items())}.",
        "",
    ]
    (d / "pilot.md").write_text("\n".join(lines))
    return d / "pilot.json"

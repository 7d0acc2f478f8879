"""The paper's claims of sections V (simulation) and VI (pilot site), each with its number,
cimkit's number from a results table, and whether it holds: the report's fidelity table.

A claim's test is written next to its sentence. Where the paper gives words, not a number
("the vast majority"), the test is the reading the issue tracker agreed on (>= 75 %); where it
gives a table, the paper's value is shown and the test is the qualitative one the paper draws
(the paper: "there is no claim about the absolute numbers"), plus NC's p_TTC and p_PET within 5
points, as the simulation should reproduce its baseline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cimkit.report.figures import PAPER_CRITICALITY, Efficiency, criticality_figures, efficiency_figures
from cimkit.report.rows import median, mode_rows

# Indices into criticality_figures(...): m_TTC, p_TTC, m_DRAC, p_DRAC, m_PET, p_PET.
P_TTC, P_DRAC, P_PET = 1, 3, 5


@dataclass(frozen=True)
class Claim:
    section: str
    says: str
    """The paper's words."""
    paper: str
    ours: str
    holds: bool | None
    """None: not measured here (a planner or a study missing)."""


def _pct(x: float) -> str:
    return f"{x:.0f} %"


def _mode_claims(rows: list[dict[str, Any]], mode: str) -> list[Claim]:
    runs, excluded = mode_rows(rows, mode)
    if "NC" not in runs:
        return []
    e: Efficiency = efficiency_figures(runs, excluded)
    coop = [k for k in ("Opt", "RL") if k in runs]
    n = max(len(e.scenarios), 1)
    crit = {
        k: criticality_figures([r for s, r in runs[k].items() if s not in excluded]) for k in (*coop, "NC")
    }
    sec = "V-A" if mode == "full" else "V-A (mixed)"
    out: list[Claim] = []
    share = {k: 100.0 * len(e.deviating[k]) / n for k in coop}
    both = " / ".join(f"{k} {_pct(share[k])}" for k in coop)
    if mode == "full":
        out.append(
            Claim(
                sec,
                "both planners realize cooperative maneuvers in the vast majority of scenarios",
                ">= 75 %",
                both,
                all(v >= 75.0 for v in share.values()) if coop else None,
            )
        )
    else:
        out.append(
            Claim(
                "VII",
                "in mixed traffic, cooperative maneuvers in about one third of the scenarios",
                "25-40 %",
                both,
                all(25.0 <= v <= 40.0 for v in share.values()) if coop else None,
            )
        )
    minor = {k: e.delay.get((k, "minor"), []) for k in coop}
    benefit = {k: 100.0 * float(np.mean(np.array(v) < 0.0)) if v else float("nan") for k, v in minor.items()}
    if mode == "full":
        out.append(
            Claim(
                sec,
                "almost all vehicles on the subordinate road benefit of a reduced delay",
                "almost all (>= 75 %)",
                " / ".join(f"{k} {_pct(benefit[k])}" for k in coop),
                all(v >= 75.0 for v in benefit.values()) if coop else None,
            )
        )
    medians = {k: median(minor[k]) for k in coop}
    if {"Opt", "RL"} <= set(coop):
        out.append(
            Claim(
                sec,
                "the optimization-based planner provides an additional benefit over the RL-based one"
                + (" (minor road)" if mode == "full" else " (minor road, mixed)"),
                "Opt < RL",
                f"Opt {medians['Opt']:+.1f} s, RL {medians['RL']:+.1f} s",
                medians["Opt"] < medians["RL"],
            )
        )
    # "Overall, the cooperation leads to a reduction in median duration": over the scenarios (each
    # scenario's mean change per vehicle), with the pooled per-vehicle median beside it, which
    # the many vehicles whose duration does not change at all (no maneuver touches them) pin
    # near 0 s.
    pooled = {k: median([*e.delay.get((k, "minor"), []), *e.delay.get((k, "major"), [])]) for k in coop}
    per_scenario = {k: median(e.scenario_delay.get(k, [])) for k in coop}
    out.append(
        Claim(
            sec,
            "the cooperation leads to a reduction in median duration"
            + ("" if mode == "full" else " (mixed: to a lesser extent)"),
            "< 0 s (median over scenarios)",
            " / ".join(f"{k} {per_scenario[k]:+.1f} s" for k in coop)
            + " per scenario; pooled per vehicle "
            + " / ".join(f"{k} {pooled[k]:+.1f} s" for k in coop),
            all(v < 0.0 for v in per_scenario.values()) if coop else None,
        )
    )
    stops = {k: e.stopped[k, "minor"] for k in (*coop, "NC")}
    if mode == "full":
        out.append(
            Claim(
                sec,
                "both planners eliminate most of the stops required on the subordinate road",
                "below half of NC's",
                " / ".join(f"{k} {_pct(e.stopped[k, 'minor'])}" for k in coop)
                + f" (NC {_pct(e.stopped['NC', 'minor'])})",
                all(e.stopped[k, "minor"] < 0.5 * e.stopped["NC", "minor"] for k in coop) if coop else None,
            )
        )
        out.append(
            Claim(
                sec,
                "the share of stopped vehicles on the major road does not increase but even decrease"
                " slightly",
                "<= NC",
                " / ".join(f"{k} {_pct(e.stopped[k, 'major'])}" for k in coop)
                + f" (NC {_pct(e.stopped['NC', 'major'])})",
                all(e.stopped[k, "major"] <= e.stopped["NC", "major"] for k in coop) if coop else None,
            )
        )
        if ("HDV", "minor") in e.stopped:
            out.append(
                Claim(
                    sec,
                    "pure HDV traffic exhibits much more stops; NC only a moderate decrease",
                    "HDV > NC",
                    f"HDV {_pct(e.stopped['HDV', 'minor'])}, NC {_pct(e.stopped['NC', 'minor'])}"
                    " (minor road)",
                    e.stopped["HDV", "minor"] > e.stopped["NC", "minor"],
                )
            )
    else:
        out.append(
            Claim(
                sec,
                "a reduction of stops can be observed",
                "< NC",
                " / ".join(f"{k} {_pct(stops[k])}" for k in coop) + f" (NC {_pct(stops['NC'])}, minor road)",
                all(stops[k] < stops["NC"] for k in coop) if coop else None,
            )
        )
        if {"Opt", "RL"} <= set(coop):
            out.append(
                Claim(
                    sec,
                    "the optimization-based planner clearly outperforms the RL-based planner in terms of"
                    " stops on the subordinate road",
                    "Opt < RL",
                    f"Opt {_pct(stops['Opt'])}, RL {_pct(stops['RL'])}",
                    stops["Opt"] < stops["RL"],
                )
            )
    table = "II" if mode == "full" else "III"
    paper = PAPER_CRITICALITY[mode]
    for idx, name in ((P_DRAC, "p_DRAC"), (P_PET, "p_PET")):
        # "Both planner methods yield a higher share of critical scenarios compared to the
        # baseline", tested as the paper's tables print it: in table III, RL's p_DRAC (5.0 %) is
        # below NC's (8.4 %), so there a planner whose printed share is not above NC's must be
        # near NC's (within 5 points), not above it.
        above = [k for k in coop if paper[k][idx] > paper["NC"][idx]]
        near = [k for k in coop if k not in above]
        test = " and ".join(
            ([f"{'/'.join(above)} > NC"] if above else [])
            + ([f"{'/'.join(near)} within 5 points of NC"] if near else [])
        )
        out.append(
            Claim(
                f"V-B, table {table}",
                f"both planners yield a higher share of critical scenarios than NC ({name})"
                + (f"; as printed: {test}" if near else ""),
                " / ".join(f"{k} {paper[k][idx]:.1f}" for k in (*coop, "NC")) + " %",
                " / ".join(f"{k} {crit[k][idx]:.1f}" for k in (*coop, "NC")) + " %",
                (
                    all(crit[k][idx] > crit["NC"][idx] for k in above)
                    and all(abs(crit[k][idx] - crit["NC"][idx]) <= 5.0 for k in near)
                )
                if coop
                else None,
            )
        )
    if {"Opt", "RL"} <= set(coop):
        closer = all(
            abs(crit["RL"][i] - crit["NC"][i]) <= abs(crit["Opt"][i] - crit["NC"][i]) for i in (P_DRAC, P_PET)
        )
        out.append(
            Claim(
                f"V-B, table {table}",
                "the RL planner's results are closer to the NC baseline (p_DRAC, p_PET)",
                "RL nearer NC than Opt",
                f"RL {crit['RL'][P_DRAC]:.1f} / {crit['RL'][P_PET]:.1f}, Opt "
                f"{crit['Opt'][P_DRAC]:.1f} / {crit['Opt'][P_PET]:.1f}, NC {crit['NC'][P_DRAC]:.1f} / "
                f"{crit['NC'][P_PET]:.1f} %",
                closer,
            )
        )
    for idx, name in ((P_TTC, "p_TTC"), (P_PET, "p_PET")):
        ours, theirs = crit["NC"][idx], paper["NC"][idx]
        out.append(
            Claim(
                f"V-B, table {table}",
                f"NC's {name}",
                f"{theirs:.1f} % (within 5 points)",
                f"{ours:.1f} %",
                abs(ours - theirs) <= 5.0,
            )
        )
    return out


def claims(rows: list[dict[str, Any]], pilot: dict[str, Any] | None = None) -> list[Claim]:
    """Every claim measurable from `rows` (an evaluation's results), and the pilot site's from a
    pilot-site study's summary (`cimkit.studies.pilot_site_study`) when given."""
    out = [*_mode_claims(rows, "full"), *_mode_claims(rows, "mixed")]
    if pilot is None:
        out.append(
            Claim(
                "VI-B",
                "pilot site: nu_1 and nu_2 gain about 7 s each",
                "~7 s",
                "no pilot-site study given",
                None,
            )
        )
        return out
    gain = pilot["median_gain"]
    out += [
        Claim(
            "VI-B",
            "pilot site: nu_1 and nu_2 gain roughly 7 s each (median vs baseline)",
            "~7 s (>= 5 s)",
            ", ".join(f"{p} nu_1 {gain[p]['nu_1']:.1f} s, nu_2 {gain[p]['nu_2']:.1f} s" for p in gain),
            all(gain[p]["nu_1"] >= 5.0 and gain[p]["nu_2"] >= 5.0 for p in gain),
        ),
        Claim(
            "VI-B",
            "nu_3 rarely loses more than 2 s",
            "<= 2 s (median <= 2.5 s)",
            ", ".join(f"{p} {-gain[p]['nu_3']:.1f} s" for p in gain),
            all(-gain[p]["nu_3"] <= 2.5 for p in gain),
        ),
        Claim(
            "VI-B",
            "cooperative mean speed around 7.5 m/s; baseline below 5 m/s",
            "7.5 / < 5 m/s",
            ", ".join(f"{p} {v:.1f}" for p, v in pilot["mean_speed"].items()) + " m/s",
            all(v > 7.0 for p, v in pilot["mean_speed"].items() if p != "baseline")
            and pilot["mean_speed"].get("baseline", 0.0) < 5.0,
        ),
    ]
    return out


def fidelity_table(rows: list[dict[str, Any]], pilot: dict[str, Any] | None = None) -> str:
    """The claims as a markdown table, then how many of them hold."""
    mark = {True: "yes", False: "**no**", None: "-"}
    found = claims(rows, pilot)
    lines = [
        "| § | the paper says | paper | cimkit | holds |",
        "| --- | --- | --- | --- | --- |",
        *(f"| {c.section} | {c.says} | {c.paper} | {c.ours} | {mark[c.holds]} |" for c in found),
        "",
        f"{sum(c.holds is True for c in found)} of the {len(found)} rows hold.",
    ]
    return "\n".join(lines)

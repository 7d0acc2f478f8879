"""What each cooperative planner changes against NC, per traffic mode: the figures that
docs/planners.md and docs/rl.md quote, from an evaluation's rows.

    .venv/bin/python studies/planner_summary.py RESULTS

RESULTS: a folder of `cimkit evaluate --traffic full mixed --planner none opt rl` (or of the main
job). Per traffic mode and planner: the scenarios whose crossing order differs from NC's, and
over them the change of the vehicles' durations against NC by road and kind (median, mean),
the share of minor-road vehicles that stop (NC -> planner), the scenario total's change
(median, mean); then the same over all scenarios. Durations are the evaluation segments'
(vehicles that did not cover their segment are left out, as in the report).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path
from typing import Any

from cimkit.report.rows import load_rows


def _fmt(xs: list[float]) -> str:
    return f"{statistics.median(xs):+.1f} / {statistics.fmean(xs):+.1f} s ({len(xs)})" if xs else "-"


def _pct(xs: list[bool]) -> str:
    return f"{100 * sum(xs) / len(xs):.0f} %" if xs else "-"


def summary(
    rows: dict[tuple[str, str, str], dict[str, Any]], traffic: str, planner: str, only_deviating: bool
) -> str:
    scenarios = sorted(s for t, p, s in rows if t == traffic and p == planner)
    deltas: dict[tuple[str, str], list[float]] = {}
    stops: dict[str, list[bool]] = {"none": [], planner: []}
    totals: list[float] = []
    deviating = 0
    for s in scenarios:
        r, nc = rows[(traffic, planner, s)], rows[(traffic, "none", s)]
        deviates = r["order"] != nc["order"]
        deviating += deviates
        if only_deviating and not deviates:
            continue
        base = {v: (d, st) for v, d, st in zip(nc["vehicle"], nc["duration"], nc["stopped"], strict=True)}
        total = 0.0
        vehicles = zip(r["vehicle"], r["duration"], r["stopped"], r["road"], r["kind"], strict=True)
        for v, d, st, road, kind in vehicles:
            d0, st0 = base[v]
            if d is None or d0 is None:
                continue
            deltas.setdefault((road, kind), []).append(d - d0)
            total += d - d0
            if road == "minor":
                stops["none"].append(st0)
                stops[planner].append(st)
        totals.append(total)
    where = f"deviating ({deviating} of {len(scenarios)})" if only_deviating else f"all {len(scenarios)}"
    parts = [f"{road} {kind} {_fmt(x)}" for (road, kind), x in sorted(deltas.items())]
    return (
        f"{traffic:5} {planner:3} {where}: duration change median / mean (vehicles): {'; '.join(parts)};"
        f" minor-road stops NC {_pct(stops['none'])} -> {_pct(stops[planner])};"
        f" scenario total {_fmt(totals)}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path, help="an evaluation's folder or its results.parquet")
    # The report's reading of the rows: a clear error for a folder without a results table.
    rows = {(r["traffic"], r["planner"], r["scenario"]): r for r in load_rows(ap.parse_args().results)}
    for traffic in ("full", "mixed"):
        for planner in ("opt", "rl"):
            if (traffic, planner) in {(t, p) for t, p, _ in rows}:
                for only in (True, False):
                    print(summary(rows, traffic, planner, only))


if __name__ == "__main__":
    main()

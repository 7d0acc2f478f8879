"""Whose minor-road stops make `opt` stop more than `rl` in mixed traffic (issue 15, the paper's
"clearly outperforms ... in terms of stops on the subordinate road"; docs/evaluation.md): from an
evaluation's rows, the mixed scenarios in which either planner deviates from NC's crossing order,
grouped by which one does, with the share of minor-road vehicles that stop, CAVs and HDVs apart.
`--stands` runs again each scenario where opt deviates and lists the minor-road HDVs that stop
with opt and not in NC: how long they stand (below the stop speed, inside the evaluation
segment) and where the stand begins.

    .venv/bin/python studies/mixed_stops.py RESULTS [--stands]

RESULTS: a folder of `cimkit evaluate --traffic mixed --planner none opt rl` (or of the main job).
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from cimkit import Map, simulation
from cimkit import scenarios as S
from cimkit.metrics import STOP_SPEED, on_segment
from cimkit.planners import make_planner


def stands(rows: dict[tuple[str, str, str], dict[str, Any]], ids: list[str]) -> None:
    """The minor-road HDVs that stop with opt and not in NC, run again with opt."""
    m = Map.builtin("ulm-lehr")
    found = []
    for s in ids:
        nc, opt = rows[("mixed", "none", s)], rows[("mixed", "opt", s)]
        if opt["order"] == nc["order"]:
            continue
        stopped_in_nc = dict(zip(nc["vehicle"], nc["stopped"], strict=True))
        vehicles = zip(opt["vehicle"], opt["stopped"], opt["road"], opt["kind"], strict=True)
        new = [
            v
            for v, stopped, road, kind in vehicles
            if road == "minor" and kind == "hdv" and stopped and not stopped_in_nc[v]
        ]
        if not new:
            continue
        r = simulation.simulate(S.by_id(s), "mixed", m, make_planner("opt", m))
        for v in new:
            d, route = r.of(v), m.route(r.route_of(v))
            k = on_segment(d["s"], route) & (d["speed"] < STOP_SPEED)
            seconds = float(np.count_nonzero(k) * simulation.DT)
            found.append((s, v, seconds, float(route.entry_s - d["s"][k][0])))
    for s, v, seconds, at in found:
        print(f"  {s} HDV {v}: stands {seconds:.2f} s from {at:.1f} m before the entry")
    if found:
        median = np.median([f[2] for f in found])
        print(f"{len(found)} minor-road HDVs stop with opt and not in NC, a median {median:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path)
    ap.add_argument("--stands", action="store_true", help="run opt's again: how long and where they stand")
    args = ap.parse_args()
    path = args.results / "results.parquet" if args.results.is_dir() else args.results
    rows = {(r["traffic"], r["planner"], r["scenario"]): r for r in pq.read_table(path).to_pylist()}
    ids = sorted({s for t, _, s in rows if t == "mixed"})
    groups: dict[tuple[bool, bool], list[str]] = collections.defaultdict(list)
    for s in ids:
        nc = rows[("mixed", "none", s)]["order"]
        opt, rl = (rows[("mixed", p, s)]["order"] != nc for p in ("opt", "rl"))
        if opt or rl:
            groups[(opt, rl)].append(s)
    for (opt, rl), scenarios in sorted(groups.items()):
        n = len(scenarios)
        print(f"opt deviates {opt!s:5}, rl deviates {rl!s:5}: {n} scenarios; minor-road vehicles that stop:")
        for planner in ("none", "opt", "rl"):
            by_kind: dict[str, list[bool]] = collections.defaultdict(list)
            for s in scenarios:
                r = rows[("mixed", planner, s)]
                for stopped, road, kind in zip(r["stopped"], r["road"], r["kind"], strict=True):
                    if road == "minor":
                        by_kind[kind].append(stopped)
            parts = [f"{k} {100 * sum(v) / len(v):.0f} % of {len(v)}" for k, v in sorted(by_kind.items())]
            print(f"  {planner:>4}: " + ", ".join(parts))
    if args.stands:
        stands(rows, ids)


if __name__ == "__main__":
    main()

"""Whose minor-road stops make `opt` stop more than `rl` in mixed traffic (issue 15, the paper's
"clearly outperforms ... in terms of stops on the subordinate road"; docs/evaluation.md): from an
evaluation's rows, the mixed scenarios in which either planner deviates from NC's crossing order,
grouped by which one does, with the share of minor-road vehicles that stop, CAVs and HDVs apart.

    .venv/bin/python studies/mixed_stops.py RESULTS

RESULTS: a folder of `cimkit evaluate --traffic mixed --planner none opt rl` (or of the main job).
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

import pyarrow.parquet as pq


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path)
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


if __name__ == "__main__":
    main()

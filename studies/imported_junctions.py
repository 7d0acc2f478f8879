"""Junctions nobody here drew (issue 27; docs/maps.md): unsignalized junctions of the
OpenStreetMap-derived networks the eclipse-sumo wheel ships for its game, each imported with
`cimkit map import`, its conflicts against SUMO's foe matrix, and NC, opt and rl on its whole
generated scenario set (480), fully automated and mixed: collisions and failed runs.

    .venv/bin/python studies/imported_junctions.py [-o /tmp/imported] [--every 1]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from cimkit import scenarios
from cimkit.evaluation import EvalConfig, evaluate
from cimkit.report import load_rows
from cimkit.sumo.install import sumo_home
from cimkit.sumo.network_import import import_network

JUNCTIONS = [
    ("DRT/osm.net.xml", "1560225335"),
    ("bs3d/bs.net.xml", "247378385"),
    ("bs3d/bs.net.xml", "269964106"),
    ("DRT/osm.net.xml", "1560225398"),
    ("DRT/osm.net.xml", "664166211"),
    ("bs3d/bs.net.xml", "34814866"),
    ("A10KW/osm.net.xml", "2840903189"),
]
"""Three-arm and four-arm junctions, priority and right-before-left, of three of the networks
(`sumo/tools/game/` in the installed wheel)."""
PLANNERS = ("none", "opt", "rl")
TRAFFIC = ("full", "mixed")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-o", "--output", type=Path, default=Path("/tmp/imported-junctions"))
    ap.add_argument("--every", type=int, default=1, help="every n-th scenario of each set (default: all 480)")
    args = ap.parse_args()
    game = sumo_home() / "tools" / "game"
    head = "| junction | type | arms | routes | conflicts | only cimkit / only SUMO / right of way |"
    cols = " | ".join(f"{'NC' if p == 'none' else p} {t}" for p in PLANNERS for t in TRAFFIC)
    print(f"{head} {cols} |")
    print("|" + " --- |" * (6 + len(PLANNERS) * len(TRAFFIC)))
    for net, junction in JUNCTIONS:
        started = time.perf_counter()
        m, report = import_network(game / net, junction)
        path = args.output / f"{m.name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        m.save(path)
        ids = tuple(s.id for s in scenarios.paper_set(m)[:: args.every])
        config = EvalConfig(traffic=TRAFFIC, planners=PLANNERS, scenarios=ids, map=str(path))
        rows = load_rows(evaluate(config, args.output / m.name, progress=False))
        cells = []
        for p in PLANNERS:
            for t in TRAFFIC:
                runs = [r for r in rows if r["planner"] == p and r["traffic"] == t]
                collided = sum(1 for r in runs if r["collisions"])
                failed = sum(1 for r in runs if r["status"] != "ok")
                cells.append(f"{collided} / {failed}")
        arms = len({r.from_arm for r in m.routes} | {r.to_arm for r in m.routes})
        diffs = f"{len(report.only_cimkit)} / {len(report.only_sumo)} / {len(report.right_of_way)}"
        print(
            f"| `{net}` {junction} | {report.junction_type} | {arms} | {len(m.route_ids)}"
            f" | {len(m.conflicts)} | {diffs} | {' | '.join(cells)} |",
            flush=True,
        )
        print(f"<!-- {m.name}: {len(ids)} scenarios, {time.perf_counter() - started:.0f} s -->", flush=True)


if __name__ == "__main__":
    main()

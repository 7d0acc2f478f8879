"""Whose minor-road stops make `opt` stop more than `rl` in mixed traffic (issue 15, the paper's
"clearly outperforms ... in terms of stops on the subordinate road"; docs/evaluation.md): from an
evaluation's rows, the mixed scenarios in which either planner deviates from NC's crossing order,
grouped by which one does, with the share of minor-road vehicles that stop, CAVs and HDVs apart.
`--stands` runs again each scenario where opt deviates and lists the minor-road HDVs that stop
with opt and not in NC: how long they stand (below the stop speed, inside the evaluation
segment) and where the stand begins; and whether opt's prediction sees the stop coming: the
scene of the cycle that first chose assignments predicted with and without them
(`_core.predict_scene`, every vehicle on its real route, where the planner assumes an HDV's
most conflicting one), the HDV's lowest predicted speed.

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

from cimkit import Map, _core, simulation
from cimkit import scenarios as S
from cimkit.metrics import STOP_SPEED, on_segment
from cimkit.planners.opt import OptPlanner
from cimkit.simulation import SimResult


def scene_at(r: SimResult, t: float) -> _core.SceneArrays:
    """Every vehicle of a run at its first recorded step at or after t, on its real route."""
    at = [(v, d, int(np.searchsorted(d["t"], t - 1e-9))) for v in r.vehicles for d in [r.of(v)]]
    at = [(v, d, k) for v, d, k in at if k < len(d["t"])]
    column = {f: np.array([d[f][k] for _, d, k in at]) for f in ("route", "s", "speed", "length", "is_cav")}
    return {
        "id": np.array([v for v, _, _ in at], dtype=np.uint32),
        "route": column["route"].astype(np.uint32),
        "s": column["s"],
        "speed": column["speed"],
        "length": column["length"],
        "is_cav": column["is_cav"].astype(bool),
    }


def predicted_low(
    m: Map, scene: _core.SceneArrays, chosen: list[tuple[int, int]], v: int
) -> tuple[float, float]:
    """Vehicle v's lowest predicted speed [m/s] with the chosen assignments (ids) and without."""
    ids = [int(i) for i in scene["id"]]
    index = [(ids.index(a), ids.index(b)) for a, b in chosen]
    with_them, without = (
        float(_core.predict_scene(m._inner, scene, p)["speed"][:, ids.index(v)].min()) for p in (index, [])
    )
    return with_them, without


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
        planner = OptPlanner(m)
        r = simulation.simulate(S.by_id(s), "mixed", m, planner)
        first = next(c for c in planner.cycles if c["chosen"])
        scene = scene_at(r, first["t"])
        for v in new:
            d, route = r.of(v), m.route(r.route_of(v))
            k = on_segment(d["s"], route) & (d["speed"] < STOP_SPEED)
            seconds = float(np.count_nonzero(k) * simulation.DT)
            found.append(
                (
                    s,
                    v,
                    seconds,
                    float(route.entry_s - d["s"][k][0]),
                    predicted_low(m, scene, first["chosen"], v),
                )
            )
    for s, v, seconds, at, (low, low_nc) in found:
        print(
            f"  {s} HDV {v}: stands {seconds:.2f} s from {at:.1f} m before the entry;"
            f" predicted lowest speed {low:.2f} m/s with the assignments, {low_nc:.2f} m/s without"
        )
    foreseen = sum(1 for f in found if f[4][0] < STOP_SPEED)
    print(f"the prediction with the assignments sees {foreseen} of these {len(found)} stops")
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

"""Why the optimization-based planner keeps the NC crossing order where it does (issue 15, the
paper's "vast majority" and "about one third"; docs/evaluation.md): every one of the paper's 480
scenarios with `opt`, fully automated and mixed, next to its NC run; for each scenario where opt
keeps the NC order, what its planning cycles saw, from the judged candidates of every cycle
(and first, in how many NC runs a vehicle that must yield entered a conflict zone before a
prioritized one it conflicts with: the paper's scenarios have "no gaps"):

- no open pair: never two CAVs with a conflict zone ahead of both (nothing to assign);
- every change invalid: no candidate that changes the prediction was valid in any cycle (the
  reasons of the refused ones are counted; a valid candidate whose efficiency before its cost
  equals the empty list's only confirms the static order, see `Predictor::acting`);
- not worth its cost: a change was valid but never beat the empty list by its 1 s cost per
  assignment (with the best gain before the cost);
- sent, order kept: assignments went out, the crossing order stayed NC's (an assignment that
  confirms the static order, or one overtaken by the traffic).

    .venv/bin/python studies/opt_deviation.py [--traffic full mixed] [--workers 2]
"""

from __future__ import annotations

import argparse
import collections
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from cimkit import Map, simulation
from cimkit.metrics import crossing_order, efficiency
from cimkit.planners.opt import OptPlanner
from cimkit.scenarios import paper_set

Judged = list[tuple[list[tuple[int, int]], float, str | None]]
"""One cycle's candidates: assignments, efficiency [s], why it was refused."""


class Recording(OptPlanner):
    """The opt planner, keeping every cycle's judged candidates."""

    def __init__(self, m: Map) -> None:
        super().__init__(m)
        self.judged: list[Judged] = []

    def plan(self, em: Any) -> Any:
        out = super().plan(em)
        self.judged.append(self._core.last_cycle["judged"])
        return out


def classify(judged: list[Judged], sent: bool) -> dict[str, Any]:
    """What the cycles of one run saw (see the module text)."""
    if sent:
        return {"class": "sent, order kept"}
    reasons: collections.Counter[str] = collections.Counter()
    best_gain, any_change = -np.inf, False
    for cycle in judged:
        empty = next((e for p, e, why in cycle if not p and why is None), None)
        for p, e, why in cycle:
            if not p:
                continue
            any_change = True
            if why is not None:
                reasons[why.split(" <")[0].split(" of ")[0].split(" at ")[0]] += 1
            elif empty is not None and e + len(p) != empty:  # a change, not a confirmation
                best_gain = max(best_gain, e + len(p) - empty)  # before the 1 s per assignment
    if not any_change:
        return {"class": "no open pair"}
    if best_gain == -np.inf:
        return {"class": "every change invalid", "reasons": reasons}
    return {"class": "not worth its cost", "gain": best_gain, "reasons": reasons}


def gap_taken(m: Map, r: simulation.SimResult) -> bool:
    """Whether a vehicle that must yield entered a conflict zone before the prioritized vehicle
    it shares it with ("gaps in main road traffic can be used"). By zones, not by the junction
    entry of the crossing order: a left turner waits inside the junction, past its entry."""
    route = {v: r.route_of(v) for v in r.vehicles}
    for c in m.conflicts:
        prioritized = c.routes[0] if c.yielding == c.routes[1] else c.routes[1]
        for a in (v for v in route if route[v] == c.yielding):
            for b in (v for v in route if route[v] == prioritized):
                if r.reached(a, c.zone_on(c.yielding)[0]) < r.reached(b, c.zone_on(prioritized)[0]):
                    return True
    return False


def run(task: tuple[str, str]) -> dict[str, Any]:
    traffic, scenario_id = task
    m = Map.builtin()
    sc = next(s for s in paper_set(m) if s.id == scenario_id)
    nc_run = simulation.simulate(sc, traffic, m)
    nc = crossing_order(efficiency(nc_run, m))
    planner = Recording(m)
    r = simulation.simulate(sc, traffic, m, planner)
    order = crossing_order(efficiency(r, m))
    sent = any(e[2] == "maneuver_received" for e in r.events)
    out = {
        "traffic": traffic,
        "scenario": scenario_id,
        "deviates": order != nc,
        "nc_gap": gap_taken(m, nc_run),
    }
    if order == nc:
        out.update(classify(planner.judged, sent))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--traffic", nargs="+", default=["full", "mixed"])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    ids = [s.id for s in paper_set()]
    tasks = [(t, s) for t in args.traffic for s in ids]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run, tasks, chunksize=8))
    for traffic in args.traffic:
        mine = [r for r in rows if r["traffic"] == traffic]
        kept = [r for r in mine if not r["deviates"]]
        n_dev, gaps = len(mine) - len(kept), sum(r["nc_gap"] for r in mine)
        print(f"{traffic}: in NC a yielding vehicle enters a zone first in {gaps} of {len(mine)}")
        print(f"{traffic}: opt deviates in {n_dev} of {len(mine)}, keeps NC's order in {len(kept)}:")
        for cls, n in collections.Counter(r["class"] for r in kept).most_common():
            group = [r for r in kept if r["class"] == cls]
            reasons: collections.Counter[str] = collections.Counter()
            for r in group:
                reasons.update(r.get("reasons", {}))
            line = f"  {cls}: {n}"
            gains = [r["gain"] for r in group if "gain" in r]
            if gains:
                above = sum(g > 1 for g in gains)
                line += f" (best gain before the cost: median {np.median(gains):.2f} s, {above} above 1 s)"
            if reasons:
                line += "; refused: " + ", ".join(f"{k} {v}" for k, v in reasons.most_common(4))
            print(line)


if __name__ == "__main__":
    main()

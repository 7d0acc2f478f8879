"""Where the major-road stops that `opt` adds in fully automated traffic come from (issue 15,
docs/evaluation.md): every one of the paper's 480 scenarios with `opt` next to its NC run; for
each major-road vehicle that stops on its evaluation segment with `opt` and not in NC, whether
a maneuver told it to let a vehicle go first (a waypoint with a preceding vehicle), from which
road that vehicle came, and where (median position while standing) and how long it stood (over its whole run);
for those told to follow, how long before the entry window's t_min they came to a stand and how
late after it the vehicle they let go first left their zone, and 6 s before the stand where that
vehicle was and when it would leave at its speed then, against t_min and when it did.

    .venv/bin/python studies/major_stops.py [--follow-time 1] [--workers 2]
"""

from __future__ import annotations

import argparse
import collections
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from cimkit import Map, _core, simulation
from cimkit.edge import Recorder
from cimkit.metrics import STOP_SPEED, efficiency
from cimkit.planners.opt import OptPlanner
from cimkit.scenarios import paper_set


def windows(planner: Recorder) -> dict[int, list[tuple[float, int, float]]]:
    """Per CAV, every waypoint with a preceding vehicle as sent: (cycle time, preceding, t_min)."""
    out: dict[int, list[tuple[float, int, float]]] = collections.defaultdict(list)
    for c in planner.cycles:
        for mv in c.maneuvers:
            for w in mv.waypoints:
                if w.preceding is not None:
                    out[mv.vehicle].append((c.em.t, w.preceding, w.t_min))
    return out


LOOKBACK = 6.0
"""[s] before a told-to-follow CAV came to a stand: about when it planned the approach that ended
there (its planner looks 8 s ahead)."""


def zone_end(m: Map, r: simulation.SimResult, v: int, other: int) -> float | None:
    """Where, on v's route, the conflict zone it shares with `other` ends [m] (None: no zone)."""
    c = next((c for c in m.conflicts if set(c.routes) == {r.route_of(v), r.route_of(other)}), None)
    return None if c is None else c.zone_on(r.route_of(v))[1]


def left_zone(m: Map, r: simulation.SimResult, v: int, other: int) -> float:
    """When v left the conflict zone it shares with `other` [s] (infinity: never)."""
    end = zone_end(m, r, v, other)
    return np.inf if end is None else r.reached(v, end)


def run(task: tuple[str, float]) -> list[dict[str, Any]]:
    scenario_id, follow_time = task
    m = Map.builtin()
    sc = next(s for s in paper_set(m) if s.id == scenario_id)
    config = simulation.SimConfig(follow_time=follow_time)
    nc = {e.vehicle: e for e in efficiency(simulation.simulate(sc, "full", m, config=config), m)}
    planner = Recorder(OptPlanner(m))
    r = simulation.simulate(sc, "full", m, planner, config)
    sent_windows = windows(planner)
    road = {e.vehicle: e.road for e in efficiency(r, m)}
    out = []
    for e in efficiency(r, m):
        if e.road != "major" or not e.stopped or nc[e.vehicle].stopped:
            continue
        d = r.of(e.vehicle)
        standing = d["speed"] < STOP_SPEED
        follows = {j for _, j, _ in sent_windows.get(e.vehicle, [])}
        row = {
            "told to follow": bool(follows),
            "after a minor-road vehicle": any(road.get(v) == "minor" for v in follows),
            "stood [s]": float(standing.sum() * _core.SIM_STEP),
            "where [m past the entry]": float(np.median(d["s"][standing])),
        }
        # The last window sent before it came to a stand: how early it stopped, how late the
        # vehicle it lets go first actually left.
        t_stop = float(d["t"][int(np.argmax(standing))])
        sent = [w for w in sent_windows.get(e.vehicle, []) if w[0] <= t_stop]
        if sent:
            _, j, t_min = sent[-1]
            row["stopped before t_min [s]"] = t_min - t_stop
            left = left_zone(m, r, j, e.vehicle)
            row["favoured left after t_min [s]"] = left - t_min
            # LOOKBACK before the stand: where the favoured vehicle was, and when it would leave
            # at its speed then (as the CAV's rules estimate it), against t_min and the truth.
            t0 = t_stop - LOOKBACK
            dj = r.of(j)
            k = int(np.argmin(np.abs(dj["t"] - t0)))
            end = zone_end(m, r, j, e.vehicle)
            assert end is not None, "a maneuver pairs only vehicles that share a zone"
            to_go = end - float(dj["s"][k])
            row["favoured then: to its zone's end [m]"] = to_go
            row["favoured then: speed [m/s]"] = float(dj["speed"][k])
            row["favoured then: leaves at that speed in [s]"] = to_go / max(float(dj["speed"][k]), 0.5)
            row["t_min then in [s]"] = t_min - t0
            row["favoured then: left in [s]"] = left - t0
        out.append(row)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--follow-time", type=float, default=0.0, help="SimConfig.follow_time [s]")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    tasks = [(s.id, args.follow_time) for s in paper_set()]
    with ProcessPoolExecutor(args.workers) as pool:
        stops = [x for rows in pool.map(run, tasks, chunksize=8) for x in rows]
    told = [x for x in stops if x["told to follow"]]
    n, ft = len(stops), args.follow_time
    print(f"fully automated, follow time {ft:g} s: {n} major-road vehicles stop with opt, not in NC")
    print(f"  told by a maneuver to let a vehicle go first: {len(told)}")
    print(f"    of them after a minor-road vehicle: {sum(x['after a minor-road vehicle'] for x in told)}")
    for name, group in (
        ("told to follow", told),
        ("not told", [x for x in stops if not x["told to follow"]]),
    ):
        if group:
            stood = np.median([x["stood [s]"] for x in group])
            where = np.median([x["where [m past the entry]"] for x in group])
            print(f"  {name}: median standstill {stood:.1f} s, {where:.1f} m past the entry")
    timed = [x for x in told if "stopped before t_min [s]" in x]
    early = np.median([x["stopped before t_min [s]"] for x in timed])
    late = [x["favoured left after t_min [s]"] for x in timed]
    print(
        f"  told to follow, against the entry window last sent ({len(timed)}): they come to a stand a"
        f" median {early:.2f} s before its t_min; the vehicle they let go first leaves their zone a"
        f" median {np.median(late):.2f} s after t_min (later in {sum(x > 0 for x in late)})"
    )
    med = {
        k: np.median([x[k] for x in timed]) for k in timed[0] if k.startswith(("favoured then", "t_min then"))
    }
    print(
        f"  {LOOKBACK:g} s before the stand (medians): " + ", ".join(f"{k} {v:.1f}" for k, v in med.items())
    )
    off = [x["favoured then: leaves at that speed in [s]"] - x["favoured then: left in [s]"] for x in timed]
    early_by = sum(o < -1 for o in off)
    print(
        f"    the estimate at that speed off by more than 1 s: {sum(abs(o) > 1 for o in off)}"
        f" (early: {early_by})"
    )


if __name__ == "__main__":
    main()

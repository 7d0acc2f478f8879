"""Why minor-road HDVs stop less in SUMO than in cimkit (docs/sumo.md): on every fourth of the
paper's scenarios in pure HDV traffic, in both simulators, the lowest speed of each minor-road
HDV on its evaluation segment and where it lies, and how often a minor-road HDV went before a
main-road one where their paths meet; then one minor-road HDV alone on the road.

    .venv/bin/python studies/sumo_differences.py
"""

from __future__ import annotations

import numpy as np

from cimkit import Map, scenarios, simulation
from cimkit.metrics import SEGMENT_AFTER, SEGMENT_BEFORE, criticality
from cimkit.scenarios import Scenario, VehicleKind, VehicleSpawn
from cimkit.simulation import SimResult
from cimkit.sumo.cosim import Cosimulation


def lowest_speeds(r: SimResult, m: Map, major: dict[str, bool]) -> list[tuple[float, float]]:
    """(lowest speed [m/s], its arc length [m]) of each minor-road vehicle on its segment."""
    out = []
    for v in r.vehicles:
        route = r.route_of(v)
        if major[route]:
            continue
        d = r.of(v)
        k = (d["s"] > -SEGMENT_BEFORE) & (d["s"] < m.route(route).exit_s + SEGMENT_AFTER)
        j = int(np.argmin(d["speed"][k]))
        out.append((float(d["speed"][k][j]), float(d["s"][k][j])))
    return out


def main() -> None:
    m = Map.builtin()
    cosim = Cosimulation(m)
    major = {
        r.id: r.from_arm in {a["id"] for a in m.info()["arms"] if a["rank"] == "major"} for r in m.routes
    }
    speeds: dict[str, list[tuple[float, float]]] = {"cimkit": [], "SUMO": []}
    minor_first = {"cimkit": 0, "SUMO": 0}
    pairs = {"cimkit": 0, "SUMO": 0}
    for sc in scenarios.paper_set()[::4]:
        for name, r in (("cimkit", simulation.simulate(sc, "hdv", m)), ("SUMO", cosim.run(sc, "hdv").result)):
            speeds[name] += lowest_speeds(r, m, major)
            for a, b, _ in criticality(r, m)["pets"]:
                if major[r.route_of(a)] != major[r.route_of(b)]:
                    pairs[name] += 1
                    minor_first[name] += not major[r.route_of(a)]
    for name, v in speeds.items():
        lows = np.array(v)
        print(
            f"{name:>6}: {len(lows)} minor-road HDVs; lowest speed median {np.median(lows[:, 0]):.2f} m/s,"
            f" below 0.5 m/s {100 * np.mean(lows[:, 0] < 0.5):.0f} %, never below 2 m/s"
            f" {100 * np.mean(lows[:, 0] >= 2):.0f} %, at s = {np.median(lows[:, 1]):.1f} m in the median;"
            f" minor road first in {minor_first[name]} of {pairs[name]} minor/major pairs"
        )
    for route in (r.id for r in m.routes if not major[r.id]):
        alone = Scenario(f"alone-{route}", (VehicleSpawn(0, route, 0, -65.0, 8.0, VehicleKind.HDV),))
        low = {
            name: lowest_speeds(r, m, major)[0][0]
            for name, r in (
                ("cimkit", simulation.simulate(alone, "hdv", m)),
                ("SUMO", cosim.run(alone, "hdv").result),
            )
        }
        print(f"alone on {route}: lowest speed cimkit {low['cimkit']:.2f} m/s, SUMO {low['SUMO']:.2f} m/s")


if __name__ == "__main__":
    main()

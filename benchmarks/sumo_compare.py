"""SUMO side by side: the same Ulm-Lehr junction (built from cimkit's map), the same step of
50 ms, through libsumo on this machine, and cimkit's world (HDVs) on the same load in the same
run; prints steps/s, vehicle-steps/s and cimkit's ratio to SUMO.

Run in the test environment (`scripts/test.sh` installs SUMO 1.28 from PyPI):
`.venv/bin/python benchmarks/sumo_compare.py`. The network is cimkit's own SUMO export
(`cimkit.sumo.network.export_network`, as the co-simulation uses it). Loads: the
8-vehicle start of the paper's scenarios; the 28-vehicle start of `cargo bench --bench
world_step` (ten vehicles on each approach 13 m apart from
65 m out, 28 of them); and flows entering every route every 16 s.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cimkit import Map
from cimkit.sumo.install import libsumo, sumo_binary
from cimkit.sumo.network import SumoNetwork, export_network

if TYPE_CHECKING:
    from cimkit._core import SpawnArrays


def sumo_version() -> str:
    from importlib.metadata import version

    return version("eclipse-sumo")


def write_routes(m: Map, network: SumoNetwork, d: Path, load: str) -> Path:
    info = {r["id"]: r for r in m.info()["routes"]}
    routes = [f'<route id="{r}" edges="{a} {b}"/>' for r, (a, b) in network.edges.items()]
    vtype = (
        '<vType id="car" length="4.8" width="1.85" accel="1.4" decel="1.8" tau="1.3" minGap="2.0"'
        ' carFollowModel="IDM"/>'
    )
    if load in STARTS:
        # Everyone at t = 0 where the load puts it, at 8 m/s; SUMO's insertion checks off (its
        # drivers would not accept the spacing at once, and the load is the same in both).
        body = [
            f'<vehicle id="v{k}" type="car" route="{r}" depart="0" departPos="{s - info[r]["s_min"]:.1f}" '
            f'departSpeed="8" insertionChecks="none"/>'
            for k, (r, s) in enumerate(STARTS[load](m))
        ]
    else:
        body = [
            f'<flow id="f_{r}" type="car" route="{r}" begin="0" end="600" period="{FLOW_PERIOD:g}"'
            ' departSpeed="max"/>'
            for r in network.edges
        ]
    (d / "j.rou.xml").write_text("<routes>\n" + "\n".join([vtype, *routes, *body]) + "\n</routes>\n")
    return d / "j.rou.xml"


def run(net: Path, routes: Path, steps: int) -> tuple[float, float, int]:
    ls = libsumo()
    ls.start(
        [
            sumo_binary("sumo"),
            "-n",
            str(net),
            "-r",
            str(routes),
            "--step-length",
            "0.05",
            "--no-step-log",
            "--no-warnings",
            "--collision.action",
            "none",
        ]
    )
    vehicle_steps, started = 0, time.perf_counter()
    for _ in range(steps):
        ls.simulationStep()
        vehicle_steps += ls.vehicle.getIDCount()
    dt = time.perf_counter() - started
    ls.close()
    return steps / dt, vehicle_steps / dt, round(vehicle_steps / steps)


PICKS = [
    ("N_to_E", 0),
    ("N_to_W", 1),
    ("N_to_E", 2),
    ("E_to_W", 0),
    ("E_to_N", 1),
    ("E_to_W", 2),
    ("W_to_N", 0),
    ("W_to_E", 1),
]
"""The paper's start: (route, slot) of 8 vehicles, slots 65 m and then every 15 m before the entry."""


def paper_start(m: Map) -> list[tuple[str, float]]:
    return [(r, -65.0 - 15.0 * slot) for r, slot in PICKS]


def bench_start(m: Map) -> list[tuple[str, float]]:
    """The world_step bench's 28 vehicles: per arm in map order, its routes taken in turn, 65 m
    out and then every 13 m, ten per arm, the first 28."""
    routes = m.info()["routes"]
    out = []
    for arm in [a["id"] for a in m.info()["arms"]]:
        own = [r["id"] for r in routes if r["from_arm"] == arm]
        out += [(own[k % len(own)], -65.0 - 13.0 * k) for k in range(10)]
    return out[:28]


STARTS = {"8": paper_start, "28": bench_start}
"""Loads that start everyone at t = 0: (route, s) of each vehicle."""
FLOW_PERIOD = 16.0
"""[s] between vehicles of each route's flow (SUMO's `period`)."""


def cimkit_spawns(m: Map, load: str, seconds: float) -> SpawnArrays:
    """The same load for cimkit's world, all HDVs: a start of `STARTS`, or each route's flow
    entering at its start every FLOW_PERIOD seconds at its first speed limit."""
    index = {r: k for k, r in enumerate(m.route_ids)}
    if load in STARTS:
        rows = [(index[r], s, 8.0, 0.0) for r, s in STARTS[load](m)]
    else:
        rows = [
            (index[r.id], r.s_min + 4.0, r.speed_limits[0][2], t)
            for r in m.routes
            for t in np.arange(0.0, seconds, FLOW_PERIOD)
        ]
    return {
        "id": np.arange(len(rows), dtype=np.uint32),
        "route": np.array([x[0] for x in rows], dtype=np.uint32),
        "s": np.array([x[1] for x in rows]),
        "speed": np.array([x[2] for x in rows]),
        "is_cav": np.zeros(len(rows), dtype=bool),
        "t_spawn": np.array([x[3] for x in rows]),
    }


def run_cimkit(m: Map, load: str, steps: int) -> tuple[float, float, int]:
    """cimkit's world on the same load and steps: timed with recording off; the vehicle-steps
    counted from a second, recorded run of the same (deterministic) world."""
    from cimkit import _core

    seconds = steps * _core.SIM_STEP
    spawns = cimkit_spawns(m, load, seconds)
    counted = _core.World(m._inner, spawns, record=True, t_max=1e9)
    counted.run_until(seconds)
    vehicle_steps = len(counted.result()["record"]["t"])
    best = float("inf")
    for _ in range(5):  # the best of five: the machine is shared
        w = _core.World(m._inner, spawns, record=False, t_max=1e9)
        started = time.perf_counter()
        w.run_until(seconds)
        best = min(best, time.perf_counter() - started)
    return steps / best, vehicle_steps / best, round(vehicle_steps / steps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=4000)
    args = ap.parse_args()
    m = Map.builtin()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        network = export_network(m, d)
        for load, steps in (("8", 200), ("28", 200), ("flows", args.steps)):
            rate, vrate, mean = run(network.net, write_routes(m, network, d, load), steps)
            print(
                f"SUMO {sumo_version()} libsumo, load {load:>5}: {steps} steps, "
                f"mean {mean} vehicles: {rate:,.0f} steps/s, {vrate:,.0f} vehicle-steps/s"
            )
            c_rate, c_vrate, c_mean = run_cimkit(m, load, steps)
            print(
                f"cimkit world (HDVs),   load {load:>5}: {steps} steps, mean {c_mean} vehicles: "
                f"{c_rate:,.0f} steps/s, {c_vrate:,.0f} vehicle-steps/s: {c_vrate / vrate:.1f}x SUMO's"
            )


if __name__ == "__main__":
    main()

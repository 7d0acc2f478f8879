"""How long `cimkit map import` takes on real networks, and writing a replay and an MCAP file
(docs/benchmarks.md): the median of `--repeat` runs each.

    .venv/bin/python benchmarks/import_and_replay.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from cimkit import scenarios
from cimkit.demand import Demand, demand_scenario, run_config
from cimkit.map import Map
from cimkit.planners import make_planner
from cimkit.plotting.mcap_file import write_mcap
from cimkit.plotting.replay import write_replay
from cimkit.simulation import SimConfig, simulate
from cimkit.sumo.install import sumo_home
from cimkit.sumo.network_import import import_network


def median_seconds(f: Callable[[], Any], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        f()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    game = sumo_home() / "tools" / "game"
    for net, junction in (("bs3d/bs.net.xml", "247378385"), ("DRT/osm.net.xml", "1560225398")):
        source = game / net
        size = source.stat().st_size / 1e6
        t = median_seconds(partial(import_network, source, junction), args.repeat)
        print(f"map import {net} ({size:.1f} MB) junction {junction}: {t:.2f} s")
    m = Map.builtin()
    result = simulate(scenarios.pilot_site(), "full", m, make_planner("opt", m))
    with tempfile.TemporaryDirectory() as d:
        first = median_seconds(lambda: write_replay(result, m, Path(d) / "r.html"), 1)
        print(f"replay, the first in a process (Plotly packed once): {first:.2f} s")
        t = median_seconds(lambda: write_replay(result, m, Path(d) / "r.html"), args.repeat)
        size = (Path(d) / "r.html").stat().st_size / 1e6
        print(f"replay of the pilot-site run with opt ({result.t_end:.1f} s): {t:.2f} s, {size:.1f} MB")
        t = median_seconds(lambda: write_mcap(result, m, Path(d) / "r.mcap"), args.repeat)
        size = (Path(d) / "r.mcap").stat().st_size / 1e6
        print(f"MCAP of the same run: {t:.2f} s, {size:.2f} MB")
        demand = simulate(
            demand_scenario(m, Demand(), "demand-900-0"), "mixed", m, None, run_config(SimConfig(), Demand())
        )
        t = median_seconds(lambda: write_replay(demand, m, Path(d) / "d.html"), args.repeat)
        size = (Path(d) / "d.html").stat().st_size / 1e6
        print(
            f"replay of demand-900-0, mixed, NC ({demand.t_end:.0f} s, {len(demand.vehicles)} vehicles):"
            f" {t:.2f} s, {size:.1f} MB"
        )


if __name__ == "__main__":
    main()

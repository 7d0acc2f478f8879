"""Round trip through the edge service on one machine: `cimkit serve` (site 1, opt) in another
process on loopback, the pilot-site scenario run lock-step through it 20 times fully automated
and 20 times mixed, once in cimkit's own messages and once in the standard's (`--v2x etsi`:
CAMs and statuses for the CAVs, a CPM for the HDVs); each cycle's wall time at the client
(messages out, planning, maneuvers back) against the service's own planning time.

    .venv/bin/python benchmarks/edge_roundtrip.py
"""

import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cimkit import Map
from cimkit import scenarios as S
from cimkit import simulation as sim
from cimkit.service.remote import RemotePlanner


def main() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    with tempfile.TemporaryDirectory() as d:
        cfg = Path(d) / "site.toml"
        cfg.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n\n[[site]]\nid = 1\nplanner = "opt"\n')
        serve = subprocess.Popen(
            [sys.executable, "-m", "cimkit.cli", "serve", "--config", str(cfg)], stdout=subprocess.PIPE
        )
        try:
            serve.stdout.readline()  # type: ignore[union-attr]
            for v2x in ("cimkit", "etsi"):
                report(v2x, *round_trips(endpoint, v2x))
        finally:
            serve.terminate()
            serve.wait()


def round_trips(endpoint: str, v2x: str) -> tuple[np.ndarray, dict[str, float]]:
    """Each lock-step cycle's round trip [ms] and the service's planning quantiles [s]."""
    m = Map.builtin()
    planner = RemotePlanner(m, endpoint, 1, v2x=v2x)
    times = []
    real_plan = planner.plan

    def timed(em):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        out = real_plan(em)
        times.append(time.perf_counter() - t0)
        return out

    planner.plan = timed  # type: ignore[method-assign]
    for traffic in ("full", "mixed"):
        for _ in range(20):
            sim.simulate(S.pilot_site(), traffic, m, planner=planner)
    stats = planner.stats()
    planner.close()
    return np.array(times) * 1e3, stats


def report(v2x: str, rt: np.ndarray, stats: dict[str, float]) -> None:
    print(
        f"{v2x}: {len(rt)} cycles: round trip p50 {np.median(rt):.2f} ms,"
        f" p99 {np.percentile(rt, 99):.2f} ms; "
        f"the service's planning p50 {stats['planning_p50'] * 1e3:.2f} ms,"
        f" p99 {stats['planning_p99'] * 1e3:.2f} ms; "
        f"p99 round trip minus p99 planning {np.percentile(rt, 99) - stats['planning_p99'] * 1e3:.2f} ms"
    )


if __name__ == "__main__":
    main()

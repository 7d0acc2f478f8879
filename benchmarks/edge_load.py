"""One service process, ten junctions: `cimkit serve` with ten real-time sites on `opt` (5 Hz),
each with eight CAVs on its six routes publishing their status at 10 Hz for `seconds`, over
loopback. Prints each site's cycles against the 5 Hz the period asks for, its planning time,
and the service process's CPU time over the run (from /proc: one core is 100 %).

    .venv/bin/python benchmarks/edge_load.py [seconds]
"""

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cimkit import Map, _core
from cimkit.service.wire import key, session

SITES = 10
ROUTES = [("N_to_E", -60.0), ("N_to_W", -85.0), ("E_to_W", -55.0), ("E_to_N", -80.0)]
ROUTES += [("W_to_E", -50.0), ("W_to_N", -72.0), ("N_to_E", -100.0), ("E_to_N", -100.0)]
"""The opt benchmark's eight CAVs (docs/benchmarks.md): every route, 50 to 100 m out."""


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 20.0
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{sock.getsockname()[1]}"
    m = Map.builtin()
    with tempfile.TemporaryDirectory() as d:
        cfg = Path(d) / "sites.toml"
        sites = "".join(
            f'[[site]]\nid = {k}\nplanner = "opt"\nrealtime = true\n\n' for k in range(1, SITES + 1)
        )
        cfg.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n\n{sites}')
        cmd = [sys.executable, "-m", "cimkit.cli", "serve", "--config", str(cfg)]
        serve = subprocess.Popen(cmd, stdout=subprocess.PIPE)
        try:
            serve.stdout.readline()  # type: ignore[union-attr]
            z = session("peer", connect=(endpoint,))
            time.sleep(0.5)
            cpu0, t0 = cpu_seconds(serve.pid), time.monotonic()
            while time.monotonic() - t0 < seconds:
                now = int(time.time() * 1000)
                for site in range(1, SITES + 1):
                    for k, (route, s) in enumerate(ROUTES):
                        p = m.route_points(route, [s + 10.0 * j for j in range(13)])
                        ahead = list(zip(p["x"][1:].tolist(), p["y"][1:].tolist(), strict=True))
                        user = (k, float(p["x"][0]), float(p["y"][0]), float(p["heading"][0]), 8.0, 4.6, 1.8)
                        z.put(key(site, "status", k), _core.edge_status(site, now, user, True, ahead))
                time.sleep(0.1)
            cpu = cpu_seconds(serve.pid) - cpu0
            elapsed = time.monotonic() - t0
            import json

            stats = [
                json.loads(next(iter(z.get(key(k, "stats"), timeout=5))).ok.payload.to_bytes())
                for k in range(1, SITES + 1)
            ]
            z.close()
        finally:
            serve.terminate()
            serve.wait()
    cycles = [s["cycles"] for s in stats]
    p99 = max(s["planning_p99"] for s in stats) * 1e3
    print(
        f"{SITES} sites x {len(ROUTES)} CAVs, {elapsed:.1f} s: cycles per site {min(cycles)}-{max(cycles)} "
        f"(5 Hz asks {elapsed * 5:.0f}); planning p99 up to {p99:.2f} ms; "
        f"service CPU {cpu:.1f} s = {100 * cpu / elapsed:.0f} % of one core; "
        f"maneuvers sent {sum(s['messages_out'] for s in stats)},"
        f" dropped {sum(sum(s['dropped'].values()) for s in stats)}"
    )


if __name__ == "__main__":
    main()

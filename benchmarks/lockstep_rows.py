"""Lock-step through the edge service against in process, row for row: `cimkit serve` (site 1,
`opt`) in another process on loopback, `cimkit evaluate --planner remote` on the 480 scenarios
fully automated and mixed (960 runs) next to `cimkit evaluate --planner opt` on the same; every
column of every row compared but the run's CPU seconds and the planner's name.

    .venv/bin/python benchmarks/lockstep_rows.py [OUT] [--first N] [--v2x etsi]

Exits 1 when a row differs, printing the first ten that do and their differing columns. With
`--v2x etsi` the simulator sends the standard's messages (CPMs for the HDVs, CAMs and cimkit
statuses for the CAVs), whose resolution is coarser than cimkit's module (a CAM's position
1e-7 deg, its heading 0.1 deg; a CPM's angle 0.1 deg): rows may differ; it exits 1 on a
collision or when fewer than 95 % of the runs keep the in-process crossing order, and says by
how much the differing runs' mean travel time moved.
"""

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from cimkit import scenarios as S

IGNORED = {"seconds", "planner"}


def evaluate(out: Path, planner: str, ids: list[str], *extra: str) -> dict[tuple[str, str], dict[str, Any]]:
    cmd = [sys.executable, "-m", "cimkit.cli", "evaluate", "-o", str(out), "--traffic", "full", "mixed"]
    cmd += ["--planner", planner, *extra] + (["--scenario", *ids] if ids else [])
    started = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    print(f"{planner}: {time.perf_counter() - started:.0f} s", flush=True)
    rows = pq.read_table(out / "results.parquet").to_pylist()
    return {(r["traffic"], r["scenario"]): r for r in rows if r["planner"] == planner}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", nargs="?", default="results/lockstep-rows")
    ap.add_argument("--first", type=int, default=None, help="the paper's first N scenarios only")
    ap.add_argument("--v2x", choices=("cimkit", "etsi"), default="cimkit")
    a = ap.parse_args()
    out = Path(a.out)
    ids = [s.id for s in S.paper_set()][: a.first] if a.first else []
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    out.mkdir(parents=True, exist_ok=True)
    cfg = out / "site.toml"
    cfg.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n\n[[site]]\nid = 1\nplanner = "opt"\n')
    serve = subprocess.Popen(
        [sys.executable, "-m", "cimkit.cli", "serve", "--config", str(cfg)], stdout=subprocess.PIPE
    )
    try:
        serve.stdout.readline()  # type: ignore[union-attr]
        # One worker: two would share the one site.
        remote = evaluate(
            out / f"remote-{a.v2x}", "remote", ids, "--endpoint", endpoint, "--workers", "1", "--v2x", a.v2x
        )
    finally:
        serve.terminate()
        serve.wait()
    local = evaluate(out / "opt", "opt", ids)
    assert local.keys() == remote.keys(), "the same runs"
    differing = {
        k: [c for c in local[k] if c not in IGNORED and repr(local[k][c]) != repr(remote[k][c])]
        for k in local
    }
    differing = {k: d for k, d in differing.items() if d}
    same_order = sum(repr(local[k]["order"]) == repr(remote[k]["order"]) for k in local)
    print(
        f"{len(local) - len(differing)} of {len(local)} rows identical,"
        f" {same_order} with the same crossing order"
    )
    for k, d in sorted(differing.items())[:10]:
        print("  differs:", k, d)
    if a.v2x == "cimkit":
        sys.exit(1 if differing else 0)
    collisions = sum(int(r["collisions"]) for r in remote.values())

    def mean_duration(row: dict[str, Any]) -> float:
        return sum(row["duration"]) / max(len(row["duration"]), 1)

    moved = [abs(mean_duration(remote[k]) - mean_duration(local[k])) for k in differing]
    if moved:
        print(
            f"  the differing runs' mean travel time moved by {sum(moved) / len(moved):.3f} s"
            f" on average, at most {max(moved):.3f} s"
        )
    print(f"  {collisions} collisions through the ETSI messages")
    if collisions or same_order < 0.95 * len(local):
        sys.exit(1)


if __name__ == "__main__":
    main()

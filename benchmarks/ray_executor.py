"""The Ray executor at scale, beside the local one on the same cores (docs/benchmarks.md).

1. A 20,160-run study (the paper's 480 scenarios x 14 CAV shares x NC, opt, rl): the local
   executor (a process per core) and Ray (an actor per core, on a local Ray instance started
   here), one after the other in fresh folders; rows compared (all but the run's wall time), the
   wall times and their ratio, and the driver's memory (resident set, sampled every second) over
   each run.
2. A dry run of the scheduler alone: 1,000,000 tasks through actors that return at once, the
   driver's memory sampled as it goes.

    .venv/bin/python benchmarks/ray_executor.py [--runs-only | --dry-run-only]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from cimkit import evaluation
from cimkit.report.rows import load_rows
from cimkit.scenarios import penetration

SHARES = tuple(range(0, 70, 5))


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


class Memory:
    """The driver's resident set, sampled every `interval` seconds while in the block."""

    def __init__(self, interval: float = 1.0) -> None:
        self.interval, self.samples = interval, list[float]()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self.samples.append(rss_mb())

    def __enter__(self) -> Memory:
        self.samples.append(rss_mb())
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join()
        self.samples.append(rss_mb())

    def line(self) -> str:
        s = np.array(self.samples)
        k = max(len(s) // 10, 1)
        return (
            f"driver RSS {s[0]:.0f} MB at the start, {np.median(s[:k]):.0f} MB median of the first"
            f" tenth, {np.median(s[-k:]):.0f} MB of the last tenth, peak {s.max():.0f} MB ({len(s)} samples)"
        )


def study(workers: int) -> None:
    config = evaluation.EvalConfig(
        traffic=tuple(penetration(s) for s in SHARES), planners=("none", "opt", "rl")
    )
    print(f"{config.n_tasks()} runs, {workers} workers")
    rows: dict[str, Any] = {}
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for executor in ("local", "ray"):
            folder = Path(tmp) / executor
            started = time.perf_counter()
            with Memory() as mem:
                path = evaluation.evaluate(config, folder, workers=workers, executor=executor, progress=False)
            times[executor] = time.perf_counter() - started
            print(
                f"{executor}: {times[executor]:.1f} s,"
                f" {config.n_tasks() / times[executor]:.1f} runs/s; {mem.line()}"
            )
            rows[executor] = {
                (r["traffic"], r["planner"], r["scenario"]): {k: v for k, v in r.items() if k != "seconds"}
                for r in load_rows(path)
            }
            shutil.rmtree(folder)
    same = rows["local"] == rows["ray"]
    print(
        f"rows identical: {same} ({len(rows['ray'])} rows);"
        f" Ray / local wall time {times['ray'] / times['local']:.3f}"
    )


def dry_run(tasks: int, workers: int) -> None:
    import ray

    ray.init(ignore_reinit_error=True, include_dashboard=False, log_to_driver=False)

    @ray.remote(num_cpus=1)
    class Echo:
        def run(self, batch: list[int]) -> list[dict[str, int]]:
            return [{"task": k} for k in batch]

    actors = [Echo.remote() for _ in range(workers)]  # type: ignore[attr-defined]
    started, done = time.perf_counter(), 0
    with Memory(interval=2.0) as mem:
        for _ in evaluation.ray_scheduler(range(tasks), actors):
            done += 1
    dt = time.perf_counter() - started
    print(f"dry run: {done} tasks in {dt:.0f} s ({done / dt:.0f} tasks/s); {mem.line()}")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--runs-only", action="store_true")
    p.add_argument("--dry-run-only", action="store_true")
    p.add_argument("--tasks", type=int, default=1_000_000)
    args = p.parse_args()
    workers = os.cpu_count() or 1
    if not args.dry_run_only:
        study(workers)
    if not args.runs_only:
        dry_run(args.tasks, workers)


if __name__ == "__main__":
    main()

"""Throughput of the driver-model training environment (`cimkit._core.DriverEnv`): vehicle-steps
per second, batched over worlds, with the actions drawn in numpy (no network), on one thread.

    .venv/bin/python benchmarks/driver_env.py
"""

import time

import numpy as np

from cimkit import _core
from cimkit.driver_model.training import training_layouts


def main() -> None:
    layouts = [m._inner for m in training_layouts()]
    rng = np.random.default_rng(0)
    for worlds in (1, 16, 64):
        env = _core.DriverEnv(layouts, worlds, 8, None, 0)
        o = env.observe()
        steps, active = 0, 0
        started = time.perf_counter()
        while time.perf_counter() - started < 3.0:
            o = env.step(o["teacher"] + rng.normal(0, 0.3, len(o["mask"])))
            steps += 1
            active += int(o["mask"].sum())
        dt = time.perf_counter() - started
        print(
            f"{worlds:3d} worlds x 8 slots: {active / dt / 1e6:.2f} M vehicle-steps/s"
            f" ({steps / dt:.0f} calls/s)"
        )


if __name__ == "__main__":
    main()

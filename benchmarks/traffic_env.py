"""Throughput of the RL planner's traffic environment (`cimkit.rl.env.TrafficVecEnv`): vehicle
steps per second (one action step = 0.1 s = two simulator steps, plus the scene graph of every
world), batched over worlds, actions from numpy, one thread; with each human driver model.

    .venv/bin/python benchmarks/traffic_env.py
"""

import time

import numpy as np

from cimkit._core import HUMAN_DRIVERS
from cimkit.rl.env import TrafficVecEnv


def main() -> None:
    for human in HUMAN_DRIVERS:
        print(f"human drivers: {human}")
        measure(human)


def measure(human: str) -> None:
    rng = np.random.default_rng(0)
    for worlds in (1, 8, 32):
        env = TrafficVecEnv(worlds=worlds, seed=0, human_driver=human)
        obs, _ = env.reset()
        steps, vehicles = 0, 0
        started = time.perf_counter()
        while time.perf_counter() - started < 3.0:
            obs, *_ = env.step([rng.uniform(-1, 1.5, len(o["ids"])) for o in obs])
            steps += 1
            vehicles += sum(len(o["ids"]) for o in obs)
        dt = time.perf_counter() - started
        print(
            f"{worlds:3d} worlds: {vehicles / dt / 1e3:.0f} k vehicle-steps/s, {steps * worlds / dt:.0f} "
            f"world-steps/s, {vehicles / max(1, steps * worlds):.1f} vehicles per world"
        )


if __name__ == "__main__":
    main()

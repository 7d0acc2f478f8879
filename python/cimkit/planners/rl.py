"""The RL-based planner in the loop (the paper's sections III-D and III-E): every 2 s the core
starts its built-in rollout from the environment model, the trained policy (a graph neural
network, `cimkit.rl.nets`) drives the CAVs through it step by step while the HDVs follow the
driver model, and the core turns where the trajectories cross the conflict zones into maneuvers.
The rollout stops at the horizon, once every pair of CAVs that can meet is through its conflict,
or at the timeout, whichever comes first."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from cimkit import _core
from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.planners.base import EnvironmentModel, Maneuver

PERIOD = 2.0
"""[s] between planning runs (the paper's)."""
LATENCY = 0.3
"""[s] fixed planning latency: above a full rollout's measured time (docs/rl.md)."""
SHIPPED_POLICY = Path(__file__).resolve().parent.parent / "rl" / "policy.pt"


POLICY_VARIABLE = "CIMKIT_RL_POLICY"
"""Environment variable naming the policy file `--planner rl` uses (CLI, `cimkit evaluate`)."""


def load_actor(path: str | Path | None = None) -> Any:
    """The policy network from a `cimkit train rl` output (`policy.pt`); default: the file named
    by $CIMKIT_RL_POLICY, else the shipped one."""
    try:
        import torch

        from cimkit.rl.nets import make_networks
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise CimkitError(
            "the rl planner needs PyTorch and PyTorch Geometric: pip install 'cimkit[rl]'"
        ) from e
    p = Path(path or os.environ.get(POLICY_VARIABLE) or SHIPPED_POLICY)
    if not p.is_file():
        raise CimkitError(
            f"no trained policy at {p}: train one with `cimkit train rl` and set {POLICY_VARIABLE} to its "
            "policy.pt (or pass policy= to RlPlanner)"
        )
    actor = make_networks()[0]()
    actor.load_state_dict(torch.load(p, weights_only=False)["actor"])
    actor.eval()
    return actor


class RlPlanner:
    name = "rl"

    def __init__(
        self,
        map_: Map,
        policy: str | Path | None = None,
        period: float = PERIOD,
        latency: float = LATENCY,
        horizon: float = 15.0,
        timeout: float = 1.0,
    ) -> None:
        self.period, self.latency, self.horizon, self.timeout = period, latency, horizon, timeout
        self._actor = load_actor(policy)
        import torch

        # A rollout's graphs have a few vertices: PyTorch's intra-op threads only contend, with
        # each other and with parallel runs (2 evaluation workers x 2 threads ran 4 times slower).
        # This sets it for the whole process.
        torch.set_num_threads(1)
        self._core = _core.RlPlanner(map_._inner)
        self.runs: list[dict[str, Any]] = []
        """Per planning run: the time, rollout steps done and seconds taken."""

    def plan(self, em: EnvironmentModel) -> list[Maneuver]:
        import torch

        from cimkit.rl.nets import one_graph

        started = time.perf_counter()
        self._core.begin(em.arrays(), em.t)
        steps = round(self.horizon / 0.1)
        done = 0
        with torch.inference_mode():
            for _ in range(steps):
                g = self._core.graph()
                if self._core.settled() or time.perf_counter() - started > self.timeout:
                    break
                accel = self._actor(one_graph(g)).numpy().astype(np.float64)
                self._core.step(accel)
                done += 1
        out = self._core.finish()
        self.runs.append({"t": em.t, "steps": done, "seconds": time.perf_counter() - started})
        return [Maneuver.from_core(m) for m in out]

"""The RL-based planner in the loop (the paper's sections III-D and III-E): every 2 s the core
starts its built-in rollout from the environment model, the trained policy (the graph network
of `cimkit.rl.nets`, evaluated in the core) drives the CAVs through it while the HDVs follow the
driver model, and the core turns where the trajectories cross the conflict zones into
maneuvers. The rollout stops at the horizon or once every pair of CAVs that can meet is through
its conflict. One call into the core per planning run; PyTorch is not needed."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from cimkit import _core
from cimkit.errors import ModelError
from cimkit.map import Map
from cimkit.planners.base import EnvironmentModel, Maneuver, PlannerBase

PERIOD = _core.RL_PERIOD
"""[s] between planning runs (the paper's 2 s; the core's, which the service's sites run on)."""
LATENCY = _core.RL_LATENCY
"""[s] fixed planning latency: chosen above the PyTorch rollout's time and kept now that a run
takes about 8 ms in the core, so that results stay comparable (docs/rl.md)."""
POLICY_VARIABLE = "CIMKIT_RL_POLICY"
"""Environment variable naming the policy file `--planner rl` uses (CLI, `cimkit evaluate`)."""


def load_policy(path: str | Path | None = None) -> _core.RlPolicy:
    """A `policy.safetensors` from `cimkit train rl`; default: the file named by
    $CIMKIT_RL_POLICY, else the policy shipped in the core."""
    named = path or os.environ.get(POLICY_VARIABLE)
    if not named:
        return _core.RlPolicy.builtin()
    p = Path(named)
    if p.suffix == ".pt":
        raise ModelError(
            f"{p}: a PyTorch checkpoint; the planner reads the policy.safetensors that `cimkit train rl` "
            "writes beside it"
        )
    return _core.RlPolicy.from_file(p)


OVERRIDE_REASONS = ("held", "following", "other")
"""Why the shield capped a CAV's action: held for another vehicle at a zone, keeping behind a
leader or stop point, or neither (`_core.RlPlanner.plan`'s overrides)."""


class RlPlanner(PlannerBase):
    name = "rl"

    def __init__(
        self,
        map_: Map,
        policy: str | Path | None = None,
        period: float = PERIOD,
        latency: float = LATENCY,
        horizon: float = _core.RL_HORIZON,
        model: _core.DriverModel | None = None,
    ) -> None:
        self.period, self.latency, self.horizon = period, latency, horizon
        self._core = _core.RlPlanner(map_._inner, model=model, policy=load_policy(policy))
        self.runs: list[dict[str, Any]] = []
        """Per planning run: the time, rollout steps done, seconds taken, and how often the safety
        shield overrode the policy (`overrides`: the CAVs' actions, those capped while held for
        another vehicle, while following a leader or stop point, for another reason, and the
        acceleration cut off in all [m/s^2])."""

    def plan(self, em: EnvironmentModel) -> list[Maneuver]:
        started = time.perf_counter()
        out, steps, overrides = self._core.plan(em.arrays(), em.t, self.horizon)
        run = {"t": em.t, "steps": steps, "seconds": time.perf_counter() - started, "overrides": overrides}
        self.runs.append(run)
        return [Maneuver.from_core(m) for m in out]

    def stats(self) -> dict[str, Any]:
        """Planning runs so far, the longest one took [s], the runs' `overrides` summed, and the
        share of the CAVs' actions over all runs that the shield overrode, by reason."""
        total = {k: sum(r["overrides"][k] for r in self.runs) for k in (*OVERRIDE_REASONS, "actions", "cut")}
        share = {k: total[k] / total["actions"] if total["actions"] else 0.0 for k in OVERRIDE_REASONS}
        return {
            "runs": len(self.runs),
            "seconds_max": max((r["seconds"] for r in self.runs), default=0.0),
            "actions": total["actions"],
            "overrides": total,
            "overridden": share,
        }

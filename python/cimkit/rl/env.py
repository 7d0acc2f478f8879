"""Gymnasium- and PettingZoo-style front ends of the core's `TrafficEnv`.

Observations are scene graphs as arrays (`x` nodes x 17, `edge_index` 2 x E, `edge_type`,
`edge_attr` E x 9, `ids`, `is_cav`; names in `cimkit.rl.NODE_FEATURES` / `EDGE_FEATURES`), ready
for PyTorch Geometric. An action is one longitudinal acceleration [m/s^2] per vehicle of the
last observation (HDV entries are ignored; values are clipped to [-6, 3], then capped by the
safety shield, `crates/cimkit-core/src/rl/shield.rs`). Rewards come by term (`REWARD_TERMS`:
speed, smoothness, collision, stop, shield), per vehicle (0 for HDVs).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar, TypeAlias

import numpy as np
import numpy.typing as npt

from cimkit import _core
from cimkit._core import ACCEL_RANGE, MAX_VEHICLES
from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.rl import EDGE_FEATURES, NODE_FEATURES, REWARD_TERMS

Graph: TypeAlias = "_core.WorldView"
StepResult = tuple[
    list[Graph],
    dict[str, list[npt.NDArray[np.float64]]],
    list[npt.NDArray[np.bool_]],
    npt.NDArray[np.bool_],
    dict[str, Any],
]
"""Observations, rewards by term, terminated, truncated, info."""


def default_layouts() -> list[Map]:
    from cimkit.driver_model.training import training_layouts

    return training_layouts()


class TrafficVecEnv:
    """`worlds` simulated junctions stepped together: continuous random traffic at a demand and
    CAV share drawn per episode, on the given layouts (default: Ulm-Lehr and three generated),
    with human drivers of the model `human_driver`."""

    def __init__(
        self,
        maps: Sequence[Map] | None = None,
        worlds: int = 8,
        demand: tuple[float, float] = (200.0, 700.0),
        cav_share: tuple[float, float] = (0.5, 1.0),
        episode: float = 60.0,
        action_period: float = 0.1,
        seed: int = 0,
        human_driver: str | None = None,
    ) -> None:
        self.maps = list(maps) if maps is not None else default_layouts()
        self.human_driver = human_driver
        """The human drivers' model (`cimkit.simulation.HUMAN_DRIVERS`; None: the default)."""
        self.demand, self.cav_share = demand, cav_share
        self.episode, self.action_period = episode, action_period
        self.num_envs = worlds
        self._env = self._make(seed)
        self._last: list[Graph] = []

    def _make(self, seed: int) -> _core.TrafficEnv:
        return _core.TrafficEnv(
            [m._inner for m in self.maps],
            self.num_envs,
            demand=self.demand,
            cav_share=self.cav_share,
            episode=self.episode,
            action_period=self.action_period,
            seed=seed,
            human_driver=self.human_driver,
        )

    def reset(self, seed: int | None = None) -> tuple[list[Graph], dict[str, Any]]:
        """The current graphs; with a seed, new worlds drawn from it."""
        if seed is not None:
            self._env = self._make(seed)
        self._last = self._env.observe()
        return self._last, {}

    def step(self, actions: Sequence[npt.ArrayLike]) -> StepResult:
        """Returns observations, rewards by term (per world, per vehicle of the observation's
        `reward_ids`), terminated (per world, per vehicle: a collision of it began), truncated
        (per world: the episode ended and the world started over; the observation is then the
        new episode's first, while the rewards are the old one's last) and info."""
        acts = [np.ascontiguousarray(a, dtype=np.float64).ravel() for a in actions]
        return self._result(self._env.step(acts))

    def teacher_actions(self) -> list[npt.NDArray[np.float64]]:
        """Per world, the demonstrations' action for every vehicle of the last observation: the
        teacher (IDM's free-road acceleration towards the limit) within the safety shield's caps."""
        return list(self._env.teacher_actions())

    def _result(self, views: list[Graph]) -> StepResult:
        rewards = {k: [v["reward"][k] for v in views] for k in REWARD_TERMS}
        terminated = [v["reward"]["collision"] < 0 for v in views]
        truncated = np.array([v["done"] for v in views])
        self._last = views
        return views, rewards, terminated, truncated, {}


def total_reward(rewards: dict[str, npt.NDArray[np.float64]], weights: dict[str, float] | None = None) -> Any:
    """The terms' weighted sum (weights default to 1)."""
    w = weights or {}
    return sum(w.get(k, 1.0) * v for k, v in rewards.items())


def _gymnasium() -> Any:
    try:
        import gymnasium
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise CimkitError("the Gymnasium front end needs gymnasium: pip install 'cimkit[rl]'") from e
    return gymnasium


def graph_space() -> Any:
    spaces = _gymnasium().spaces
    return spaces.Graph(
        node_space=spaces.Box(-np.inf, np.inf, (len(NODE_FEATURES),), np.float32),
        edge_space=spaces.Box(-np.inf, np.inf, (len(EDGE_FEATURES),), np.float32),
    )


def graph_instance(g: Graph) -> Any:
    return _gymnasium().spaces.GraphInstance(g["x"], g["edge_attr"], g["edge_index"].T)


def make_gym_env(**kwargs: Any) -> Any:
    """A single-world `gymnasium.Env`: the observation is a `GraphInstance` (edge types and ids
    in `info`), the action a vector of `MAX_VEHICLES` accelerations, entry k for node k; the
    reward the sum of the CAVs' reward terms."""
    gym = _gymnasium()

    class TrafficGymEnv(gym.Env):  # type: ignore[misc, name-defined]
        metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

        def __init__(self) -> None:
            self.vec = TrafficVecEnv(worlds=1, **kwargs)
            self.observation_space = graph_space()
            self.action_space = gym.spaces.Box(*ACCEL_RANGE, (MAX_VEHICLES,), np.float64)

        def _out(self, g: Graph) -> tuple[Any, dict[str, Any]]:
            return graph_instance(g), {"edge_type": g["edge_type"], "ids": g["ids"], "is_cav": g["is_cav"]}

        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            super().reset(seed=seed)
            obs, _ = self.vec.reset(seed)
            return self._out(obs[0])

        def step(self, action: Any) -> Any:
            n = len(self.vec._last[0]["ids"])
            obs, rewards, terminated, truncated, _ = self.vec.step([np.asarray(action)[:n]])
            reward = float(total_reward({k: v[0] for k, v in rewards.items()}).sum())
            g, info = self._out(obs[0])
            info["reward_terms"] = {k: float(v[0].sum()) for k, v in rewards.items()}
            return g, reward, bool(terminated[0].any()), bool(truncated[0]), info

    return TrafficGymEnv()


def make_parallel_env(**kwargs: Any) -> Any:
    """A PettingZoo `ParallelEnv` over one world: the agents are the CAVs present (`cav_<id>`),
    each observes the whole scene graph and its own node (`{"graph": ..., "node": k}`) and acts
    with one acceleration; its reward is the sum of its terms."""
    try:
        from pettingzoo import ParallelEnv
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise CimkitError("the PettingZoo front end needs pettingzoo: pip install 'cimkit[rl]'") from e
    spaces = _gymnasium().spaces

    class TrafficParallelEnv(ParallelEnv):  # type: ignore[misc]
        metadata: ClassVar[dict[str, Any]] = {"name": "cimkit_traffic_v0", "render_modes": []}

        def __init__(self) -> None:
            self.vec = TrafficVecEnv(worlds=1, **kwargs)
            self.possible_agents = [f"cav_{i}" for i in range(4096)]
            self.agents: list[str] = []
            self._obs_space = spaces.Dict({"graph": graph_space(), "node": spaces.Discrete(MAX_VEHICLES)})
            self._act_space = spaces.Box(*ACCEL_RANGE, (1,), np.float64)

        def observation_space(self, agent: str) -> Any:
            return self._obs_space

        def action_space(self, agent: str) -> Any:
            return self._act_space

        def _observe(self, g: Graph) -> dict[str, Any]:
            self._graph = g
            self.agents = [f"cav_{i}" for i, c in zip(g["ids"], g["is_cav"], strict=True) if c]
            inst = graph_instance(g)
            nodes = {f"cav_{i}": k for k, i in enumerate(g["ids"])}
            return {a: {"graph": inst, "node": nodes[a]} for a in self.agents}

        def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            obs, _ = self.vec.reset(seed)
            o = self._observe(obs[0])
            return o, {a: {} for a in self.agents}

        def step(self, actions: dict[str, Any]) -> Any:
            g = self._graph
            acts = np.zeros(len(g["ids"]))
            for k, i in enumerate(g["ids"]):
                a = actions.get(f"cav_{i}")
                if a is not None:
                    acts[k] = float(np.asarray(a).ravel()[0])
            before = list(self.agents)
            obs, rewards, _, truncated, _ = self.vec.step([acts])
            total = total_reward({k: v[0] for k, v in rewards.items()})
            o = self._observe(obs[0])
            # Agents come and go with their vehicles: every agent of this step (those that acted
            # and those that entered during it) gets a reward, terminated, truncated and info. An
            # agent's episode ends when its vehicle has left the junction (a collision costs its
            # penalty; the vehicle drives on); an ended episode truncates everyone.
            live = set(self.agents)
            entered = [] if truncated[0] else [a for a in self.agents if a not in set(before)]
            everyone = before + entered
            paid = {f"cav_{i}": k for k, i in enumerate(obs[0]["reward_ids"])}
            rew = {a: float(total[paid[a]]) if a in paid else 0.0 for a in everyone}
            term = {a: a not in live for a in everyone}
            trunc = {a: bool(truncated[0]) for a in everyone}
            if truncated[0]:
                o = {}
                self.agents = []
            return o, rew, term, trunc, {a: {} for a in everyone}

    return TrafficParallelEnv()

"""Gymnasium- and PettingZoo-style front ends of the core's `TrafficEnv`.

Observations are scene graphs as arrays (`x` nodes x 17, `edge_index` 2 x E, `edge_type`,
`edge_attr` E x 9, `ids`, `is_cav`; names in `cimkit.rl.NODE_FEATURES` / `EDGE_FEATURES`), ready
for PyTorch Geometric. An action is one longitudinal acceleration [m/s^2] per vehicle of the
last observation (HDV entries are ignored; values are clipped to [-6, 3], then capped by the
safety shield, `crates/cimkit-core/src/rl/shield.rs`). Rewards come by term (`REWARD_TERMS`:
speed, smoothness, collision, stop, shield), per vehicle (0 for HDVs).

For libraries that take only fixed-size arrays (Stable-Baselines3, RLlib, CleanRL),
`make_gym_env(observation="kinematics")` gives highway-env's kind of observation instead: a
matrix of the nearest vehicles' features with a presence column (`KINEMATICS`), and actions in
[-1, 1] (float32) scaled to the acceleration range.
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
from cimkit.rl import EDGE_FEATURES, NODE_FEATURES, NODE_SCALES, REWARD_TERMS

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
    with human drivers of the model `human_driver`; a share `platoons` of the episodes starts
    with the paper's platoons (no gaps), the arrivals after."""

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
        platoons: float = 0.0,
    ) -> None:
        self.maps = list(maps) if maps is not None else default_layouts()
        self.platoons = platoons
        self.human_driver = human_driver
        """The human drivers' model (`cimkit._core.HUMAN_DRIVERS`; None: the default)."""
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
            platoons=self.platoons,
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

    def step_own_planners(self) -> StepResult:
        """One step with every CAV driving by its own planner (the simulator's CAVs under the
        right-of-way rules: the non-cooperative baseline), returning as `step` does."""
        return self._result(self._env.step_own_planners())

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


KINEMATICS: tuple[str, ...] = ("presence", "x", "y", "heading_cos", "heading_sin", *NODE_FEATURES)
"""The columns of the flat observation, one row per vehicle: present (1) or an empty row (0);
the position relative to the junction's centre in 50 m and the heading; the scene graph's node
features (`NODE_FEATURES`, already scaled)."""
FLAT_VEHICLES = 32
"""Rows of the flat observation by default: the scene's vehicles nearest to the junction."""
POSITION_SCALE = NODE_SCALES[NODE_FEATURES.index("d_entry")]
"""[m] per unit of the flat observation's x and y (the node features' distance scale)."""


def flat_observation(
    g: Graph, vehicles: int = FLAT_VEHICLES
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]:
    """The flat observation of a scene graph: `vehicles` rows of `KINEMATICS`, the vehicles
    nearest to the junction first (before the entry by their distance to it, inside it first,
    past the exit by their distance from it), empty rows last; and for each row the graph's node
    index (-1 for an empty row)."""
    x, pose = g["x"], g["pose"]
    d_entry, d_exit = x[:, NODE_FEATURES.index("d_entry")], x[:, NODE_FEATURES.index("d_exit")]
    distance = np.where(d_entry > 0, d_entry, np.where(d_exit > 0, 0.0, -d_exit))
    nodes = np.argsort(distance, kind="stable")[:vehicles]
    obs = np.zeros((vehicles, len(KINEMATICS)), np.float32)
    k = len(nodes)
    obs[:k, 0] = 1.0
    obs[:k, 1:3] = pose[nodes, :2] / POSITION_SCALE
    obs[:k, 3], obs[:k, 4] = np.cos(pose[nodes, 2]), np.sin(pose[nodes, 2])
    obs[:k, 5:] = x[nodes]
    order = np.full(vehicles, -1, np.int64)
    order[:k] = nodes
    return obs, order


def scaled_accelerations(action: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Actions in [-1, 1] (clipped) as accelerations over `ACCEL_RANGE` [m/s^2]."""
    lo, hi = ACCEL_RANGE
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return lo + 0.5 * (a + 1.0) * (hi - lo)


def make_gym_env(observation: str = "graph", vehicles: int = FLAT_VEHICLES, **kwargs: Any) -> Any:
    """A single-world `gymnasium.Env`; the reward is the sum of the CAVs' reward terms.

    `observation="graph"`: a `GraphInstance` (edge types and ids in `info`), the action a vector
    of `MAX_VEHICLES` accelerations [m/s^2], entry k for node k. `observation="kinematics"`: the
    flat observation (`flat_observation`: `vehicles` rows of `KINEMATICS`, float32, as one
    vector row by row; `info["ids"]` the vehicle of each row, -1 for none) that
    Stable-Baselines3, RLlib and CleanRL take as it is, the action `vehicles` values in [-1, 1]
    (float32), entry k for row k, scaled to `ACCEL_RANGE`; a CAV beyond the rows drives by the
    teacher (IDM within the shield's caps), an HDV's entry is ignored. `kwargs` go to
    `TrafficVecEnv` (maps, demand, cav_share, episode, action_period, human_driver)."""
    if observation == "kinematics":
        return _make_flat_env(vehicles, kwargs)
    if observation != "graph":
        raise CimkitError(f"unknown observation '{observation}' (graph or kinematics)")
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


def _make_flat_env(vehicles: int, kwargs: dict[str, Any]) -> Any:
    gym = _gymnasium()
    if vehicles < 1:
        raise CimkitError(f"the flat observation needs at least one row, not {vehicles}")

    class TrafficKinematicsEnv(gym.Env):  # type: ignore[misc, name-defined]
        metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

        def __init__(self) -> None:
            self.vec = TrafficVecEnv(worlds=1, **kwargs)
            # One vector, the matrix row by row: the common libraries' MLPs take 1-D observations.
            shape = (vehicles * len(KINEMATICS),)
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape, np.float32)
            self.action_space = gym.spaces.Box(-1.0, 1.0, (vehicles,), np.float32)
            self._order = np.full(vehicles, -1, np.int64)

        def _out(self, g: Graph) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
            obs, self._order = flat_observation(g, vehicles)
            rows = self._order >= 0
            ids = np.full(vehicles, -1, np.int64)
            ids[rows] = g["ids"][self._order[rows]]
            return obs.ravel(), {"ids": ids}

        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            super().reset(seed=seed)
            obs, _ = self.vec.reset(seed)
            return self._out(obs[0])

        def step(self, action: Any) -> Any:
            accel = self.vec.teacher_actions()[0].copy()
            rows = self._order >= 0
            accel[self._order[rows]] = scaled_accelerations(np.asarray(action).ravel()[: len(rows)])[rows]
            obs, rewards, terminated, truncated, _ = self.vec.step([accel])
            reward = float(total_reward({k: v[0] for k, v in rewards.items()}).sum())
            out, info = self._out(obs[0])
            info["reward_terms"] = {k: float(v[0].sum()) for k, v in rewards.items()}
            return out, reward, bool(terminated[0].any()), bool(truncated[0]), info

    return TrafficKinematicsEnv()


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

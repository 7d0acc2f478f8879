"""Type stubs of the Rust extension module (crates/cimkit-py)."""

from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

class CimkitError(Exception): ...
class MapError(CimkitError): ...
class QueryError(CimkitError): ...
class ModelError(CimkitError): ...

FloatArray = npt.NDArray[np.float64]

class Map:
    @staticmethod
    def from_json(text: str) -> Map: ...
    @staticmethod
    def builtin(name: str) -> Map: ...
    @staticmethod
    def builtin_names() -> list[str]: ...
    @staticmethod
    def junction(params_json: str) -> Map: ...
    @property
    def name(self) -> str: ...
    def to_json(self) -> str: ...
    def info_json(self) -> str: ...
    def sample_route(self, route: str, step: float) -> dict[str, FloatArray]: ...
    def route_points(self, route: str, s: FloatArray) -> dict[str, FloatArray]: ...
    def project(self, x: FloatArray, y: FloatArray, heading: FloatArray) -> dict[str, Any]: ...
    def project_on_route(self, route: str, x: FloatArray, y: FloatArray) -> dict[str, FloatArray]: ...
    def lane_centerline(self, lane: str) -> dict[str, FloatArray]: ...

def simulate(
    map: Map,
    spawn: dict[str, Any],
    seed: int = 0,
    t_max: float = 120.0,
    maneuver_latency: float = 0.015,
    record: bool = True,
) -> dict[str, Any]: ...

class World:
    def __init__(
        self,
        map: Map,
        spawn: dict[str, Any],
        seed: int = 0,
        t_max: float = 120.0,
        maneuver_latency: float = 0.015,
        record: bool = True,
    ) -> None: ...
    @property
    def t(self) -> float: ...
    @property
    def outcome(self) -> str: ...
    def run_until(self, t: float) -> str: ...
    def snapshot(self) -> dict[str, Any]: ...
    def submit_maneuvers(
        self,
        maneuvers: list[tuple[int, int, int, list[tuple[float, float, float, int | None, int | None]]]],
        extra_latency: float = 0.0,
    ) -> None: ...
    def result(self) -> dict[str, Any]: ...

TTC_OVERLAPPING: float
TTC_CRITICAL: float
DRAC_CRITICAL: float
PET_CRITICAL: float
STOP_SPEED: float

def ttc_2d(
    x_i: FloatArray,
    y_i: FloatArray,
    vx_i: FloatArray,
    vy_i: FloatArray,
    hx_i: FloatArray,
    hy_i: FloatArray,
    length_i: FloatArray,
    width_i: FloatArray,
    x_j: FloatArray,
    y_j: FloatArray,
    vx_j: FloatArray,
    vy_j: FloatArray,
    hx_j: FloatArray,
    hy_j: FloatArray,
    length_j: FloatArray,
    width_j: FloatArray,
) -> FloatArray: ...
def criticality(map: Map, record: dict[str, Any]) -> dict[str, Any]: ...

# The optimization-based planner and its driver model (crates/cimkit-py/src/opt.rs).

ACC_INPUTS: list[str]
GAP_INPUTS: list[str]
ZONE_PAD: float
LEAD_RANGE: float
STOP_BEHIND: float

ManeuverTuple = tuple[int, int, int, list[tuple[float, float, float, int | None, int | None]]]

class DriverModel:
    @staticmethod
    def builtin() -> DriverModel: ...
    @staticmethod
    def from_json(text: str) -> DriverModel: ...
    def accel(self, obs: npt.NDArray[np.float32]) -> FloatArray: ...
    def gap_logit(self, obs: npt.NDArray[np.float32]) -> FloatArray: ...
    @property
    def accel_range(self) -> tuple[float, float]: ...

class OptPlanner:
    def __init__(
        self,
        map: Map,
        model: DriverModel | None = None,
        max_candidates: int = 100,
        horizon: float = 15.0,
        dt: float = 0.1,
    ) -> None: ...
    def plan(self, em: dict[str, Any], t: float) -> list[ManeuverTuple]: ...
    @property
    def last_cycle(self) -> dict[str, Any]: ...

def predict_scene(
    map: Map,
    scene: dict[str, Any],
    assignments: list[tuple[int, int]] = ...,
    model: DriverModel | None = None,
    horizon: float = 15.0,
    dt: float = 0.1,
) -> dict[str, Any]: ...

class DriverEnv:
    def __init__(
        self, maps: list[Map], worlds: int, slots: int, gap_model: DriverModel | None = None, seed: int = 0
    ) -> None: ...
    def observe(self) -> dict[str, Any]: ...
    def step(self, actions: FloatArray) -> dict[str, Any]: ...
    @property
    def slots(self) -> int: ...

# The RL planner's environment (crates/cimkit-py/src/rl.rs).

NODE_FEATURES: list[str]
EDGE_FEATURES: list[str]
REWARD_TERMS: list[str]

class TrafficEnv:
    def __init__(
        self,
        maps: list[Map],
        worlds: int,
        demand: tuple[float, float] = (200.0, 700.0),
        cav_share: tuple[float, float] = (0.5, 1.0),
        episode: float = 60.0,
        action_period: float = 0.1,
        seed: int = 0,
    ) -> None: ...
    def observe(self) -> list[dict[str, Any]]: ...
    def step(self, actions: list[FloatArray]) -> list[dict[str, Any]]: ...
    def teacher_actions(self) -> list[FloatArray]: ...
    @property
    def worlds(self) -> int: ...

class RlPlanner:
    def __init__(self, map: Map, model: DriverModel | None = None) -> None: ...
    def begin(self, em: dict[str, Any], t: float) -> None: ...
    def graph(self) -> dict[str, Any]: ...
    def settled(self) -> bool: ...
    def step(self, accel: FloatArray) -> None: ...
    def finish(self) -> list[ManeuverTuple]: ...

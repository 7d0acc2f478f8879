"""Type stubs of the Rust extension module (crates/cimkit-py), checked against it by
`python -m mypy.stubtest cimkit._core`. Arrays are struct-of-arrays with fixed dtypes: one
entry per vehicle (or per recorded row); units as in the core ([m], [s], [m/s], [rad])."""

import os
from typing import Literal, NotRequired, TypedDict, final, type_check_only

import numpy as np
import numpy.typing as npt

__all__ = [
    "ACCEL_RANGE",
    "ACC_INPUTS",
    "CAV_SIZE",
    "COMMIT_RANGE",
    "DRAC_CRITICAL",
    "EDGE_FEATURES",
    "EDGE_PROTOCOL_VERSION",
    "EDGE_SILENCE_TIMEOUT_MS",
    "EDGE_TYPES",
    "GAP_INPUTS",
    "HDV_SIZE",
    "HUMAN_DRIVERS",
    "LEAD_RANGE",
    "MAX_SPAWN_SPEED",
    "MAX_VEHICLES",
    "NODE_FEATURES",
    "NODE_SCALES",
    "OPT_LATENCY",
    "OPT_PERIOD",
    "PET_CRITICAL",
    "REWARD_TERMS",
    "RL_HORIZON",
    "RL_LATENCY",
    "RL_PERIOD",
    "SEGMENT_AFTER",
    "SEGMENT_BEFORE",
    "SIM_DEFAULTS",
    "SIM_STEP",
    "SPAWN_MARGIN",
    "STOP_BEHIND",
    "STOP_SPEED",
    "TTC_CRITICAL",
    "TTC_OVERLAPPING",
    "ZONE_PAD",
    "CimkitError",
    "ConfigError",
    "DriverEnv",
    "DriverModel",
    "EdgeSite",
    "Map",
    "MapError",
    "ModelError",
    "OptPlanner",
    "PlanError",
    "QueryError",
    "RlPlanner",
    "RlPolicy",
    "ScenarioError",
    "TrafficEnv",
    "World",
    "__version__",
    "check_sim_config",
    "criticality",
    "edge_frame",
    "edge_key",
    "edge_objects",
    "edge_read_maneuver",
    "edge_status",
    "edge_unframe",
    "edge_waypoints_on_route",
    "etsi_cam",
    "etsi_cpm",
    "map_from_mapem",
    "map_to_mapem",
    "predict_scene",
    "simulate",
    "ttc_2d",
]

__version__: str

class CimkitError(Exception): ...
class MapError(CimkitError): ...
class QueryError(CimkitError): ...
class ScenarioError(CimkitError): ...
class PlanError(CimkitError): ...
class ModelError(CimkitError): ...
class ConfigError(CimkitError): ...

_FloatArray = npt.NDArray[np.float64]
_F32Array = npt.NDArray[np.float32]
_U32Array = npt.NDArray[np.uint32]
_I64Array = npt.NDArray[np.int64]
_BoolArray = npt.NDArray[np.bool_]
_WaypointTuple = tuple[float, float, float, int | None, int | None]
_ManeuverTuple = tuple[int, int, int, list[_WaypointTuple]]
_Outcome = Literal["running", "completed", "timeout"]

# -- the map ------------------------------------------------------------------------------

@type_check_only
class RouteSamples(TypedDict):
    s: _FloatArray
    x: _FloatArray
    y: _FloatArray
    heading: _FloatArray
    curvature: _FloatArray
    speed_limit: _FloatArray
    width_left: _FloatArray
    width_right: _FloatArray

@type_check_only
class LaneProjection(TypedDict):
    lane: list[str]
    s: _FloatArray
    offset: _FloatArray
    distance: _FloatArray
    heading_error: _FloatArray

@type_check_only
class RouteProjection(TypedDict):
    s: _FloatArray
    offset: _FloatArray
    distance: _FloatArray

@type_check_only
class Centerline(TypedDict):
    s: _FloatArray
    x: _FloatArray
    y: _FloatArray
    heading: _FloatArray

@final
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
    def sample_route(self, route: str, step: float) -> RouteSamples: ...
    def route_points(self, route: str, s: _FloatArray) -> RouteSamples: ...
    def project(self, x: _FloatArray, y: _FloatArray, heading: _FloatArray) -> LaneProjection: ...
    def project_on_route(self, route: str, x: _FloatArray, y: _FloatArray) -> RouteProjection: ...
    def lane_centerline(self, lane: str) -> Centerline: ...

# -- the simulator ------------------------------------------------------------------------

SIM_STEP: float
MAX_SPAWN_SPEED: float
SPAWN_MARGIN: float
HDV_SIZE: tuple[float, float]
"""An HDV's length and width [m]."""
CAV_SIZE: tuple[float, float]
"""A CAV's length and width [m] (the research vehicle's)."""

@type_check_only
class SpawnArrays(TypedDict):
    id: _U32Array
    route: _U32Array
    s: _FloatArray
    speed: _FloatArray
    is_cav: _BoolArray
    t_spawn: _FloatArray

@type_check_only
class Record(TypedDict):
    """Every recorded step of every vehicle, one row each, grouped by time step."""

    t: _FloatArray
    id: _U32Array
    x: _FloatArray
    y: _FloatArray
    heading: _FloatArray
    speed: _FloatArray
    accel: _FloatArray
    route: _U32Array
    s: _FloatArray
    is_cav: _BoolArray
    length: _FloatArray
    width: _FloatArray

_Event = tuple[float, int, str, int | None, str]
"""(t, vehicle, kind, other vehicle, detail)."""

@type_check_only
class RunResult(TypedDict):
    record: Record
    events: list[_Event]
    outcome: _Outcome
    t: float
    steps: int

@type_check_only
class Snapshot(TypedDict):
    """The environment model an edge server would see now (`route` of every vehicle)."""

    t: float
    id: _U32Array
    x: _FloatArray
    y: _FloatArray
    heading: _FloatArray
    speed: _FloatArray
    accel: _FloatArray
    length: _FloatArray
    width: _FloatArray
    route: _U32Array
    s: _FloatArray
    is_cav: _BoolArray

def simulate(
    map: Map,
    spawn: SpawnArrays,
    seed: int = 0,
    t_max: float | None = None,
    comm_latency: float | None = None,
    record: bool = True,
    follow_time: float | None = None,
    arrival_gap: float | None = None,
    human_driver: str | None = None,
    human_margin: float | None = None,
) -> RunResult: ...

"""Runs one scenario to its end; a setting left at None takes `SIM_DEFAULTS`' value."""

@type_check_only
class SimDefaults(TypedDict):
    t_max: float
    comm_latency: float
    follow_time: float
    arrival_gap: float
    human_driver: str
    human_margin: float

SIM_DEFAULTS: SimDefaults
"""The core's defaults of the run settings a user may set ([s], and the human driver's name)."""
HUMAN_DRIVERS: list[str]
"""The simulated human drivers' models by name."""

def check_sim_config(
    t_max: float | None = None,
    comm_latency: float | None = None,
    follow_time: float | None = None,
    arrival_gap: float | None = None,
    human_driver: str | None = None,
    human_margin: float | None = None,
) -> None: ...

@final
class World:
    def __new__(
        cls,
        map: Map,
        spawn: SpawnArrays,
        seed: int = 0,
        t_max: float | None = None,
        comm_latency: float | None = None,
        record: bool = True,
        follow_time: float | None = None,
        arrival_gap: float | None = None,
        human_driver: str | None = None,
        human_margin: float | None = None,
    ) -> World: ...
    @property
    def t(self) -> float: ...
    @property
    def outcome(self) -> _Outcome: ...
    def run_until(self, t: float) -> _Outcome: ...
    def snapshot(self) -> Snapshot: ...
    def submit_maneuvers(self, maneuvers: list[_ManeuverTuple], extra_latency: float = 0.0) -> None: ...
    def result(self) -> RunResult: ...
    def drive_externally(self, id: int) -> None: ...
    def sync(self, state: SyncArrays) -> None: ...
    def remove_vehicle(self, id: int) -> None: ...
    def enter_externally(self) -> None:
        """Later entries wait for `insert` (co-simulation: the other simulator decides when)."""
    def insert(self, id: int) -> None:
        """The waiting vehicle `id` enters now, at its start."""

@type_check_only
class SyncArrays(TypedDict):
    """Vehicles' state from another simulator, for `World.sync` (one entry per vehicle)."""

    id: _U32Array
    x: _FloatArray
    y: _FloatArray
    heading: _FloatArray
    speed: _FloatArray
    accel: _FloatArray

# -- metrics ------------------------------------------------------------------------------

TTC_OVERLAPPING: float
TTC_CRITICAL: float
DRAC_CRITICAL: float
PET_CRITICAL: float
SEGMENT_BEFORE: float
SEGMENT_AFTER: float
STOP_SPEED: float

@type_check_only
class Criticality(TypedDict):
    ttc_min: float
    drac_max: float
    pet_min: float
    pets: list[tuple[int, int, float]]
    """(vehicle first through, vehicle second, PET [s])."""

def ttc_2d(
    x_i: _FloatArray,
    y_i: _FloatArray,
    vx_i: _FloatArray,
    vy_i: _FloatArray,
    hx_i: _FloatArray,
    hy_i: _FloatArray,
    length_i: _FloatArray,
    width_i: _FloatArray,
    x_j: _FloatArray,
    y_j: _FloatArray,
    vx_j: _FloatArray,
    vy_j: _FloatArray,
    hx_j: _FloatArray,
    hy_j: _FloatArray,
    length_j: _FloatArray,
    width_j: _FloatArray,
) -> _FloatArray: ...
def criticality(map: Map, record: Record, window: str = ...) -> Criticality: ...

# -- the optimization-based planner and its driver model (crates/cimkit-py/src/opt.rs) ----

ACC_INPUTS: list[str]
GAP_INPUTS: list[str]
ZONE_PAD: float
OPT_PERIOD: float
OPT_LATENCY: float
LEAD_RANGE: float
STOP_BEHIND: float
ACCEL_RANGE: tuple[float, float]
COMMIT_RANGE: float
MAX_VEHICLES: int

@type_check_only
class EmArrays(TypedDict):
    """An environment model: `route` is the route index for CAVs, -1 for HDVs (unknown)."""

    id: _U32Array
    x: _FloatArray
    y: _FloatArray
    heading: _FloatArray
    speed: _FloatArray
    length: _FloatArray
    is_cav: _BoolArray
    route: _I64Array

@type_check_only
class SceneArrays(TypedDict):
    id: _U32Array
    route: _U32Array
    s: _FloatArray
    speed: _FloatArray
    length: _FloatArray
    is_cav: _BoolArray

@type_check_only
class CycleReport(TypedDict):
    t: float
    vehicles: int
    candidates: int
    capped: bool
    """Whether the candidate limit left some out."""
    valid: int
    chosen: list[tuple[int, int]]
    """(prioritized id, yielding id)."""
    efficiency: float
    judged: list[tuple[list[tuple[int, int]], float, str | None]]
    """Every candidate: assignments, efficiency [s], why it was refused."""

@type_check_only
class ScenePrediction(TypedDict):
    efficiency: float
    valid: bool
    violation: tuple[float, int, int] | None
    order: list[tuple[float, float]]
    s: NotRequired[_FloatArray]
    """steps x vehicles [m] (absent for an empty scene)."""
    speed: NotRequired[_FloatArray]
    dt: float

@type_check_only
class DriverEnvStep(TypedDict):
    obs: _F32Array
    mask: _BoolArray
    teacher: _FloatArray
    reward: _FloatArray
    done: _BoolArray
    collided: _BoolArray

@final
class DriverModel:
    @staticmethod
    def builtin() -> DriverModel: ...
    @staticmethod
    def class_weighted() -> DriverModel: ...
    @staticmethod
    def from_json(text: str) -> DriverModel: ...
    def accel(self, obs: _F32Array) -> _FloatArray: ...
    def gap_logit(self, obs: _F32Array) -> _FloatArray: ...
    @property
    def accel_range(self) -> tuple[float, float]: ...

@final
class OptPlanner:
    def __new__(
        cls,
        map: Map,
        model: DriverModel | None = None,
        max_candidates: int = 100,
        horizon: float = 15.0,
        dt: float = 0.1,
        margin: float = 0.0,
        closure: bool = True,
        always_change: bool = False,
    ) -> OptPlanner: ...
    def plan(self, em: EmArrays, t: float) -> list[_ManeuverTuple]: ...
    @property
    def last_cycle(self) -> CycleReport: ...

def predict_scene(
    map: Map,
    scene: SceneArrays,
    assignments: list[tuple[int, int]] = ...,
    model: DriverModel | None = None,
    horizon: float = 15.0,
    dt: float = 0.1,
) -> ScenePrediction: ...

@final
class DriverEnv:
    def __new__(
        cls, maps: list[Map], worlds: int, slots: int, gap_model: DriverModel | None = None, seed: int = 0
    ) -> DriverEnv: ...
    def observe(self) -> DriverEnvStep: ...
    def step(self, actions: _FloatArray) -> DriverEnvStep: ...
    @property
    def slots(self) -> int: ...

# -- the RL planner and its environment (crates/cimkit-py/src/rl.rs) ------------------------

NODE_FEATURES: list[str]
NODE_SCALES: list[float]
"""What each of NODE_FEATURES is divided by in the graph (1: a flag)."""
EDGE_FEATURES: list[str]
REWARD_TERMS: list[str]
EDGE_TYPES: dict[str, int]
"""The scene graph's edge types by name (`edge_type` values)."""
RL_PERIOD: float
RL_LATENCY: float
RL_HORIZON: float

@type_check_only
class SceneGraph(TypedDict):
    """PyG arrays: x (n x 17), edge_index (2 x E), edge_type (E), edge_attr (E x 9)."""

    x: _F32Array
    edge_index: _I64Array
    edge_type: _I64Array
    edge_attr: _F32Array
    is_cav: _BoolArray

@type_check_only
class WorldView(SceneGraph):
    ids: _U32Array
    pose: _FloatArray
    """n x 3: position relative to the junction's centre [m] and heading [rad], per vehicle."""
    reward: dict[str, _FloatArray]
    """Per reward term, one entry per id of `reward_ids`."""
    reward_ids: _U32Array
    done: bool

@final
class TrafficEnv:
    def __new__(
        cls,
        maps: list[Map],
        worlds: int,
        demand: tuple[float, float] = ...,
        cav_share: tuple[float, float] = ...,
        episode: float = 60.0,
        action_period: float = 0.1,
        seed: int = 0,
        human_driver: str | None = None,
        platoons: float = 0.0,
    ) -> TrafficEnv: ...
    def observe(self) -> list[WorldView]: ...
    def step(self, actions: list[_FloatArray]) -> list[WorldView]: ...
    def step_own_planners(self) -> list[WorldView]: ...
    def teacher_actions(self) -> list[_FloatArray]: ...
    @property
    def worlds(self) -> int: ...

@type_check_only
class GraphArrays(TypedDict):
    x: _F32Array
    edge_index: _I64Array
    edge_type: _I64Array
    edge_attr: _F32Array

@final
class RlPolicy:
    @staticmethod
    def builtin() -> RlPolicy: ...
    @staticmethod
    def builtin_file() -> bytes: ...
    @staticmethod
    def from_file(path: str | os.PathLike[str]) -> RlPolicy: ...
    def accelerations(self, graph: GraphArrays) -> _F32Array: ...
    @property
    def accel_range(self) -> tuple[float, float]: ...
    @property
    def speed_governor(self) -> float | None:
        """tau [s] of the speed governor min(accel, (v_max - v) / tau); None: none."""

@type_check_only
class ShieldOverrides(TypedDict):
    """A planning run's CAV actions and those the shield capped, by reason; `cut` [m/s^2]."""

    actions: int
    held: int
    following: int
    other: int
    cut: float

@final
class RlPlanner:
    def __new__(
        cls, map: Map, model: DriverModel | None = None, policy: RlPolicy | None = None
    ) -> RlPlanner: ...
    def plan(
        self, em: EmArrays, t: float, horizon: float = ...
    ) -> tuple[list[_ManeuverTuple], int, ShieldOverrides]: ...
    def overrides(self) -> ShieldOverrides: ...
    def begin(self, em: EmArrays, t: float) -> None: ...
    def graph(self) -> SceneGraph: ...
    def settled(self) -> bool: ...
    def step(self, accel: _FloatArray) -> None: ...
    def finish(self) -> list[_ManeuverTuple]: ...

# -- the edge service (crates/cimkit-py/src/edge.rs) ------------------------------------------

EDGE_PROTOCOL_VERSION: int
EDGE_SILENCE_TIMEOUT_MS: int

def edge_key(site: int, *parts: str) -> str: ...

@type_check_only
class SiteStats(TypedDict):
    messages_in: int
    messages_out: int
    cycles: int
    forgotten: int
    known: int
    planning_p50: float | None
    planning_p99: float | None
    planning_max: float | None
    dropped: dict[str, int]

@final
class EdgeSite:
    def __new__(
        cls,
        site: int,
        map: Map,
        planner: str,
        epoch_ms: int = 0,
        stale_after: float = 1.0,
        retention: float | None = None,
        future_tolerance: float | None = None,
        reference: tuple[float, float, float] | None = None,
    ) -> EdgeSite: ...
    def receive(self, message: bytes, now_ms: int, station: int | None = None) -> None: ...
    def receive_etsi(self, message: bytes, now_ms: int) -> None: ...
    @property
    def known(self) -> int: ...
    def plan(self, now_ms: int, fresh: float | None = None) -> list[tuple[int, bytes]]: ...
    @property
    def latest_ms(self) -> int: ...
    @property
    def stats(self) -> SiteStats: ...

_UserTuple = tuple[int, float, float, float, float, float, float]
_WaypointOut = tuple[float, float, int, int, int | None, int | None]

def edge_status(
    site: int,
    now_ms: int,
    vehicle: _UserTuple,
    automated: bool,
    route: list[tuple[float, float]],
    response: tuple[int, int, str] | None = None,
) -> bytes: ...
def edge_objects(site: int, now_ms: int, sender: int, users: list[_UserTuple]) -> bytes: ...
def etsi_cam(
    map: Map,
    now_ms: int,
    vehicle: _UserTuple,
    station_type: int = 5,
    reference: tuple[float, float, float] | None = None,
) -> bytes: ...
def etsi_cpm(
    map: Map,
    now_ms: int,
    sender: int,
    at: tuple[float, float],
    users: list[_UserTuple],
    confidence: float | None = None,
    reference: tuple[float, float, float] | None = None,
) -> bytes: ...
def map_to_mapem(
    map: Map, intersection: int = 1, reference: tuple[float, float, float] | None = None
) -> bytes: ...
def map_from_mapem(message: bytes, reference: tuple[float, float, float] | None = None) -> str: ...
def edge_waypoints_on_route(
    map: Map,
    route: str,
    waypoints: list[tuple[float, float, int, int, int | None, int | None]],
    epoch_ms: int,
) -> list[tuple[float, float, float, int | None, int | None]]: ...
def edge_read_maneuver(
    message: bytes,
) -> tuple[int, int, int, list[int], list[_WaypointOut], str | None]: ...
def edge_frame(messages: list[bytes]) -> bytes: ...
def edge_unframe(payload: bytes) -> list[bytes]: ...

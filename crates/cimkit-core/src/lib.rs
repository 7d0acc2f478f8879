//! cimkit-core: the pure-Rust core of cimkit (no Python here; `cimkit-py` binds it).
//!
//! Layers, each using only those before it (docs/architecture.md has the picture):
//! `map` (geometry, lanes, routes, conflict zones, right of way, runtime tables) -> `driver`
//! (the learned driver model) -> `rules` (right-of-way reasoning shared by every driver) ->
//! `scene` (the lane-based scene) -> `predict` (scene prediction) -> `edge` (environment model,
//! maneuvers, dependency rules: what any planner on an edge server needs) -> `sim` (the
//! simulator) -> `metrics` -> the planners `opt` and `rl` (never each other) -> `envs` (training
//! environments).

pub mod cpu;
pub mod driver;
pub mod edge;
pub mod envs;
pub mod error;
pub mod map;
pub mod metrics;
pub mod opt;
pub mod predict;
pub mod rl;
pub mod rules;
pub mod scene;
pub mod sim;

pub use error::{Error, MapError, QueryError};
pub use map::spec::MapSpec;
pub use map::Map;

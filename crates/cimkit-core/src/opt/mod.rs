//! The optimization-based cooperative planner (the paper's sections III-C and III-E): priority
//! assignment search over scene predictions with the learned driver model. The environment
//! model, maneuvers and dependency rules it uses are the edge layer's (`crate::edge`).

pub mod planner;
pub mod search;

pub use planner::{CycleReport, OptConfig, OptPlanner};

//! The RL planner's pieces in the core (the paper's section III-D): the scene graph, the safety
//! shield on the policy's actions and the planner's rollout. Its training environment is in
//! `envs::traffic`.

pub mod graph;
pub mod planner;
pub mod policy;
pub mod shield;

pub use graph::{scene_graph, SceneGraph, ShieldView, CROSSING, EDGE_FEATURES, NODE_FEATURES, NODE_SCALES, SAME_LANE};

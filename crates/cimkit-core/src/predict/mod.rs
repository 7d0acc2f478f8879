//! Scene prediction with the learned driver model (the paper's section III-C): lane-based,
//! joint for all vehicles, once per candidate list of priority assignments.

pub mod env;
pub mod rollout;
pub mod scene;

pub use rollout::{Memo, Prediction, Predictor, Trajectories, HORIZON, STEP};
pub use scene::{
    interact, Assignments, CavOrder, GapPolicy, RouteSet, Rules, Scene, SceneIndex, SceneState, SceneVehicle, View,
};

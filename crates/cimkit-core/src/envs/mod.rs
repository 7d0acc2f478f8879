//! Training environments, batched over many worlds in one call: the driver-model environment in
//! which MLP_acc is trained (`driver`), and the multi-agent traffic environment over the
//! simulator in which the RL planner's policy is trained (`traffic`).

pub mod driver;
pub mod traffic;

pub use driver::{DriverEnv, EnvStep};
pub use traffic::{TrafficConfig, TrafficEnv, WorldView, REWARD_TERMS};

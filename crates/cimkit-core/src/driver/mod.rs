//! The learned driver model of the optimization-based planner (the paper's section III-C.1):
//! MLP_acc gives the acceleration over the next step, MLP_gap whether a vehicle crosses or
//! merges before a prioritized one. Trained in Python (PyTorch), evaluated here.
//!
//! File format `cimkit-driver-model` v1 (JSON, see docs/driver-model.md): both networks in
//! PyTorch's layout (weight out x in, bias), their input names (checked against ours, so a file
//! for other inputs is refused), input offsets and scales, and the acceleration range.

pub mod mlp;
pub mod observation;

use serde::Deserialize;

use crate::error::Error;

pub use mlp::{Dense, Mlp};
pub use observation::{acc_observation, gap_observation, AccObservation, GapObservation, Lead, ACC_INPUTS, GAP_INPUTS};

/// The range of learned accelerations [m/s^2]: MLP_acc's in training and the RL policy's
/// actions. Its floor is the hardest braking the right of way counts on (`rules::HARD_BRAKE`).
pub const ACCEL_RANGE: [f64; 2] = [-6.0, 3.0];

pub const FORMAT: &str = "cimkit-driver-model";
pub const VERSION: u32 = 1;

/// A driver-model problem, named as such.
fn model_error(m: String) -> Error {
    Error::Model(format!("driver model: {m}"))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LayerSpec {
    weight: Vec<Vec<f64>>,
    bias: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MlpSpec {
    inputs: Vec<String>,
    offset: Vec<f64>,
    scale: Vec<f64>,
    layers: Vec<LayerSpec>,
}

#[derive(Deserialize)]
struct ModelSpec {
    format: String,
    version: u32,
    accel_range: [f64; 2],
    acc: MlpSpec,
    gap: MlpSpec,
}

#[derive(Debug, Clone, PartialEq)]
pub struct DriverModel {
    pub acc: Mlp,
    pub gap: Mlp,
    /// Accelerations are clipped to [min, max] [m/s^2].
    pub accel_min: f64,
    pub accel_max: f64,
}

impl DriverModel {
    pub fn from_json(text: &str) -> Result<Self, Error> {
        let spec: ModelSpec =
            serde_json::from_str(text).map_err(|e| model_error(format!("not a driver model: {e}")))?;
        if spec.format != FORMAT || spec.version != VERSION {
            return Err(model_error(format!(
                "format {:?} version {} is not {FORMAT:?} version {VERSION}",
                spec.format, spec.version
            )));
        }
        let [lo, hi] = spec.accel_range;
        if !(lo.is_finite() && hi.is_finite() && lo < 0.0 && hi > 0.0) {
            return Err(model_error(format!("accel_range [{lo}, {hi}] must bracket 0")));
        }
        Ok(Self {
            acc: build("acc", &spec.acc, &ACC_INPUTS)?,
            gap: build("gap", &spec.gap, &GAP_INPUTS)?,
            accel_min: lo,
            accel_max: hi,
        })
    }

    /// Acceleration over the next step [m/s^2].
    #[inline]
    pub fn accel(&self, obs: &AccObservation) -> f64 {
        (self.acc.forward(obs) as f64).clamp(self.accel_min, self.accel_max)
    }

    /// Logit of "goes before the prioritized vehicle" (> 0: it goes).
    #[inline]
    pub fn gap_logit(&self, obs: &GapObservation) -> f64 {
        self.gap.forward(obs) as f64
    }

    /// The model shipped in the package (trained by `cimkit train driver-model`).
    pub fn builtin() -> Self {
        Self::from_json(include_str!("../../models/driver-model.json")).expect("the shipped driver model is valid")
    }

    /// The model shipped until 2026-12-18, whose MLP_gap was trained with its two classes
    /// weighed equally (so it predicts "go" far more often than the drivers it models go):
    /// kept to measure what calibrating it changed (`cimkit study ablation`).
    pub fn class_weighted() -> Self {
        Self::from_json(include_str!("../../models/driver-model-class-weighted.json"))
            .expect("the class-weighted driver model is valid")
    }
}

fn build(name: &str, spec: &MlpSpec, expected: &[&str]) -> Result<Mlp, Error> {
    let err = |m: String| model_error(format!("{name}: {m}"));
    if spec.inputs.iter().map(String::as_str).ne(expected.iter().copied()) {
        return Err(err(format!("inputs {:?}, expected {expected:?}", spec.inputs)));
    }
    let layers = spec
        .layers
        .iter()
        .map(|l| Dense::from_torch(&l.weight, &l.bias))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| err(e.to_string()))?;
    Mlp::new(&spec.offset, &spec.scale, layers).map_err(|e| err(e.to_string()))
}

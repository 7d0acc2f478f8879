//! Scene prediction with the learned driver model (the paper's section III-C): lane-based,
//! joint for all vehicles, once per candidate list of priority assignments.

pub mod rollout;

pub use rollout::{Memo, Prediction, Predictor, Trajectories, HORIZON, STEP};

use crate::driver::DriverModel;
use crate::error::{Error, QueryError};
use crate::map::MapTables;
use crate::scene::{Scene, SceneVehicle, MAX_VEHICLES};

/// A vehicle whose route is known (a scene built by hand, not associated from an environment
/// model): where it is on that route [m], its speed [m/s] and length [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnownVehicle {
    pub id: u32,
    pub cav: bool,
    pub route: usize,
    pub s: f64,
    pub v: f64,
    pub length: f64,
}

/// Predicts a scene of vehicles on known routes under assignments given as (prioritized id,
/// yielding id), trajectories recorded. Refuses, naming the vehicle or the setting, more than
/// `MAX_VEHICLES` vehicles, repeated ids, unknown routes or ids, and invalid states or steps.
pub fn predict_known(
    map: &MapTables,
    model: &DriverModel,
    vehicles: &[KnownVehicle],
    assignments: &[(u32, u32)],
    horizon: f64,
    dt: f64,
) -> Result<Prediction, Error> {
    if vehicles.len() > MAX_VEHICLES {
        return Err(
            QueryError::Invalid(format!("{} vehicles: a scene holds up to {MAX_VEHICLES}", vehicles.len())).into()
        );
    }
    if !(dt > 0.0 && horizon >= dt && horizon.is_finite()) {
        return Err(Error::Config(format!("need 0 < dt <= horizon, got dt {dt} s, horizon {horizon} s")));
    }
    let routes = map.map.routes.len();
    let mut scene = Scene { t: 0.0, vehicles: Vec::with_capacity(vehicles.len()) };
    for v in vehicles {
        let bad = |what: String| Error::from(QueryError::Invalid(format!("vehicle {}: {what}", v.id)));
        if v.route >= routes {
            return Err(bad(format!("unknown route index {} (map has {routes})", v.route)));
        }
        if !(v.s.is_finite() && v.v.is_finite() && v.v >= 0.0 && v.length.is_finite() && v.length > 0.0) {
            return Err(bad(format!("invalid s {}, speed {} or length {}", v.s, v.v, v.length)));
        }
        if scene.vehicles.iter().any(|o| o.id == v.id) {
            return Err(bad("appears twice".into()));
        }
        scene.vehicles.push(SceneVehicle {
            id: v.id,
            cav: v.cav,
            route: v.route,
            routes: 1 << v.route,
            s: v.s,
            v: v.v,
            length: v.length,
        });
    }
    let index = |x: u32| {
        vehicles
            .iter()
            .position(|v| v.id == x)
            .ok_or(QueryError::Invalid(format!("assignment names unknown vehicle {x}")))
    };
    let p = assignments.iter().map(|&(a, b)| Ok((index(a)?, index(b)?))).collect::<Result<Vec<_>, QueryError>>()?;
    let mut predictor = Predictor::new(map, model);
    (predictor.horizon, predictor.dt) = (horizon, dt);
    Ok(predictor.predict(&scene, &p, true))
}

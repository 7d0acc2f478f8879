//! The driver model's inputs, the paper's table I: what one vehicle observes for its
//! acceleration (MLP_acc) and for a gap decision towards a prioritized vehicle (MLP_gap).
//! Distances are clipped to the range a driver reacts to, so that far-away and absent
//! leaders look alike.

use std::f64::consts::{PI, TAU};

use crate::map::profile::{RouteTable, PROFILE_STEP};

/// Where the relative lane heading is sampled, ahead (+) and behind (-) the vehicle [m].
pub const HEADING_OFFSETS: [f64; 6] = [-10.0, -3.0, 3.0, 10.0, 30.0, 100.0];
const _: () = assert!(PROFILE_STEP == 0.5, "heading offsets are whole multiples of the table step");
/// Leaders and stop points beyond this distance are not seen (also: "none") [m].
pub const LEAD_RANGE: f64 = 150.0;
/// Distances to the stop line are clipped to [-STOP_BEHIND, LEAD_RANGE] [m].
pub const STOP_BEHIND: f64 = 50.0;

pub const ACC_INPUTS: [&str; 11] =
    ["d_stop", "v", "v_max", "dpsi_m10", "dpsi_m3", "dpsi_3", "dpsi_10", "dpsi_30", "dpsi_100", "d_lead", "v_lead"];
pub const GAP_INPUTS: [&str; 4] = ["d_target", "v", "v_other", "d_stop_other"];

pub type AccObservation = [f32; ACC_INPUTS.len()];
pub type GapObservation = [f32; GAP_INPUTS.len()];

/// Something ahead on the path: bumper gap [m] and speed [m/s]; stop points have speed 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lead {
    pub gap: f64,
    pub v: f64,
}

fn clip_distance(d: f64) -> f64 {
    d.clamp(-STOP_BEHIND, LEAD_RANGE)
}

/// Observation for MLP_acc of a vehicle at `s` on a route with stop line `stop_line_s`.
pub fn acc_observation(table: &RouteTable, stop_line_s: f64, s: f64, v: f64, lead: Option<Lead>) -> AccObservation {
    let here = table.index(s);
    let v_max = table.speed_limit[here];
    let psi = table.heading[here];
    // The offsets are whole table steps, so their samples are a shift of ours; headings are in
    // (-pi, pi], so one correction wraps a difference (no fmod per input).
    let last = table.heading.len() as i64 - 1;
    let dpsi = |d: f64| {
        let k = (here as i64 + (d / PROFILE_STEP) as i64).clamp(0, last) as usize;
        let x = table.heading[k] - psi;
        (if x > PI {
            x - TAU
        } else if x <= -PI {
            x + TAU
        } else {
            x
        }) as f32
    };
    let (d_lead, v_lead) = match lead {
        Some(l) if l.gap < LEAD_RANGE => (l.gap.max(0.0), l.v),
        _ => (LEAD_RANGE, v_max),
    };
    [
        clip_distance(stop_line_s - s) as f32,
        v as f32,
        v_max as f32,
        dpsi(HEADING_OFFSETS[0]),
        dpsi(HEADING_OFFSETS[1]),
        dpsi(HEADING_OFFSETS[2]),
        dpsi(HEADING_OFFSETS[3]),
        dpsi(HEADING_OFFSETS[4]),
        dpsi(HEADING_OFFSETS[5]),
        d_lead as f32,
        v_lead as f32,
    ]
}

/// Observation for MLP_gap of vehicle i (at `zone_end_i - d_target` ...) towards vehicle j.
pub fn gap_observation(d_target_i: f64, v_i: f64, v_j: f64, d_stop_j: f64) -> GapObservation {
    [clip_distance(d_target_i) as f32, v_i as f32, v_j as f32, clip_distance(d_stop_j) as f32]
}

//! Right-of-way reasoning that every driver shares: the simulator's HDVs and CAVs, the scene
//! prediction's vehicles and the RL planner's safety shield. Kinematics of "can I still stop",
//! "when do I get there", where a yielding vehicle waits, and the padding of conflict zones.

use crate::map::MapTables;

/// Hardest braking a driver uses to honour a stop point [m/s^2]; beyond it, it goes on.
pub const HARD_BRAKE: f64 = 6.0;
/// Distance kept before a zone when waiting for it [m].
pub const ZONE_MARGIN: f64 = 0.5;
/// Below this speed a vehicle counts as standing where it is, for the right of way [m/s].
pub const HOLDING_SPEED: f64 = 0.1;
/// Below this speed a vehicle creeps: it can hold where it is, even a little past its stop point [m/s].
pub const CREEPING_SPEED: f64 = 1.0;
/// Once a driver has taken a gap in front of a prioritized vehicle, it gives it up (while it can
/// still stop) only when it would clear their zone less than this before the other arrives [s]:
/// below its safety time, so that it does not waver from one step to the next.
pub const KEPT_GAP_MARGIN: f64 = 0.5;
pub use crate::map::conflict::{CONFLICT_SAMPLE_STEP, ZONE_PAD};

/// A conflict zone as the interaction rules use it: the map's, padded by ZONE_PAD on both ends.
pub fn padded(z: [f64; 2]) -> [f64; 2] {
    [z[0] - ZONE_PAD, z[1] + ZONE_PAD]
}

/// Whether a vehicle at `s` with speed `v` stands in the padding of a zone that begins at `z0`
/// (padded), short of the geometric zone: waiting there for one it lets go first, it does not
/// occupy the zone (waiting for it would wait for ever: it waits for the other). The geometric
/// zone begins somewhere within one sample step before its sampled start, so one standing closer
/// than that may already reach into the other's path and occupies the zone (demand-1200-7, Opt:
/// a CAV that crept to a stand 0.02 m short of it was hit by the car it waited for).
#[inline]
pub fn stands_in_padding(s: f64, v: f64, z0: f64) -> bool {
    v < HOLDING_SPEED && s < z0 + ZONE_PAD - CONFLICT_SAMPLE_STEP
}

/// Where a vehicle at `s` creeping (below CREEPING_SPEED) in the padding of a zone that begins
/// at `z0` (padded), short of the geometric zone, waits for one it lets go first: ZONE_MARGIN
/// before the geometric zone (`can_stop` lets a creeping one hold a little past it); None where
/// it is not creeping there. One that drives on into the padding is committed: braking it to a
/// stand inside the junction stalled the queues behind it; one taken as committed or inside
/// while creeping went beside the vehicle it yields to.
#[inline]
pub fn padding_hold(s: f64, v: f64, z0: f64) -> Option<f64> {
    (v < CREEPING_SPEED && s < z0 + ZONE_PAD).then_some(z0 + ZONE_PAD - ZONE_MARGIN)
}

/// Time to cover `d` metres from speed `v` with acceleration `a` up to `v_cap` [s].
#[inline]
pub fn travel_time(d: f64, v: f64, a: f64, v_cap: f64) -> f64 {
    if d <= 0.0 {
        return 0.0;
    }
    let v_cap = v_cap.max(v).max(0.1);
    if a <= 1e-9 {
        return if v > 1e-6 { d / v } else { f64::INFINITY };
    }
    let t1 = (v_cap - v) / a;
    let d1 = 0.5 * (v + v_cap) * t1;
    if d1 >= d {
        (-v + (v * v + 2.0 * a * d).sqrt()) / a
    } else {
        t1 + (d - d1) / v_cap
    }
}

/// Whether a vehicle at `s` with speed `v` can still stop at `stop_s` (braking at most
/// HARD_BRAKE). A car creeping just past the point can hold where it is.
#[inline]
pub fn can_stop(s: f64, v: f64, stop_s: f64) -> bool {
    can_stop_braking(s, v, stop_s, HARD_BRAKE)
}

/// `can_stop` braking at most `decel` [m/s^2].
#[inline]
pub fn can_stop_braking(s: f64, v: f64, stop_s: f64, decel: f64) -> bool {
    let d = stop_s - s;
    (d > 0.0 && v * v <= 2.0 * decel * d) || (v < CREEPING_SPEED && d > -1.0)
}

/// Whether a vehicle at `s` with speed `v`, still short of its stop point before the zone `z`
/// (geometric, on its route), can no longer stop there braking at most `decel` [m/s^2]: it is
/// committed to the zone (the planners keep such a vehicle's order).
#[inline]
pub fn committed_to_zone(s: f64, v: f64, z: [f64; 2], decel: f64) -> bool {
    let stop = padded(z)[0] - ZONE_MARGIN;
    s < stop && !can_stop_braking(s, v, stop, decel)
}

/// Where a vehicle of `length` on route r waits when it must yield: its stop line on a minor
/// road, just before its first conflict zone on the main road.
#[inline]
pub fn wait_point(map: &MapTables, r: usize, length: f64) -> f64 {
    let zone = map.first_zone[r] - ZONE_PAD - ZONE_MARGIN;
    if map.major[r] {
        zone
    } else {
        zone.min(map.map.route(r).stop_line_s - 0.5 * length - 0.3)
    }
}

/// Whether a vehicle at `sj` on route `rj` (lane slot `slot_j`), a sibling of route `ri` that has
/// turned off their shared approach, may still stick into ri's path ahead of `si`: it is then
/// followed like a leader until it has cleared the diverge.
#[inline]
pub fn turning_off_ahead(map: &MapTables, ri: usize, rj: usize, si: f64, sj: f64, slot_j: usize) -> bool {
    rj != ri && map.siblings[ri].contains(&rj) && slot_j > 0 && sj > si && sj <= map.diverge_clear[rj][ri]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn travel_time_matches_kinematics() {
        assert!((travel_time(10.0, 5.0, 0.0, 10.0) - 2.0).abs() < 1e-12);
        // From rest at 2 m/s^2 over 4 m: t = sqrt(2 d / a) = 2 s.
        assert!((travel_time(4.0, 0.0, 2.0, 50.0) - 2.0).abs() < 1e-12);
        // Accelerate to the cap (1 s, 1 m), then cruise 9 m at 2 m/s.
        assert!((travel_time(10.0, 0.0, 2.0, 2.0) - 5.5).abs() < 1e-12);
        assert_eq!(travel_time(5.0, 0.0, 0.0, 5.0), f64::INFINITY);
    }

    #[test]
    fn one_standing_within_a_sample_step_of_the_zone_occupies_it() {
        let z0 = 10.0; // padded start: the sampled geometric zone begins at 11 m
        assert!(stands_in_padding(10.5, 0.0, z0));
        assert!(stands_in_padding(z0 + ZONE_PAD - CONFLICT_SAMPLE_STEP - 0.01, 0.0, z0));
        // 0.02 m short of the sampled start (demand-1200-7): it may reach into the other path.
        assert!(!stands_in_padding(z0 + ZONE_PAD - 0.02, 0.0, z0));
        assert!(!stands_in_padding(10.5, 0.5, z0)); // rolling, it is on its way in
    }
}

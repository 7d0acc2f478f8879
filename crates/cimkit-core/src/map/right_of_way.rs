//! Turn classification and the static right of way between two conflicting routes.
//!
//! Rules, applied in order (German StVO / the paper's junction):
//! 1. `MinorYieldsToMajor`: a route from a minor arm yields to one from a major arm.
//! 2. `LeftTurnYieldsToOncoming`: between equal ranks, a left-turning route yields to one that
//!    does not turn left (the left turn off the main road yields to the oncoming arm).
//! 3. `RightBeforeLeft`: otherwise the route approaching from the other's right has priority.

use serde::Serialize;

use crate::map::geometry::{wrap_angle, Vec2};

/// How a route leaves the junction relative to the road it came on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Turn {
    /// Stays on the main road (major arm to major arm), however the road bends.
    FollowMainRoad,
    Straight,
    Left,
    Right,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PriorityRule {
    MinorYieldsToMajor,
    LeftTurnYieldsToOncoming,
    RightBeforeLeft,
}

/// Turns whose heading change is below this count as straight [rad].
pub const STRAIGHT_TOLERANCE: f64 = std::f64::consts::PI / 6.0;

/// Classifies a turn from the heading at the intersection entry and at the exit.
/// `main_road_exit_heading` is the exit heading of the route that follows the main road from the
/// same approach, when there is one: leaving the main road is left or right of following it.
pub fn classify_turn(
    from_major: bool,
    to_major: bool,
    entry_heading: f64,
    exit_heading: f64,
    main_road_exit_heading: Option<f64>,
) -> Turn {
    if from_major && to_major {
        return Turn::FollowMainRoad;
    }
    if let (true, Some(main)) = (from_major, main_road_exit_heading) {
        return if wrap_angle(exit_heading - main) > 0.0 { Turn::Left } else { Turn::Right };
    }
    let delta = wrap_angle(exit_heading - entry_heading);
    if delta.abs() < STRAIGHT_TOLERANCE {
        Turn::Straight
    } else if delta > 0.0 {
        Turn::Left
    } else {
        Turn::Right
    }
}

/// One side of a conflict as the rules see it.
#[derive(Debug, Clone, Copy)]
pub struct Approaching {
    pub major: bool,
    pub turn: Turn,
    /// Where the route enters the junction [m] and its heading there [rad].
    pub entry: Vec2,
    pub entry_heading: f64,
}

/// Returns whether `a` has priority over `b`, and by which rule.
pub fn priority(a: &Approaching, b: &Approaching) -> (bool, PriorityRule) {
    if a.major != b.major {
        return (a.major, PriorityRule::MinorYieldsToMajor);
    }
    let (a_left, b_left) = (a.turn == Turn::Left, b.turn == Turn::Left);
    if a_left != b_left {
        return (b_left, PriorityRule::LeftTurnYieldsToOncoming);
    }
    // b is on a's right when it lies clockwise of a's driving direction: then b goes first.
    let b_on_right = Vec2::from_angle(a.entry_heading).cross(b.entry - a.entry) < 0.0;
    (!b_on_right, PriorityRule::RightBeforeLeft)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn at(x: f64, y: f64, heading: f64, major: bool, turn: Turn) -> Approaching {
        Approaching { major, turn, entry: Vec2::new(x, y), entry_heading: heading }
    }

    #[test]
    fn the_minor_road_yields_whatever_it_does() {
        let minor = at(-5.0, -2.0, 0.0, false, Turn::Right);
        let major = at(2.0, 5.0, -FRAC_PI_2, true, Turn::Left);
        assert_eq!(priority(&major, &minor), (true, PriorityRule::MinorYieldsToMajor));
        assert_eq!(priority(&minor, &major), (false, PriorityRule::MinorYieldsToMajor));
    }

    #[test]
    fn a_left_turn_off_the_main_road_yields_to_the_oncoming_arm() {
        let east_left = at(5.0, 2.0, PI, true, Turn::Left);
        let north_through = at(-2.0, 5.0, -FRAC_PI_2, true, Turn::FollowMainRoad);
        assert_eq!(priority(&north_through, &east_left), (true, PriorityRule::LeftTurnYieldsToOncoming));
    }

    #[test]
    fn between_equals_the_vehicle_from_the_right_goes_first() {
        // Driving north from the south; the other comes from the east (our right), driving west.
        let south = at(1.0, -5.0, FRAC_PI_2, false, Turn::Straight);
        let east = at(5.0, 1.0, PI, false, Turn::Straight);
        assert_eq!(priority(&east, &south), (true, PriorityRule::RightBeforeLeft));
        assert_eq!(priority(&south, &east), (false, PriorityRule::RightBeforeLeft));
    }

    #[test]
    fn turns_are_classified_against_the_main_road_when_leaving_it() {
        assert_eq!(classify_turn(true, true, 0.0, 2.0, None), Turn::FollowMainRoad);
        // Nearly straight geometrically, but left of the main road that bends right.
        assert_eq!(classify_turn(true, false, PI - 0.4, -PI + 0.2, Some(FRAC_PI_2)), Turn::Left);
        assert_eq!(classify_turn(false, true, 0.2, FRAC_PI_2, None), Turn::Left);
        assert_eq!(classify_turn(false, true, 0.2, -0.6, None), Turn::Right);
        assert_eq!(classify_turn(false, false, 0.0, 0.1, None), Turn::Straight);
    }
}

//! The dependency rules: which lists of priority assignments give maneuvers that do not depend on
//! HDV behaviour (the paper's section III-C.2; docs/planners.md lists them). Structural rules are
//! checked before predicting, `no_wait_for_hdv` on the prediction.
//!
//! 1. `cav_pairs_only`: both vehicles of an assignment are CAVs that share a conflict zone
//!    neither has left, so no CAV is ever given priority over an HDV.
//! 2. `no_hdv_ahead`: no HDV drives ahead of the prioritized CAV on its path before the zone:
//!    the CAV's arrival would hang on that human's gap decisions and turn.
//! 3. `acyclic`: the wait-for graph (yielding -> prioritized, follower -> leader on a shared lane)
//!    has no cycle; a cycle is a deadlock.
//! 4. `expressible`: each CAV waits for at most two vehicles and goes before at most two (two
//!    waypoints, each with one preceding and one following vehicle).
//! 5. `no_wait_for_hdv`: in the prediction the prioritized CAV is never held for an HDV (its gap,
//!    or a zone the HDV occupies on any route it may take) before it has left the zone.

use crate::map::MapTables;
use crate::predict::Prediction;
use crate::scene::{Assignments, PairOrder, Scene};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    CavPairsOnly,
    NoHdvAhead,
    Acyclic,
    Expressible,
    NoWaitForHdv,
}

impl Rule {
    pub fn name(self) -> &'static str {
        match self {
            Rule::CavPairsOnly => "cav_pairs_only",
            Rule::NoHdvAhead => "no_hdv_ahead",
            Rule::Acyclic => "acyclic",
            Rule::Expressible => "expressible",
            Rule::NoWaitForHdv => "no_wait_for_hdv",
        }
    }
}

/// The zones of a and b's routes at their conflict, if they conflict: (on a, on b).
pub fn pair_zones(map: &MapTables, scene: &Scene, a: usize, b: usize) -> Option<([f64; 2], [f64; 2])> {
    PairOrder::of(map, scene, a, b).map(|o| (o.za, o.zb))
}

/// Whether `j` drives ahead of `i` on i's path, and where on i's route.
fn ahead_on_path(map: &MapTables, scene: &Scene, i: usize, j: usize) -> Option<f64> {
    let (vi, vj) = (&scene.vehicles[i], &scene.vehicles[j]);
    let at = map.map.route(vj.route).locate(vj.s);
    map.map.route(vi.route).arc_length_of(at.lane, at.lane_s).filter(|&s| s > vi.s)
}

/// Checks rules 1 to 4; the first broken one, with the assignment that breaks it.
pub fn check_structure(map: &MapTables, scene: &Scene, p: &Assignments) -> Result<(), (Rule, (usize, usize))> {
    let n = scene.vehicles.len();
    for &(a, b) in p {
        let (va, vb) = (&scene.vehicles[a], &scene.vehicles[b]);
        let open = pair_zones(map, scene, a, b).is_some_and(|(za, zb)| va.s <= za[1] && vb.s <= zb[1]);
        if !(va.cav && vb.cav && open) {
            return Err((Rule::CavPairsOnly, (a, b)));
        }
        let za = pair_zones(map, scene, a, b).unwrap().0;
        let hdv_ahead = (0..n)
            .any(|h| h != a && !scene.vehicles[h].cav && ahead_on_path(map, scene, a, h).is_some_and(|s| s < za[1]));
        if hdv_ahead {
            return Err((Rule::NoHdvAhead, (a, b)));
        }
    }
    for i in 0..n {
        let (pre, fol) = (p.iter().filter(|q| q.1 == i).count(), p.iter().filter(|q| q.0 == i).count());
        if pre > 2 || fol > 2 {
            let q = *p.iter().find(|q| q.0 == i || q.1 == i).unwrap();
            return Err((Rule::Expressible, q));
        }
    }
    // Wait-for edges among the vehicles the assignments touch and those on their lanes.
    let mut waits: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &(a, b) in p {
        waits[b].push(a);
    }
    for (i, w) in waits.iter_mut().enumerate() {
        w.extend((0..n).filter(|&j| j != i && ahead_on_path(map, scene, i, j).is_some()));
    }
    if let Some(i) = find_cycle(&waits) {
        let q = *p.iter().find(|q| q.0 == i || q.1 == i).unwrap_or(&p[0]);
        return Err((Rule::Acyclic, q));
    }
    Ok(())
}

/// A vertex on a cycle of the directed graph, if there is one (iterative three-colour DFS).
fn find_cycle(edges: &[Vec<usize>]) -> Option<usize> {
    let n = edges.len();
    let mut colour = vec![0u8; n]; // 0 new, 1 on the stack, 2 done
    for root in 0..n {
        if colour[root] != 0 {
            continue;
        }
        let mut stack = vec![(root, 0usize)];
        colour[root] = 1;
        while let Some(&mut (v, ref mut k)) = stack.last_mut() {
            if let Some(&w) = edges[v].get(*k) {
                *k += 1;
                match colour[w] {
                    1 => return Some(w),
                    0 => {
                        colour[w] = 1;
                        stack.push((w, 0));
                    }
                    _ => {}
                }
            } else {
                colour[v] = 2;
                stack.pop();
            }
        }
    }
    None
}

/// Rule 5 on a prediction made with `p`.
pub fn check_prediction(p: &Assignments, prediction: &Prediction) -> Result<(), (Rule, (usize, usize))> {
    for (&(a, b), &(leave_a, _)) in p.iter().zip(&prediction.order) {
        if prediction.last_held_by_hdv[a] > f64::NEG_INFINITY && prediction.last_held_by_hdv[a] < leave_a {
            return Err((Rule::NoWaitForHdv, (a, b)));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::find_cycle;

    #[test]
    fn cycles_are_found_and_chains_are_not() {
        assert_eq!(find_cycle(&[vec![1], vec![2], vec![]]), None);
        assert!(find_cycle(&[vec![1], vec![2], vec![0]]).is_some());
        assert!(find_cycle(&[vec![], vec![1]]).is_some());
    }
}

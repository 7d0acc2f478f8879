//! Priority assignment search (the paper's section III-C.2): from the previous cycle's list,
//! candidates that add, remove or reverse one assignment between conflicting CAVs, each predicted
//! and judged; the most efficient valid one wins.

use crate::edge::dependency::{check_prediction, check_structure, pair_zones, Rule};
use crate::map::MapTables;
use crate::predict::{Prediction, Predictor};
use crate::rules::{can_stop, padded, ZONE_MARGIN};
use crate::scene::{normalised, Assignment, Scene};

/// The paper's limit on candidates per cycle.
pub const MAX_CANDIDATES: usize = 100;
/// Efficiency cost of each assignment: the paper's 1 s penalty on maneuver complexity [s].
pub const ASSIGNMENT_COST: f64 = 1.0;

/// CAV pairs (i < j) that share a conflict zone neither has left.
pub fn conflicting_cav_pairs(predictor: &Predictor<'_>, scene: &Scene) -> Vec<Assignment> {
    let vs = &scene.vehicles;
    let mut out = Vec::new();
    for i in 0..vs.len() {
        for j in i + 1..vs.len() {
            if vs[i].cav && vs[j].cav {
                if let Some((zi, zj)) = pair_zones(predictor.map, scene, i, j) {
                    // Through once past the zone by its speed times the safety margin (see
                    // `Rules::pet_margin`): until then the other may still have to wait.
                    let m = predictor.margin;
                    if vs[i].s <= zi[1] + vs[i].v * m && vs[j].s <= zj[1] + vs[j].v * m {
                        out.push((i, j));
                    }
                }
            }
        }
    }
    out
}

/// The assignments of `previous` whose pair is among the open `pairs` (i < j).
fn still_open(previous: &[Assignment], pairs: &[Assignment]) -> Vec<Assignment> {
    previous.iter().copied().filter(|&(a, b)| pairs.contains(&(a.min(b), a.max(b)))).collect()
}

/// The assignments of the previous list whose favoured CAV can no longer stop before their zone:
/// they stay. Without its maneuver such a CAV falls back on the rules, which the prediction,
/// knowing every CAV's route, reads as going on anyway, while the CAV itself, not knowing the
/// others' routes, yields inside the junction (docs/evaluation.md, enum-041).
pub fn held(map: &MapTables, scene: &Scene, previous: &[Assignment], pairs: &[Assignment]) -> Vec<Assignment> {
    still_open(previous, pairs)
        .into_iter()
        .filter(|&(a, b)| {
            let va = &scene.vehicles[a];
            pair_zones(map, scene, a, b).is_some_and(|(za, _)| {
                let stop = padded(za)[0] - ZONE_MARGIN;
                va.s < stop && !can_stop(va.s, va.v, stop)
            })
        })
        .collect()
}

/// The candidates of one cycle: the previous list (kept to pairs still open), the least list
/// (the `held` assignments alone: empty unless one is), and one change per open pair not held;
/// at most `limit`, without repeats.
pub fn candidates(
    previous: &[Assignment],
    pairs: &[Assignment],
    held: &[Assignment],
    limit: usize,
) -> Vec<Vec<Assignment>> {
    let base = still_open(previous, pairs);
    let mut out: Vec<Vec<Assignment>> = vec![normalised(base.clone())];
    let push = |p: Vec<Assignment>, out: &mut Vec<Vec<Assignment>>| {
        let p = normalised(p);
        if out.len() < limit && !out.contains(&p) {
            out.push(p);
        }
    };
    push(held.to_vec(), &mut out);
    for &(i, j) in pairs {
        if held.contains(&(i, j)) || held.contains(&(j, i)) {
            continue;
        }
        let without: Vec<Assignment> = base.iter().copied().filter(|&q| q != (i, j) && q != (j, i)).collect();
        let with = |q: Assignment| {
            let mut p = without.clone();
            p.push(q);
            p
        };
        if base.contains(&(i, j)) {
            push(without.clone(), &mut out);
            push(with((j, i)), &mut out);
        } else if base.contains(&(j, i)) {
            push(without.clone(), &mut out);
            push(with((i, j)), &mut out);
        } else {
            push(with((i, j)), &mut out);
            push(with((j, i)), &mut out);
        }
    }
    out
}

/// How one candidate fared.
#[derive(Debug, Clone)]
pub struct Judged {
    pub assignments: Vec<Assignment>,
    /// e(P) = -1 s * |P| + sum of the integrals of v / v_max [s].
    pub efficiency: f64,
    /// Why it is invalid: a broken dependency rule, a zone violation or a broken order.
    pub invalid: Option<String>,
    pub prediction: Option<Prediction>,
}

/// Judges every candidate; structurally invalid ones are not predicted.
pub fn judge_all(predictor: &Predictor<'_>, scene: &Scene, cands: Vec<Vec<Assignment>>) -> Vec<Judged> {
    let rule =
        |r: Rule, (a, b): Assignment| format!("{} <{}, {}>", r.name(), scene.vehicles[a].id, scene.vehicles[b].id);
    let structure: Vec<_> = cands.iter().map(|p| check_structure(predictor.map, scene, p)).collect();
    let sound: Vec<Vec<Assignment>> =
        cands.iter().zip(&structure).filter(|(_, ok)| ok.is_ok()).map(|(p, _)| p.clone()).collect();
    let mut predictions = predictor.predict_many(scene, &sound).into_iter();
    cands
        .into_iter()
        .zip(structure)
        .map(|(p, ok)| {
            if let Err((r, q)) = ok {
                return Judged {
                    assignments: p,
                    efficiency: f64::NEG_INFINITY,
                    invalid: Some(rule(r, q)),
                    prediction: None,
                };
            }
            let pred = predictions.next().expect("one prediction per sound candidate");
            let invalid = if let Some((t, i, j)) = pred.violation {
                Some(format!("violation of {} and {} at +{t:.1} s", scene.vehicles[i].id, scene.vehicles[j].id))
            } else if !pred.is_valid(predictor.margin) {
                Some("assigned order not kept".to_string())
            } else {
                check_prediction(&p, &pred).err().map(|(r, q)| rule(r, q))
            };
            let efficiency = pred.efficiency - ASSIGNMENT_COST * p.len() as f64;
            Judged { assignments: p, efficiency, invalid, prediction: Some(pred) }
        })
        .collect()
}

/// A candidate that drops assignments must beat the previous cycle's list by this much [s].
pub const REVISION_MARGIN: f64 = 0.5 * ASSIGNMENT_COST;

/// The most efficient valid candidate (fewer assignments on a tie), if any is valid. A candidate
/// that drops some of the previous list (the first candidate) must beat it by `REVISION_MARGIN`
/// plus the cost of what it drops: an assignment already sent is not withdrawn just to save its
/// cost once its outcome is settled (the prediction no longer changes with it).
pub fn best(judged: &[Judged]) -> Option<&Judged> {
    let top = judged.iter().filter(|j| j.invalid.is_none()).max_by(|a, b| {
        a.efficiency.total_cmp(&b.efficiency).then_with(|| b.assignments.len().cmp(&a.assignments.len()))
    })?;
    let Some(prev) = judged.first().filter(|p| p.invalid.is_none()) else { return Some(top) };
    let dropped = prev.assignments.iter().filter(|q| !top.assignments.contains(q)).count();
    let bar = if dropped == 0 {
        prev.efficiency
    } else {
        prev.efficiency + REVISION_MARGIN + ASSIGNMENT_COST * dropped as f64
    };
    Some(if top.efficiency > bar { top } else { prev })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneVehicle;

    #[test]
    fn candidates_add_remove_and_reverse_one_assignment() {
        let pairs = [(0, 1), (0, 2)];
        let c = candidates(&[], &pairs, &[], 100);
        assert_eq!(c, vec![vec![], vec![(0, 1)], vec![(1, 0)], vec![(0, 2)], vec![(2, 0)]]);
        let c = candidates(&[(1, 0)], &pairs, &[], 100);
        assert_eq!(c[0], vec![(1, 0)]);
        assert!(c.contains(&vec![]) && c.contains(&vec![(0, 1)]));
        assert!(c.contains(&vec![(0, 2), (1, 0)]) && c.contains(&vec![(1, 0), (2, 0)]));
        // Closed pairs drop out of the previous list; the limit holds.
        assert_eq!(candidates(&[(1, 3)], &pairs, &[], 100)[0], vec![]);
        assert_eq!(candidates(&[], &pairs, &[], 3).len(), 3);
    }

    #[test]
    fn a_held_assignment_is_in_every_candidate() {
        let pairs = [(0, 1), (0, 2)];
        let c = candidates(&[(1, 0)], &pairs, &[(1, 0)], 100);
        assert!(c.iter().all(|p| p.contains(&(1, 0))), "{c:?}");
        assert!(c.contains(&vec![(1, 0)]) && c.contains(&vec![(0, 2), (1, 0)]) && c.contains(&vec![(1, 0), (2, 0)]));
    }

    #[test]
    fn an_assignment_is_held_once_its_favoured_cav_cannot_stop_before_the_zone() {
        let map = MapTables::new(crate::map::builtin::builtin_map("ulm-lehr").unwrap());
        let r = |id: &str| map.map.routes.iter().position(|x| x.id == id).unwrap();
        let scene_at = |s_ew: f64| Scene {
            t: 0.0,
            vehicles: [("E_to_W", s_ew), ("N_to_E", -25.0)]
                .iter()
                .enumerate()
                .map(|(k, &(route, s))| {
                    let route = r(route);
                    SceneVehicle { id: k as u32, cav: true, route, routes: 1 << route, s, v: 8.0, length: 4.6 }
                })
                .collect(),
        };
        let pairs = [(0, 1)];
        // E->W, favoured over N->E, 40 m out at 8 m/s: it could still stop; 1 m past the
        // entry (4 m before the padded zone) it could not.
        assert!(held(&map, &scene_at(-40.0), &[(0, 1)], &pairs).is_empty());
        assert_eq!(held(&map, &scene_at(1.0), &[(0, 1)], &pairs), vec![(0, 1)]);
        // Only assignments of the previous list, and only while their pair is open.
        assert!(held(&map, &scene_at(1.0), &[], &pairs).is_empty());
        assert!(held(&map, &scene_at(1.0), &[(0, 1)], &[]).is_empty());
    }
}

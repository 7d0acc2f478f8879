//! Priority assignment search (the paper's section III-C.2): from the previous cycle's list,
//! candidates that add, remove or reverse one assignment between conflicting CAVs, and that add
//! or reverse one together with the assignments it needs on a lane without overtaking (its
//! closure), each predicted and judged; the most efficient valid one wins.

use crate::edge::dependency::{check_prediction, check_structure, pair_zones, Rule};
use crate::map::MapTables;
use crate::predict::{Prediction, Predictor};
use crate::rules::{committed_to_zone, HARD_BRAKE};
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
            pair_zones(map, scene, a, b).is_some_and(|(za, _)| committed_to_zone(va.s, va.v, za, HARD_BRAKE))
        })
        .collect()
}

/// Whether vehicle `c` is queued behind `b`: where `b` is lies on `c`'s route, ahead of `c`.
fn queued_behind(map: &MapTables, scene: &Scene, c: usize, b: usize) -> bool {
    let (vb, vc) = (&scene.vehicles[b], &scene.vehicles[c]);
    let at = map.map.route(vb.route).locate(vb.s);
    map.map.route(vc.route).arc_length_of(at.lane, at.lane_s).is_some_and(|s| s > vc.s)
}

/// The assignment `<a, b>` with what it needs to be kept on lanes without overtaking: the CAVs
/// queued ahead of `a` also go before `b`, and `a` (and those) also before the CAVs queued behind
/// `b`, wherever their pair is open (`pairs`, i < j). A reversal that puts a minor-road CAV before
/// a major-road one is otherwise refused: the CAV behind the one that now yields still goes first.
pub fn closure(map: &MapTables, scene: &Scene, pairs: &[Assignment], (a, b): Assignment) -> Vec<Assignment> {
    let cavs = |x: usize| (0..scene.vehicles.len()).filter(move |&y| y != x && scene.vehicles[y].cav);
    let first: Vec<usize> = std::iter::once(a).chain(cavs(a).filter(|&d| queued_behind(map, scene, a, d))).collect();
    let then: Vec<usize> = std::iter::once(b).chain(cavs(b).filter(|&c| queued_behind(map, scene, c, b))).collect();
    let open = |x: usize, y: usize| pairs.contains(&(x.min(y), x.max(y)));
    let mut out = vec![(a, b)];
    for &x in &first {
        for &y in &then {
            if (x, y) != (a, b) && x != y && open(x, y) && !then.contains(&x) && !first.contains(&y) {
                out.push((x, y));
            }
        }
    }
    out
}

/// The candidates of one cycle: the previous list (kept to pairs still open), the least list
/// (the `held` assignments alone: empty unless one is), and per open pair not held its changes
/// (add, remove or reverse the one assignment, and, given the map and scene, add or reverse it
/// with its `closure`); the first `limit` without repeats, and whether more were left out (the
/// paper: "the search is limited to the first 100 priority assignments").
pub fn candidates(
    closures: Option<(&MapTables, &Scene)>,
    previous: &[Assignment],
    pairs: &[Assignment],
    held: &[Assignment],
    limit: usize,
) -> (Vec<Vec<Assignment>>, bool) {
    let base = still_open(previous, pairs);
    let mut out: Vec<Vec<Assignment>> = vec![normalised(base.clone())];
    let mut capped = false;
    let mut push = |p: Vec<Assignment>, out: &mut Vec<Vec<Assignment>>| {
        let p = normalised(p);
        if !out.contains(&p) {
            if out.len() < limit {
                out.push(p);
            } else {
                capped = true;
            }
        }
    };
    let same_pair = |x: &Assignment, y: &Assignment| x == y || (x.1, x.0) == *y;
    let with = |add: &[Assignment]| {
        let mut p: Vec<Assignment> = base.iter().copied().filter(|q| !add.iter().any(|x| same_pair(q, x))).collect();
        p.extend_from_slice(add);
        p
    };
    push(held.to_vec(), &mut out);
    // The single changes first, in pair order; then the closures of the added and reversed ones.
    let mut added = Vec::new();
    for &(i, j) in pairs {
        if held.contains(&(i, j)) || held.contains(&(j, i)) {
            continue;
        }
        let without: Vec<Assignment> = base.iter().copied().filter(|q| !same_pair(q, &(i, j))).collect();
        let new: Vec<Assignment> = if base.contains(&(i, j)) {
            push(without, &mut out);
            vec![(j, i)]
        } else if base.contains(&(j, i)) {
            push(without, &mut out);
            vec![(i, j)]
        } else {
            vec![(i, j), (j, i)]
        };
        for q in new {
            push(with(&[q]), &mut out);
            added.push(q);
        }
    }
    if let Some((map, scene)) = closures {
        for q in added {
            let closed = closure(map, scene, pairs, q);
            if closed.len() > 1 && !closed.iter().any(|c| held.iter().any(|h| same_pair(c, h) && c != h)) {
                push(with(&closed), &mut out);
            }
        }
    }
    (out, capped)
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

/// The most efficient valid candidate that changes the empty list's prediction (its efficiency
/// before the cost differs), whatever it costs; none without a valid empty list to compare with.
pub fn best_change(judged: &[Judged]) -> Option<&Judged> {
    let empty = judged.iter().find(|j| j.assignments.is_empty() && j.invalid.is_none())?.efficiency;
    let changes = |j: &&Judged| {
        j.invalid.is_none() && (j.efficiency + ASSIGNMENT_COST * j.assignments.len() as f64 - empty).abs() > 1e-9
    };
    judged.iter().filter(changes).max_by(|a, b| a.efficiency.total_cmp(&b.efficiency))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneVehicle;

    fn ulm_lehr() -> MapTables {
        MapTables::new(crate::map::builtin::builtin_map("ulm-lehr").unwrap())
    }

    /// CAVs at 8 m/s on (route, arc length), ids 0, 1, ...
    fn scene(map: &MapTables, at: &[(&str, f64)]) -> Scene {
        let r = |id: &str| map.map.routes.iter().position(|x| x.id == id).unwrap();
        let vehicles = at
            .iter()
            .enumerate()
            .map(|(k, &(route, s))| {
                let route = r(route);
                SceneVehicle { id: k as u32, cav: true, route, routes: 1 << route, s, v: 8.0, length: 4.6 }
            })
            .collect();
        Scene { t: 0.0, vehicles }
    }

    #[test]
    fn candidates_add_remove_and_reverse_one_assignment() {
        // Three CAVs on three approaches: no queue, so no change needs another.
        let map = ulm_lehr();
        let sc = scene(&map, &[("E_to_W", -30.0), ("N_to_E", -30.0), ("W_to_N", -30.0)]);
        let pairs = [(0, 1), (0, 2)];
        let c =
            |prev: &[Assignment], held: &[Assignment], limit| candidates(Some((&map, &sc)), prev, &pairs, held, limit);
        let (got, capped) = c(&[], &[], 100);
        assert_eq!(got, vec![vec![], vec![(0, 1)], vec![(1, 0)], vec![(0, 2)], vec![(2, 0)]]);
        assert!(!capped);
        let (got, _) = c(&[(1, 0)], &[], 100);
        assert_eq!(got[0], vec![(1, 0)]);
        assert!(got.contains(&vec![]) && got.contains(&vec![(0, 1)]));
        assert!(got.contains(&vec![(0, 2), (1, 0)]) && got.contains(&vec![(1, 0), (2, 0)]));
        // Closed pairs drop out of the previous list; the limit holds, and says so.
        assert_eq!(c(&[(1, 3)], &[], 100).0[0], vec![]);
        assert_eq!(c(&[], &[], 3), (vec![vec![], vec![(0, 1)], vec![(1, 0)]], true));
    }

    #[test]
    fn a_change_comes_also_with_the_assignments_the_queues_need() {
        // Two CAVs from the east (0 ahead of 1), two from the north (2 ahead of 3); east and north
        // conflict. Putting 3 before 0 needs 2 (ahead of 3) before 0 and both before 1 (behind 0).
        let map = ulm_lehr();
        let sc = scene(&map, &[("E_to_W", -30.0), ("E_to_W", -45.0), ("N_to_E", -20.0), ("N_to_E", -35.0)]);
        let pairs = [(0, 2), (0, 3), (1, 2), (1, 3)];
        assert_eq!(closure(&map, &sc, &pairs, (3, 0)), vec![(3, 0), (3, 1), (2, 0), (2, 1)]);
        assert_eq!(closure(&map, &sc, &pairs, (0, 2)), vec![(0, 2), (0, 3)]);
        assert_eq!(closure(&map, &sc, &pairs, (1, 2)), vec![(1, 2), (1, 3), (0, 2), (0, 3)]);
        // Pairs no longer open are left out.
        assert_eq!(closure(&map, &sc, &[(0, 2)], (2, 0)), vec![(2, 0)]);
        let (got, _) = candidates(Some((&map, &sc)), &[], &pairs, &[], 100);
        assert!(!candidates(None, &[], &pairs, &[], 100).0.contains(&vec![(0, 2), (0, 3)]));
        assert!(got.contains(&vec![(0, 2)]) && got.contains(&vec![(0, 2), (0, 3)]));
        assert!(got.contains(&normalised(vec![(3, 0), (3, 1), (2, 0), (2, 1)])));
    }

    #[test]
    fn a_held_assignment_is_in_every_candidate() {
        let map = ulm_lehr();
        let sc = scene(&map, &[("E_to_W", -30.0), ("N_to_E", -30.0), ("W_to_N", -30.0)]);
        let pairs = [(0, 1), (0, 2)];
        let (c, _) = candidates(Some((&map, &sc)), &[(1, 0)], &pairs, &[(1, 0)], 100);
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

    #[test]
    fn the_best_change_is_taken_at_a_loss_and_never_a_confirmation() {
        let j = |assignments: Vec<Assignment>, efficiency: f64, invalid: Option<&str>| Judged {
            assignments,
            efficiency,
            invalid: invalid.map(str::to_string),
            prediction: None,
        };
        // The empty list 50 s; (0, 1) confirms its prediction (49 s is 50 s less its cost),
        // (1, 0) loses 2 s before its cost, (0, 2) was refused.
        let judged = vec![
            j(vec![], 50.0, None),
            j(vec![(0, 1)], 49.0, None),
            j(vec![(1, 0)], 47.0, None),
            j(vec![(0, 2)], 60.0, Some("violation")),
        ];
        assert!(best(&judged).unwrap().assignments.is_empty());
        assert_eq!(best_change(&judged).unwrap().assignments, vec![(1, 0)]);
        assert!(best_change(&judged[..2]).is_none());
        assert!(best_change(&judged[1..]).is_none(), "no valid empty list to compare with");
    }
}

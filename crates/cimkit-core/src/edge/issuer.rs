//! Maneuver ids and updates: a planner hands each CAV a maneuver id, revises it with growing
//! update ids, and withdraws it when its constraints vanish (the research group's
//! maneuver coordination message, uulm-mrm/v2x_etsi_asn1 `TS103561_LUKAS_MCM.asn`).

use std::collections::HashMap;

use super::derive::Constraints;
use super::maneuver::Maneuver;
use crate::scene::Scene;

#[derive(Debug, Clone)]
struct Issued {
    maneuver_id: u32,
    update_id: u32,
    signature: (Vec<u32>, Vec<u32>),
}

/// How many cycles a withdrawal is sent in all. A maneuver under way is sent again every cycle,
/// so a lost update is repaired by the next; a withdrawal sent once and lost left the CAV on its
/// old maneuver until it could no longer meet it (rand-149, opt, 25 % message loss: the CAV it
/// had let go first then went by the rules into it). Repeats are harmless: a CAV drops a
/// withdrawal that does not name the maneuver it holds.
pub const WITHDRAWAL_CYCLES: u32 = 5;

/// The maneuver ids a planner has handed out, so that revisions and withdrawals follow them.
#[derive(Debug, Clone)]
pub struct Issuer {
    issued: HashMap<u32, Issued>,
    /// Withdrawn maneuvers still to be sent: (maneuver id, last update id sent, sends left).
    withdrawn: HashMap<u32, (u32, u32, u32)>,
    next: u32,
}

impl Default for Issuer {
    fn default() -> Self {
        Self { issued: HashMap::new(), withdrawn: HashMap::new(), next: 1 }
    }
}

impl Issuer {
    /// Maneuver ids: a CAV keeps its maneuver id while it waits for and goes before the same
    /// vehicles (each revision gets the next update id); new partners make a new maneuver.
    pub fn issue(&mut self, scene: &Scene, constraints: Vec<Constraints>) -> Vec<Maneuver> {
        let mut out = Vec::new();
        let constrained: Vec<u32> = constraints.iter().map(|c| c.vehicle).collect();
        // Withdraw what no longer holds, from CAVs still in the scene; each withdrawal goes out
        // in WITHDRAWAL_CYCLES cycles, this one first, until the CAV gets a new maneuver or leaves.
        let present: Vec<u32> = scene.vehicles.iter().map(|v| v.id).collect();
        let withdrawn = &mut self.withdrawn;
        self.issued.retain(|vehicle, m| {
            if constrained.contains(vehicle) {
                return true;
            }
            if present.contains(vehicle) {
                withdrawn.insert(*vehicle, (m.maneuver_id, m.update_id, WITHDRAWAL_CYCLES));
            }
            false
        });
        self.withdrawn.retain(|vehicle, (maneuver_id, update_id, left)| {
            if constrained.contains(vehicle) || !present.contains(vehicle) {
                return false;
            }
            *update_id += 1;
            *left -= 1;
            out.push(Maneuver {
                vehicle: *vehicle,
                maneuver_id: *maneuver_id,
                update_id: *update_id,
                waypoints: Vec::new(),
            });
            *left > 0
        });
        for c in constraints {
            let signature = (c.preceding.clone(), c.following.clone());
            let entry = match self.issued.get(&c.vehicle) {
                Some(m) if m.signature == signature => {
                    Issued { maneuver_id: m.maneuver_id, update_id: m.update_id + 1, signature }
                }
                _ => {
                    self.next += 1;
                    Issued { maneuver_id: self.next - 1, update_id: 0, signature }
                }
            };
            out.push(Maneuver {
                vehicle: c.vehicle,
                maneuver_id: entry.maneuver_id,
                update_id: entry.update_id,
                waypoints: c.waypoints,
            });
            self.issued.insert(c.vehicle, entry);
        }
        out.sort_by_key(|m| m.vehicle);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edge::Waypoint;
    use crate::scene::SceneVehicle;

    fn scene(ids: &[u32]) -> Scene {
        let vehicles = ids
            .iter()
            .map(|&id| SceneVehicle { id, cav: true, route: 0, routes: 1, s: 0.0, v: 0.0, length: 4.6 })
            .collect();
        Scene { t: 0.0, vehicles }
    }

    fn waits_for(vehicle: u32, other: u32) -> Constraints {
        let w = Waypoint { s: 5.0, t_min: 1.0, t_max: 9.0, preceding: Some(other), following: None };
        Constraints { vehicle, preceding: vec![other], following: vec![], waypoints: vec![w] }
    }

    #[test]
    fn a_withdrawal_is_sent_again_for_a_few_cycles_and_then_no_more() {
        let (mut issuer, sc) = (Issuer::default(), scene(&[1, 2]));
        let first = issuer.issue(&sc, vec![waits_for(1, 2)]);
        assert_eq!(first.len(), 1);
        let id = first[0].maneuver_id;
        let sent: Vec<Vec<Maneuver>> = (0..WITHDRAWAL_CYCLES + 2).map(|_| issuer.issue(&sc, vec![])).collect();
        for (k, cycle) in sent.iter().enumerate() {
            if (k as u32) < WITHDRAWAL_CYCLES {
                assert_eq!(cycle.len(), 1, "cycle {k}: {cycle:?}");
                let m = &cycle[0];
                assert!(m.is_withdrawal() && m.maneuver_id == id && m.update_id == k as u32 + 1, "{m:?}");
            } else {
                assert!(cycle.is_empty(), "cycle {k}: {cycle:?}");
            }
        }
    }

    #[test]
    fn a_new_maneuver_or_leaving_ends_the_repeats() {
        let (mut issuer, sc) = (Issuer::default(), scene(&[1, 2]));
        issuer.issue(&sc, vec![waits_for(1, 2)]);
        assert!(issuer.issue(&sc, vec![])[0].is_withdrawal());
        let again = issuer.issue(&sc, vec![waits_for(1, 2)]);
        assert_eq!(again.len(), 1, "{again:?}");
        assert!(!again[0].is_withdrawal());
        assert!(issuer.issue(&sc, vec![])[0].is_withdrawal());
        assert!(issuer.issue(&scene(&[2]), vec![]).is_empty(), "vehicle 1 has left");
    }
}

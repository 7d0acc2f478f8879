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

/// The maneuver ids a planner has handed out, so that revisions and withdrawals follow them.
#[derive(Debug, Clone)]
pub struct Issuer {
    issued: HashMap<u32, Issued>,
    next: u32,
}

impl Default for Issuer {
    fn default() -> Self {
        Self { issued: HashMap::new(), next: 1 }
    }
}

impl Issuer {
    /// Maneuver ids: a CAV keeps its maneuver id while it waits for and goes before the same
    /// vehicles (each revision gets the next update id); new partners make a new maneuver.
    pub fn issue(&mut self, scene: &Scene, constraints: Vec<Constraints>) -> Vec<Maneuver> {
        let mut out = Vec::new();
        let constrained: Vec<u32> = constraints.iter().map(|c| c.vehicle).collect();
        // Withdraw what no longer holds, from CAVs still in the scene.
        let present: Vec<u32> = scene.vehicles.iter().map(|v| v.id).collect();
        self.issued.retain(|vehicle, m| {
            if constrained.contains(vehicle) {
                return true;
            }
            if present.contains(vehicle) {
                out.push(Maneuver {
                    vehicle: *vehicle,
                    maneuver_id: m.maneuver_id,
                    update_id: m.update_id + 1,
                    waypoints: Vec::new(),
                });
            }
            false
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

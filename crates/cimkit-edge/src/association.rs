//! Which perceived objects are which road users. Sensors number their objects each in their own
//! id space, so an object is known by (sender, object id); a vehicle seen by two sensors, or a
//! connected vehicle that is also perceived, is one road user. Each cycle the objects are
//! matched, by where they are and how they move at the cycle's time, against the statuses
//! (a vehicle's own word is preferred: an object within the gates of one is that vehicle) and
//! against the other senders' objects (one road user per match, under one stable id).

use std::collections::{BTreeMap, HashMap, HashSet};

/// Two sightings are one road user when, brought to the same time at constant velocity, their
/// positions lie within this distance [m] ...
pub const GATE_DISTANCE: f64 = 2.5;
/// ... and their velocities within this difference [m/s]. Vehicles this close that move alike
/// would overlap (cars are 4-5 m long); one lane over (3 m and more) or one behind the other
/// stays apart. A sensor's noise (tenths of a metre, of a m/s) is well inside.
pub const GATE_SPEED: f64 = 2.0;

/// The first id handed to a road user whose sender's object id is already taken [0x8000_0000,
/// u32::MAX]: the simulator's and the pilot site's ids stay below.
pub const FIRST_OWN_ID: u32 = 0x8000_0000;

/// A perceived object's identity: its sender and the sender's id for it.
pub type ObjectKey = (u32, u32);

/// Where a road user is and how it moves, with when that was measured [m, m/s, ms].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    pub t_ms: u64,
}

impl Sighting {
    fn at(&self, t_ms: u64) -> (f64, f64) {
        let dt = (t_ms as f64 - self.t_ms as f64) / 1e3;
        (self.x + self.vx * dt, self.y + self.vy * dt)
    }

    /// Within both gates of `other`, compared at the later of the two times.
    pub fn matches(&self, other: &Sighting) -> bool {
        let t = self.t_ms.max(other.t_ms);
        let ((ax, ay), (bx, by)) = (self.at(t), other.at(t));
        (ax - bx).hypot(ay - by) <= GATE_DISTANCE && (self.vx - other.vx).hypot(self.vy - other.vy) <= GATE_SPEED
    }
}

/// What a perceived object is this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Identity {
    /// The connected vehicle of this station id, which speaks for itself.
    Station(u32),
    /// A road user only the perception sees, under this id.
    Track(u32),
}

/// The road-user id each perceived object has been given; kept from cycle to cycle, so a road
/// user keeps its id (the planners follow vehicles by id) while any of its senders sees it.
#[derive(Debug, Clone, Default)]
pub struct Tracks {
    ids: HashMap<ObjectKey, u32>,
    next_own: u32,
}

impl Tracks {
    /// Forgets an object (not heard of for the site's retention).
    pub fn forget(&mut self, key: &ObjectKey) {
        self.ids.remove(key);
    }

    /// How many objects have an id.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The identity of each object (in the order given) among the connected vehicles
    /// `stations` (id and sighting), each object matched at most once per station.
    pub fn associate(&mut self, stations: &[(u32, Sighting)], objects: &[(ObjectKey, Sighting)]) -> Vec<Identity> {
        let mut out = vec![Identity::Track(0); objects.len()];
        let station_ids: HashSet<u32> = stations.iter().map(|s| s.0).collect();
        // The vehicles' own word first: an object within the gates of a status is that vehicle.
        let mut unclaimed = Vec::new();
        for (k, (_, o)) in objects.iter().enumerate() {
            match stations.iter().find(|(_, s)| s.matches(o)) {
                Some(&(id, _)) => out[k] = Identity::Station(id),
                None => unclaimed.push(k),
            }
        }
        // Objects with an id keep it while they still match the id's other sightings and no
        // connected vehicle has taken it; two of one sender are never one road user (a sensor
        // does not see a vehicle twice).
        let mut members: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        let mut new = Vec::new();
        for &k in &unclaimed {
            let (key, o) = objects[k];
            let joins = |id: u32, members: &BTreeMap<u32, Vec<usize>>| {
                !station_ids.contains(&id)
                    && members.get(&id).is_none_or(|m| {
                        m.iter().all(|&j| objects[j].0 .0 != key.0) && m.iter().any(|&j| objects[j].1.matches(&o))
                    })
            };
            match self.ids.get(&key) {
                Some(&id) if joins(id, &members) => members.entry(id).or_default().push(k),
                _ => new.push(k),
            }
        }
        for k in new {
            let (key, o) = objects[k];
            let fits = members.iter().find(|(_, m)| {
                m.iter().all(|&j| objects[j].0 .0 != key.0) && m.iter().any(|&j| objects[j].1.matches(&o))
            });
            let id = match fits {
                Some((&id, _)) => id,
                None => self.free_id(key.1, &station_ids, &members),
            };
            self.ids.insert(key, id);
            members.entry(id).or_default().push(k);
        }
        for (id, m) in members {
            for k in m {
                out[k] = Identity::Track(id);
            }
        }
        out
    }

    /// The sender's own id when no other road user has it, else the next of the site's own.
    fn free_id(&mut self, wanted: u32, stations: &HashSet<u32>, members: &BTreeMap<u32, Vec<usize>>) -> u32 {
        let taken = |id: u32, ids: &HashMap<ObjectKey, u32>| {
            stations.contains(&id) || members.contains_key(&id) || ids.values().any(|&v| v == id)
        };
        if !taken(wanted, &self.ids) {
            return wanted;
        }
        loop {
            let id = FIRST_OWN_ID + self.next_own;
            self.next_own = (self.next_own + 1) % FIRST_OWN_ID;
            if !taken(id, &self.ids) {
                return id;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seen(x: f64, vx: f64) -> Sighting {
        Sighting { x, y: 0.0, vx, vy: 0.0, t_ms: 1_000 }
    }

    #[test]
    fn the_gates_compare_at_one_time() {
        let a = seen(0.0, 10.0);
        // 100 ms later and 1 m further on: the same vehicle.
        assert!(a.matches(&Sighting { x: 1.0, t_ms: 1_100, ..a }));
        assert!(!a.matches(&seen(3.0, 10.0)), "3 m apart");
        assert!(!a.matches(&seen(0.0, 7.0)), "3 m/s apart");
    }

    #[test]
    fn ids_are_scoped_by_sender_and_kept() {
        let mut t = Tracks::default();
        // Two sensors call two different vehicles "5", and one of them also sees a CAV.
        let objects = [((1, 5), seen(0.0, 10.0)), ((2, 5), seen(50.0, 10.0)), ((2, 6), seen(100.2, 8.1))];
        let cav = [(7, seen(100.0, 8.0))];
        let ids = t.associate(&cav, &objects);
        assert_eq!(ids[0], Identity::Track(5));
        assert!(matches!(ids[1], Identity::Track(id) if id >= FIRST_OWN_ID));
        assert_eq!(ids[2], Identity::Station(7));
        // Next cycle the same, and a third sensor's sighting of the first vehicle joins it.
        let again = t.associate(&cav, &[objects[0], objects[1], ((3, 40), seen(0.3, 9.8))]);
        assert_eq!(again[..2], ids[..2]);
        assert_eq!(again[2], Identity::Track(5));
    }

    #[test]
    fn one_sender_never_sees_one_vehicle_twice_and_parted_sightings_part() {
        let mut t = Tracks::default();
        let ids = t.associate(&[], &[((1, 1), seen(0.0, 10.0)), ((1, 2), seen(0.5, 10.0))]);
        assert_ne!(ids[0], ids[1]);
        // Two senders' sightings joined, then apart: the one that left gets its own id.
        let mut t = Tracks::default();
        let first = t.associate(&[], &[((1, 1), seen(0.0, 10.0)), ((2, 9), seen(0.2, 10.0))]);
        assert_eq!(first[0], first[1]);
        let later = t.associate(&[], &[((1, 1), seen(0.0, 10.0)), ((2, 9), seen(20.0, 10.0))]);
        assert_ne!(later[0], later[1]);
    }
}

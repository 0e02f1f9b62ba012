//! Contact and sensor events of the testbed world, classified for scoring (paper II: the
//! gripper's three cradles must take the gear's three points, A the front gear and the
//! rear tires B, C, with nothing else touching; paper V-A: the mechanism tolerates 4 mm).
//!
//! Every [`crate::testbed::Testbed::step`] runs Rapier with a [`Collector`] (an
//! [`EventHandler`] that gathers the step's raw collision starts and contact forces into a
//! `Mutex<Vec>`), then [`classify`] turns them into [`ContactEvent`]s through the
//! testbed's collider → [`ColliderInfo`] map:
//!
//! - [`ContactKind::TireInCradleZone`]: a gear keypoint's marker (a tiny solid ball at A, B
//!   or C that only the capture zones see) entered its cradle's capture-zone sensor.
//! - [`ContactKind::UndesiredCollision`]: a solid contact started between the target side
//!   (a tire, the target platform) and the chaser side (a cradle, the chaser platform),
//!   unless it is a tire on its own cradle while that cradle's keypoint is inside its zone
//!   (a seated tire).
//!
//! Units: times in s, speeds in mm/s, forces in N (the world itself is in metres, see
//! [`crate::rig`]). Frames: the contact point and the bodies' velocities are taken in
//! the Rapier world (z up); only their magnitudes leave this module. Events of one step are
//! sorted by time, then names, then kind, so the output is deterministic whatever order
//! Rapier reports them in.
use std::collections::HashMap;
use std::sync::Mutex;

use glam::Vec3;
use rapier3d::prelude::{
    ColliderHandle, ColliderSet, CollisionEvent, ContactPair, EventHandler, NarrowPhase, Real,
    RigidBodySet, SoftBodySet, SoftBodyTearEvent,
};
use serde::Serialize;

use super::rig::MM_PER_M;

/// The gear's three keypoints (paper III-A1): A the front gear (between its two tires),
/// B and C the rear tires; names by index.
pub const KEYPOINT_NAMES: [&str; 3] = ["front", "rear_b", "rear_c"];

/// What a collider is, for classification.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ColliderRole {
    /// One of the four tires, in `TireId::ALL` order; its keypoint is [`tire_keypoint`].
    Tire(usize),
    /// The marker ball at keypoint `k` (0 = A, 1 = B, 2 = C): seen only by the zones.
    Keypoint(usize),
    /// A collider of the target platform (plates, legs).
    TargetPlatform,
    /// Cradle `k` of the gripper, under keypoint `k`.
    Cradle(usize),
    /// The capture-zone sensor of cradle `k`.
    Zone(usize),
    /// The docking mechanism's frame under the cradles (paper Fig. 8: height H_C, its
    /// foremost point a_c from O3 at β0 to its bottom plane).
    Mechanism,
    /// A collider of the chaser platform (plates, legs).
    ChaserPlatform,
    /// The gear's structure around the tires: belly, struts, axles
    /// ([`crate::gear_parts`]).
    GearStructure(super::gear_parts::GearPart),
    /// The navigation camera's bracket on the chaser's base (fixed).
    CameraMount,
}

impl ColliderRole {
    /// The target side: tires, keypoint markers, the gear's structure, the target platform.
    pub fn is_target_side(self) -> bool {
        matches!(
            self,
            Self::Tire(_) | Self::Keypoint(_) | Self::TargetPlatform | Self::GearStructure(_)
        )
    }
}

/// The keypoint (0 = A, 1 = B, 2 = C) a tire (in `TireId::ALL` order) belongs to.
pub fn tire_keypoint(tire: usize) -> usize {
    match tire {
        0 | 1 => 0,
        2 => 1,
        _ => 2,
    }
}

/// A collider's name (e.g. `target.tire.front_right`) and role.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ColliderInfo {
    /// Name for logs.
    pub name: String,
    /// Role for classification.
    pub role: ColliderRole,
}

/// What happened.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ContactKind {
    /// The keypoint of `tire` (`front`, `rear_b`, `rear_c`: [`KEYPOINT_NAMES`]) entered its
    /// cradle's capture zone.
    TireInCradleZone {
        /// The keypoint's name.
        tire: &'static str,
    },
    /// A solid contact between the two vehicles outside the capture zones.
    UndesiredCollision,
}

/// One classified event.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactEvent {
    /// Simulated time at the end of the step that saw it, s.
    pub t_s: f64,
    /// What happened.
    pub kind: ContactKind,
    /// The two colliders' names, target side first.
    pub bodies: (String, String),
    /// Speed of the chaser-side body relative to the target-side body at the contact
    /// point when it began, mm/s.
    pub relative_speed_mm_s: f64,
    /// Total contact force of the pair in that step, N (0 for sensor events).
    pub force_n: f64,
}

/// A raw collision start seen during one step.
#[derive(Debug, Clone, Copy)]
struct RawStart {
    c1: ColliderHandle,
    c2: ColliderHandle,
    sensor: bool,
    /// Relative speed at the contact point, m/s.
    speed_m_s: f32,
}

#[derive(Debug, Default)]
struct Raw {
    starts: Vec<RawStart>,
    /// Contact force magnitude per pair in this step, N.
    forces: Vec<(ColliderHandle, ColliderHandle, f32)>,
    stops: Vec<(ColliderHandle, ColliderHandle)>,
}

/// The event handler of one step: collects collision starts (with the relative speed at
/// the deepest contact point) and contact forces.
#[derive(Debug, Default)]
pub struct Collector {
    raw: Mutex<Raw>,
    /// Solid contacts between the vehicles that started but have pushed no force yet (a
    /// contact starts within Rapier's prediction distance, before the surfaces touch).
    pending: Vec<RawStart>,
    /// A seated tire pressing its own cradle harder than this is a collision, N
    /// (`None`: no limit).
    force_limit_n: Option<f64>,
}

impl Collector {
    /// A collector that scores a seated tire pressing its cradle above `limit_n` as a
    /// collision.
    pub fn with_force_limit(limit_n: f64) -> Self {
        Self {
            force_limit_n: Some(limit_n),
            ..Self::default()
        }
    }
}

impl Collector {
    fn with_raw(&self, f: impl FnOnce(&mut Raw)) {
        // A poisoned lock only means a panic elsewhere; keep collecting.
        let mut guard = match self.raw.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        f(&mut guard);
    }
}

impl EventHandler for Collector {
    fn handle_collision_event(
        &self,
        bodies: &RigidBodySet,
        colliders: &ColliderSet,
        event: CollisionEvent,
        contact_pair: Option<&ContactPair>,
    ) {
        let (c1, c2, flags) = match event {
            CollisionEvent::Started(c1, c2, flags) => (c1, c2, flags),
            CollisionEvent::Stopped(c1, c2, _) => {
                self.with_raw(|raw| raw.stops.push((c1, c2)));
                return;
            }
        };
        let (Some(a), Some(b)) = (colliders.get(c1), colliders.get(c2)) else {
            return;
        };
        // The contact point: the deepest contact, else midway between the colliders.
        let point = contact_pair
            .and_then(|p| p.find_deepest_contact())
            .map(|(_, c)| a.position().transform_point(c.local_p1))
            .unwrap_or_else(|| (a.translation() + b.translation()) * 0.5);
        let velocity = |parent: Option<rapier3d::prelude::RigidBodyHandle>| {
            parent
                .and_then(|h| bodies.get(h))
                .map_or(Vec3::ZERO, |body| body.velocity_at_point(point))
        };
        let speed_m_s = (velocity(b.parent()) - velocity(a.parent())).length();
        let sensor = flags.contains(rapier3d::prelude::CollisionEventFlags::SENSOR);
        self.with_raw(|raw| {
            raw.starts.push(RawStart {
                c1,
                c2,
                sensor,
                speed_m_s,
            })
        });
    }

    fn handle_contact_force_event(
        &self,
        _dt: Real,
        _bodies: &RigidBodySet,
        _colliders: &ColliderSet,
        contact_pair: &ContactPair,
        total_force_magnitude: Real,
    ) {
        self.with_raw(|raw| {
            raw.forces.push((
                contact_pair.collider1,
                contact_pair.collider2,
                total_force_magnitude,
            ))
        });
    }

    fn handle_soft_body_tear_event(&self, _soft_bodies: &SoftBodySet, _event: &SoftBodyTearEvent) {}
}

impl Collector {
    /// Takes the events collected so far and classifies them at time `t_s` (see
    /// [`classify`]).
    pub fn drain(
        &mut self,
        t_s: f64,
        names: &HashMap<ColliderHandle, ColliderInfo>,
        zones: &[ColliderHandle; 3],
        markers: &[ColliderHandle; 3],
        narrow_phase: &NarrowPhase,
    ) -> Vec<ContactEvent> {
        let mut raw = Raw::default();
        self.with_raw(|r| std::mem::swap(r, &mut raw));
        // Whether keypoint k is inside its zone now (a seated tire is no collision).
        let seated: [bool; 3] = std::array::from_fn(|k| {
            narrow_phase
                .intersection_pair(zones[k], markers[k])
                .unwrap_or(false)
        });
        let same = |a: &RawStart, (c1, c2): (ColliderHandle, ColliderHandle)| {
            (a.c1, a.c2) == (c1, c2) || (a.c1, a.c2) == (c2, c1)
        };
        // Starts and stops within one step cancel; then the new starts join the pending.
        let mut starts = raw.starts;
        for &stop in &raw.stops {
            self.pending.retain(|p| !same(p, stop));
            starts.retain(|p| p.sensor || !same(p, stop));
        }
        let (sensors, solids): (Vec<RawStart>, Vec<RawStart>) =
            starts.into_iter().partition(|s| s.sensor);
        self.pending.extend(solids);
        let (events, done) = classify(
            t_s,
            &sensors,
            &self.pending,
            &raw.forces,
            names,
            seated,
            self.force_limit_n.unwrap_or(f64::INFINITY),
        );
        self.pending = self
            .pending
            .iter()
            .zip(done)
            .filter(|(_, d)| !d)
            .map(|(p, _)| *p)
            .collect();
        events
    }
}

/// Classifies one step's sensor starts and the pending solid contacts (see the module
/// docs): a pending contact becomes an event in the first step it carries a force.
/// `seated[k]`: keypoint k is in its zone. Returns the events, sorted, and for each pending
/// contact whether it is done (reported, or not between the two vehicles).
fn classify(
    t_s: f64,
    sensors: &[RawStart],
    pending: &[RawStart],
    forces: &[(ColliderHandle, ColliderHandle, f32)],
    names: &HashMap<ColliderHandle, ColliderInfo>,
    seated: [bool; 3],
    force_limit_n: f64,
) -> (Vec<ContactEvent>, Vec<bool>) {
    // Target side first; `None` unless one collider is on each side.
    let sides = |s: &RawStart| {
        let (i1, i2) = (names.get(&s.c1)?, names.get(&s.c2)?);
        let (t, c) = if i1.role.is_target_side() {
            (i1, i2)
        } else {
            (i2, i1)
        };
        (t.role.is_target_side() && !c.role.is_target_side()).then_some((t, c))
    };
    let event = |s: &RawStart, kind, t: &ColliderInfo, c: &ColliderInfo, force_n| ContactEvent {
        t_s,
        kind,
        bodies: (t.name.clone(), c.name.clone()),
        relative_speed_mm_s: f64::from(s.speed_m_s) * MM_PER_M,
        force_n,
    };
    let mut out = Vec::new();
    for s in sensors {
        if let Some((t, c)) = sides(s)
            && let (ColliderRole::Keypoint(k), ColliderRole::Zone(z)) = (t.role, c.role)
            && k == z
        {
            let kind = ContactKind::TireInCradleZone {
                tire: KEYPOINT_NAMES[k],
            };
            out.push(event(s, kind, t, c, 0.0));
        }
    }
    let done = pending
        .iter()
        .map(|s| {
            let Some((t, c)) = sides(s) else {
                return true;
            };
            let force_n: f64 = forces
                .iter()
                .filter(|(a, b, _)| (*a, *b) == (s.c1, s.c2) || (*a, *b) == (s.c2, s.c1))
                .map(|(_, _, f)| f64::from(*f))
                .sum();
            if force_n <= 0.0 || force_n.is_nan() {
                return false;
            }
            if let (ColliderRole::Tire(tire), ColliderRole::Cradle(k)) = (t.role, c.role)
                && tire_keypoint(tire) == k
                && seated[k]
                && force_n <= force_limit_n
            {
                // A seated tire guided by its own cradle within the force limit: wait (it
                // may push on after leaving the zone, or harder).
                return false;
            }
            out.push(event(s, ContactKind::UndesiredCollision, t, c, force_n));
            true
        })
        .collect();
    sort_events(&mut out);
    (out, done)
}

/// Sorts events by time, then names, then kind (sensor events first): a deterministic
/// order for output.
pub fn sort_events(events: &mut [ContactEvent]) {
    let rank = |k: &ContactKind| match k {
        ContactKind::TireInCradleZone { .. } => 0,
        ContactKind::UndesiredCollision => 1,
    };
    events.sort_by(|a, b| {
        a.t_s
            .total_cmp(&b.t_s)
            .then_with(|| a.bodies.cmp(&b.bodies))
            .then_with(|| rank(&a.kind).cmp(&rank(&b.kind)))
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(name: &str, role: ColliderRole) -> ColliderInfo {
        ColliderInfo {
            name: name.to_owned(),
            role,
        }
    }

    #[test]
    fn classification_follows_the_roles() {
        let h = |i: u32| ColliderHandle::from_raw_parts(i, 0);
        let mut names = HashMap::new();
        names.insert(h(0), info("target.tire.rear_b", ColliderRole::Tire(2)));
        names.insert(
            h(1),
            info("chaser.gripper.cradle_b", ColliderRole::Cradle(1)),
        );
        names.insert(
            h(2),
            info("target.gear.keypoint_b", ColliderRole::Keypoint(1)),
        );
        names.insert(h(3), info("chaser.gripper.zone_b", ColliderRole::Zone(1)));
        names.insert(h(4), info("chaser.leg3", ColliderRole::ChaserPlatform));
        let start = |c1, c2, sensor| RawStart {
            c1,
            c2,
            sensor,
            speed_m_s: 0.01,
        };
        let starts = [start(h(1), h(0), false), start(h(3), h(2), true)];
        let forces = [(h(0), h(1), 2.0), (h(1), h(0), 1.0)];
        let (sensors, solids): (Vec<RawStart>, Vec<RawStart>) =
            starts.into_iter().partition(|s| s.sensor);
        let (ev, done) = classify(0.5, &sensors, &solids, &forces, &names, [false; 3], 140.0);
        assert_eq!(done, [true]);
        assert_eq!(ev.len(), 2);
        // Sorted by names: keypoint_b < tire.rear_b.
        assert_eq!(ev[0].kind, ContactKind::TireInCradleZone { tire: "rear_b" });
        assert_eq!(ev[1].bodies.1, "chaser.gripper.cradle_b");
        assert_eq!(ev[1].kind, ContactKind::UndesiredCollision);
        assert!((ev[1].force_n - 3.0).abs() < 1e-9);
        assert!((ev[1].relative_speed_mm_s - 10.0).abs() < 1e-4);
        // No force yet: still pending (the tire-leg pair carries none here).
        let with_leg = [solids[0], start(h(0), h(4), false)];
        let (ev, done) = classify(0.5, &[], &with_leg, &forces, &names, [false; 3], 140.0);
        assert_eq!((ev.len(), done), (1, vec![true, false]));
        // A seated tire on its own cradle is no collision, within the force limit.
        let seated = [false, true, false];
        let (ev, done) = classify(0.5, &[], &solids, &forces, &names, seated, 140.0);
        assert!(ev.is_empty());
        assert_eq!(done, [false]);
        // Pressing harder than the limit (3 N here against 2.5 N) is one.
        let (ev, done) = classify(0.5, &[], &solids, &forces, &names, seated, 2.5);
        assert_eq!(ev.len(), 1);
        assert_eq!(ev[0].kind, ContactKind::UndesiredCollision);
        assert_eq!(done, [true]);
    }
}

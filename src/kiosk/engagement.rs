//! Choosing the shopper among the bodies the sensor reports.
//!
//! Rules: a body counts only when its torso is tracked and its HipCenter is
//! inside the engagement zone (distance range from the sensor, lateral
//! window). A newcomer engages after staying in the zone for
//! `engage_after_ms` (people walking past are ignored). The engaged shopper
//! keeps the mirror while inside the zone widened by `hysteresis_m`; another
//! body takes over only when the shopper is gone or the other is closer by
//! more than `hysteresis_m`. A shopper unseen for `lost_after_ms` is lost.
//!
//! Allocates nothing: candidates are tracked in a fixed array.

use crate::hw::{Body, MAX_BODIES, SkeletonFrame};
use crate::skeleton::Joint;
use crate::skeleton::zone::EngagementZone;

/// What the engagement rules decided for one skeleton frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Choice {
    /// Nobody engaged.
    Nobody,
    /// A body is in the zone but has not dwelt long enough yet.
    Approaching,
    /// The shopper (position in the frame's bodies and tracking id), and
    /// whether they just took over the mirror.
    Shopper { index: usize, id: u32, is_new: bool },
    /// The engaged shopper is not visible this frame but not lost yet.
    Missing,
}

#[derive(Clone, Copy, Debug, Default)]
struct Dweller {
    id: u32,
    since_ms: f64,
    seen_ms: f64,
    used: bool,
}

/// The engagement state across frames.
#[derive(Clone, Debug)]
pub struct Engagement {
    zone: EngagementZone,
    shopper: Option<u32>,
    shopper_seen_ms: f64,
    dwellers: [Dweller; MAX_BODIES],
}

impl Engagement {
    pub fn new(zone: &EngagementZone) -> Self {
        Engagement {
            zone: zone.clone(),
            shopper: None,
            shopper_seen_ms: 0.0,
            dwellers: [Dweller::default(); MAX_BODIES],
        }
    }

    /// Replaces the zone (live reload); keeps the engaged shopper.
    pub fn set_zone(&mut self, zone: &EngagementZone) {
        self.zone = zone.clone();
    }

    /// The engaged shopper's tracking id.
    pub fn shopper_id(&self) -> Option<u32> {
        self.shopper
    }

    /// Forgets everybody.
    pub fn reset(&mut self) {
        self.shopper = None;
        self.dwellers = [Dweller::default(); MAX_BODIES];
    }

    fn in_zone(&self, b: &Body, margin: f32) -> bool {
        if !b.skeleton.has_torso() {
            return false;
        }
        let p = b.skeleton.joint(Joint::HipCenter);
        let z = &self.zone;
        p[2] >= z.min_distance_m - margin
            && p[2] <= z.max_distance_m + margin
            && p[0].abs() <= z.half_width_m + margin
    }

    /// Applies the rules to one frame taken at `now_ms`.
    pub fn update(&mut self, frame: &SkeletonFrame, now_ms: f64) -> Choice {
        let h = self.zone.hysteresis_m;
        // Refresh dwell times of bodies in the zone; drop those that left.
        for d in self.dwellers.iter_mut() {
            if d.used && !frame.bodies().iter().any(|b| b.id == d.id) {
                d.used = false;
            }
        }
        let mut closest: Option<(usize, &Body, f32, f64)> = None;
        let mut current: Option<(usize, &Body)> = None;
        for (i, b) in frame.bodies().iter().enumerate() {
            let z = b.skeleton.joint(Joint::HipCenter)[2];
            if Some(b.id) == self.shopper && self.in_zone(b, h) {
                current = Some((i, b));
            }
            if !self.in_zone(b, 0.0) {
                if let Some(d) = self.dwellers.iter_mut().find(|d| d.used && d.id == b.id) {
                    d.used = false;
                }
                continue;
            }
            let since = match self.dwellers.iter_mut().find(|d| d.used && d.id == b.id) {
                Some(d) => {
                    d.seen_ms = now_ms;
                    d.since_ms
                }
                None => {
                    if let Some(d) = self.dwellers.iter_mut().find(|d| !d.used) {
                        *d = Dweller {
                            id: b.id,
                            since_ms: now_ms,
                            seen_ms: now_ms,
                            used: true,
                        };
                    }
                    now_ms
                }
            };
            if closest.is_none_or(|(_, _, cz, _)| z < cz) {
                closest = Some((i, b, z, since));
            }
        }
        let dwelt = |since: f64| now_ms - since >= self.zone.engage_after_ms as f64;
        if let Some((ci, cur)) = current {
            self.shopper_seen_ms = now_ms;
            let cz = cur.skeleton.joint(Joint::HipCenter)[2];
            if let Some((oi, other, oz, since)) = closest
                && other.id != cur.id
                && oz + h < cz
                && dwelt(since)
            {
                self.shopper = Some(other.id);
                return Choice::Shopper {
                    index: oi,
                    id: other.id,
                    is_new: true,
                };
            }
            return Choice::Shopper {
                index: ci,
                id: cur.id,
                is_new: false,
            };
        }
        if self.shopper.is_some() {
            if now_ms - self.shopper_seen_ms < self.zone.lost_after_ms as f64 {
                return Choice::Missing;
            }
            self.shopper = None;
        }
        match closest {
            Some((i, b, _, since)) if dwelt(since) => {
                self.shopper = Some(b.id);
                self.shopper_seen_ms = now_ms;
                Choice::Shopper {
                    index: i,
                    id: b.id,
                    is_new: true,
                }
            }
            Some(_) => Choice::Approaching,
            None => Choice::Nobody,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{JOINT_COUNT, Skeleton};

    fn body(id: u32, x: f32, z: f32) -> Body {
        let mut joints = [[x, 0.0, z]; JOINT_COUNT];
        joints[Joint::ShoulderLeft.index()] = [x - 0.2, 0.4, z];
        joints[Joint::ShoulderRight.index()] = [x + 0.2, 0.4, z];
        Body {
            id,
            skeleton: Skeleton::tracked(0.0, joints),
        }
    }

    fn frame(bodies: &[Body]) -> SkeletonFrame {
        let mut f = SkeletonFrame::default();
        for b in bodies {
            f.push(*b);
        }
        f
    }

    #[test]
    fn passer_by_is_ignored_and_dweller_engages() {
        let mut e = Engagement::new(&EngagementZone::default());
        // Walks across the window in 200 ms: never engaged.
        for i in 0..7 {
            let c = e.update(
                &frame(&[body(1, -0.8 + i as f32 * 0.25, 2.0)]),
                i as f64 * 33.0,
            );
            assert!(!matches!(c, Choice::Shopper { .. }), "frame {i}: {c:?}");
        }
        let mut e = Engagement::new(&EngagementZone::default());
        let mut engaged_at = None;
        for i in 0..20 {
            if let Choice::Shopper { is_new: true, .. } =
                e.update(&frame(&[body(2, 0.0, 2.0)]), i as f64 * 33.0)
            {
                engaged_at = Some(i);
            }
        }
        assert_eq!(engaged_at, Some(10)); // 330 ms >= 300 ms dwell
    }

    #[test]
    fn hysteresis_keeps_the_shopper_and_loss_is_reported() {
        let z = EngagementZone {
            engage_after_ms: 0,
            ..EngagementZone::default()
        };
        let mut e = Engagement::new(&z);
        assert!(matches!(
            e.update(&frame(&[body(1, 0.0, 2.0)]), 0.0),
            Choice::Shopper { is_new: true, .. }
        ));
        // Someone slightly closer (less than the hysteresis) does not take over.
        let c = e.update(&frame(&[body(1, 0.0, 2.0), body(2, 0.3, 1.9)]), 33.0);
        assert!(matches!(
            c,
            Choice::Shopper {
                id: 1,
                is_new: false,
                ..
            }
        ));
        // Much closer: takes over.
        let c = e.update(&frame(&[body(1, 0.0, 2.0), body(2, 0.3, 1.5)]), 66.0);
        assert!(matches!(
            c,
            Choice::Shopper {
                id: 2,
                is_new: true,
                ..
            }
        ));
        // Shopper drifts just beyond the zone edge: kept.
        let c = e.update(&frame(&[body(2, 0.9, 1.5)]), 99.0);
        assert!(matches!(c, Choice::Shopper { id: 2, .. }));
        // Gone: missing, then nobody after lost_after_ms.
        assert_eq!(e.update(&frame(&[]), 200.0), Choice::Missing);
        assert_eq!(e.update(&frame(&[]), 600.0), Choice::Nobody);
        // Out of the distance range: not a candidate.
        assert_eq!(
            e.update(&frame(&[body(3, 0.0, 5.0)]), 700.0),
            Choice::Nobody
        );
    }
}

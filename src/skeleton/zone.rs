//! The engagement zone: where a body must stand to count as the shopper.
//!
//! The kiosk's engagement rules (`kiosk::engagement`) and the depth
//! tracker's blob choice both read it; `[engagement]` in the configuration
//! fills it (validated there: the distances are ordered, the windows within
//! their documented ranges).

use std::time::Duration;

/// Distance range and lateral window from the sensor (HipCenter, metres in
/// skeleton space), with the hysteresis and timings of engagement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EngagementZone {
    /// Distance range from the sensor (HipCenter z).
    pub min_distance_m: f32,
    pub max_distance_m: f32,
    /// Lateral window: |HipCenter x| at most this.
    pub half_width_m: f32,
    /// Margin a tracked shopper may drift beyond the zone before being
    /// dropped, and by which a newcomer must be closer to take over.
    pub hysteresis_m: f32,
    /// A shopper missing for this long counts as lost.
    pub lost_after: Duration,
    /// A newcomer must stay in the zone this long before the mirror
    /// engages (people walking past are ignored).
    pub engage_after: Duration,
}

impl Default for EngagementZone {
    fn default() -> Self {
        EngagementZone {
            min_distance_m: 0.8,
            max_distance_m: 3.5,
            half_width_m: 0.8,
            hysteresis_m: 0.15,
            lost_after: Duration::from_millis(400),
            engage_after: Duration::from_millis(300),
        }
    }
}

impl EngagementZone {
    /// [`lost_after`](Self::lost_after) in milliseconds, for clocks kept in
    /// `f64` ms.
    pub fn lost_after_ms(&self) -> f64 {
        self.lost_after.as_millis() as f64
    }

    /// [`engage_after`](Self::engage_after) in milliseconds.
    pub fn engage_after_ms(&self) -> f64 {
        self.engage_after.as_millis() as f64
    }
}

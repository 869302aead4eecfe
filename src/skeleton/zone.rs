//! The engagement zone: where in front of the sensor a body counts as the
//! shopper, and for how long it must stay or be missing. The tracker looks
//! for a person inside it, the daemon's engagement rules
//! (`kiosk::engagement`) choose the shopper with it; the configuration's
//! `[engagement]` table is this type.

use serde::Deserialize;

/// Who counts as the shopper (the configuration's `[engagement]` table).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngagementZone {
    /// Distance range from the sensor (HipCenter z).
    pub min_distance_m: f32,
    pub max_distance_m: f32,
    /// Lateral window: |HipCenter x| at most this.
    pub half_width_m: f32,
    /// Margin a tracked shopper may drift beyond the zone before being dropped,
    /// and by which a newcomer must be closer to take over.
    pub hysteresis_m: f32,
    /// A shopper missing for this long counts as lost.
    pub lost_after_ms: u32,
    /// A newcomer must stay in the zone this long before the mirror engages
    /// (people walking past are ignored).
    pub engage_after_ms: u32,
}

impl Default for EngagementZone {
    fn default() -> Self {
        EngagementZone {
            min_distance_m: 0.8,
            max_distance_m: 3.5,
            half_width_m: 0.8,
            hysteresis_m: 0.15,
            lost_after_ms: 400,
            engage_after_ms: 300,
        }
    }
}

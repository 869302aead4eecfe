//! Kinect v1 skeletons: the 20 joints in SDK order, per-joint tracking states,
//! track files (the project's own and other tools' layouts, [`formats`]) and
//! joint filters.
//!
//! Coordinates are metres in Kinect skeleton space: origin at the sensor, +x
//! towards the sensor's left (the right side of a shopper facing it), +y up,
//! +z away from the sensor. A joint whose coordinates are not finite is
//! treated as not tracked everywhere ([`Skeleton::sanitize`]).

pub mod filter;
pub mod formats;
pub mod math;
pub mod projection;
pub mod resample;
pub mod track;
pub mod zone;

pub use projection::{Extrinsics, Intrinsics};
pub use track::{Track, TrackError};
pub use zone::EngagementZone;

/// Number of joints of a Kinect v1 skeleton.
pub const JOINT_COUNT: usize = 20;

/// The 20 Kinect v1 joints, in the SDK's `NUI_SKELETON_POSITION_INDEX` order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Joint {
    HipCenter = 0,
    Spine,
    ShoulderCenter,
    Head,
    ShoulderLeft,
    ElbowLeft,
    WristLeft,
    HandLeft,
    ShoulderRight,
    ElbowRight,
    WristRight,
    HandRight,
    HipLeft,
    KneeLeft,
    AnkleLeft,
    FootLeft,
    HipRight,
    KneeRight,
    AnkleRight,
    FootRight,
}

impl Joint {
    /// All joints in SDK order.
    pub const ALL: [Joint; JOINT_COUNT] = [
        Joint::HipCenter,
        Joint::Spine,
        Joint::ShoulderCenter,
        Joint::Head,
        Joint::ShoulderLeft,
        Joint::ElbowLeft,
        Joint::WristLeft,
        Joint::HandLeft,
        Joint::ShoulderRight,
        Joint::ElbowRight,
        Joint::WristRight,
        Joint::HandRight,
        Joint::HipLeft,
        Joint::KneeLeft,
        Joint::AnkleLeft,
        Joint::FootLeft,
        Joint::HipRight,
        Joint::KneeRight,
        Joint::AnkleRight,
        Joint::FootRight,
    ];

    /// Index in SDK order.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The SDK name (`HipCenter`, `ShoulderLeft`, ...).
    pub const fn name(self) -> &'static str {
        match self {
            Joint::HipCenter => "HipCenter",
            Joint::Spine => "Spine",
            Joint::ShoulderCenter => "ShoulderCenter",
            Joint::Head => "Head",
            Joint::ShoulderLeft => "ShoulderLeft",
            Joint::ElbowLeft => "ElbowLeft",
            Joint::WristLeft => "WristLeft",
            Joint::HandLeft => "HandLeft",
            Joint::ShoulderRight => "ShoulderRight",
            Joint::ElbowRight => "ElbowRight",
            Joint::WristRight => "WristRight",
            Joint::HandRight => "HandRight",
            Joint::HipLeft => "HipLeft",
            Joint::KneeLeft => "KneeLeft",
            Joint::AnkleLeft => "AnkleLeft",
            Joint::FootLeft => "FootLeft",
            Joint::HipRight => "HipRight",
            Joint::KneeRight => "KneeRight",
            Joint::AnkleRight => "AnkleRight",
            Joint::FootRight => "FootRight",
        }
    }

    /// Looks a joint up by its SDK name (exact, case-sensitive).
    pub fn from_name(name: &str) -> Option<Joint> {
        Joint::ALL.iter().copied().find(|j| j.name() == name)
    }

    /// The parent in the Kinect skeleton hierarchy (`None` for HipCenter).
    pub const fn parent(self) -> Option<Joint> {
        use Joint::*;
        Some(match self {
            HipCenter => return None,
            Spine => HipCenter,
            ShoulderCenter => Spine,
            Head => ShoulderCenter,
            ShoulderLeft => ShoulderCenter,
            ElbowLeft => ShoulderLeft,
            WristLeft => ElbowLeft,
            HandLeft => WristLeft,
            ShoulderRight => ShoulderCenter,
            ElbowRight => ShoulderRight,
            WristRight => ElbowRight,
            HandRight => WristRight,
            HipLeft => HipCenter,
            KneeLeft => HipLeft,
            AnkleLeft => KneeLeft,
            FootLeft => AnkleLeft,
            HipRight => HipCenter,
            KneeRight => HipRight,
            AnkleRight => KneeRight,
            FootRight => AnkleRight,
        })
    }
}

/// Tracking state of one joint, with the Kinect SDK's numeric values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
#[repr(u8)]
pub enum JointState {
    #[default]
    NotTracked = 0,
    Inferred = 1,
    Tracked = 2,
}

impl JointState {
    /// From the SDK's numeric value.
    pub const fn from_u8(v: u8) -> Option<JointState> {
        match v {
            0 => Some(JointState::NotTracked),
            1 => Some(JointState::Inferred),
            2 => Some(JointState::Tracked),
            _ => None,
        }
    }

    /// True for inferred and tracked joints.
    pub const fn is_usable(self) -> bool {
        !matches!(self, JointState::NotTracked)
    }
}

/// A 3D point or vector in metres.
pub type Vec3 = [f32; 3];

/// One skeleton at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Skeleton {
    /// Capture time in milliseconds (arbitrary epoch, monotonic within a track).
    pub t_ms: f64,
    /// Joint positions in metres, SDK order.
    pub joints: [Vec3; JOINT_COUNT],
    /// Tracking state per joint, SDK order.
    pub states: [JointState; JOINT_COUNT],
}

impl Default for Skeleton {
    fn default() -> Self {
        Skeleton {
            t_ms: 0.0,
            joints: [[0.0; 3]; JOINT_COUNT],
            states: [JointState::NotTracked; JOINT_COUNT],
        }
    }
}

impl Skeleton {
    /// A skeleton with every joint tracked.
    pub fn tracked(t_ms: f64, joints: [Vec3; JOINT_COUNT]) -> Self {
        let mut s = Skeleton {
            t_ms,
            joints,
            states: [JointState::Tracked; JOINT_COUNT],
        };
        s.sanitize();
        s
    }

    /// Position of one joint.
    #[inline]
    pub fn joint(&self, j: Joint) -> Vec3 {
        self.joints[j.index()]
    }

    /// State of one joint.
    #[inline]
    pub fn state(&self, j: Joint) -> JointState {
        self.states[j.index()]
    }

    /// Marks every joint with a non-finite coordinate as not tracked and zeroes
    /// it, so that no NaN travels further. Returns how many joints it changed.
    pub fn sanitize(&mut self) -> usize {
        let mut n = 0;
        for (p, s) in self.joints.iter_mut().zip(self.states.iter_mut()) {
            if !p.iter().all(|v| v.is_finite()) {
                *p = [0.0; 3];
                if *s != JointState::NotTracked {
                    n += 1;
                }
                *s = JointState::NotTracked;
            }
        }
        n
    }

    /// True when at least HipCenter, both shoulders and both hips are usable.
    pub fn has_torso(&self) -> bool {
        [
            Joint::HipCenter,
            Joint::ShoulderLeft,
            Joint::ShoulderRight,
            Joint::HipLeft,
            Joint::HipRight,
        ]
        .iter()
        .all(|&j| self.state(j).is_usable())
    }

    /// Distance between two joints, metres.
    pub fn distance(&self, a: Joint, b: Joint) -> f32 {
        let (p, q) = (self.joint(a), self.joint(b));
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_in_sdk_order() {
        for (i, j) in Joint::ALL.iter().enumerate() {
            assert_eq!(j.index(), i);
            assert_eq!(Joint::from_name(j.name()), Some(*j));
        }
        assert_eq!(Joint::from_name("hipcenter"), None);
    }

    #[test]
    fn nan_joint_becomes_not_tracked() {
        let mut joints = [[0.1; 3]; JOINT_COUNT];
        joints[5][1] = f32::NAN;
        joints[7][2] = f32::INFINITY;
        let s = Skeleton::tracked(0.0, joints);
        assert_eq!(s.states[5], JointState::NotTracked);
        assert_eq!(s.states[7], JointState::NotTracked);
        assert_eq!(s.joints[5], [0.0; 3]);
        assert_eq!(s.states[4], JointState::Tracked);
    }

    #[test]
    fn hierarchy_reaches_root() {
        for j in Joint::ALL {
            let mut cur = j;
            let mut steps = 0;
            while let Some(p) = cur.parent() {
                cur = p;
                steps += 1;
                assert!(steps < JOINT_COUNT);
            }
            assert_eq!(cur, Joint::HipCenter);
        }
    }
}

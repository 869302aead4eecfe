//! Bodies: proportions, colours and the rig (bone lengths) of the clothing
//! model and of synthetic shoppers, and the articulated surface built on the
//! 20 Kinect joints (tapered capsules for limbs, an elliptical sweep for the
//! torso, ellipsoids for head, hands and feet).
//!
//! The surface is rebuilt from joint positions alone, so any motion source
//! (procedural, retargeted BVH) drives it. Proportions are fractions of the
//! height (anthropometric averages rounded); `width` scales every lateral
//! and depth measure. Mesh building reuses the caller's buffers.

use serde::Deserialize;

use super::StudioError;
use super::mesh::{Material, MeshBuilder};
use crate::skeleton::math::*;
use crate::skeleton::{JOINT_COUNT, Joint, Vec3};

/// Height of the floor in Kinect space: the sensor stands 0.9 m above it.
pub const FLOOR_Y: f32 = -0.9;
/// Distance from the sensor at which subjects stand, metres.
pub const SUBJECT_Z: f32 = 2.5;

/// Proportions and colours of one body.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BodyParams {
    /// Standing height, metres (default 1.70; 1.45..=2.05 accepted).
    pub height_m: f32,
    /// Lateral and depth scale of torso and limbs (default 1.0; 0.8..=1.25).
    pub width: f32,
    /// Skin colour, sRGB.
    pub skin: [u8; 3],
    /// Hair colour, sRGB.
    pub hair: [u8; 3],
    /// Upper-body clothing colour of a shopper, sRGB.
    pub top: [u8; 3],
    /// Lower-body clothing colour of a shopper, sRGB.
    pub bottom: [u8; 3],
}

impl Default for BodyParams {
    fn default() -> Self {
        BodyParams {
            height_m: 1.70,
            width: 1.0,
            skin: [224, 178, 150],
            hair: [70, 45, 30],
            top: [200, 200, 195],
            bottom: [60, 62, 70],
        }
    }
}

const SKINS: [[u8; 3]; 6] = [
    [241, 204, 180],
    [224, 178, 150],
    [198, 144, 110],
    [160, 110, 80],
    [120, 80, 56],
    [90, 60, 44],
];
const HAIRS: [[u8; 3]; 5] = [
    [30, 24, 20],
    [70, 45, 30],
    [140, 100, 60],
    [200, 170, 110],
    [110, 40, 20],
];
const TOPS: [[u8; 3]; 6] = [
    [200, 200, 195],
    [150, 40, 40],
    [60, 60, 66],
    [210, 190, 140],
    [120, 90, 140],
    [90, 120, 80],
];
const BOTTOMS: [[u8; 3]; 4] = [[50, 55, 75], [40, 40, 42], [110, 95, 75], [70, 80, 100]];

impl BodyParams {
    /// Checks the ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(1.45..=2.05).contains(&self.height_m) {
            return Err(crate::util::param::ParamError::new(
                "height_m",
                format!("height_m = {} is outside 1.45..=2.05", self.height_m),
            ));
        }
        if !(0.8..=1.25).contains(&self.width) {
            return Err(crate::util::param::ParamError::new(
                "width",
                format!("width = {} is outside 0.8..=1.25", self.width),
            ));
        }
        Ok(())
    }

    /// The clothing model of garment captures (1.72 m, slim).
    pub fn model() -> BodyParams {
        BodyParams {
            height_m: 1.72,
            width: 0.96,
            ..BodyParams::default()
        }
    }

    /// Shopper preset `n`: height and width within +-10 % of the model's,
    /// skin, hair and clothing colours varied; the same `n` always gives the
    /// same body.
    pub fn shopper(n: u32) -> BodyParams {
        let mut r = crate::util::rng::Rng::new(u64::from(n), 0x5B0D, 0);
        let m = BodyParams::model();
        BodyParams {
            height_m: m.height_m * r.range(0.9, 1.1),
            width: m.width * r.range(0.9, 1.1),
            skin: SKINS[(r.next_u64() % SKINS.len() as u64) as usize],
            hair: HAIRS[(r.next_u64() % HAIRS.len() as u64) as usize],
            top: TOPS[(n as usize + 1) % TOPS.len()],
            bottom: BOTTOMS[(r.next_u64() % BOTTOMS.len() as u64) as usize],
        }
    }

    /// The rig (bone lengths and offsets) of this body.
    pub fn rig(&self) -> Rig {
        let h = self.height_m;
        let w = self.width;
        Rig {
            height: h,
            width: w,
            hc_height: 0.545 * h,
            spine1: 0.085 * h,
            spine2: 0.185 * h,
            neck: 0.09 * h,
            shoulder_lat: 0.105 * h * w,
            shoulder_drop: 0.012 * h,
            upper_arm: 0.172 * h,
            forearm: 0.150 * h,
            hand: 0.05 * h,
            hip_lat: 0.054 * h * w,
            hip_drop: 0.03 * h,
            thigh: 0.24 * h,
            shank: 0.235 * h,
            foot_fwd: 0.075 * h,
            foot_drop: 0.028 * h,
        }
    }
}

/// Bone lengths and joint offsets of a body, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rig {
    pub height: f32,
    pub width: f32,
    /// HipCenter above the floor when standing.
    pub hc_height: f32,
    pub spine1: f32,
    pub spine2: f32,
    pub neck: f32,
    pub shoulder_lat: f32,
    pub shoulder_drop: f32,
    pub upper_arm: f32,
    pub forearm: f32,
    pub hand: f32,
    pub hip_lat: f32,
    pub hip_drop: f32,
    pub thigh: f32,
    pub shank: f32,
    pub foot_fwd: f32,
    pub foot_drop: f32,
}

impl Rig {
    /// Length of the bone from `j`'s parent to `j` (0 for HipCenter).
    pub fn bone_length(&self, j: Joint) -> f32 {
        use Joint::*;
        match j {
            HipCenter => 0.0,
            Spine => self.spine1,
            ShoulderCenter => self.spine2,
            Head => self.neck,
            ShoulderLeft | ShoulderRight => {
                (self.shoulder_lat.powi(2) + self.shoulder_drop.powi(2)).sqrt()
            }
            ElbowLeft | ElbowRight => self.upper_arm,
            WristLeft | WristRight => self.forearm,
            HandLeft | HandRight => self.hand,
            HipLeft | HipRight => (self.hip_lat.powi(2) + self.hip_drop.powi(2)).sqrt(),
            KneeLeft | KneeRight => self.thigh,
            AnkleLeft | AnkleRight => self.shank,
            FootLeft | FootRight => (self.foot_fwd.powi(2) + self.foot_drop.powi(2)).sqrt(),
        }
    }

    /// Leg length hip joint to ankle (used to scale root motion).
    pub fn leg_length(&self) -> f32 {
        self.thigh + self.shank
    }

    /// Height of the ankle joint above the floor when standing.
    pub fn ankle_height(&self) -> f32 {
        self.hc_height - self.hip_drop - self.thigh - self.shank
    }
}

/// A local frame: origin and unit axes (subject's left, up, forward).
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub o: Vec3,
    pub lat: Vec3,
    pub up: Vec3,
    pub fwd: Vec3,
}

impl Frame {
    /// World point of local (lat, up, fwd) coordinates.
    #[inline]
    pub fn at(&self, l: f32, u: f32, f: f32) -> Vec3 {
        let p = madd(self.o, self.lat, l);
        let p = madd(p, self.up, u);
        madd(p, self.fwd, f)
    }

    /// An orthonormal frame from a lateral hint and an up vector (up kept).
    pub fn from_lat_up(o: Vec3, lat: Vec3, up: Vec3) -> Frame {
        let up = norm_or(up, [0.0, 1.0, 0.0]);
        let lat = norm_or(madd(lat, up, -dot(lat, up)), [-1.0, 0.0, 0.0]);
        // Subject's left x up = forward (towards where the subject faces).
        let fwd = cross(lat, up);
        Frame { o, lat, up, fwd }
    }

    /// Blend of two frames (axes re-orthonormalised).
    pub fn blend(a: &Frame, b: &Frame, t: f32) -> Frame {
        Frame::from_lat_up(
            lerp(a.o, b.o, t),
            lerp(a.lat, b.lat, t),
            lerp(a.up, b.up, t),
        )
    }
}

/// Frames of the pelvis (at HipCenter) and of the chest (at ShoulderCenter)
/// derived from the joints.
pub fn body_frames(j: &[Vec3; JOINT_COUNT]) -> (Frame, Frame) {
    let g = |k: Joint| j[k.index()];
    let pelvis = Frame::from_lat_up(
        g(Joint::HipCenter),
        sub(g(Joint::HipLeft), g(Joint::HipRight)),
        sub(g(Joint::Spine), g(Joint::HipCenter)),
    );
    let chest = Frame::from_lat_up(
        g(Joint::ShoulderCenter),
        sub(g(Joint::ShoulderLeft), g(Joint::ShoulderRight)),
        sub(g(Joint::ShoulderCenter), g(Joint::Spine)),
    );
    (pelvis, chest)
}

/// One cross-section of the torso sweep: height fraction along the spine
/// polyline (0 crotch .. 1 neck base), half-width and half-depth (metres at
/// 1.70 m, width 1.0) and a forward offset.
#[derive(Clone, Copy, Debug)]
pub struct Section {
    pub s: f32,
    pub half_w: f32,
    pub half_d: f32,
    pub fwd: f32,
}

/// The torso profile from the crotch to the neck base.
pub const TORSO: [Section; 9] = [
    Section {
        s: 0.00,
        half_w: 0.135,
        half_d: 0.085,
        fwd: 0.0,
    },
    Section {
        s: 0.10,
        half_w: 0.170,
        half_d: 0.105,
        fwd: 0.0,
    },
    Section {
        s: 0.22,
        half_w: 0.172,
        half_d: 0.108,
        fwd: 0.0,
    },
    Section {
        s: 0.38,
        half_w: 0.135,
        half_d: 0.092,
        fwd: 0.005,
    },
    Section {
        s: 0.55,
        half_w: 0.140,
        half_d: 0.100,
        fwd: 0.01,
    },
    Section {
        s: 0.70,
        half_w: 0.160,
        half_d: 0.112,
        fwd: 0.012,
    },
    Section {
        s: 0.85,
        half_w: 0.175,
        half_d: 0.095,
        fwd: 0.0,
    },
    Section {
        s: 0.95,
        half_w: 0.120,
        half_d: 0.075,
        fwd: -0.005,
    },
    Section {
        s: 1.00,
        half_w: 0.055,
        half_d: 0.050,
        fwd: 0.0,
    },
];

/// Where the torso section at height fraction `s` sits: its frame, and its
/// half-width and half-depth for a body (inflated by `pad` metres).
pub fn torso_section(j: &[Vec3; JOINT_COUNT], rig: &Rig, s: f32, pad: f32) -> (Frame, f32, f32) {
    let (pelvis, chest) = body_frames(j);
    let k = rig.height / 1.70;
    let hc = j[Joint::HipCenter.index()];
    let sp = j[Joint::Spine.index()];
    let sc = j[Joint::ShoulderCenter.index()];
    // s = 0 lies below HipCenter by the crotch depth; s = 0.22 at HipCenter;
    // s = 0.45 at Spine; s = 1 at ShoulderCenter.
    let crotch = madd(hc, pelvis.up, -0.10 * k);
    let o = if s < 0.22 {
        lerp(crotch, hc, s / 0.22)
    } else if s < 0.45 {
        lerp(hc, sp, (s - 0.22) / 0.23)
    } else {
        lerp(sp, sc, (s - 0.45) / 0.55)
    };
    let t = ((s - 0.22) / 0.7).clamp(0.0, 1.0);
    let mut f = Frame::blend(&pelvis, &chest, t);
    f.o = o;
    let i = TORSO
        .iter()
        .position(|q| q.s >= s)
        .unwrap_or(TORSO.len() - 1)
        .max(1);
    let (a, b) = (TORSO[i - 1], TORSO[i]);
    let u = ((s - a.s) / (b.s - a.s).max(1e-6)).clamp(0.0, 1.0);
    let hw = (a.half_w + (b.half_w - a.half_w) * u) * k * rig.width + pad;
    let hd = (a.half_d + (b.half_d - a.half_d) * u) * k * rig.width + pad;
    f.o = madd(f.o, f.fwd, (a.fwd + (b.fwd - a.fwd) * u) * k);
    (f, hw, hd)
}

/// Limb radii (metres at 1.70 m, width 1.0): (start, end) of each segment.
pub const UPPER_ARM_R: (f32, f32) = (0.046, 0.036);
pub const FOREARM_R: (f32, f32) = (0.035, 0.026);
pub const THIGH_R: (f32, f32) = (0.078, 0.050);
pub const SHANK_R: (f32, f32) = (0.048, 0.032);

/// The colours a body is drawn with.
#[derive(Clone, Copy, Debug)]
pub struct BodyLook {
    pub skin: Material,
    pub hair: Material,
    pub top: Material,
    pub bottom: Material,
    pub shoes: Material,
}

impl BodyLook {
    /// Everything in one colour (the chroma-key bodysuit, gloves and hood).
    pub fn suit(rgb: [u8; 3]) -> BodyLook {
        let m = Material::solid(rgb);
        BodyLook {
            skin: m,
            hair: m,
            top: m,
            bottom: m,
            shoes: m,
        }
    }

    /// A shopper in plain clothes.
    pub fn plain(p: &BodyParams) -> BodyLook {
        BodyLook {
            skin: Material::solid(p.skin),
            hair: Material::solid(p.hair),
            top: Material::solid(p.top),
            bottom: Material::solid(p.bottom),
            shoes: Material::solid([35, 30, 28]),
        }
    }
}

/// Appends the body surface for joints `j` to `mb`.
pub fn build_body(mb: &mut MeshBuilder, j: &[Vec3; JOINT_COUNT], rig: &Rig, look: &BodyLook) {
    let k = rig.height / 1.70;
    let w = rig.width;
    let g = |x: Joint| j[x.index()];
    // Torso: crotch..0.3 in the bottom colour, above in the top colour.
    let rings = 14;
    let seg = 20;
    mb.torso_sweep(j, rig, 0.0, 0.30, 0.0, 5, seg, look.bottom, true, false);
    mb.torso_sweep(
        j,
        rig,
        0.30,
        1.0,
        0.0,
        rings - 5,
        seg,
        look.top,
        false,
        true,
    );
    // Neck and head.
    let (_, chest) = body_frames(j);
    let head_c = madd(g(Joint::Head), chest.up, 0.02 * k);
    mb.capsule(
        g(Joint::ShoulderCenter),
        head_c,
        0.05 * k,
        0.045 * k,
        10,
        look.skin,
    );
    let head = Frame { o: head_c, ..chest };
    mb.head(
        &head,
        [0.078 * k, 0.112 * k, 0.095 * k],
        look.skin,
        look.hair,
    );
    for (sh, el, wr, ha) in [
        (
            Joint::ShoulderLeft,
            Joint::ElbowLeft,
            Joint::WristLeft,
            Joint::HandLeft,
        ),
        (
            Joint::ShoulderRight,
            Joint::ElbowRight,
            Joint::WristRight,
            Joint::HandRight,
        ),
    ] {
        mb.capsule(
            g(sh),
            g(el),
            UPPER_ARM_R.0 * k * w,
            UPPER_ARM_R.1 * k * w,
            12,
            look.top,
        );
        mb.capsule(
            g(el),
            g(wr),
            FOREARM_R.0 * k * w,
            FOREARM_R.1 * k * w,
            12,
            look.skin,
        );
        let hand_dir = norm_or(sub(g(ha), g(wr)), [0.0, -1.0, 0.0]);
        let c = madd(g(wr), hand_dir, 0.055 * k);
        mb.ellipsoid_along(
            c,
            hand_dir,
            chest.fwd,
            [0.042 * k, 0.07 * k, 0.02 * k],
            10,
            look.skin,
        );
    }
    for (hip, kn, an, ft) in [
        (
            Joint::HipLeft,
            Joint::KneeLeft,
            Joint::AnkleLeft,
            Joint::FootLeft,
        ),
        (
            Joint::HipRight,
            Joint::KneeRight,
            Joint::AnkleRight,
            Joint::FootRight,
        ),
    ] {
        mb.capsule(
            g(hip),
            g(kn),
            THIGH_R.0 * k * w,
            THIGH_R.1 * k * w,
            14,
            look.bottom,
        );
        mb.capsule(
            g(kn),
            g(an),
            SHANK_R.0 * k * w,
            SHANK_R.1 * k * w,
            12,
            look.bottom,
        );
        let fdir = norm_or(sub(g(ft), g(an)), [0.0, 0.0, -1.0]);
        let c = lerp(g(an), g(ft), 0.6);
        mb.ellipsoid_along(
            c,
            fdir,
            [0.0, 1.0, 0.0],
            [0.045 * k, 0.12 * k, 0.04 * k],
            10,
            look.shoes,
        );
    }
}

/// Checks a body's parameters and turns a failure into the studio's error.
pub fn check(p: &BodyParams) -> Result<(), StudioError> {
    p.validate().map_err(StudioError::Param)
}

//! Retargeting BVH motion onto the 20 Kinect joints of a body.
//!
//! A [`JointMap`] names, for each Kinect joint, the BVH joint(s) that stand
//! for it (the first that exists is used). Built-in maps cover the
//! Bandai-Namco Research Motion naming, the CMU conversions and Mixamo
//! (prefix `mixamorig:` ignored); [`JointMap::detect`] picks the one whose
//! names a file carries. A map file (TOML) gives its own:
//!
//! ```toml
//! up = "y"             # the file's up axis: "y" (default) or "z"
//! [joints]
//! HipCenter = "Hips"
//! HandLeft = ["LeftHandIndex1", "LeftHand"]
//! # ... all 20 Kinect joints
//! ```
//!
//! Retargeting keeps the source's bone directions and the target rig's bone
//! lengths, so a clip plays on any body with constant bone lengths; where a
//! Kinect joint maps onto the same BVH joint as its parent (the Bandai-Namco
//! hands), the bone continues its parent's direction. Root motion is scaled
//! by the ratio of leg lengths. The clip is turned so the subject faces the
//! sensor at its first frame and placed `SUBJECT_Z` metres away, feet on the
//! floor. Output is Kinect skeleton space (+x the sensor's left, +y up, +z
//! away).
//!
//! # Clips that travel
//! A walk or a dance carries its root across the capture volume: kept as
//! recorded, a walk towards the sensor ends behind it. [`Travel`] says what
//! happens to the horizontal root path (the vertical one, jumps and
//! crouches, is always kept):
//! - [`Travel::InPlace`] drops it: the hips stay on the standing spot and
//!   the subject walks on the spot (the default of garment captures, whose
//!   model stands on a mark before the screen).
//! - [`Travel::Zone`] keeps it, fitted into [`TravelZone`] (the mirror's
//!   engagement zone, pulled in so that no joint comes within
//!   [`NEAREST_JOINT_M`] of the sensor): per axis (x, z), a path that fits
//!   the zone is shifted into it as a whole, a longer one is scaled down to
//!   the zone's extent. The map is one affine function per clip, so the
//!   motion stays as smooth as recorded: no wrap, no jump, no hold at an
//!   edge; a long walk only covers less ground than its steps (the feet
//!   slide). The default of shoppers.

use std::path::Path;

use serde::Deserialize;

use super::StudioError;
use super::body::{FLOOR_Y, Rig, SUBJECT_Z};
use super::bvh::Bvh;
use crate::skeleton::math::*;
use crate::skeleton::{JOINT_COUNT, Joint, Vec3};

/// BVH joint names per Kinect joint (SDK order), first match wins.
#[derive(Clone, Debug, PartialEq)]
pub struct JointMap {
    pub name: String,
    pub names: [Vec<String>; JOINT_COUNT],
    /// Index of the up axis in the file (1 = y, 2 = z).
    pub up_axis: usize,
    /// Joint names a file must have for [`JointMap::detect`] to pick this
    /// map (telling schemes with shared names apart).
    pub signature: Vec<String>,
}

fn map_of(name: &str, table: [&[&str]; JOINT_COUNT]) -> JointMap {
    JointMap {
        name: name.to_string(),
        names: table.map(|c| c.iter().map(|s| s.to_string()).collect()),
        up_axis: 1,
        signature: Vec::new(),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    #[serde(default)]
    up: Option<String>,
    joints: std::collections::BTreeMap<String, OneOrMany>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

impl JointMap {
    /// The Bandai-Namco Research Motion dataset's naming.
    pub fn bandai_namco() -> JointMap {
        map_of(
            "bandai-namco",
            [
                &["Hips"],
                &["Spine"],
                &["Neck"],
                &["Head"],
                &["UpperArm_L"],
                &["LowerArm_L"],
                &["Hand_L"],
                &["Hand_L"],
                &["UpperArm_R"],
                &["LowerArm_R"],
                &["Hand_R"],
                &["Hand_R"],
                &["UpperLeg_L"],
                &["LowerLeg_L"],
                &["Foot_L"],
                &["Toes_L"],
                &["UpperLeg_R"],
                &["LowerLeg_R"],
                &["Foot_R"],
                &["Toes_R"],
            ],
        )
    }

    /// The CMU motion-capture BVH conversions' naming.
    pub fn cmu() -> JointMap {
        map_of(
            "cmu",
            [
                &["Hips"],
                &["Spine", "LowerBack"],
                &["Neck", "Neck1"],
                &["Head"],
                &["LeftArm"],
                &["LeftForeArm"],
                &["LeftHand"],
                &["LeftFingerBase", "LeftHandIndex1", "LeftHand"],
                &["RightArm"],
                &["RightForeArm"],
                &["RightHand"],
                &["RightFingerBase", "RightHandIndex1", "RightHand"],
                &["LeftUpLeg"],
                &["LeftLeg"],
                &["LeftFoot"],
                &["LeftToeBase"],
                &["RightUpLeg"],
                &["RightLeg"],
                &["RightFoot"],
                &["RightToeBase"],
            ],
        )
    }

    /// Mixamo's naming (with or without the `mixamorig:` prefix).
    pub fn mixamo() -> JointMap {
        map_of(
            "mixamo",
            [
                &["Hips"],
                &["Spine1", "Spine"],
                &["Neck"],
                &["Head"],
                &["LeftArm"],
                &["LeftForeArm"],
                &["LeftHand"],
                &["LeftHandMiddle1", "LeftHandIndex1", "LeftHand"],
                &["RightArm"],
                &["RightForeArm"],
                &["RightHand"],
                &["RightHandMiddle1", "RightHandIndex1", "RightHand"],
                &["LeftUpLeg"],
                &["LeftLeg"],
                &["LeftFoot"],
                &["LeftToeBase", "LeftToe_End"],
                &["RightUpLeg"],
                &["RightLeg"],
                &["RightFoot"],
                &["RightToeBase", "RightToe_End"],
            ],
        )
    }

    /// The built-in maps, most specific first.
    pub fn builtin() -> [JointMap; 3] {
        let mut cmu = JointMap::cmu();
        cmu.signature = vec!["LowerBack".into()];
        [JointMap::bandai_namco(), cmu, JointMap::mixamo()]
    }

    /// The first built-in map whose signature names exist in `bvh` and that
    /// resolves every joint.
    pub fn detect(bvh: &Bvh) -> Option<JointMap> {
        JointMap::builtin().into_iter().find(|m| {
            m.signature.iter().all(|n| bvh.joint_index(n).is_some()) && m.resolve(bvh).is_ok()
        })
    }

    /// Reads a map file (see the module documentation).
    pub fn read(path: &Path) -> Result<JointMap, StudioError> {
        let text = std::fs::read_to_string(path).map_err(|source| StudioError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        JointMap::parse(&text, path)
    }

    /// Parses a map file's text; `path` is used in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<JointMap, StudioError> {
        let f: MapFile = toml::from_str(text).map_err(|source| StudioError::MapFile {
            path: path.to_path_buf(),
            source: Box::new(source),
        })?;
        let bad = |msg: String| StudioError::Retarget {
            path: path.to_path_buf(),
            msg,
        };
        let up_axis = match f.up.as_deref() {
            None | Some("y") | Some("Y") => 1,
            Some("z") | Some("Z") => 2,
            Some(o) => return Err(bad(format!("up = \"{o}\": expected \"y\" or \"z\""))),
        };
        let mut names: [Vec<String>; JOINT_COUNT] = Default::default();
        for (k, v) in f.joints {
            let j = Joint::from_name(&k)
                .ok_or_else(|| bad(format!("joints.{k}: not a Kinect joint name")))?;
            names[j.index()] = match v {
                OneOrMany::One(s) => vec![s],
                OneOrMany::Many(v) => v,
            };
        }
        if let Some(j) = Joint::ALL.iter().find(|j| names[j.index()].is_empty()) {
            return Err(bad(format!("joints.{} is missing", j.name())));
        }
        Ok(JointMap {
            name: path.display().to_string(),
            names,
            up_axis,
            signature: Vec::new(),
        })
    }

    /// BVH joint index per Kinect joint, or the first Kinect joint that has
    /// no match.
    pub fn resolve(&self, bvh: &Bvh) -> Result<[usize; JOINT_COUNT], String> {
        let mut out = [0usize; JOINT_COUNT];
        for j in Joint::ALL {
            let cands = &self.names[j.index()];
            let found = cands.iter().find_map(|n| {
                bvh.joint_index(n).or_else(|| {
                    bvh.joints
                        .iter()
                        .position(|b| b.name.rsplit(':').next() == Some(n.as_str()))
                })
            });
            out[j.index()] = found.ok_or_else(|| {
                format!(
                    "map `{}`: no BVH joint for {} (tried {})",
                    self.name,
                    j.name(),
                    cands.join(", ")
                )
            })?;
        }
        Ok(out)
    }
}

/// What happens to a clip's horizontal root travel (module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Travel {
    /// Dropped: the hips stay on the standing spot.
    #[default]
    InPlace,
    /// Kept, fitted into [`TravelZone::studio`].
    Zone,
}

impl Travel {
    /// `in-place` or `zone`.
    pub fn from_name(s: &str) -> Option<Travel> {
        match s {
            "in-place" => Some(Travel::InPlace),
            "zone" => Some(Travel::Zone),
            _ => None,
        }
    }
}

/// No joint of a travelling clip comes closer to the sensor than this,
/// metres (below about 1 m a Kinect v1 sees a giant arm or nothing).
pub const NEAREST_JOINT_M: f32 = 1.0;

/// How far any joint gets ahead of the hips towards the sensor, metres: at
/// most 0.60 over the Bandai-Namco clips (a hand held forward, a bow); kept
/// with a margin.
pub const REACH_M: f32 = 0.75;

/// Where the hips of a travelling clip may go (Kinect skeleton space,
/// metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TravelZone {
    pub x: [f32; 2],
    pub z: [f32; 2],
}

impl TravelZone {
    /// The mirror's default engagement zone (`[engagement]`), pulled in by
    /// its hysteresis and more: laterally by 0.2 m, at the back by 0.3 m,
    /// at the front to [`NEAREST_JOINT_M`] + [`REACH_M`] (or the zone's own
    /// front, if farther).
    pub fn studio() -> TravelZone {
        let e = crate::skeleton::zone::EngagementZone::default();
        let half = (e.half_width_m - 0.2).max(0.0);
        let near = e.min_distance_m.max(NEAREST_JOINT_M + REACH_M);
        let far = (e.max_distance_m - 0.3).max(near);
        TravelZone {
            x: [-half, half],
            z: [near, far],
        }
    }
}

/// The affine map `v -> a * v + b` taking a path spanning `[lo, hi]` into
/// `zone`: shifted (a = 1) when it fits, else scaled onto the zone.
fn fit_axis(lo: f32, hi: f32, zone: [f32; 2]) -> (f32, f32) {
    let (span, room) = (hi - lo, zone[1] - zone[0]);
    if span <= room {
        let shift = if lo < zone[0] {
            zone[0] - lo
        } else if hi > zone[1] {
            zone[1] - hi
        } else {
            0.0
        };
        (1.0, shift)
    } else {
        let a = room / span;
        (a, zone[0] - a * lo)
    }
}

/// Options of retargeting.
#[derive(Clone, Debug, PartialEq)]
pub struct RetargetOptions {
    /// Playback speed factor.
    pub speed: f32,
    /// What happens to the horizontal root travel.
    pub travel: Travel,
}

impl Default for RetargetOptions {
    fn default() -> Self {
        RetargetOptions::new(Travel::default())
    }
}

impl RetargetOptions {
    /// Natural speed, `travel`.
    pub fn new(travel: Travel) -> RetargetOptions {
        RetargetOptions { speed: 1.0, travel }
    }
}

/// A BVH clip converted to Kinect-space bone directions and a root path.
#[derive(Clone, Debug, PartialEq)]
pub struct Retargeted {
    pub name: String,
    /// Seconds per stored frame (after the speed factor).
    pub frame_time: f64,
    /// HipCenter per frame, source units relative to the first frame's
    /// ground point, in Kinect orientation.
    root: Vec<Vec3>,
    /// Unit direction parent -> joint per frame and joint (HipCenter unused).
    dirs: Vec<[Vec3; JOINT_COUNT]>,
    /// Source hip-to-ankle length, source units.
    src_leg: f32,
    /// Lowest ankle height over the clip above the source floor, source units.
    src_root_h0: f32,
    travel: Travel,
    /// Extent of the root path, source units: (min x, min z), (max x, max z).
    root_min: [f32; 2],
    root_max: [f32; 2],
}

impl Retargeted {
    /// Retargets `bvh` through `map` for bodies like `rig` (lengths are
    /// applied at sampling time).
    pub fn new(
        bvh: &Bvh,
        map: &JointMap,
        opts: &RetargetOptions,
        _rig: &Rig,
    ) -> Result<Retargeted, String> {
        let idx = map.resolve(bvh)?;
        if bvh.frame_count == 0 {
            return Err("the clip has no frames".into());
        }
        let mut w = Vec::new();
        let n = bvh.frame_count;
        let up_i = map.up_axis;
        let to3 = |p: [f64; 3]| -> Vec3 {
            // Reorder so the file's up axis becomes y (z-up files: x, z, -y).
            if up_i == 2 {
                [p[0] as f32, p[2] as f32, -p[1] as f32]
            } else {
                [p[0] as f32, p[1] as f32, p[2] as f32]
            }
        };
        let mut src: Vec<[Vec3; JOINT_COUNT]> = Vec::with_capacity(n);
        for f in 0..n {
            bvh.world_positions(f, &mut w);
            src.push(idx.map(|i| to3(w[i])));
        }
        let g = |f: usize, j: Joint| src[f][j.index()];
        // Facing at frame 0: subject's left from the hips, up = +y.
        let lat0 = sub(g(0, Joint::HipLeft), g(0, Joint::HipRight));
        let lat0 = norm_or([lat0[0], 0.0, lat0[2]], [1.0, 0.0, 0.0]);
        let up = [0.0, 1.0, 0.0];
        let fwd0 = cross(lat0, up);
        // Rotation taking (lat0, up, fwd0) to Kinect's (-x, +y, -z).
        let s = from_cols(lat0, up, fwd0);
        let st = [
            [s[0][0], s[1][0], s[2][0]],
            [s[0][1], s[1][1], s[2][1]],
            [s[0][2], s[1][2], s[2][2]],
        ];
        let k = from_cols([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]);
        let r = mul_mm(&k, &st);
        let src_leg = dist(g(0, Joint::HipLeft), g(0, Joint::KneeLeft))
            + dist(g(0, Joint::KneeLeft), g(0, Joint::AnkleLeft));
        if !(src_leg.is_finite() && src_leg > 1e-6) {
            return Err("the source legs have zero length".into());
        }
        let min_ankle = src
            .iter()
            .map(|f| f[Joint::AnkleLeft.index()][1].min(f[Joint::AnkleRight.index()][1]))
            .fold(f32::INFINITY, f32::min);
        let origin = g(0, Joint::HipCenter);
        let mut root = Vec::with_capacity(n);
        let mut dirs = Vec::with_capacity(n);
        for f in &src {
            let mut rel = sub(f[Joint::HipCenter.index()], origin);
            rel[1] = f[Joint::HipCenter.index()][1] - min_ankle;
            if opts.travel == Travel::InPlace {
                rel[0] = 0.0;
                rel[2] = 0.0;
            }
            root.push(mul_mv(&r, rel));
            let mut d = [[0.0f32; 3]; JOINT_COUNT];
            for j in Joint::ALL {
                let Some(p) = j.parent() else { continue };
                let v = mul_mv(&r, sub(f[j.index()], f[p.index()]));
                d[j.index()] = if len(v) > 1e-6 * src_leg {
                    norm_or(v, [0.0, -1.0, 0.0])
                } else {
                    // Same source joint as the parent: continue the parent bone.
                    d[p.index()]
                };
            }
            dirs.push(d);
        }
        let h0 = root[0][1];
        let (mut root_min, mut root_max) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for r in &root {
            for (k, v) in [r[0], r[2]].into_iter().enumerate() {
                root_min[k] = root_min[k].min(v);
                root_max[k] = root_max[k].max(v);
            }
        }
        Ok(Retargeted {
            name: format!("bvh({n} frames, map {})", map.name),
            frame_time: bvh.frame_time / f64::from(opts.speed.max(1e-3)),
            root,
            dirs,
            src_leg,
            src_root_h0: h0,
            travel: opts.travel,
            root_min,
            root_max,
        })
    }

    /// Duration, seconds: every stored frame lasts one frame time, so `n`
    /// frames span `n * frame_time` (the last one is held for its own frame
    /// time, as a player shows it) and a clip resampled at its own rate
    /// gives back all `n` frames.
    pub fn duration(&self) -> f64 {
        self.dirs.len() as f64 * self.frame_time
    }

    /// Frames stored (the source's).
    pub fn frame_count(&self) -> usize {
        self.dirs.len()
    }

    /// Joints at time `t` (seconds from the clip's start) on `rig`.
    pub fn joints_at(&self, t: f64, rig: &Rig) -> [Vec3; JOINT_COUNT] {
        let n = self.dirs.len();
        let f = (t / self.frame_time).max(0.0);
        let i0 = (f.floor() as usize).min(n - 1);
        let i1 = (i0 + 1).min(n - 1);
        let a = (f - i0 as f64).clamp(0.0, 1.0) as f32;
        let ratio = rig.leg_length() / self.src_leg;
        let root = lerp(self.root[i0], self.root[i1], a);
        // Standing height of the source root maps onto the rig's.
        let stand = rig.hc_height - rig.ankle_height();
        let y = FLOOR_Y + rig.ankle_height() + stand + (root[1] - self.src_root_h0) * ratio;
        let mut j = [[0.0f32; 3]; JOINT_COUNT];
        let (mut x, mut z) = (root[0] * ratio, SUBJECT_Z + root[2] * ratio);
        if self.travel == Travel::Zone {
            let zone = TravelZone::studio();
            let (ax, bx) = fit_axis(self.root_min[0] * ratio, self.root_max[0] * ratio, zone.x);
            let (az, bz) = fit_axis(
                SUBJECT_Z + self.root_min[1] * ratio,
                SUBJECT_Z + self.root_max[1] * ratio,
                zone.z,
            );
            (x, z) = (ax * x + bx, az * z + bz);
        }
        j[0] = [x, y, z];
        for k in Joint::ALL.iter().skip(1) {
            let p = k.parent().map_or(0, |p| p.index());
            let d = norm_or(
                lerp(self.dirs[i0][k.index()], self.dirs[i1][k.index()], a),
                [0.0, -1.0, 0.0],
            );
            j[k.index()] = madd(j[p], d, rig.bone_length(*k));
        }
        j
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::studio::body::BodyParams;

    #[test]
    fn travel_fits_the_zone_by_shift_or_scale() {
        let zone = [1.0, 3.0];
        assert_eq!(fit_axis(2.0, 2.5, zone), (1.0, 0.0));
        assert_eq!(fit_axis(0.0, 1.0, zone), (1.0, 1.0));
        assert_eq!(fit_axis(2.5, 3.5, zone), (1.0, -0.5));
        let (a, b) = fit_axis(-5.0, 3.0, zone);
        assert!((a * -5.0 + b - 1.0).abs() < 1e-6 && (a * 3.0 + b - 3.0).abs() < 1e-6);
        let z = TravelZone::studio();
        assert!(z.z[0] >= NEAREST_JOINT_M + REACH_M && z.z[1] > z.z[0] && z.x[0] < 0.0);
    }

    /// A standing CMU-style skeleton (y up, facing +z), `frames` still frames.
    fn cmu_bvh(prefix: &str, frames: usize) -> String {
        let mut s = format!(
            "HIERARCHY\nROOT {prefix}Hips\n{{\nOFFSET 0 95 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        );
        // Chains written flat (each joint a child of the previous) by nesting.
        let chains: [&[(&str, [f32; 3])]; 5] = [
            &[
                ("LowerBack", [0.0, 5.0, 0.0]),
                ("Spine", [0.0, 15.0, 0.0]),
                ("Spine1", [0.0, 15.0, 0.0]),
                ("Neck", [0.0, 15.0, 0.0]),
                ("Head", [0.0, 10.0, 0.0]),
            ],
            &[
                ("LeftArm", [18.0, 45.0, 0.0]),
                ("LeftForeArm", [28.0, 0.0, 0.0]),
                ("LeftHand", [25.0, 0.0, 0.0]),
                ("LeftFingerBase", [8.0, 0.0, 0.0]),
            ],
            &[
                ("RightArm", [-18.0, 45.0, 0.0]),
                ("RightForeArm", [-28.0, 0.0, 0.0]),
                ("RightHand", [-25.0, 0.0, 0.0]),
                ("RightFingerBase", [-8.0, 0.0, 0.0]),
            ],
            &[
                ("LeftUpLeg", [9.0, -5.0, 0.0]),
                ("LeftLeg", [0.0, -42.0, 0.0]),
                ("LeftFoot", [0.0, -40.0, 0.0]),
                ("LeftToeBase", [0.0, -5.0, 12.0]),
            ],
            &[
                ("RightUpLeg", [-9.0, -5.0, 0.0]),
                ("RightLeg", [0.0, -42.0, 0.0]),
                ("RightFoot", [0.0, -40.0, 0.0]),
                ("RightToeBase", [0.0, -5.0, 12.0]),
            ],
        ];
        let mut channels = 6;
        for chain in chains {
            for (name, off) in chain.iter() {
                s.push_str(&format!(
                    "JOINT {prefix}{name}\n{{\nOFFSET {} {} {}\nCHANNELS 3 Zrotation Xrotation Yrotation\n",
                    off[0], off[1], off[2]
                ));
                channels += 3;
            }
            for _ in chain.iter() {
                s.push_str("}\n");
            }
        }
        s.push_str("}\nMOTION\n");
        s.push_str(&format!("Frames: {frames}\nFrame Time: 0.0333333\n"));
        for _ in 0..frames {
            let mut v = vec!["0"; channels];
            v[1] = "95";
            s.push_str(&v.join(" "));
            s.push('\n');
        }
        s
    }

    #[test]
    fn naming_schemes_are_recognised() {
        let p = Path::new("t.bvh");
        let cmu = Bvh::parse(&cmu_bvh("", 3), p).unwrap();
        assert_eq!(JointMap::detect(&cmu).unwrap().name, "cmu");
        // The same names without LowerBack and with Mixamo's prefix.
        let mix = cmu_bvh("mixamorig:", 3).replace("mixamorig:LowerBack", "mixamorig:Spine0");
        let mix = Bvh::parse(&mix, p).unwrap();
        assert_eq!(JointMap::detect(&mix).unwrap().name, "mixamo");
        let rig = BodyParams::default().rig();
        let rt =
            Retargeted::new(&cmu, &JointMap::cmu(), &RetargetOptions::default(), &rig).unwrap();
        let j = rt.joints_at(0.0, &rig);
        // Facing the sensor: the subject's left (file +x) is the sensor's right.
        assert!(j[Joint::ShoulderLeft.index()][0] < j[Joint::ShoulderRight.index()][0]);
        // Toes point towards the sensor.
        assert!(j[Joint::FootLeft.index()][2] < j[Joint::AnkleLeft.index()][2]);
    }

    #[test]
    fn map_files_parse_and_name_their_errors() {
        let p = Path::new("map.toml");
        let mut text = String::from("up = \"y\"\n[joints]\n");
        for (j, names) in Joint::ALL.iter().zip(JointMap::cmu().names) {
            text.push_str(&format!("{} = {:?}\n", j.name(), names));
        }
        let m = JointMap::parse(&text, p).unwrap();
        assert_eq!(m.names, JointMap::cmu().names);
        let missing = text.replace("HandRight = ", "# HandRight = ");
        let e = JointMap::parse(&missing, p).unwrap_err().to_string();
        assert!(e.contains("HandRight"), "{e}");
        let bad = text.replace("[joints]", "[joints]\nElbow = \"x\"");
        assert!(
            JointMap::parse(&bad, p)
                .unwrap_err()
                .to_string()
                .contains("joints.Elbow")
        );
        assert!(JointMap::parse("up = 3", p).is_err());
    }
}

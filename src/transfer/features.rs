//! Pose features: the 20 joints relative to HipCenter, in millimetres.
//!
//! Millimetres, not metres: the paper's lambda = 100 only makes sense when a
//! jump costs as much as a sizeable pose difference (DESIGN.md section 2).

use crate::skeleton::{JOINT_COUNT, Joint, Skeleton};

/// Length of a pose vector: 20 joints x 3 coordinates.
pub const POSE_DIM: usize = JOINT_COUNT * 3;

/// Writes the unweighted pose vector of `s` into `out`: each joint minus
/// HipCenter, times 1000 (mm). Not-tracked joints contribute zeros; the
/// search's per-joint weights decide how much they count.
pub fn pose_vector(s: &Skeleton, out: &mut [f32; POSE_DIM]) {
    let root = s.joint(Joint::HipCenter);
    for j in 0..JOINT_COUNT {
        let p = s.joints[j];
        let usable = s.states[j].is_usable();
        for k in 0..3 {
            out[j * 3 + k] = if usable {
                (p[k] - root[k]) * 1000.0
            } else {
                0.0
            };
        }
    }
}

/// Frames in a motion window: t-10 .. t.
pub const MOTION_FRAMES: usize = 11;

/// Length of a motion vector: 11 pose vectors.
pub const MOTION_DIM: usize = MOTION_FRAMES * POSE_DIM;

/// The database frame that stands for `t - k` in the motion window of frame
/// `j`: `j - k`, clamped at the start of `j`'s clip (`index_in_clip` is
/// `j`'s index within its clip).
#[inline]
pub fn motion_source_frame(j: usize, index_in_clip: u32, k: usize) -> usize {
    // Also clamped at frame 0: in a view built by hand `index_in_clip` may
    // exceed `j` (a garment file cannot: its clip rule forbids it).
    j - k.min(index_in_clip as usize).min(j)
}

/// Writes the motion vector of database frame `j`: block `k` (of
/// [`MOTION_FRAMES`], `POSE_DIM` values each) holds the pose of frame
/// `j - k`, clamped at the clip's start. Newest first.
pub fn db_motion_vector(db: &super::DbView<'_>, j: usize, out: &mut [f32]) {
    let idx = db.index_in_clip[j];
    for (k, block) in out
        .chunks_exact_mut(POSE_DIM)
        .take(MOTION_FRAMES)
        .enumerate()
    {
        block.copy_from_slice(db.pose_of(motion_source_frame(j, idx, k)));
    }
}

/// The shopper's last [`MOTION_FRAMES`] pose vectors, for the query's motion
/// vector. Before 11 frames have arrived, the window is clamped at the
/// stream's start (frame 0 stands for every earlier frame), the same rule
/// as the database's clamp at a clip's start. Allocates nothing.
#[derive(Clone, Debug)]
pub struct MotionHistory {
    ring: [[f32; POSE_DIM]; MOTION_FRAMES],
    /// Frames pushed since the last reset.
    frames: u64,
}

impl Default for MotionHistory {
    fn default() -> Self {
        MotionHistory {
            ring: [[0.0; POSE_DIM]; MOTION_FRAMES],
            frames: 0,
        }
    }
}

impl MotionHistory {
    /// Appends the newest pose vector.
    pub fn push(&mut self, pose: &[f32; POSE_DIM]) {
        self.ring[(self.frames % MOTION_FRAMES as u64) as usize] = *pose;
        self.frames += 1;
    }

    /// Frames pushed since the last reset.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Forgets everything (a new shopper).
    pub fn reset(&mut self) {
        self.frames = 0;
    }

    /// The pose vector standing for `t - k` (t the newest frame), clamped at
    /// the stream's start. Requires at least one pushed frame.
    pub fn back(&self, k: usize) -> &[f32; POSE_DIM] {
        debug_assert!(self.frames > 0);
        let t = self.frames.saturating_sub(1);
        let src = t.saturating_sub(k as u64);
        &self.ring[(src % MOTION_FRAMES as u64) as usize]
    }

    /// Writes the motion vector (newest first, as [`db_motion_vector`]).
    pub fn motion_vector(&self, out: &mut [f32]) {
        for (k, block) in out
            .chunks_exact_mut(POSE_DIM)
            .take(MOTION_FRAMES)
            .enumerate()
        {
            block.copy_from_slice(self.back(k));
        }
    }
}

/// The model's torso length in mm (HipCenter to ShoulderCenter), the median
/// over the database's frames; `None` for an empty database or one whose
/// torsos are all zero. Allocates a scratch copy (call at start-up).
pub fn median_torso_mm(db: &super::DbView<'_>) -> Option<f32> {
    let sc = Joint::ShoulderCenter.index() * 3;
    let mut lengths: Vec<f32> = (0..db.len())
        .map(|i| {
            let p = &db.pose_of(i)[sc..sc + 3];
            (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
        })
        .filter(|l| l.is_finite() && *l > 0.0)
        .collect();
    median(&mut lengths)
}

/// The median (upper middle) of `v`, `None` when empty; reorders `v`.
fn median(v: &mut [f32]) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*m)
}

/// The shopper's torso length in mm, when HipCenter and ShoulderCenter are
/// both usable.
pub fn torso_mm(s: &Skeleton) -> Option<f32> {
    if s.state(Joint::HipCenter).is_usable() && s.state(Joint::ShoulderCenter).is_usable() {
        let l = s.distance(Joint::HipCenter, Joint::ShoulderCenter) * 1000.0;
        (l.is_finite() && l > 0.0).then_some(l)
    } else {
        None
    }
}

/// Bone lengths of the canonical body every skeleton is retargeted onto
/// before any distance, mm, per joint (the bone from its parent; 0 for
/// HipCenter). The medians of 48 real Kinect v1 (SDK 1.8) recordings of
/// eight adults (PRECOG 2016, `docs/real-shoppers.md`), so that distances
/// are millimetres of a body the SDK would report.
pub const CANONICAL_BONE_MM: [f32; JOINT_COUNT] = [
    0.0, 81.0, 359.0, 184.0, // HipCenter, Spine, ShoulderCenter, Head
    197.0, 248.0, 234.0, 80.0, // ShoulderLeft, ElbowLeft, WristLeft, HandLeft
    197.0, 248.0, 234.0, 80.0, // ShoulderRight, ElbowRight, WristRight, HandRight
    104.0, 490.0, 375.0, 88.0, // HipLeft, KneeLeft, AnkleLeft, FootLeft
    104.0, 490.0, 375.0, 88.0, // HipRight, KneeRight, AnkleRight, FootRight
];

/// Direction of each bone of a person standing at rest facing the sensor
/// (+x the person's right, +y up, +z away from the sensor), used for a bone
/// whose end is missing (not tracked in the recording).
const REST_DIR: [[f32; 3]; JOINT_COUNT] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.8, 0.6],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [-0.87, -0.5, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.87, -0.5, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [-0.7, -0.7, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -0.3, -0.95],
    [0.7, -0.7, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -0.3, -0.95],
];

/// Parent index per joint (HipCenter its own), SDK order.
const PARENT: [usize; JOINT_COUNT] = {
    let mut p = [0usize; JOINT_COUNT];
    let mut j = 1;
    while j < JOINT_COUNT {
        p[j] = match Joint::ALL[j].parent() {
            Some(q) => q.index(),
            None => 0,
        };
        j += 1;
    }
    p
};

/// True when joint `j` of an unweighted pose vector holds a position: a
/// joint that was not tracked is stored as zeros ([`pose_vector`]), and a
/// real joint never sits exactly on HipCenter.
#[inline]
fn present(rel: &[f32], j: usize) -> bool {
    j == 0
        || rel[j * 3..j * 3 + 3].iter().any(|&v| v != 0.0)
            && rel[j * 3..j * 3 + 3].iter().all(|v| v.is_finite())
}

/// Torso yaw of an unweighted pose vector, radians, 0 when the body faces
/// the sensor, positive when its right side turns away from it: the angle
/// in the floor plane of the body's lateral axis (left to right shoulder
/// plus left to right hip). `None` when neither pair is present or the
/// axis is degenerate (a body seen exactly side-on by a sensor that keeps
/// both shoulders on one spot).
pub fn torso_yaw(rel: &[f32]) -> Option<f32> {
    let (mut lx, mut lz, mut pairs) = (0.0f32, 0.0f32, 0);
    for (l, r) in [
        (Joint::ShoulderLeft, Joint::ShoulderRight),
        (Joint::HipLeft, Joint::HipRight),
    ] {
        let (l, r) = (l.index(), r.index());
        if present(rel, l) && present(rel, r) {
            lx += rel[r * 3] - rel[l * 3];
            lz += rel[r * 3 + 2] - rel[l * 3 + 2];
            pairs += 1;
        }
    }
    if pairs == 0 || lx.hypot(lz) < 20.0 {
        return None;
    }
    Some(lz.atan2(lx))
}

/// Twist of the torso: the yaw of the shoulder line minus that of the hip
/// line (same convention as [`torso_yaw`]), wrapped to +-90 degrees;
/// `None` without both pairs. Radians.
pub fn torso_twist(rel: &[f32]) -> Option<f32> {
    let line = |l: Joint, r: Joint| {
        let (l, r) = (l.index(), r.index());
        if !(present(rel, l) && present(rel, r)) {
            return None;
        }
        let (dx, dz) = (rel[r * 3] - rel[l * 3], rel[r * 3 + 2] - rel[l * 3 + 2]);
        (dx.hypot(dz) >= 20.0).then(|| dz.atan2(dx))
    };
    let s = line(Joint::ShoulderLeft, Joint::ShoulderRight)?;
    let h = line(Joint::HipLeft, Joint::HipRight)?;
    let mut d = s - h;
    while d > std::f32::consts::PI {
        d -= std::f32::consts::TAU;
    }
    while d < -std::f32::consts::PI {
        d += std::f32::consts::TAU;
    }
    Some(d.clamp(-std::f32::consts::FRAC_PI_2, std::f32::consts::FRAC_PI_2))
}

/// The canonical torso in the body's own axes (lateral towards its right,
/// up from HipCenter to ShoulderCenter, back away from its front), mm: the
/// SDK's own layout (medians of the real recordings; see
/// [`CANONICAL_BONE_MM`]). Where a skeleton source puts Spine, the
/// shoulders and the hips relative to each other is a convention of its
/// tracker, not a pose, so the torso joints are placed from the torso's
/// orientation alone.
pub const TORSO_REST: [(Joint, [f32; 3]); 6] = [
    (Joint::Spine, [0.0, 64.0, 41.0]),
    (Joint::ShoulderCenter, [0.0, 424.0, 0.0]),
    (Joint::ShoulderLeft, [-166.0, 314.0, 0.0]),
    (Joint::ShoulderRight, [166.0, 314.0, 0.0]),
    (Joint::HipLeft, [-73.0, -72.0, -11.0]),
    (Joint::HipRight, [73.0, -72.0, -11.0]),
];

#[inline]
fn norm3(v: [f32; 3]) -> Option<[f32; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (n > 1.0 && n.is_finite()).then(|| [v[0] / n, v[1] / n, v[2] / n])
}

/// Retargets an unweighted pose vector (`rel`, joints minus HipCenter, mm)
/// onto the canonical body, with the torso's yaw taken out:
///
/// - the torso (Spine, ShoulderCenter, shoulders, hips) is the canonical
///   torso ([`TORSO_REST`]) turned by the measured torso's lean (its up
///   axis HipCenter to ShoulderCenter; forward or sideways), so the
///   source's conventions for those joints drop out;
/// - the head and every limb bone keep their measured direction, times
///   [`CANONICAL_BONE_MM`], hung from the canonical torso;
/// - the yaw goes into the three HipCenter coordinates (always 0 in a raw
///   pose vector) as the point `yaw_radius_mm * (sin yaw, 0, cos yaw)`, so
///   the ordinary weighted distance compares facing too: two yaws `a`
///   apart differ by `2 r sin(a / 2)` mm there (r = 500: 87 mm at 10
///   degrees, 216 mm at 25);
/// - the torso's twist ([`torso_twist`], shoulders against hips), which
///   the canonical torso does not show, goes into the middle one as
///   `twist_radius_mm * sin twist` (500: 87 mm at 10 degrees): a clothing
///   model twisting at the waist is not a match for a shopper standing
///   square, whose bodice and skirt it would show turned apart.
///
/// A tall shopper and a short model in the same pose and facing are at
/// distance 0, whatever their tracker's joint conventions. `fallback_yaw`
/// is used when the pose gives none ([`torso_yaw`]); the yaw used is
/// returned. A missing joint (zeros in `rel`) takes its rest direction.
/// Allocates nothing.
pub fn canonical_pose(
    rel: &[f32],
    yaw_radius_mm: f32,
    twist_radius_mm: f32,
    fallback_yaw: f32,
    out: &mut [f32; POSE_DIM],
) -> f32 {
    debug_assert!(rel.len() >= POSE_DIM);
    let yaw = torso_yaw(rel).unwrap_or(fallback_yaw);
    let (s, c) = yaw.sin_cos();
    // Yaw taken out: the lateral axis (cos yaw, sin yaw) in x-z becomes +x.
    let deyaw = |v: [f32; 3]| [v[0] * c + v[2] * s, v[1], -v[0] * s + v[2] * c];
    let at = |j: usize| [rel[j * 3], rel[j * 3 + 1], rel[j * 3 + 2]];
    let sc = Joint::ShoulderCenter.index();
    let up = if present(rel, sc) {
        norm3(deyaw(at(sc))).unwrap_or([0.0, 1.0, 0.0])
    } else {
        [0.0, 1.0, 0.0]
    };
    // Lateral: +x made orthogonal to `up`; back = lateral x up.
    let lat = norm3([1.0 - up[0] * up[0], -up[0] * up[1], -up[0] * up[2]].map(|v| v * 1000.0))
        .unwrap_or([1.0, 0.0, 0.0]);
    let back = [
        lat[1] * up[2] - lat[2] * up[1],
        lat[2] * up[0] - lat[0] * up[2],
        lat[0] * up[1] - lat[1] * up[0],
    ];
    let mut pos = [[0.0f32; 3]; JOINT_COUNT];
    let mut placed = [false; JOINT_COUNT];
    placed[0] = true;
    for (j, o) in TORSO_REST {
        let j = j.index();
        for k in 0..3 {
            pos[j][k] = o[0] * lat[k] + o[1] * up[k] + o[2] * back[k];
        }
        placed[j] = true;
    }
    for j in 1..JOINT_COUNT {
        if placed[j] {
            continue;
        }
        let p = PARENT[j];
        let mut d = REST_DIR[j];
        if present(rel, j) && present(rel, p) {
            let a = at(j);
            let b = at(p);
            if let Some(n) = norm3(deyaw([a[0] - b[0], a[1] - b[1], a[2] - b[2]])) {
                d = n;
            }
        }
        let l = CANONICAL_BONE_MM[j];
        for k in 0..3 {
            pos[j][k] = pos[p][k] + d[k] * l;
        }
    }
    for j in 1..JOINT_COUNT {
        out[j * 3..j * 3 + 3].copy_from_slice(&pos[j]);
    }
    out[0] = yaw_radius_mm * s;
    out[1] = twist_radius_mm * torso_twist(rel).unwrap_or(0.0).sin();
    out[2] = yaw_radius_mm * c;
    yaw
}

/// The yaw a canonical pose vector carries in its HipCenter coordinates
/// (see [`canonical_pose`]), radians.
#[inline]
pub fn canonical_yaw(pose: &[f32]) -> f32 {
    pose[0].atan2(pose[2])
}

/// Torso yaw of every database frame ([`torso_yaw`]), a frame without one
/// holding its clip's previous yaw (0 at a clip's start). Allocates.
pub fn database_yaws(db: &super::DbView<'_>) -> Vec<f32> {
    let mut prev = 0.0f32;
    (0..db.len())
        .map(|i| {
            if db.index_in_clip[i] == 0 {
                prev = 0.0;
            }
            prev = torso_yaw(db.pose_of(i)).unwrap_or(prev);
            prev
        })
        .collect()
}

/// The whole database retargeted (see [`canonical_pose`]), frame-major,
/// for the engine to search instead of the stored raw poses; `yaws` are
/// the frames' yaws ([`database_yaws`]). Allocates the copy (call at
/// start-up or at a garment switch).
pub fn canonical_database(
    db: &super::DbView<'_>,
    yaws: &[f32],
    yaw_radius_mm: f32,
    twist_radius_mm: f32,
) -> Vec<f32> {
    let mut out = vec![0.0f32; db.len() * POSE_DIM];
    let mut one = [0.0f32; POSE_DIM];
    for (i, o) in out.chunks_exact_mut(POSE_DIM).enumerate() {
        canonical_pose(
            db.pose_of(i),
            yaw_radius_mm,
            twist_radius_mm,
            yaws[i],
            &mut one,
        );
        o.copy_from_slice(&one);
    }
    out
}

/// Median 3D shoulder width of the database's frames (ShoulderLeft to
/// ShoulderRight), mm, over the frames that face the sensor within 30
/// degrees (a turned body's reported shoulders close up); `None` when no
/// frame qualifies. Allocates a scratch copy (call at start-up).
pub fn median_shoulder_mm(db: &super::DbView<'_>) -> Option<f32> {
    let (l, r) = (
        Joint::ShoulderLeft.index() * 3,
        Joint::ShoulderRight.index() * 3,
    );
    let mut w: Vec<f32> = (0..db.len())
        .filter_map(|i| {
            let p = db.pose_of(i);
            let yaw = torso_yaw(p)?;
            if yaw.abs() > 30f32.to_radians() {
                return None;
            }
            let d = ((p[l] - p[r]).powi(2)
                + (p[l + 1] - p[r + 1]).powi(2)
                + (p[l + 2] - p[r + 2]).powi(2))
            .sqrt();
            (d.is_finite() && d > 0.0).then_some(d)
        })
        .collect();
    median(&mut w)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A standing pose (sensor space, metres) with the bones scaled per
    /// segment group: `limb` the arms and legs, `trunk` the spine.
    fn body(limb: f32, trunk: f32, yaw_deg: f32, arm_up: bool) -> Skeleton {
        let mut rel = [[0.0f32; 3]; JOINT_COUNT];
        let mut dirs = REST_DIR;
        if arm_up {
            dirs[Joint::ElbowRight.index()] = [0.6, 0.8, 0.0];
            dirs[Joint::WristRight.index()] = [0.0, 1.0, 0.0];
        }
        for j in 1..JOINT_COUNT {
            let p = PARENT[j];
            let d = dirs[j];
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let k = if j <= 3 { trunk } else { limb };
            let l = CANONICAL_BONE_MM[j] / 1000.0 * k;
            for a in 0..3 {
                rel[j][a] = rel[p][a] + d[a] / n * l;
            }
        }
        let (s, c) = yaw_deg.to_radians().sin_cos();
        let mut joints = [[0.0f32; 3]; JOINT_COUNT];
        for j in 0..JOINT_COUNT {
            // Rotate about +y so the lateral axis (1, 0, 0) becomes
            // (cos, sin) in x-z, then stand 2.5 m from the sensor.
            let [x, y, z] = rel[j];
            joints[j] = [x * c - z * s, y + 0.1, x * s + z * c + 2.5];
        }
        Skeleton::tracked(0.0, joints)
    }

    fn canon(s: &Skeleton) -> ([f32; POSE_DIM], f32) {
        let mut raw = [0.0; POSE_DIM];
        pose_vector(s, &mut raw);
        let mut out = [0.0; POSE_DIM];
        let yaw = canonical_pose(&raw, 500.0, 500.0, 0.0, &mut out);
        (out, yaw)
    }

    fn dist(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f32>()
            .sqrt()
    }

    #[test]
    fn proportions_drop_out_and_pose_stays() {
        let (tall, _) = canon(&body(1.2, 1.1, 0.0, true));
        let (short, _) = canon(&body(0.85, 0.8, 0.0, true));
        assert!(dist(&tall, &short) < 1.0, "{}", dist(&tall, &short));
        // Raw positions of the same pair differ by far more.
        let (mut a, mut b) = ([0.0; POSE_DIM], [0.0; POSE_DIM]);
        pose_vector(&body(1.2, 1.1, 0.0, true), &mut a);
        pose_vector(&body(0.85, 0.8, 0.0, true), &mut b);
        assert!(dist(&a, &b) > 300.0);
        // Another pose of the same body is far.
        let (down, _) = canon(&body(1.2, 1.1, 0.0, false));
        assert!(dist(&tall, &down) > 300.0);
    }

    #[test]
    fn yaw_is_measured_and_kept_only_in_the_facing_term() {
        for deg in [-60.0f32, -25.0, 0.0, 10.0, 45.0, 80.0] {
            let (p, yaw) = canon(&body(1.0, 1.0, deg, true));
            assert!(
                (yaw.to_degrees() - deg).abs() < 0.01,
                "{deg}: {}",
                yaw.to_degrees()
            );
            assert!((canonical_yaw(&p).to_degrees() - deg).abs() < 0.01);
            let (front, _) = canon(&body(1.0, 1.0, 0.0, true));
            // Joints equal after the yaw is taken out; the facing term
            // differs by the chord 2 r sin(a / 2).
            assert!(dist(&p[3..], &front[3..]) < 1.0);
            let chord = 2.0 * 500.0 * (deg.to_radians() / 2.0).sin().abs();
            assert!((dist(&p[..3], &front[..3]) - chord).abs() < 0.5);
        }
    }

    #[test]
    fn twist_is_measured_and_costs_in_its_own_term() {
        let square = body(1.0, 1.0, 0.0, false);
        let (p0, _) = canon(&square);
        assert!(p0[1].abs() < 1e-3, "no twist standing square: {}", p0[1]);
        for deg in [-30.0f32, 15.0, 40.0] {
            // The shoulders turned about the spine against the hips.
            let mut s = square;
            let (sn, cs) = deg.to_radians().sin_cos();
            let hc = s.joint(Joint::HipCenter);
            for j in [Joint::ShoulderLeft, Joint::ShoulderRight] {
                let p = s.joint(j);
                let (x, z) = (p[0] - hc[0], p[2] - hc[2]);
                s.joints[j.index()] = [hc[0] + x * cs - z * sn, p[1], hc[2] + x * sn + z * cs];
            }
            let mut raw = [0.0; POSE_DIM];
            pose_vector(&s, &mut raw);
            let t = torso_twist(&raw).expect("both lines");
            assert!(
                (t.to_degrees() - deg).abs() < 0.01,
                "{deg}: {}",
                t.to_degrees()
            );
            let (p, _) = canon(&s);
            assert!((p[1] - 500.0 * t.sin()).abs() < 1e-2);
        }
        // Without the hips there is no twist to measure.
        let mut s = square;
        s.states[Joint::HipLeft.index()] = crate::skeleton::JointState::NotTracked;
        let mut raw = [0.0; POSE_DIM];
        pose_vector(&s, &mut raw);
        assert_eq!(torso_twist(&raw), None);
    }

    #[test]
    fn missing_joints_take_their_rest_direction() {
        let mut s = body(1.0, 1.0, 0.0, true);
        s.states[Joint::ElbowRight.index()] = crate::skeleton::JointState::NotTracked;
        let (p, _) = canon(&s);
        assert!(p.iter().all(|v| v.is_finite()));
        let e = Joint::ElbowRight.index() * 3;
        let sr = Joint::ShoulderRight.index() * 3;
        // Straight down from the shoulder by the canonical upper arm.
        assert!((p[e] - p[sr]).abs() < 1e-3);
        assert!((p[sr + 1] - p[e + 1] - CANONICAL_BONE_MM[Joint::ElbowRight.index()]).abs() < 1e-2);
    }
}

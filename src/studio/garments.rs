//! The studio's garments: a flared dress (fitted bodice, simulated skirt), a
//! long-sleeved jacket (shell over torso and arms, simulated swaying hem) and
//! a tight T-shirt (pure pose matching), each with a printed pattern that
//! makes misalignment and smearing visible (gingham checks, pinstripes, a
//! dot motif). None uses the blue or green of a chroma-key backdrop.
//!
//! Shells are the body's own surfaces inflated by a few millimetres, so a
//! garment follows the body exactly; cloth parts come from [`super::cloth`].
//! Folds finer than the cloth grid are added where a ring of cloth is
//! gathered (its slack), with a fixed number of folds around the ring.

use super::body::{FOREARM_R, Rig, UPPER_ARM_R, body_frames};
use super::cloth::{Cloth, ClothParams};
use super::mesh::{Material, MeshBuilder, Pattern, SurfaceKind};
use crate::skeleton::math::*;
use crate::skeleton::{JOINT_COUNT, Joint, Vec3};

/// The garments the studio can dress a body in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GarmentKind {
    Dress,
    Jacket,
    Tshirt,
}

impl GarmentKind {
    pub const ALL: [GarmentKind; 3] =
        [GarmentKind::Dress, GarmentKind::Jacket, GarmentKind::Tshirt];

    /// The identifier used on the command line and in `capture.toml`.
    pub const fn name(self) -> &'static str {
        match self {
            GarmentKind::Dress => "dress",
            GarmentKind::Jacket => "jacket",
            GarmentKind::Tshirt => "tshirt",
        }
    }

    /// The name shown to shoppers.
    pub const fn display_name(self) -> &'static str {
        match self {
            GarmentKind::Dress => "Flared dress",
            GarmentKind::Jacket => "Striped jacket",
            GarmentKind::Tshirt => "Dotted T-shirt",
        }
    }

    /// Looks a garment up by identifier.
    pub fn from_name(s: &str) -> Option<GarmentKind> {
        GarmentKind::ALL.iter().copied().find(|g| g.name() == s)
    }

    /// The printed fabric.
    pub fn material(self) -> Material {
        match self {
            GarmentKind::Dress => Material {
                a: [238, 228, 206],
                b: [186, 28, 40],
                pattern: Pattern::Checks { period: 0.06 },
                layer: SurfaceKind::Garment,
            },
            GarmentKind::Jacket => Material {
                a: [198, 152, 98],
                b: [86, 52, 34],
                pattern: Pattern::Stripes {
                    period: 0.04,
                    duty: 0.28,
                    along_v: true,
                },
                layer: SurfaceKind::Garment,
            },
            GarmentKind::Tshirt => Material {
                a: [236, 200, 52],
                b: [196, 38, 50],
                pattern: Pattern::Dots { period: 0.07 },
                layer: SurfaceKind::Garment,
            },
        }
    }

    /// The simulated part's parameters, if the garment has one.
    pub fn cloth_params(self) -> Option<ClothParams> {
        match self {
            GarmentKind::Dress => Some(ClothParams::default()),
            GarmentKind::Jacket => Some(ClothParams {
                rows: 5,
                cols: 40,
                length_m: 0.15,
                flare_deg: 14.0,
                attach_s: 0.10,
                pad_m: 0.018,
                compress_stiffness: 0.6,
                bend_stiffness: 0.6,
                damping: 1.2,
                ..ClothParams::default()
            }),
            GarmentKind::Tshirt => None,
        }
    }
}

/// Number of synthesised folds around a ring of gathered cloth.
const FOLDS: usize = 14;
/// Fold depth per unit of slack, as a fraction of the ring's rest radius.
const FOLD_DEPTH: f32 = 0.22;

/// Appends the cloth surface from particle positions `pos` (a snapshot of
/// `cloth`), with folds where it is gathered.
pub fn build_cloth(
    mb: &mut MeshBuilder,
    cloth: &Cloth,
    pos: &[Vec3],
    j: &[Vec3; JOINT_COUNT],
    m: Material,
    length_m: f32,
) {
    let (rows, cols) = cloth.dims();
    let (pelvis, _) = body_frames(j);
    let seg = length_m / (rows - 1) as f32;
    let mut slack = [0.0f32; 64];
    for (r, s) in slack.iter_mut().enumerate().take(rows) {
        *s = cloth.ring_slack(pos, r).min(0.8);
    }
    let rest = cloth.ring_rest();
    let folds = FOLDS.min(cols / 3).max(1);
    mb.grid(
        rows,
        cols,
        true,
        |r, c| {
            let p = pos[r * cols + c % cols];
            let d = sub(p, pelvis.o);
            let radial = norm_or(madd(d, pelvis.up, -dot(d, pelvis.up)), pelvis.fwd);
            let phase = std::f32::consts::TAU * (folds * c) as f32 / cols as f32;
            let depth = FOLD_DEPTH * slack[r] * rest[r] / std::f32::consts::TAU;
            (
                madd(p, radial, depth * phase.sin()),
                [rest[r] * c as f32 / cols as f32, seg * r as f32],
            )
        },
        |_, _| m,
    );
}

/// Appends garment `g` on the body in pose `j`; `cloth` is the simulated
/// part's state (required for garments that have one, else ignored).
pub fn build_garment(
    mb: &mut MeshBuilder,
    g: GarmentKind,
    j: &[Vec3; JOINT_COUNT],
    rig: &Rig,
    cloth: Option<(&Cloth, &[Vec3])>,
) {
    let m = g.material();
    let k = rig.height / 1.70;
    let w = rig.width;
    let at = |x: Joint| j[x.index()];
    let arms = [
        (Joint::ShoulderLeft, Joint::ElbowLeft, Joint::WristLeft),
        (Joint::ShoulderRight, Joint::ElbowRight, Joint::WristRight),
    ];
    match g {
        GarmentKind::Dress => {
            let p = GarmentKind::Dress.cloth_params().unwrap_or_default();
            mb.torso_sweep(j, rig, p.attach_s, 0.93, 0.008, 10, 28, m, false, false);
            if let Some((c, pos)) = cloth {
                build_cloth(mb, c, pos, j, m, p.length_m);
            }
        }
        GarmentKind::Jacket => {
            let p = GarmentKind::Jacket.cloth_params().unwrap_or_default();
            mb.torso_sweep(j, rig, p.attach_s, 0.97, 0.018, 14, 28, m, false, false);
            for (sh, el, wr) in arms {
                let pad = 0.016;
                mb.tube(
                    at(sh),
                    at(el),
                    UPPER_ARM_R.0 * k * w + pad,
                    UPPER_ARM_R.1 * k * w + pad,
                    14,
                    m,
                    true,
                    false,
                    0.0,
                    1.0,
                );
                mb.tube(
                    at(el),
                    at(wr),
                    FOREARM_R.0 * k * w + pad + 0.01,
                    FOREARM_R.1 * k * w + pad,
                    14,
                    m,
                    true,
                    false,
                    0.0,
                    0.92,
                );
            }
            if let Some((c, pos)) = cloth {
                build_cloth(mb, c, pos, j, m, p.length_m);
            }
        }
        GarmentKind::Tshirt => {
            mb.torso_sweep(j, rig, 0.14, 0.96, 0.006, 12, 28, m, false, false);
            for (sh, el, _) in arms {
                let pad = 0.009;
                mb.tube(
                    at(sh),
                    at(el),
                    UPPER_ARM_R.0 * k * w + pad,
                    UPPER_ARM_R.1 * k * w + pad,
                    14,
                    m,
                    true,
                    false,
                    0.0,
                    0.45,
                );
            }
        }
    }
}

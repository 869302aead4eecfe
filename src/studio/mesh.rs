//! Triangle meshes the renderer draws: vertices with normals and surface
//! coordinates, one material per triangle, and the builders of the studio's
//! primitives (grids, elliptical sweeps, tapered capsules, ellipsoids).
//!
//! SurfaceKind coordinates (`uv`) are in metres along the surface, so a printed
//! pattern keeps its size from garment to garment and body to body. Normals
//! are accumulated from the faces of each primitive (seams of closed grids
//! are welded), so cloth and rigid parts shade the same way. A builder is
//! cleared and refilled every frame; its vectors keep their capacity.

use super::body::{Rig, torso_section};
use crate::skeleton::math::*;
use crate::skeleton::{JOINT_COUNT, Vec3};

/// What a material's colour varies with over the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pattern {
    /// Colour `a` everywhere.
    Solid,
    /// Stripes of colour `b` on `a`: `period` metres, `duty` the fraction in
    /// `b`; `along_v` makes them run along `v` (vertical stripes on a torso).
    Stripes {
        period: f32,
        duty: f32,
        along_v: bool,
    },
    /// Gingham checks: bands of `b` in both directions, darker where they cross.
    Checks { period: f32 },
    /// A printed motif: dots of `b` on a staggered grid, with a ring around each.
    Dots { period: f32 },
}

/// Which output layer a surface belongs to (the garment's alpha is the
/// coverage of garment surfaces).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SurfaceKind {
    Body,
    Garment,
}

/// A surface's colours and pattern.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub a: [u8; 3],
    pub b: [u8; 3],
    pub pattern: Pattern,
    pub layer: SurfaceKind,
}

impl Material {
    /// A plain body-layer colour.
    pub const fn solid(rgb: [u8; 3]) -> Material {
        Material {
            a: rgb,
            b: rgb,
            pattern: Pattern::Solid,
            layer: SurfaceKind::Body,
        }
    }

    /// The straight colour at surface point `uv`, as 0..=255 floats.
    #[inline]
    pub fn eval(&self, uv: [f32; 2]) -> [f32; 3] {
        let t = match self.pattern {
            Pattern::Solid => 0.0,
            Pattern::Stripes {
                period,
                duty,
                along_v,
            } => {
                let x = if along_v { uv[0] } else { uv[1] };
                let f = frac(x / period);
                if f < duty { 1.0 } else { 0.0 }
            }
            Pattern::Checks { period } => {
                let fu = frac(uv[0] / period) < 0.5;
                let fv = frac(uv[1] / period) < 0.5;
                0.5 * (f32::from(u8::from(fu)) + f32::from(u8::from(fv)))
            }
            Pattern::Dots { period } => {
                let row = uv[1] / period - frac(uv[1] / period);
                let shift = if (row as i64) & 1 == 0 { 0.0 } else { 0.5 };
                let fu = frac(uv[0] / period + shift) - 0.5;
                let fv = frac(uv[1] / period) - 0.5;
                let r = (fu * fu + fv * fv).sqrt();
                if r < 0.22 || (0.30..0.36).contains(&r) {
                    1.0
                } else {
                    0.0
                }
            }
        };
        let (a, b) = (self.a, self.b);
        [
            a[0] as f32 + (b[0] as f32 - a[0] as f32) * t,
            a[1] as f32 + (b[1] as f32 - a[1] as f32) * t,
            a[2] as f32 + (b[2] as f32 - a[2] as f32) * t,
        ]
    }
}

/// One vertex: camera-space position (metres, Kinect skeleton space), unit
/// normal, surface coordinates (metres).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vertex {
    pub p: Vec3,
    pub n: Vec3,
    pub uv: [f32; 2],
}

/// A triangle soup under construction.
#[derive(Clone, Debug, Default)]
pub struct MeshBuilder {
    pub verts: Vec<Vertex>,
    pub tris: Vec<[u32; 3]>,
    /// Material index (into `materials`) per triangle.
    pub tri_mat: Vec<u16>,
    pub materials: Vec<Material>,
}

impl MeshBuilder {
    /// Empties the mesh, keeping capacity.
    pub fn clear(&mut self) {
        self.verts.clear();
        self.tris.clear();
        self.tri_mat.clear();
        self.materials.clear();
    }

    fn material_index(&mut self, m: Material) -> u16 {
        if let Some(i) = self.materials.iter().position(|x| *x == m) {
            return i as u16;
        }
        self.materials.push(m);
        (self.materials.len() - 1) as u16
    }

    /// Appends a grid of `rows x cols` points from `f(i, j) -> (position, uv)`
    /// with triangles between neighbours; `closed` wraps the columns (the
    /// seam column is duplicated so `uv` stays continuous, and its normals
    /// are welded). `mat(i, j)` gives the material of cell (i, j). Returns the
    /// index of the first vertex.
    pub fn grid(
        &mut self,
        rows: usize,
        cols: usize,
        closed: bool,
        mut f: impl FnMut(usize, usize) -> (Vec3, [f32; 2]),
        mut mat: impl FnMut(usize, usize) -> Material,
    ) -> u32 {
        let base = self.verts.len() as u32;
        let vcols = if closed { cols + 1 } else { cols };
        for i in 0..rows {
            for j in 0..vcols {
                let (p, uv) = f(i, j);
                self.verts.push(Vertex { p, n: [0.0; 3], uv });
            }
        }
        let tri_start = self.tris.len();
        let cells = if closed { cols } else { cols.saturating_sub(1) };
        for i in 0..rows.saturating_sub(1) {
            for j in 0..cells {
                let m = mat(i, j);
                let mi = self.material_index(m);
                let a = base + (i * vcols + j) as u32;
                let b = a + 1;
                let c = a + vcols as u32;
                let d = c + 1;
                self.tris.push([a, c, b]);
                self.tris.push([b, c, d]);
                self.tri_mat.push(mi);
                self.tri_mat.push(mi);
            }
        }
        self.accumulate_normals(tri_start, base as usize);
        if closed {
            for i in 0..rows {
                let a = base as usize + i * vcols;
                let b = a + cols;
                let n = add(self.verts[a].n, self.verts[b].n);
                self.verts[a].n = n;
                self.verts[b].n = n;
            }
        }
        for v in &mut self.verts[base as usize..] {
            v.n = norm_or(v.n, [0.0, 0.0, -1.0]);
        }
        base
    }

    fn accumulate_normals(&mut self, tri_start: usize, _vert_start: usize) {
        for t in &self.tris[tri_start..] {
            let [a, b, c] = t.map(|i| i as usize);
            // For grids whose rows run along the axis and whose columns run
            // around it this points outwards; shading is two-sided anyway.
            // Grid triangles are (i,j), (i+1,j), (i,j+1): for rows along an
            // axis and columns around it this points outwards.
            let n = cross(
                sub(self.verts[c].p, self.verts[a].p),
                sub(self.verts[b].p, self.verts[a].p),
            );
            for i in [a, b, c] {
                self.verts[i].n = add(self.verts[i].n, n);
            }
        }
    }

    /// Closes a ring of grid vertices (`row` of a closed grid starting at
    /// `base` with `cols` cells) with a fan to its centroid.
    pub fn cap_ring(&mut self, base: u32, row: usize, cols: usize, m: Material, outward: Vec3) {
        let vcols = cols + 1;
        let first = base as usize + row * vcols;
        let mut c = [0.0; 3];
        for j in 0..cols {
            c = add(c, self.verts[first + j].p);
        }
        c = scale(c, 1.0 / cols as f32);
        let uv = self.verts[first].uv;
        let ci = self.verts.len() as u32;
        self.verts.push(Vertex {
            p: c,
            n: outward,
            uv,
        });
        let mi = self.material_index(m);
        for j in 0..cols {
            let a = (first + j) as u32;
            self.tris.push([ci, a, a + 1]);
            self.tri_mat.push(mi);
        }
    }

    /// The torso surface (or a garment shell over it, inflated by `pad`)
    /// between height fractions `s0` and `s1` of the torso profile.
    #[allow(clippy::too_many_arguments)]
    pub fn torso_sweep(
        &mut self,
        j: &[Vec3; JOINT_COUNT],
        rig: &Rig,
        s0: f32,
        s1: f32,
        pad: f32,
        rings: usize,
        segs: usize,
        m: Material,
        cap_bottom: bool,
        cap_top: bool,
    ) -> u32 {
        let rings = rings.max(2);
        let mut sections = [(
            super::body::Frame::from_lat_up([0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
            0.0,
            0.0,
        ); 32];
        let rings = rings.min(sections.len());
        let mut vdist = [0.0f32; 32];
        for r in 0..rings {
            let s = s0 + (s1 - s0) * r as f32 / (rings - 1) as f32;
            sections[r] = torso_section(j, rig, s, pad);
            if r > 0 {
                vdist[r] = vdist[r - 1] + dist(sections[r].0.o, sections[r - 1].0.o);
            }
        }
        let girth = sections[..rings]
            .iter()
            .map(|&(_, hw, hd)| {
                std::f32::consts::PI
                    * (3.0 * (hw + hd) - ((3.0 * hw + hd) * (hw + 3.0 * hd)).sqrt())
            })
            .sum::<f32>()
            / rings as f32;
        let base = self.grid(
            rings,
            segs,
            true,
            |r, c| {
                let (f, hw, hd) = sections[r];
                // Column 0 (the seam) at the back, the front at the middle.
                let th = std::f32::consts::TAU * c as f32 / segs as f32 + std::f32::consts::PI;
                let p = f.at(hw * th.sin(), 0.0, hd * th.cos());
                // u by angle, scaled by the mean girth: the print keeps its
                // angle around the body, as on fabric cut in panels.
                (p, [girth * c as f32 / segs as f32, vdist[r]])
            },
            |_, _| m,
        );
        if cap_bottom {
            let down = scale(sections[0].0.up, -1.0);
            self.cap_ring(base, 0, segs, m, down);
        }
        if cap_top {
            let up = sections[rings - 1].0.up;
            self.cap_ring(base, rings - 1, segs, m, up);
        }
        base
    }

    /// A tapered capsule from `a` (radius `ra`) to `b` (radius `rb`) with
    /// rounded ends.
    pub fn capsule(&mut self, a: Vec3, b: Vec3, ra: f32, rb: f32, segs: usize, m: Material) {
        self.tube(a, b, ra, rb, segs, m, true, true, 0.0, 1.0);
    }

    /// A tube along `a -> b` between fractions `t0..t1`, radius interpolated
    /// from `ra` to `rb`, with optional hemispherical ends.
    #[allow(clippy::too_many_arguments)]
    pub fn tube(
        &mut self,
        a: Vec3,
        b: Vec3,
        ra: f32,
        rb: f32,
        segs: usize,
        m: Material,
        cap_a: bool,
        cap_b: bool,
        t0: f32,
        t1: f32,
    ) {
        let axis = norm_or(sub(b, a), [0.0, -1.0, 0.0]);
        let l = dist(a, b);
        let hint = if axis[1].abs() < 0.9 {
            [0.0, 1.0, 0.0]
        } else {
            [0.0, 0.0, -1.0]
        };
        let e1 = norm_or(cross(axis, hint), [1.0, 0.0, 0.0]);
        let e2 = cross(axis, e1);
        // Rows: (axial position, radius).
        let mut rows = [(0.0f32, 0.0f32); 16];
        let mut n = 0;
        let r_at = |t: f32| ra + (rb - ra) * t;
        let (ra0, rb1) = (r_at(t0), r_at(t1));
        if cap_a {
            for k in 0..3 {
                let phi = std::f32::consts::FRAC_PI_2 * (1.0 - k as f32 / 3.0);
                rows[n] = (t0 * l - ra0 * phi.sin(), ra0 * phi.cos());
                n += 1;
            }
        }
        for k in 0..4 {
            let t = t0 + (t1 - t0) * k as f32 / 3.0;
            rows[n] = (t * l, r_at(t));
            n += 1;
        }
        if cap_b {
            for k in 1..=3 {
                let phi = std::f32::consts::FRAC_PI_2 * k as f32 / 3.0;
                rows[n] = (t1 * l + rb1 * phi.sin(), rb1 * phi.cos());
                n += 1;
            }
        }
        let rmean = 0.5 * (ra0 + rb1);
        self.grid(
            n,
            segs,
            true,
            |i, c| {
                let (s, r) = rows[i];
                let th = std::f32::consts::TAU * c as f32 / segs as f32;
                let d = add(scale(e1, th.cos() * r), scale(e2, th.sin() * r));
                (add(madd(a, axis, s), d), [rmean * th, s])
            },
            |_, _| m,
        );
    }

    /// An ellipsoid centred at `c` with its long axis along `along`, second
    /// axis near `hint`; `radii` = (across, along, along hint).
    pub fn ellipsoid_along(
        &mut self,
        c: Vec3,
        along: Vec3,
        hint: Vec3,
        radii: [f32; 3],
        segs: usize,
        m: Material,
    ) {
        let ax = norm_or(along, [0.0, 1.0, 0.0]);
        let h = norm_or(
            madd(hint, ax, -dot(hint, ax)),
            if ax[1].abs() < 0.9 {
                [0.0, 1.0, 0.0]
            } else {
                [0.0, 0.0, -1.0]
            },
        );
        let h = norm_or(madd(h, ax, -dot(h, ax)), [1.0, 0.0, 0.0]);
        let e = cross(ax, h);
        self.ellipsoid(c, [e, ax, h], radii, segs, |_, _| m);
    }

    /// An ellipsoid with axes `axes` (unit) and `radii`; the poles lie on the
    /// second axis. `mat(dir)` picks a material from the local unit direction
    /// of a cell (components along the three axes).
    pub fn ellipsoid(
        &mut self,
        c: Vec3,
        axes: [Vec3; 3],
        radii: [f32; 3],
        segs: usize,
        mut mat: impl FnMut(usize, Vec3) -> Material,
    ) {
        let rows = segs / 2 + 1;
        let dir = |i: usize, k: usize| {
            let v = std::f32::consts::PI * i as f32 / (rows - 1) as f32;
            let th = std::f32::consts::TAU * k as f32 / segs as f32;
            [v.sin() * th.cos(), -v.cos(), v.sin() * th.sin()]
        };
        self.grid(
            rows,
            segs,
            true,
            |i, k| {
                let d = dir(i, k);
                let p = madd(
                    madd(madd(c, axes[0], d[0] * radii[0]), axes[1], d[1] * radii[1]),
                    axes[2],
                    d[2] * radii[2],
                );
                (p, [k as f32 * 0.02, i as f32 * 0.02])
            },
            |i, k| {
                let a = dir(i, k);
                let b = dir(i + 1, k + 1);
                mat(i, scale(add(a, b), 0.5))
            },
        );
    }

    /// A head: an ellipsoid in `f` (lat, up, fwd radii) with hair over the
    /// top and back and skin on the face.
    pub fn head(
        &mut self,
        f: &super::body::Frame,
        radii: [f32; 3],
        skin: Material,
        hair: Material,
    ) {
        self.ellipsoid(f.o, [f.lat, f.up, f.fwd], radii, 16, |_, d| {
            // d = (lat, up, fwd) components.
            if d[1] > 0.35 || (d[2] < -0.1 && d[1] > -0.55) {
                hair
            } else {
                skin
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_normals_point_outward_on_a_tube() {
        let mut mb = MeshBuilder::default();
        mb.capsule(
            [0.0, 0.0, 2.0],
            [0.0, 0.5, 2.0],
            0.1,
            0.1,
            12,
            Material::solid([9, 9, 9]),
        );
        assert!(!mb.tris.is_empty());
        for v in &mb.verts {
            let radial = [v.p[0], 0.0, v.p[2] - 2.0];
            if len(radial) > 0.05 {
                assert!(dot(v.n, radial) > 0.0, "{v:?}");
            }
        }
        let m = Material {
            a: [0, 0, 0],
            b: [255, 255, 255],
            pattern: Pattern::Checks { period: 0.1 },
            layer: SurfaceKind::Garment,
        };
        assert_eq!(m.eval([0.01, 0.01]), [255.0; 3]);
        assert_eq!(m.eval([0.06, 0.06]), [0.0; 3]);
        assert_eq!(m.eval([0.01, 0.06]), [127.5; 3]);
    }
}

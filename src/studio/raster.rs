//! The studio's renderer: a z-buffered triangle rasteriser with a pinhole
//! camera of Kinect-like intrinsics, supersampled anti-aliasing and diffuse +
//! ambient light.
//!
//! Written here rather than taken from a crate: tiny-skia (and other 2D
//! rasterisers) draw anti-aliased paths but have no depth buffer, and the
//! studio needs per-sample depth and a per-sample layer flag to produce the
//! garment's exact alpha next to the colour. Each pixel holds `ss x ss`
//! samples (default 3 x 3); a sample stores 1/z, a colour and flags
//! (covered, garment). Resolving averages the samples into a premultiplied
//! RGBA foreground whose alpha is the coverage, plus the garment's coverage
//! as its alpha. Shading is per vertex (two-sided: normals are turned to the
//! camera), the printed pattern per sample (from interpolated surface
//! coordinates), so patterns stay sharp on coarse meshes.
//!
//! Invariants: after [`Renderer::new`] nothing allocates except the
//! per-vertex scratch growing to the largest mesh seen; only the region a
//! frame touched is cleared for the next.

use serde::Deserialize;

use super::mesh::{MeshBuilder, SurfaceKind};
use crate::imaging::RgbaImage;
use crate::skeleton::math::*;
use crate::skeleton::{Intrinsics, Vec3};

/// Lighting and sampling parameters.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RasterParams {
    /// Samples per pixel along each axis (1..=4).
    pub supersample: u32,
    /// Ambient light level (0..=1).
    pub ambient: f32,
    /// Diffuse light level (0..=1.5).
    pub diffuse: f32,
    /// Direction towards the key light, Kinect space (normalised on use).
    pub light_dir: [f32; 3],
}

impl Default for RasterParams {
    fn default() -> Self {
        RasterParams {
            supersample: 3,
            ambient: 0.36,
            diffuse: 0.74,
            // From above, in front, towards the image's left.
            light_dir: [0.45, 0.55, -0.70],
        }
    }
}

impl RasterParams {
    /// Checks the ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(1..=4).contains(&self.supersample) {
            return Err(crate::util::param::ParamError::new(
                "supersample",
                format!("supersample = {} is outside 1..=4", self.supersample),
            ));
        }
        if !(0.0..=1.0).contains(&self.ambient) {
            return Err(crate::util::param::ParamError::new(
                "ambient",
                format!("ambient = {} is outside 0..=1", self.ambient),
            ));
        }
        if !(0.0..=1.5).contains(&self.diffuse) {
            return Err(crate::util::param::ParamError::new(
                "diffuse",
                format!("diffuse = {} is outside 0..=1.5", self.diffuse),
            ));
        }
        if len(self.light_dir) < 1e-6 {
            return Err(crate::util::param::ParamError::new(
                "light_dir",
                "light_dir is a zero vector",
            ));
        }
        Ok(())
    }
}

const COVERED: u32 = 1 << 24;
const GARMENT: u32 = 2 << 24;

/// Rasteriser state for one image size; reuse it across frames.
#[derive(Clone, Debug)]
pub struct Renderer {
    k: Intrinsics,
    p: RasterParams,
    light: Vec3,
    ss: usize,
    sw: usize,
    sh: usize,
    inv_z: Vec<f32>,
    color: Vec<u32>,
    scr: Vec<[f32; 3]>,
    shade: Vec<f32>,
    /// Dirty sample region [x0, y0, x1, y1) to clear before the next frame.
    dirty: [usize; 4],
}

impl Renderer {
    /// A renderer for camera `k`.
    pub fn new(k: Intrinsics, p: RasterParams) -> Renderer {
        let ss = p.supersample.clamp(1, 4) as usize;
        let sw = k.width as usize * ss;
        let sh = k.height as usize * ss;
        Renderer {
            k,
            light: norm_or(p.light_dir, [0.0, 0.0, -1.0]),
            p,
            ss,
            sw,
            sh,
            inv_z: vec![0.0; sw * sh],
            color: vec![0; sw * sh],
            scr: Vec::new(),
            shade: Vec::new(),
            dirty: [0, 0, sw, sh],
        }
    }

    /// The camera.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.k
    }

    fn clear_dirty(&mut self) {
        let [x0, y0, x1, y1] = self.dirty;
        for y in y0..y1 {
            let r = y * self.sw;
            self.inv_z[r + x0..r + x1].fill(0.0);
            self.color[r + x0..r + x1].fill(0);
        }
        self.dirty = [self.sw, self.sh, 0, 0];
    }

    /// Draws `mesh` into a cleared sample buffer.
    pub fn draw(&mut self, mesh: &MeshBuilder) {
        self.clear_dirty();
        let ss = self.ss as f32;
        let (fx, fy) = (self.k.fx * ss, self.k.fy * ss);
        let cx = (self.k.cx + 0.5) * ss - 0.5;
        let cy = (self.k.cy + 0.5) * ss - 0.5;
        self.scr.clear();
        self.shade.clear();
        for v in &mesh.verts {
            let z = v.p[2];
            let iz = if z > 0.05 { 1.0 / z } else { -1.0 };
            self.scr
                .push([cx - fx * v.p[0] * iz, cy - fy * v.p[1] * iz, iz]);
            let mut n = v.n;
            if dot(n, v.p) > 0.0 {
                n = scale(n, -1.0);
            }
            self.shade
                .push(self.p.ambient + self.p.diffuse * dot(n, self.light).max(0.0));
        }
        let (sw, sh) = (self.sw as i64, self.sh as i64);
        let mut dirty = self.dirty;
        for (t, &mi) in mesh.tris.iter().zip(&mesh.tri_mat) {
            let [a, b, c] = t.map(|i| i as usize);
            let (pa, pb, pc) = (self.scr[a], self.scr[b], self.scr[c]);
            if pa[2] <= 0.0 || pb[2] <= 0.0 || pc[2] <= 0.0 {
                continue;
            }
            let mut area = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
            if area.abs() < 1e-9 {
                continue;
            }
            // Orient every triangle the same way (no back-face culling: cloth
            // is seen from both sides).
            let (pb, pc, b, c) = if area < 0.0 {
                area = -area;
                (pc, pb, c, b)
            } else {
                (pb, pc, b, c)
            };
            let x0 = pa[0].min(pb[0]).min(pc[0]).ceil().max(0.0) as i64;
            let x1 = pa[0].max(pb[0]).max(pc[0]).floor().min((sw - 1) as f32) as i64;
            let y0 = pa[1].min(pb[1]).min(pc[1]).ceil().max(0.0) as i64;
            let y1 = pa[1].max(pb[1]).max(pc[1]).floor().min((sh - 1) as f32) as i64;
            if x0 > x1 || y0 > y1 {
                continue;
            }
            dirty[0] = dirty[0].min(x0 as usize);
            dirty[1] = dirty[1].min(y0 as usize);
            dirty[2] = dirty[2].max(x1 as usize + 1);
            dirty[3] = dirty[3].max(y1 as usize + 1);
            let m = mesh.materials[mi as usize];
            let flags = COVERED
                | if m.layer == SurfaceKind::Garment {
                    GARMENT
                } else {
                    0
                };
            let inv_area = 1.0 / area;
            let (sa, sb, sc) = (self.shade[a], self.shade[b], self.shade[c]);
            let (ua, ub, uc) = (mesh.verts[a].uv, mesh.verts[b].uv, mesh.verts[c].uv);
            // Edge functions: w_a is the weight of vertex a (edge b -> c).
            let e =
                |p: [f32; 3], q: [f32; 3]| (p[1] - q[1], q[0] - p[0], p[0] * q[1] - p[1] * q[0]);
            let ea = e(pb, pc);
            let eb = e(pc, pa);
            let ec = e(pa, pb);
            let solid = matches!(m.pattern, super::mesh::Pattern::Solid);
            for y in y0..=y1 {
                let fy = y as f32;
                // The span of this row inside all three edges (one sample of
                // slack each side; the exact test below decides).
                let (mut xs, mut xe) = (x0 as f32, x1 as f32);
                for (ex, ey, ez) in [ea, eb, ec] {
                    let w0 = ey * fy + ez;
                    if ex > 1e-12 {
                        xs = xs.max((-w0 / ex).floor() - 1.0);
                    } else if ex < -1e-12 {
                        xe = xe.min((-w0 / ex).ceil() + 1.0);
                    }
                }
                if xs > xe {
                    continue;
                }
                let (xs, xe) = (xs as i64, xe as i64);
                let fx0 = xs as f32;
                let mut wa = ea.0 * fx0 + ea.1 * fy + ea.2;
                let mut wb = eb.0 * fx0 + eb.1 * fy + eb.2;
                let mut wc = ec.0 * fx0 + ec.1 * fy + ec.2;
                let row = y as usize * self.sw;
                for x in xs..=xe {
                    if wa >= 0.0 && wb >= 0.0 && wc >= 0.0 {
                        let (ba, bb, bc) = (wa * inv_area, wb * inv_area, wc * inv_area);
                        let iz = ba * pa[2] + bb * pb[2] + bc * pc[2];
                        let idx = row + x as usize;
                        if iz > self.inv_z[idx] {
                            self.inv_z[idx] = iz;
                            let s = ba * sa + bb * sb + bc * sc;
                            let col = if solid {
                                m.a.map(f32::from)
                            } else {
                                let uv = [
                                    ba * ua[0] + bb * ub[0] + bc * uc[0],
                                    ba * ua[1] + bb * ub[1] + bc * uc[1],
                                ];
                                m.eval(uv)
                            };
                            let q = |v: f32| (v * s).clamp(0.0, 255.0) as u32;
                            self.color[idx] = q(col[0]) | q(col[1]) << 8 | q(col[2]) << 16 | flags;
                        }
                    }
                    wa += ea.0;
                    wb += eb.0;
                    wc += ec.0;
                }
            }
        }
        self.dirty = dirty;
    }

    /// Averages the samples of the last [`draw`](Self::draw): `fg` gets the
    /// premultiplied colour with coverage as alpha, `garment_alpha` (one byte
    /// per pixel) the coverage of garment surfaces. Returns the pixel box
    /// `[x0, y0, x1, y1)` that holds anything (empty when x0 >= x1).
    pub fn resolve(&self, fg: &mut RgbaImage, garment_alpha: &mut [u8]) -> [u32; 4] {
        let (w, h) = (self.k.width as usize, self.k.height as usize);
        fg.resize(w as u32, h as u32);
        fg.data.fill(0);
        garment_alpha[..w * h].fill(0);
        let ss = self.ss;
        let [dx0, dy0, dx1, dy1] = self.dirty;
        if dx0 >= dx1 || dy0 >= dy1 {
            return [0, 0, 0, 0];
        }
        let (px0, py0) = (dx0 / ss, dy0 / ss);
        let (px1, py1) = (dx1.div_ceil(ss).min(w), dy1.div_ceil(ss).min(h));
        let n = (ss * ss) as u32;
        let half = n / 2;
        for py in py0..py1 {
            for px in px0..px1 {
                let (mut r, mut g, mut b, mut cov, mut gar) = (0u32, 0u32, 0u32, 0u32, 0u32);
                for sy in 0..ss {
                    let row = (py * ss + sy) * self.sw + px * ss;
                    for &c in &self.color[row..row + ss] {
                        if c & COVERED != 0 {
                            r += c & 0xFF;
                            g += (c >> 8) & 0xFF;
                            b += (c >> 16) & 0xFF;
                            cov += 1;
                            gar += u32::from(c & GARMENT != 0);
                        }
                    }
                }
                if cov > 0 {
                    let i = (py * w + px) * 4;
                    fg.data[i] = ((r + half) / n) as u8;
                    fg.data[i + 1] = ((g + half) / n) as u8;
                    fg.data[i + 2] = ((b + half) / n) as u8;
                    fg.data[i + 3] = ((cov * 255 + half) / n) as u8;
                    garment_alpha[py * w + px] = ((gar * 255 + half) / n) as u8;
                }
            }
        }
        [px0 as u32, py0 as u32, px1 as u32, py1 as u32]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::studio::mesh::{Material, Pattern};

    #[test]
    fn a_near_square_hides_a_far_one_and_edges_are_fractional() {
        let k = Intrinsics::default().scaled_to(64, 48);
        let mut r = Renderer::new(k, RasterParams::default());
        let mut mb = MeshBuilder::default();
        let quad = |mb: &mut MeshBuilder, z: f32, half: f32, m: Material| {
            mb.grid(
                2,
                2,
                false,
                |i, j| {
                    // Tilted by 0.2 rad so edges cross pixels at odd places.
                    let (x, y) = (half * (j as f32 * 2.0 - 1.0), half * (i as f32 * 2.0 - 1.0));
                    let (s, c) = 0.2f32.sin_cos();
                    ([c * x - s * y, s * x + c * y, z], [0.0; 2])
                },
                |_, _| m,
            );
        };
        let red = Material::solid([255, 0, 0]);
        let green = Material {
            a: [0, 255, 0],
            b: [0, 255, 0],
            pattern: Pattern::Solid,
            layer: SurfaceKind::Garment,
        };
        quad(&mut mb, 2.0, 0.31, green);
        quad(&mut mb, 3.0, 1.0, red);
        r.draw(&mb);
        let mut fg = RgbaImage::default();
        let mut ga = vec![0u8; 64 * 48];
        let bb = r.resolve(&mut fg, &mut ga);
        assert!(bb[0] < bb[2]);
        let c = fg.pixel(32, 24);
        assert!(c[1] > 100 && c[0] == 0 && c[3] == 255, "{c:?}");
        assert_eq!(ga[24 * 64 + 32], 255);
        let corner = fg.pixel(32 - 12, 24 - 10);
        assert!(corner[0] > 50 && corner[1] == 0, "{corner:?}");
        assert_eq!(fg.pixel(0, 0)[3], 0);
        // Some pixel along an edge is partly covered.
        assert!(ga.iter().any(|&a| a > 0 && a < 255));
    }
}

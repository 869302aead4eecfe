//! Fold-free grids: the MLS map may fold where the control points demand
//! it (an elbow bent against the model's, two joints of the shopper
//! crossing that do not cross in the model), which tears or mirrors the
//! cloth. After a grid is built, [`GridMap::unfold`] finds the cells whose
//! bilinear map does not keep its orientation at every corner (the
//! Jacobian determinant of a bilinear cell is positive everywhere inside
//! when it is at the four corners) and first relaxes the nodes around
//! them (Gauss-Seidel sweeps of the Laplacian with the region's border
//! held, in widening regions): the folded patch becomes the smoothest map
//! that still meets the unfolded warp around it, so a sleeve stays joined
//! to the arm it follows. Where that is not enough it pulls the nodes
//! towards the placement-only map (translate and scale, which never
//! folds), in widening rings and growing strength; as a last resort the
//! whole grid becomes the placement-only map. The deformation is thus
//! limited only where it would fold: elsewhere the garment still follows
//! the limbs.
//!
//! A cell counts as folded when a corner's determinant is below
//! [`FOLD_MARGIN`] times the placement's cell area (so nearly-degenerate
//! cells, which smear, are mended too). Allocates nothing: the per-node
//! weights live in a buffer the grid allocated in `new`.

use super::GridMap;
use crate::imaging::placement::Placement;

/// Smallest corner determinant a cell may have, as a share of the
/// placement-only map's (`(cell / scale)^2`).
pub const FOLD_MARGIN: f32 = 0.02;

/// Relaxation regions of the fix-up: (radius in nodes around each folded
/// cell, sweeps).
const RELAX: [(u32, u32); 3] = [(1, 8), (2, 16), (4, 32)];
/// Rings of the fix-up's second stage: (radius in nodes, strength).
const ROUNDS: [(u32, f32); 4] = [(1, 0.5), (2, 0.8), (3, 1.0), (5, 1.0)];

#[inline]
fn cross(u: [f32; 2], v: [f32; 2]) -> f32 {
    u[0] * v[1] - u[1] * v[0]
}

#[inline]
fn sub(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

impl GridMap {
    /// True when cell `(i, j)` (nodes `(i..=i+1, j..=j+1)`) folds: a corner
    /// determinant at most `min_det`, or a node not finite.
    fn cell_folds(&self, i: u32, j: u32, min_det: f32) -> bool {
        let (a, b, c, d) = (
            self.node(i, j),
            self.node(i + 1, j),
            self.node(i, j + 1),
            self.node(i + 1, j + 1),
        );
        let dets = [
            cross(sub(b, a), sub(c, a)),
            cross(sub(d, b), sub(a, b)),
            cross(sub(a, c), sub(d, c)),
            cross(sub(c, d), sub(b, d)),
        ];
        dets.iter().any(|v| v.is_nan() || *v <= min_det)
    }

    /// Folded cells of the grid as it stands (see the module doc).
    pub fn folded_cells(&self, placement: &Placement) -> u32 {
        let min_det = self.min_det(placement);
        let mut n = 0;
        for j in 0..self.rows.saturating_sub(1) {
            for i in 0..self.cols.saturating_sub(1) {
                n += self.cell_folds(i, j, min_det) as u32;
            }
        }
        n
    }

    fn min_det(&self, placement: &Placement) -> f32 {
        let a = self.cell as f32 / placement.scale.max(1e-6);
        FOLD_MARGIN * a * a
    }

    /// Weights the nodes within `radius` of a folded cell's nodes: 1, or
    /// with `falloff = Some(k)` `k` at the cell falling linearly to 0 past
    /// `radius` (the largest over the folded cells); the others 0. False
    /// when no cell folds.
    fn mark_folds(&mut self, radius: u32, min_det: f32, falloff: Option<f32>) -> bool {
        let (cols, rows) = (self.cols, self.rows);
        let count = (cols * rows) as usize;
        self.unfold_weights[..count].fill(0.0);
        let mut any = false;
        for j in 0..rows - 1 {
            for i in 0..cols - 1 {
                if !self.cell_folds(i, j, min_det) {
                    continue;
                }
                any = true;
                let (i0, j0) = (i.saturating_sub(radius), j.saturating_sub(radius));
                let (i1, j1) = (
                    (i + 1 + radius).min(cols - 1),
                    (j + 1 + radius).min(rows - 1),
                );
                for y in j0..=j1 {
                    for x in i0..=i1 {
                        let k = match falloff {
                            None => 1.0,
                            Some(strength) => {
                                // Distance in nodes from the cell's own nodes.
                                let dx = x.saturating_sub(i + 1).max(i.saturating_sub(x));
                                let dy = y.saturating_sub(j + 1).max(j.saturating_sub(y));
                                let d = dx.max(dy) as f32;
                                strength * (1.0 - d / (radius + 1) as f32)
                            }
                        };
                        let w = &mut self.unfold_weights[(y * cols + x) as usize];
                        if k > *w {
                            *w = k;
                        }
                    }
                }
            }
        }
        any
    }

    /// The placement-only map at node `(i, j)`.
    fn rigid_node(&self, i: u32, j: u32, placement: &Placement, origin: [f32; 2]) -> [f32; 2] {
        let v = [
            (self.x0 + (i * self.cell) as i32) as f32,
            (self.y0 + (j * self.cell) as i32) as f32,
        ];
        let q = placement.invert(v);
        [q[0] - origin[0], q[1] - origin[1]]
    }

    /// Mends every folded cell (see the module doc); returns how many
    /// cells were folded before and how many are left after (0 unless the
    /// placement itself is degenerate).
    pub fn unfold(&mut self, placement: &Placement, origin: [i32; 2]) -> (u32, u32) {
        let folded = self.folded_cells(placement);
        if folded == 0 || self.cols < 2 || self.rows < 2 {
            return (folded, folded);
        }
        let o = [origin[0] as f32, origin[1] as f32];
        let min_det = self.min_det(placement);
        let (cols, rows) = (self.cols, self.rows);
        for (radius, sweeps) in RELAX {
            if !self.mark_folds(radius, min_det, None) {
                return (folded, 0);
            }
            for _ in 0..sweeps {
                for y in 1..rows - 1 {
                    for x in 1..cols - 1 {
                        let at = (y * cols + x) as usize;
                        if self.unfold_weights[at] <= 0.0 {
                            continue;
                        }
                        let c = cols as usize;
                        let (l, r, u, d) = (
                            self.nodes[at - 1],
                            self.nodes[at + 1],
                            self.nodes[at - c],
                            self.nodes[at + c],
                        );
                        let avg = [
                            (l[0] + r[0] + u[0] + d[0]) * 0.25,
                            (l[1] + r[1] + u[1] + d[1]) * 0.25,
                        ];
                        if avg[0].is_finite() && avg[1].is_finite() {
                            self.nodes[at] = avg;
                        }
                    }
                }
            }
        }
        for (radius, strength) in ROUNDS {
            let any = self.mark_folds(radius, min_det, Some(strength));
            if !any {
                return (folded, 0);
            }
            for y in 0..rows {
                for x in 0..cols {
                    let at = (y * cols + x) as usize;
                    let k = self.unfold_weights[at];
                    if k <= 0.0 {
                        continue;
                    }
                    let r = self.rigid_node(x, y, placement, o);
                    let n = &mut self.nodes[at];
                    if !(n[0].is_finite() && n[1].is_finite()) {
                        *n = r;
                        continue;
                    }
                    n[0] += k * (r[0] - n[0]);
                    n[1] += k * (r[1] - n[1]);
                }
            }
        }
        if self.folded_cells(placement) == 0 {
            return (folded, 0);
        }
        for y in 0..rows {
            for x in 0..cols {
                let r = self.rigid_node(x, y, placement, o);
                self.nodes[(y * cols + x) as usize] = r;
            }
        }
        (folded, self.folded_cells(placement))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{ControlPoints, MlsParams};
    use super::*;

    fn build(cp: &ControlPoints, pl: &Placement) -> GridMap {
        let mut g = GridMap::new(320, 240, 8);
        g.build([0, 0, 320, 240], cp, &MlsParams::default(), pl, [0, 0]);
        g
    }

    fn points(pairs: &[([f32; 2], [f32; 2])]) -> ControlPoints {
        let mut cp = ControlPoints::default();
        for (k, (p, q)) in pairs.iter().enumerate() {
            cp.p[k] = *p;
            cp.q[k] = *q;
            cp.c[k] = 1.0;
        }
        cp.n = pairs.len();
        cp
    }

    #[test]
    fn a_smooth_warp_has_no_fold_and_is_left_alone() {
        let pl = Placement {
            scale: 1.2,
            translate: [10.0, -4.0],
            limb: 1.0,
        };
        let cp = points(&[
            ([100.0, 100.0], [104.0, 98.0]),
            ([200.0, 100.0], [203.0, 101.0]),
            ([150.0, 200.0], [150.0, 205.0]),
        ]);
        let mut g = build(&cp, &pl);
        let before = g.nodes().to_vec();
        assert_eq!(g.unfold(&pl, [0, 0]), (0, 0));
        assert_eq!(g.nodes(), &before[..]);
    }

    #[test]
    fn crossed_control_points_fold_and_are_mended() {
        let pl = Placement::IDENTITY;
        // Two points that swap sides: the map must mirror between them.
        let cp = points(&[
            ([140.0, 120.0], [180.0, 120.0]),
            ([180.0, 120.0], [140.0, 120.0]),
            ([160.0, 60.0], [160.0, 60.0]),
            ([160.0, 180.0], [160.0, 180.0]),
        ]);
        let mut g = build(&cp, &pl);
        let folded = g.folded_cells(&pl);
        assert!(folded > 0, "the test warp should fold");
        assert_eq!(g.unfold(&pl, [0, 0]), (folded, 0));
        assert_eq!(g.folded_cells(&pl), 0);
        // Far from the fold the warp is untouched: a corner node keeps
        // its MLS value, which is not the placement-only one here.
        let fresh = build(&cp, &pl);
        assert_eq!(g.node(0, 0), fresh.node(0, 0));
    }
}

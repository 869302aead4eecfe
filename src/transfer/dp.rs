//! Selection by dynamic programming: the paper's objective
//! `E = sum_i D(l_i, i) + lambda * sum_i S(l_{i-1}, l_i)` minimised over one
//! window of candidate sets.
//!
//! [`WindowDp`] solves one window given three cost functions: `d(k, b)`
//! (candidate `b` of window frame `k`, in mm), `start(b)` (the smoothness
//! cost from the already committed label of the frame before the window to
//! candidate `b` of frame 0) and `trans(k, a, b)` (from candidate `a` of
//! frame `k - 1` to candidate `b` of frame `k`, handed in as one table per
//! frame with a row stride). The engine keeps the
//! N x N transition matrices in a ring, computed once when the newer frame
//! arrives, and hands them in through `trans`; the solver itself does no
//! distance work.
//!
//! Ties are broken towards the lower candidate position (candidates are
//! sorted best first), so results are deterministic. The sweep runs frame
//! by frame through the min-plus kernel of the held [`SimdLevel`]
//! ([`Kernels::min_plus_cols`]: blocks of columns held in registers over
//! all rows, so nothing goes back to memory between rows; every level
//! gives the scalar result bit for bit: one add and one ordered compare
//! per element, rows in ascending order). Allocates only in
//! [`WindowDp::new`]; [`WindowDp::solve`] allocates nothing.

use super::DbView;
use super::search::{Kernels, SimdLevel};

/// True when `b` continues `a`'s run: the same clip and
/// `0 <= index(b) - index(a) <= max_skip` (0 holds the frame; playing
/// backwards is not a continuation, cloth dynamics are not reversible).
#[inline]
pub fn is_continuation(db: &DbView<'_>, a: usize, b: usize, max_skip: u32) -> bool {
    db.clip[a] == db.clip[b] && b >= a && {
        let (ia, ib) = (db.index_in_clip[a], db.index_in_clip[b]);
        ib >= ia && ib - ia <= max_skip && (b - a) as u32 == ib - ia
    }
}

/// Scratch for solving windows of up to `max_frames` frames with up to
/// `max_candidates` candidates each.
#[derive(Clone, Debug)]
pub struct WindowDp {
    kernels: Kernels,
    max_candidates: usize,
    max_frames: usize,
    cost: Vec<f32>,
    next: Vec<f32>,
    back: Vec<u32>,
}

impl WindowDp {
    /// Allocates the scratch, with the best kernel level of this CPU.
    /// `max_candidates` must fit a `u16`.
    pub fn new(max_candidates: usize, max_frames: usize) -> WindowDp {
        WindowDp::with_level(max_candidates, max_frames, SimdLevel::detect())
    }

    /// As [`WindowDp::new`] with the kernel level forced to `level` (or the
    /// best supported level below it).
    pub fn with_level(max_candidates: usize, max_frames: usize, level: SimdLevel) -> WindowDp {
        assert!(max_candidates <= u16::MAX as usize && max_frames > 0);
        WindowDp {
            kernels: Kernels::new(level),
            max_candidates,
            max_frames,
            cost: vec![0.0; max_candidates],
            next: vec![0.0; max_candidates],
            back: vec![0; max_candidates * max_frames],
        }
    }

    /// Forces the kernel level (clamped to what the CPU supports).
    pub fn set_level(&mut self, level: SimdLevel) {
        self.kernels = Kernels::new(level);
    }

    /// The kernel level in use.
    pub fn level(&self) -> SimdLevel {
        self.kernels.level()
    }

    /// Minimises the window's cost. `counts[k]` is the number of candidates
    /// of window frame `k` (every count at least 1, at most
    /// `max_candidates`; at most `max_frames` frames). `trans(k)` is the
    /// table of transition costs into frame `k` and its row stride: the cost
    /// from candidate `a` of frame `k - 1` to candidate `b` of frame `k` at
    /// `a * stride + b` (stride at least `counts[k]`). Writes
    /// the optimal candidate position per frame into `path` and returns the
    /// optimal cost; returns `None` (and leaves `path` alone) for an empty
    /// window, an empty candidate set or a short table.
    pub fn solve<'t>(
        &mut self,
        counts: &[usize],
        d: impl Fn(usize, usize) -> f32,
        start: impl Fn(usize) -> f32,
        trans: impl Fn(usize) -> (&'t [f32], usize),
        path: &mut [u16],
    ) -> Option<f32> {
        let frames = counts.len();
        if frames == 0
            || frames > self.max_frames
            || path.len() < frames
            || counts.iter().any(|&c| c == 0 || c > self.max_candidates)
        {
            return None;
        }
        let cap = self.max_candidates;
        for b in 0..counts[0] {
            self.cost[b] = d(0, b) + start(b);
        }
        for k in 1..frames {
            let (na, nb) = (counts[k - 1], counts[k]);
            let (table, stride) = trans(k);
            if stride < nb || table.len() < (na - 1) * stride + nb {
                return None;
            }
            let next = &mut self.next[..nb];
            let back = &mut self.back[k * cap..k * cap + nb];
            self.kernels
                .min_plus_cols(&self.cost[..na], table, stride, next, back);
            for (b, n) in next.iter_mut().enumerate() {
                *n += d(k, b);
            }
            std::mem::swap(&mut self.cost, &mut self.next);
        }
        let last = frames - 1;
        let mut best = f32::INFINITY;
        let mut arg = 0usize;
        for b in 0..counts[last] {
            if self.cost[b] < best {
                best = self.cost[b];
                arg = b;
            }
        }
        path[last] = arg as u16;
        for k in (1..frames).rev() {
            path[k - 1] = self.back[k * cap + path[k] as usize] as u16;
        }
        Some(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn continuation_rule() {
        let pose = vec![0f32; 6 * 60];
        let clip = [0, 0, 0, 0, 1, 1];
        let idx = [0, 1, 2, 3, 0, 1];
        let db = DbView {
            pose: &pose,
            clip: &clip,
            index_in_clip: &idx,
        };
        assert!(is_continuation(&db, 0, 0, 0));
        assert!(is_continuation(&db, 0, 3, 3));
        assert!(!is_continuation(&db, 0, 3, 2));
        assert!(!is_continuation(&db, 2, 1, 4), "backwards");
        assert!(!is_continuation(&db, 3, 4, 4), "other clip");
    }

    fn rnd(seed: &mut u64) -> f32 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Minimum over every label chain, by enumeration.
    fn exhaustive(
        counts: &[usize],
        d: &[Vec<f32>],
        start: &[f32],
        tr: &[Vec<f32>],
        cap: usize,
    ) -> f32 {
        let frames = counts.len();
        let mut labels = vec![0usize; frames];
        let mut best = f32::INFINITY;
        loop {
            let mut c = d[0][labels[0]] + start[labels[0]];
            for k in 1..frames {
                c += tr[k][labels[k - 1] * cap + labels[k]] + d[k][labels[k]];
            }
            best = best.min(c);
            let mut k = frames;
            loop {
                if k == 0 {
                    return best;
                }
                k -= 1;
                labels[k] += 1;
                if labels[k] < counts[k] {
                    break;
                }
                labels[k] = 0;
            }
        }
    }

    #[test]
    fn every_level_gives_the_scalar_solution_bit_for_bit() {
        // Widths that exercise 8-lane, 4-lane and scalar tails; coarse
        // values so that ties (lowest `a` wins) are frequent.
        let mut seed = 91;
        for cap in [1usize, 3, 4, 7, 8, 13, 21, 80] {
            let frames = 5;
            let mut reference = WindowDp::with_level(cap, frames, SimdLevel::Scalar);
            for instance in 0..20 {
                let counts: Vec<usize> = (0..frames)
                    .map(|_| 1 + (rnd(&mut seed) * cap as f32) as usize % cap)
                    .collect();
                let d: Vec<f32> = (0..frames * cap)
                    .map(|_| (rnd(&mut seed) * 8.0).floor())
                    .collect();
                let tr: Vec<f32> = (0..frames * cap * cap)
                    .map(|_| {
                        let r = rnd(&mut seed);
                        if r < 0.02 {
                            f32::NAN
                        } else {
                            (r * 6.0).floor()
                        }
                    })
                    .collect();
                let mut want = [0u16; 5];
                let solve = |dp: &mut WindowDp, path: &mut [u16]| {
                    dp.solve(
                        &counts,
                        |k, b| d[k * cap + b],
                        |_| 0.0,
                        |k| (&tr[k * cap * cap..(k + 1) * cap * cap], cap),
                        path,
                    )
                };
                let cost = solve(&mut reference, &mut want).unwrap();
                for level in SimdLevel::supported() {
                    let mut dp = WindowDp::with_level(cap, frames, level);
                    assert_eq!(dp.level(), level);
                    let mut path = [0u16; 5];
                    let got = solve(&mut dp, &mut path).unwrap();
                    assert_eq!(
                        got.to_bits(),
                        cost.to_bits(),
                        "{level:?} cap {cap} #{instance}"
                    );
                    assert_eq!(path, want, "{level:?} cap {cap} #{instance}");
                }
            }
        }
    }

    #[test]
    fn window_dp_equals_exhaustive_search_on_seeded_instances() {
        let mut seed = 2024;
        let cap = 4;
        let mut dp = WindowDp::new(cap, 6);
        let mut path = [0u16; 6];
        for instance in 0..400 {
            let frames = 1 + instance % 6;
            let counts: Vec<usize> = (0..frames)
                .map(|_| 1 + (rnd(&mut seed) * cap as f32) as usize % cap)
                .collect();
            // Integer-valued costs make exact ties common; compare costs, and
            // paths only when the optimum is unique.
            let d: Vec<Vec<f32>> = (0..frames)
                .map(|_| (0..cap).map(|_| (rnd(&mut seed) * 50.0).floor()).collect())
                .collect();
            let start: Vec<f32> = (0..cap)
                .map(|_| if rnd(&mut seed) < 0.3 { 0.0 } else { 100.0 })
                .collect();
            let tr: Vec<Vec<f32>> = (0..frames)
                .map(|_| {
                    (0..cap * cap)
                        .map(|_| {
                            if rnd(&mut seed) < 0.4 {
                                0.0
                            } else {
                                (rnd(&mut seed) * 120.0).floor()
                            }
                        })
                        .collect()
                })
                .collect();
            let got = dp
                .solve(
                    &counts,
                    |k, b| d[k][b],
                    |b| start[b],
                    |k| (&tr[k][..], cap),
                    &mut path,
                )
                .unwrap();
            let want = exhaustive(&counts, &d, &start, &tr, cap);
            assert_eq!(got, want, "instance {instance}");
            // The returned path must achieve the returned cost.
            let mut c = d[0][path[0] as usize] + start[path[0] as usize];
            for k in 1..frames {
                c += tr[k][path[k - 1] as usize * cap + path[k] as usize] + d[k][path[k] as usize];
            }
            assert_eq!(
                c, got,
                "instance {instance}: path does not achieve its cost"
            );
            assert!(
                path[..frames]
                    .iter()
                    .zip(&counts)
                    .all(|(&p, &n)| (p as usize) < n)
            );
        }
    }

    #[test]
    fn bad_windows_are_refused() {
        let mut dp = WindowDp::new(3, 2);
        let mut path = [0u16; 3];
        assert!(
            dp.solve(&[], |_, _| 0.0, |_| 0.0, |_| (&[0.0; 4][..], 4), &mut path)
                .is_none()
        );
        assert!(
            dp.solve(
                &[1, 0],
                |_, _| 0.0,
                |_| 0.0,
                |_| (&[0.0; 4][..], 4),
                &mut path
            )
            .is_none()
        );
        assert!(
            dp.solve(
                &[1, 1, 1],
                |_, _| 0.0,
                |_| 0.0,
                |_| (&[0.0; 4][..], 4),
                &mut path
            )
            .is_none()
        );
        assert!(
            dp.solve(&[4], |_, _| 0.0, |_| 0.0, |_| (&[0.0; 4][..], 4), &mut path)
                .is_none()
        );
    }
}

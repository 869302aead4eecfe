//! The MLS grid at every SIMD level: each level against the scalar
//! reference (within `SIMD_TOLERANCE_PX`, exactly on control points), and
//! the deformation's own properties (targets reached, identity, rigid
//! lengths) checked on the grid each level builds.

use fitmirror::imaging::SimdLevel;
use fitmirror::imaging::mls::{ControlPoints, GridMap, MlsMode, MlsParams, SIMD_TOLERANCE_PX};
use fitmirror::imaging::placement::Placement;
use fitmirror::imaging::synth::{posed_joints, synth_garment};
use fitmirror::skeleton::{JOINT_COUNT, JointState};

const TRACKED: [JointState; JOINT_COUNT] = [JointState::Tracked; JOINT_COUNT];

const MODES: [MlsMode; 3] = [MlsMode::Rigid, MlsMode::Similarity, MlsMode::Affine];

/// The synthetic garment's joints as control points, the shopper's arms
/// raised by `lift`, under placement `pl`.
fn bent_control_points(mode: MlsMode, pl: &Placement) -> (ControlPoints, MlsParams) {
    let g = synth_garment(300, 400, [170, 40]);
    let shopper = posed_joints(&g.joints_2d, 1.0, [0.0, 0.0], 0.35);
    let params = MlsParams {
        mode,
        // The kernel tests run on the joints alone (15 points); the arm
        // midpoints have their own test below.
        arm_midpoints: false,
        ..MlsParams::default()
    };
    let cp = ControlPoints::from_joints(&shopper, &TRACKED, &g.joints_2d, &TRACKED, pl, &params);
    (cp, params)
}

#[test]
fn arm_midpoints_keep_the_sleeve_on_a_raised_arm() {
    // The shopper's arms raised against the model's: the middle of each
    // upper arm and forearm must sample the middle of the model's.
    let g = synth_garment(300, 400, [170, 40]);
    let shopper = posed_joints(&g.joints_2d, 1.0, [0.0, 0.0], 0.6);
    let pl = Placement::IDENTITY;
    let off = |midpoints: bool| {
        let params = MlsParams {
            arm_midpoints: midpoints,
            ..MlsParams::default()
        };
        let cp =
            ControlPoints::from_joints(&shopper, &TRACKED, &g.joints_2d, &TRACKED, &pl, &params);
        assert_eq!(cp.n, if midpoints { 19 } else { 15 });
        let grid = grid_at(
            SimdLevel::Scalar,
            [0, 0, 640, 480],
            &cp,
            &params,
            &pl,
            [170, 40],
        );
        let mut worst = 0.0f32;
        for (a, b) in fitmirror::imaging::mls::ARM_BONES {
            let (i, k) = (a.index(), b.index());
            let p = [
                (shopper[i][0] + shopper[k][0]) / 2.0,
                (shopper[i][1] + shopper[k][1]) / 2.0,
            ];
            let want = [
                (g.joints_2d[i][0] + g.joints_2d[k][0]) / 2.0 - 170.0,
                (g.joints_2d[i][1] + g.joints_2d[k][1]) / 2.0 - 40.0,
            ];
            let got = grid.sample(p[0], p[1]);
            worst = worst.max((got[0] - want[0]).hypot(got[1] - want[1]));
        }
        worst
    };
    let (with, without) = (off(true), off(false));
    eprintln!("arm middles off their place: {with:.2} px with midpoints, {without:.2} px without");
    assert!(with < 1.0, "{with}");
    assert!(without > 2.0 * with.max(0.5), "{without}");
}

fn grid_at(
    level: SimdLevel,
    bbox: [u32; 4],
    cp: &ControlPoints,
    params: &MlsParams,
    pl: &Placement,
    origin: [i32; 2],
) -> GridMap {
    let mut grid = GridMap::with_level(640, 480, params.grid_px, level);
    assert_eq!(grid.level(), level);
    grid.build(bbox, cp, params, pl, origin);
    grid
}

#[test]
fn mls_grid_levels_match_scalar() {
    let pl = Placement {
        scale: 1.13,
        translate: [-21.5, 13.25],
        limb: 1.0,
    };
    let origin = [170, 40];
    // Odd node counts (not multiples of 4 or 8), the renderer's kind of box,
    // and the whole frame.
    let boxes = [[101, 48, 534, 465], [3, 5, 61, 30], [0, 0, 640, 480]];
    let mut worst = 0.0f32;
    for mode in MODES {
        let (cp, mut params) = bent_control_points(mode, &pl);
        for alpha in [1.0, 0.5, 1.7, 3.3] {
            params.alpha = alpha;
            for bbox in boxes {
                let want = grid_at(SimdLevel::Scalar, bbox, &cp, &params, &pl, origin);
                for &level in &SimdLevel::available()[1..] {
                    let got = grid_at(level, bbox, &cp, &params, &pl, origin);
                    assert_eq!((got.cols, got.rows), (want.cols, want.rows));
                    let mut err = 0.0f32;
                    for (g, w) in got.nodes().iter().zip(want.nodes()) {
                        assert!(g[0].is_finite() && g[1].is_finite(), "{level:?}");
                        err = err.max((g[0] - w[0]).abs()).max((g[1] - w[1]).abs());
                    }
                    assert!(
                        err <= SIMD_TOLERANCE_PX,
                        "{level:?} {mode:?} alpha {alpha} box {bbox:?}: {err} px"
                    );
                    worst = worst.max(err);
                }
            }
        }
    }
    eprintln!("largest SIMD - scalar node difference {worst} px");
}

#[test]
fn mls_nodes_on_control_points_equal_scalar() {
    // Near the origin f32 resolves 1e-6 px: control points exactly on node
    // (1, 1), 5e-6 px beside node (0, 2) (the scalar code snaps both onto
    // their targets) and 1.2e-5 px beside node (4, 0) (it does not; the
    // vector kernels hand it to scalar all the same).
    let pl = Placement {
        scale: 1.13,
        translate: [-21.5, 13.25],
        limb: 1.0,
    };
    let bbox = [3, 5, 61, 30];
    for mode in MODES {
        let (mut cp, mut params) = bent_control_points(mode, &pl);
        cp.p[0] = [11.0, 13.0];
        cp.p[1] = [3.0 + 5e-6, 21.0];
        cp.p[2] = [35.0 + 1.2e-5, 5.0];
        // Targets a few pixels away (a plausible local deformation).
        for (k, d) in [[4.0, -2.0], [3.0, 1.5], [-2.0, 3.0]].iter().enumerate() {
            cp.q[k] = [cp.p[k][0] + d[0], cp.p[k][1] + d[1]];
        }
        for alpha in [1.0, 2.5] {
            params.alpha = alpha;
            let want = grid_at(SimdLevel::Scalar, bbox, &cp, &params, &pl, [7, 9]);
            let t = pl.invert(cp.q[0]);
            assert_eq!(want.node(1, 1), [t[0] - 7.0, t[1] - 9.0]);
            for &level in &SimdLevel::available()[1..] {
                let got = grid_at(level, bbox, &cp, &params, &pl, [7, 9]);
                // Pinning leaves a node on its control point alone (its
                // interpolation weight is 1 and the residual 0).
                assert_eq!(got.node(1, 1), want.node(1, 1), "{level:?} {mode:?}");
                for (i, j) in [(0, 2), (4, 0)] {
                    let (g, w) = (got.node(i, j), want.node(i, j));
                    assert!(
                        (g[0] - w[0]).abs() < 1e-5 && (g[1] - w[1]).abs() < 1e-5,
                        "{level:?} {mode:?} alpha {alpha} node ({i}, {j}): {g:?} vs {w:?}"
                    );
                }
                for (g, w) in got.nodes().iter().zip(want.nodes()) {
                    assert!(
                        (g[0] - w[0]).abs() <= SIMD_TOLERANCE_PX,
                        "{level:?} {mode:?}"
                    );
                    assert!(
                        (g[1] - w[1]).abs() <= SIMD_TOLERANCE_PX,
                        "{level:?} {mode:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn mls_control_points_reach_their_targets_on_the_grid() {
    let pl = Placement::IDENTITY;
    for &level in SimdLevel::available() {
        for mode in MODES {
            let (cp, params) = bent_control_points(mode, &pl);
            assert_eq!(cp.n, 15);
            let grid = grid_at(level, [0, 0, 640, 480], &cp, &params, &pl, [0, 0]);
            for i in 0..cp.n {
                let p = cp.p[i];
                if p[0] < 0.0 || p[1] < 0.0 || p[0] > 639.0 || p[1] > 479.0 {
                    continue;
                }
                let got = grid.sample(p[0], p[1]);
                let err = ((got[0] - cp.q[i][0]).powi(2) + (got[1] - cp.q[i][1]).powi(2)).sqrt();
                assert!(
                    err < 0.5,
                    "{level:?} {mode:?} point {i}: grid error {err} px"
                );
            }
        }
    }
}

#[test]
fn mls_grid_is_identity_when_source_equals_target() {
    let g = synth_garment(300, 400, [170, 40]);
    let pl = Placement::IDENTITY;
    for &level in SimdLevel::available() {
        for mode in MODES {
            for alpha in [1.0, 1.5] {
                let params = MlsParams {
                    mode,
                    alpha,
                    ..MlsParams::default()
                };
                let cp = ControlPoints::from_joints(
                    &g.joints_2d,
                    &TRACKED,
                    &g.joints_2d,
                    &TRACKED,
                    &pl,
                    &params,
                );
                let grid = grid_at(level, [3, 5, 600, 470], &cp, &params, &pl, [0, 0]);
                for j in 0..grid.rows {
                    for i in 0..grid.cols {
                        let v = grid.node(i, j);
                        let want = [(3 + i * 8) as f32, (5 + j * 8) as f32];
                        assert!(
                            (v[0] - want[0]).abs() < 1e-2 && (v[1] - want[1]).abs() < 1e-2,
                            "{level:?} {mode:?} alpha {alpha} node ({i}, {j}): {v:?}"
                        );
                    }
                }
            }
        }
    }
}

/// Median and 90th percentile of `| |f(v + h) - f(v)| / h - 1 |` over the
/// garment area, away from the control points (where the map is singular),
/// from the nodes of a 2 px grid built at `level`.
fn local_stretch(mode: MlsMode, level: SimdLevel) -> (f32, f32) {
    let pl = Placement::IDENTITY;
    let (cp, params) = bent_control_points(mode, &pl);
    let params = MlsParams {
        grid_px: 2,
        ..params
    };
    let grid = grid_at(level, [170, 40, 470, 440], &cp, &params, &pl, [0, 0]);
    let h = grid.cell as f32;
    let mut v = Vec::new();
    for j in (0..grid.rows - 1).step_by(3) {
        for i in (0..grid.cols - 1).step_by(3) {
            let p = [(170 + 2 * i) as f32, (40 + 2 * j) as f32];
            if (0..cp.n).any(|k| (cp.p[k][0] - p[0]).hypot(cp.p[k][1] - p[1]) < 12.0) {
                continue;
            }
            let f0 = grid.node(i, j);
            for f1 in [grid.node(i + 1, j), grid.node(i, j + 1)] {
                v.push(((f1[0] - f0[0]).hypot(f1[1] - f0[1]) / h - 1.0).abs());
            }
        }
    }
    v.sort_by(|a, b| a.total_cmp(b));
    (v[v.len() / 2], v[v.len() * 9 / 10])
}

#[test]
fn rigid_mls_preserves_local_lengths() {
    // Rigid MLS fits a rotation at every point; lengths change only where
    // the rotation itself varies (between a raised arm and the torso).
    for &level in SimdLevel::available() {
        let (rigid_med, rigid_p90) = local_stretch(MlsMode::Rigid, level);
        let (sim_med, _) = local_stretch(MlsMode::Similarity, level);
        let (aff_med, aff_p90) = local_stretch(MlsMode::Affine, level);
        assert!(
            rigid_med < 0.07,
            "{level:?} rigid median stretch {rigid_med}"
        );
        assert!(
            rigid_med < 0.7 * sim_med && rigid_med < 0.7 * aff_med,
            "{level:?} rigid {rigid_med} similarity {sim_med} affine {aff_med}"
        );
        assert!(
            rigid_p90 < aff_p90,
            "{level:?} rigid p90 {rigid_p90} affine p90 {aff_p90}"
        );
    }
}

//! Containment under motion (unsweep): exact vs sampled, certified `inner` cells, forward
//! checks, order invariance, and the latch envelope against manifold3d's intersection of moved
//! copies.

mod common;

use common::Rng;
use feasible::geom::motion::Motion;
use feasible::geom::polygon::{Extrusion, Polygon};
use feasible::geom::{Cuboid, GridSpec, Occupancy, TriMesh, load_mesh};
use feasible::prune::check::{check_points, sample_cells};
use feasible::prune::{
    ContainmentUnderMotion, Domain, KeepRegion, Mode, PointwiseConstraint, Side, TrajectoryTest,
    prune,
};
use glam::{DVec2, DVec3};

/// The latch envelope of the paper's example, extruded 0..5.
fn latch() -> TriMesh {
    let p = [
        (0., 0.),
        (60., 0.),
        (60., 20.),
        (50., 20.),
        (50., 10.),
        (12., 10.),
        (12., 40.),
        (0., 40.),
    ];
    let poly = Polygon::new(p.iter().map(|&(x, y)| DVec2::new(x, y)).collect()).unwrap();
    Extrusion::new(poly, 2, 0.0, 5.0)
        .unwrap()
        .to_mesh()
        .unwrap()
}

fn swing() -> Motion {
    Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0).unwrap()
}

/// manifold3d's intersection of N moved copies falls to V∞ = 1842.5275 (first order in the step;
/// tests/reference/unsweep_reference.py, N = 22 … 337).
const LATCH_LIMIT: f64 = 1842.52748;

/// One layer of the latch problem at mid-height: the answer is a prism, so its area × 5 is the volume.
fn latch_layer(h: f64, mode: Mode) -> (f64, Occupancy, ContainmentUnderMotion) {
    let c = ContainmentUnderMotion::new("swing", &latch(), swing(), TrajectoryTest::Exact).unwrap();
    let domain = Domain::Box {
        min: DVec3::new(0.0, 0.0, 2.5),
        max: DVec3::new(60.0, 40.0, 2.5),
    };
    let spec = domain.grid(h).unwrap();
    assert!(spec.is_planar());
    let cells = domain.cells(spec, Mode::Center);
    let ok = c.classify(&spec, mode, &cells.cells).unwrap();
    let occ = Occupancy { spec, cells: ok };
    (occ.volume() * 5.0, occ, c)
}

#[test]
fn latch_unsweep_matches_the_manifold3d_limit_and_inner_never_exits() {
    let (v_center, _, _) = latch_layer(0.1, Mode::Center);
    let (v_inner, inner, c) = latch_layer(0.1, Mode::Inner);
    let err = (v_center - LATCH_LIMIT) / LATCH_LIMIT;
    eprintln!(
        "latch h=0.1: center {v_center:.3} ({:+.3}%), inner {v_inner:.3}, limit {LATCH_LIMIT}",
        100.0 * err
    );
    // Observed −0.012% (exact trajectories at cell centres): the bound is 2.5× that, not 17×.
    assert!(
        err.abs() < 3e-4,
        "center volume {v_center} vs limit {LATCH_LIMIT} ({:+.4}%)",
        100.0 * err
    );
    // A naive 22-pose sampler on the same grid keeps cells that leave the envelope between its
    // poses: the exact set is a strict subset of it, by more than the voxelization's own error.
    let sampled =
        ContainmentUnderMotion::new("sampled", &latch(), swing(), TrajectoryTest::Sampled(22))
            .unwrap();
    let spec = inner.spec;
    let domain_cells = Domain::Box {
        min: DVec3::new(0.0, 0.0, 2.5),
        max: DVec3::new(60.0, 40.0, 2.5),
    }
    .cells(spec, Mode::Center);
    let s_cells = sampled
        .classify(&spec, Mode::Center, &domain_cells.cells)
        .unwrap();
    let exact_cells = c
        .classify(&spec, Mode::Center, &domain_cells.cells)
        .unwrap();
    assert!(
        exact_cells.iter().zip(&s_cells).all(|(&e, &s)| !e || s),
        "exact ⊆ sampled"
    );
    let v_sampled = s_cells.iter().filter(|&&v| v).count() as f64 * spec.cell_volume() * 5.0;
    eprintln!(
        "22-pose sampler {v_sampled:.3} ({:+.4}% vs the limit)",
        100.0 * (v_sampled - LATCH_LIMIT) / LATCH_LIMIT
    );
    assert!(
        v_sampled - v_center > 1e-4 * LATCH_LIMIT,
        "the 22-pose sampler keeps {v_sampled}, the exact test {v_center}"
    );
    assert!(
        v_inner < LATCH_LIMIT,
        "inner {v_inner} must be below the limit"
    );
    // Forward check of the certified cells next to the boundary: corners and edges of every cell,
    // 2000 poses.
    let edge = inner.boundary();
    let pts = sample_cells(&inner, 3, |i| edge[i]);
    let report = check_points(&pts, c.envelope(), c.motion(), 2000);
    eprintln!(
        "inner boundary check: {} points x {} poses, {} exits",
        report.points, report.poses, report.exits
    );
    assert!(report.points > 10_000);
    assert_eq!(
        report.exits, 0,
        "an inner cell leaves the envelope: {:?}",
        report.first_exit
    );
}

#[test]
fn exact_trajectories_never_admit_what_sampling_rejects_and_catch_exits_between_poses() {
    // A coarse sampler (8 poses, 3° apart) admits points that leave the envelope between
    // its poses; the exact test rejects them, and their true exit depth is positive and at most
    // half the arc length between two poses (the nearest pose is inside). A point the exact test
    // rejects that stays deep inside would have a negative margin below −2δ.
    let c_exact =
        ContainmentUnderMotion::new("exact", &latch(), swing(), TrajectoryTest::Exact).unwrap();
    let poses = 8;
    let c_sampled =
        ContainmentUnderMotion::new("sampled", &latch(), swing(), TrajectoryTest::Sampled(poses))
            .unwrap();
    let step = 21f64.to_radians() / (poses - 1) as f64;
    let pivot = DVec3::new(6.0, 6.0, 0.0);
    let delta = 1e-4 * 60.0; // the margin's step (1e-4 of the envelope's size)
    let mut rng = Rng(5);
    let (mut only_sampled, mut only_exact, mut both) = (0, 0, 0);
    let m = swing();
    for k in 0..20_000 {
        // Half uniform, half on the arcs through the envelope's reflex corners (12, 10) and
        // (50, 10), where exits between poses happen.
        let x = if k % 2 == 0 {
            rng.point_in(DVec3::new(0.0, 0.0, 0.1), DVec3::new(60.0, 40.0, 4.9))
        } else {
            let corner = if k % 4 == 1 {
                DVec3::new(12.0, 10.0, 0.0)
            } else {
                DVec3::new(50.0, 10.0, 0.0)
            };
            let near =
                corner + rng.point_in(DVec3::new(-0.6, -0.6, 0.1), DVec3::new(0.6, 0.6, 4.9));
            m.pose(rng.next_f64()).inverse().transform_point3(near)
        };
        let e = c_exact.admits(x, 0.0);
        let s = c_sampled.admits(x, 0.0);
        only_exact += (e && !s) as usize;
        if s && !e {
            only_sampled += 1;
            let m = c_exact.margin(x).unwrap();
            let rho = (x - pivot).truncate().length();
            let bound = 0.5 * rho * step;
            assert!(
                m > -2.0 * delta && m <= bound + 2.0 * delta,
                "{x}: the exact test rejects it with margin {m} (exit depth between 0 and {bound})"
            );
        }
        both += e as usize;
    }
    eprintln!(
        "exact admits {both}; sampling ({poses} poses) also admits {only_sampled} that exit between poses"
    );
    assert_eq!(
        only_exact, 0,
        "the exact test admits points a sampled pose rejects"
    );
    assert!(
        only_sampled >= 50,
        "the coarse sampler should admit points that exit between its poses ({only_sampled})"
    );
    assert!(both > 1500);
}

#[test]
fn pruning_is_the_same_in_every_order() {
    let env = latch();
    let keep_out = Cuboid::new(DVec3::new(20.0, 0.0, 0.0), DVec3::new(30.0, 4.0, 5.0)).unwrap();
    let keep_in = Cuboid::new(DVec3::new(-1.0, -1.0, -1.0), DVec3::new(55.0, 41.0, 6.0)).unwrap();
    let make = |k: usize| -> Box<dyn PointwiseConstraint> {
        match k {
            0 => Box::new(
                ContainmentUnderMotion::new("swing", &env, swing(), TrajectoryTest::Exact).unwrap(),
            ),
            1 => Box::new(
                KeepRegion::new("clamp", &common::cuboid_mesh(&keep_out), Side::Out).unwrap(),
            ),
            _ => {
                Box::new(KeepRegion::new("bay", &common::cuboid_mesh(&keep_in), Side::In).unwrap())
            }
        }
    };
    let domain = Domain::Box {
        min: DVec3::ZERO,
        max: DVec3::new(60.0, 40.0, 5.0),
    };
    let spec = domain.grid(1.0).unwrap();
    for mode in [Mode::Center, Mode::Inner] {
        let cells = domain.cells(spec, mode);
        let mut results: Vec<Vec<bool>> = Vec::new();
        for order in [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ] {
            let cs: Vec<_> = order.iter().map(|&k| (make(k), mode)).collect();
            let m = prune(&cells, None, &cs, |_, _| {}).unwrap();
            // Provenance is per constraint, whatever the order.
            let mut removed: Vec<(String, usize)> = m
                .provenance
                .iter()
                .map(|p| (p.name.clone(), p.removed.iter().filter(|&&r| r).count()))
                .collect();
            removed.sort();
            assert!(removed.iter().all(|(_, n)| *n > 0), "{removed:?}");
            results.push(m.occupancy.cells);
        }
        assert!(
            results.windows(2).all(|w| w[0] == w[1]),
            "{mode:?}: order changed the result"
        );
        // Not by construction only: the result equals the cells that every constraint admits,
        // decided one cell at a time by the constraints' own point tests. In `inner` mode the
        // swept-box certificate is tighter than the ball of the half-diagonal (the disc times
        // slab of a cell lies inside that ball), so it keeps every cell the ball test certifies
        // and more, and every point sampled in a kept cell passes the exact point tests.
        let r = mode.radius(&spec);
        let cs: Vec<_> = (0..3).map(make).collect();
        let by_point: Vec<bool> = (0..spec.len())
            .map(|i| cells.cells[i] && cs.iter().all(|c| c.admits(spec.center_of(i), r)))
            .collect();
        if mode == Mode::Center {
            let wrong = (0..spec.len())
                .filter(|&i| by_point[i] != results[0][i])
                .count();
            assert_eq!(
                wrong, 0,
                "cells that differ from the pointwise intersection"
            );
        } else {
            let missed = (0..spec.len())
                .filter(|&i| by_point[i] && !results[0][i])
                .count();
            assert_eq!(missed, 0, "inner drops cells the ball certificate keeps");
            let (ball, ours) = (
                by_point.iter().filter(|&&k| k).count(),
                results[0].iter().filter(|&&k| k).count(),
            );
            assert!(
                ours > ball,
                "inner keeps {ours} cells, the ball test {ball}"
            );
            // 4 × 4 × 4 points per kept cell, the outer ones 1e-6 of the cell inside its faces
            // (a point exactly on ∂E is on the boundary, which the point tests may call either
            // side; kept cells may lie on the envelope's flat top and bottom faces).
            let off = [-0.5 + 1e-6, -1.0 / 6.0, 1.0 / 6.0, 0.5 - 1e-6];
            let bad = (0..spec.len())
                .filter(|&i| results[0][i])
                .flat_map(|i| {
                    let c = spec.center_of(i);
                    (0..64).map(move |k| {
                        c + DVec3::new(off[k % 4], off[(k / 4) % 4], off[k / 16]) * spec.spacing
                    })
                })
                .filter(|&x| !cs.iter().all(|c| c.admits(x, 0.0)))
                .count();
            assert_eq!(
                bad, 0,
                "points of kept inner cells that violate a constraint"
            );
        }
    }
}

#[test]
fn preserved_cells_removed_by_a_constraint_are_a_conflict_and_empty_results_an_error() {
    let env = latch();
    let c: Vec<(Box<dyn PointwiseConstraint>, Mode)> = vec![(
        Box::new(
            ContainmentUnderMotion::new("swing", &env, swing(), TrajectoryTest::Exact).unwrap(),
        ),
        Mode::Center,
    )];
    let domain = Domain::Box {
        min: DVec3::ZERO,
        max: DVec3::new(60.0, 40.0, 5.0),
    };
    let spec = domain.grid(1.0).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    // The far tip of the hook swings out of the envelope: preserving it is infeasible.
    let keep: Vec<bool> = (0..spec.len())
        .map(|i| spec.center_of(i).x > 58.0 && spec.center_of(i).y > 18.0)
        .collect();
    let err = prune(&cells, Some(&keep), &c, |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("infeasible") && err.contains("swing"), "{err}");
    // A keep-out covering everything leaves nothing.
    let all = Cuboid::new(DVec3::splat(-1.0), DVec3::new(61.0, 41.0, 6.0)).unwrap();
    let c: Vec<(Box<dyn PointwiseConstraint>, Mode)> = vec![(
        Box::new(KeepRegion::new("all", &common::cuboid_mesh(&all), Side::Out).unwrap()),
        Mode::Center,
    )];
    let err = prune(&cells, None, &c, |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("no material"), "{err}");
    // An open envelope is refused.
    let bunny = load_mesh(common::shared_mesh("stanford-bunny.obj")).unwrap();
    let err = ContainmentUnderMotion::new("open", &bunny, swing(), TrajectoryTest::Exact)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("not closed"), "{err}");
}

#[test]
fn a_screw_keeps_no_cell_a_sample_of_which_leaves_at_500_poses_in_either_mode() {
    // Inner mode on this 3D grid certifies the screw by the polar unsweep (slabs widened by
    // the advance), center mode tests each centre by certified sphere tracing.
    let env = latch();
    let screw = Motion::screw_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -15.0, 1.0).unwrap();
    let c =
        ContainmentUnderMotion::new("screw", &env, screw.clone(), TrajectoryTest::Exact).unwrap();
    let domain = Domain::Box {
        min: DVec3::ZERO,
        max: DVec3::new(60.0, 40.0, 5.0),
    };
    let spec = GridSpec::covering(DVec3::ZERO, DVec3::new(60.0, 40.0, 5.0), 1.0).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    for mode in [Mode::Center, Mode::Inner] {
        let ok = c.classify(&spec, mode, &cells.cells).unwrap();
        let occ = Occupancy { spec, cells: ok };
        assert!(occ.count() > 0);
        let per_axis = if mode == Mode::Inner { 3 } else { 1 };
        let pts = sample_cells(&occ, per_axis, |_| true);
        let r = check_points(&pts, c.envelope(), &screw, 500);
        assert_eq!(r.exits, 0, "{mode:?}: {:?}", r.first_exit);
    }
    assert_eq!(
        c.test_used(Mode::Inner, &spec).map(|t| t.0).as_deref(),
        Some("swept_slab_polar")
    );
}

#[test]
fn regularization_drops_slivers_and_stays_inside() {
    let spec = GridSpec::new(DVec3::ZERO, 1.0, [20, 10, 1]).unwrap();
    // A block with a one-cell-thin spike.
    let cells: Vec<bool> = (0..spec.len())
        .map(|i| {
            let [x, y, _] = spec.coords(i);
            (x < 8 && y < 8) || (y == 4 && x < 18)
        })
        .collect();
    let occ = Occupancy { spec, cells };
    let keep = vec![false; spec.len()];
    let reg = feasible::prune::regularize(&occ, &keep);
    assert!(
        reg.cells.iter().zip(&occ.cells).all(|(&r, &o)| !r || o),
        "opening must be a subset"
    );
    assert!(!reg.get(15, 4, 0), "the spike survives");
    assert!(reg.get(3, 3, 0), "the block is lost");
    // The cross-shaped structuring element rounds the block's four corners; the spike is gone
    // except where it meets the block.
    assert_eq!(reg.count(), 64 - 4 + 1, "{:?}", reg.cells);
}

/// manifold3d, rocker-arm screwed 0 → 30° about z through (x_min, y_mid, z_mid) advancing 0.1:
/// N = 43: 0.0133105729, N = 169: 0.0133018243 (tests/reference/unsweep_reference.py, 12 s and
/// 113 s here); first-order extrapolation 0.0132989081.
#[test]
fn rocker_arm_screw_unsweep_converges_to_the_manifold3d_limit() {
    let mesh = load_mesh(common::shared_mesh("rocker-arm.obj")).unwrap();
    let b = mesh.bounds();
    let pivot = DVec3::new(
        b.min.x,
        0.5 * (b.min.y + b.max.y),
        0.5 * (b.min.z + b.max.z),
    );
    let screw = Motion::screw_deg(DVec3::Z, pivot, 0.0, 30.0, 0.1).unwrap();
    let c =
        ContainmentUnderMotion::new("screw", &mesh, screw.clone(), TrajectoryTest::Exact).unwrap();
    let domain = Domain::Box {
        min: b.min,
        max: b.max,
    };
    let limit = 0.0132989081;
    let mut errs = Vec::new();
    for n in [32.0, 64.0] {
        let spec = domain.grid(b.size().max_element() / n).unwrap();
        let cells = domain.cells(spec, Mode::Center);
        let occ = Occupancy {
            spec,
            cells: c.classify(&spec, Mode::Center, &cells.cells).unwrap(),
        };
        errs.push((occ.volume() - limit) / limit);
        let pts = sample_cells(&occ, 1, |_| true);
        let r = check_points(&pts, c.envelope(), &screw, 200);
        assert_eq!(r.exits, 0, "{:?}", r.first_exit);
    }
    eprintln!("rocker-arm screw: relative volume error at 32, 64 voxels {errs:?}");
    assert!(errs[1].abs() < 0.03, "{errs:?}");
}

#[test]
fn a_mesh_domain_restricts_the_design_space() {
    let mesh = load_mesh(common::shared_mesh("fandisk.obj")).unwrap();
    let solid = feasible::geom::MeshSolid::new(&mesh, feasible::geom::PmcMethod::Auto).unwrap();
    let exact = feasible::geom::MeshReport::of(&mesh).signed_volume;
    let domain = Domain::Mesh(Box::new(solid));
    let spec = domain
        .grid(domain.bounds().size().max_element() / 64.0)
        .unwrap();
    let center = domain.cells(spec, Mode::Center);
    let inner = domain.cells(spec, Mode::Inner);
    assert!((center.volume() - exact).abs() / exact < 0.03);
    assert!(
        inner.volume() < exact
            && inner
                .cells
                .iter()
                .zip(&center.cells)
                .all(|(&i, &c)| !i || c)
    );
}

/// A sequence whose later parts do not start at rest: a rotation from 30° to 60° about a pivot,
/// then a translation along a path that starts at [1, 0, 0].
fn offset_sequence() -> Motion {
    Motion::Sequence(vec![
        Motion::rotation_deg(DVec3::Z, DVec3::new(5.0, 5.0, 0.0), 0.0, 20.0).unwrap(),
        Motion::rotation_deg(DVec3::Z, DVec3::new(4.0, 6.0, 0.0), 30.0, 60.0).unwrap(),
        Motion::translation(vec![DVec3::new(1.0, 0.0, 0.0), DVec3::new(1.0, 1.5, 0.0)]).unwrap(),
    ])
}

#[test]
fn a_sequence_whose_parts_do_not_start_at_rest_moves_continuously() {
    let m = offset_sequence();
    let mut rng = Rng(7);
    for _ in 0..50 {
        let x = rng.point_in(DVec3::ZERO, DVec3::new(10.0, 10.0, 1.0));
        let v = m.speed_bound(x);
        let n = 3000;
        for i in 0..n {
            let (s0, s1) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
            let step = m.pose(s1).transform_point3(x) - m.pose(s0).transform_point3(x);
            assert!(
                step.length() <= v * (s1 - s0) * (1.0 + 1e-6) + 1e-12,
                "jump of {} at s = {s0} for x = {x} (speed bound {v})",
                step.length()
            );
        }
    }
}

#[test]
fn the_exact_test_and_sphere_tracing_cover_a_sequence_that_does_not_start_at_rest() {
    use feasible::geom::trajectory::{ball_stays_inside, trajectory_meets_surface};
    use feasible::geom::{MeshSolid, PmcMethod, Solid};
    let env = common::cuboid_mesh(&Cuboid::new(DVec3::ZERO, DVec3::new(10.0, 10.0, 1.0)).unwrap());
    let solid = MeshSolid::new(&env, PmcMethod::Parity).unwrap();
    let m = offset_sequence();
    let poses = m.sample(20_000);
    let mut rng = Rng(11);
    let (mut n_exact, mut n_dense, mut n_traced) = (0, 0, 0);
    for _ in 0..400 {
        let x = rng.point_in(DVec3::new(0.0, 0.0, 0.5), DVec3::new(10.0, 10.0, 0.5));
        let dense = poses.iter().all(|t| solid.contains(t.transform_point3(x)));
        let exact = solid.contains(m.pose(0.0).transform_point3(x))
            && !trajectory_meets_surface(&solid, &m, x);
        let traced = ball_stays_inside(&solid, &m, x, 0.0);
        // The least distance along the dense poses: a point far from the boundary must agree.
        let margin = poses
            .iter()
            .map(|t| solid.bvh().distance(t.transform_point3(x)))
            .fold(f64::INFINITY, f64::min);
        if exact {
            assert!(
                dense,
                "exact admits {x}, but a dense pose leaves the envelope"
            );
        } else if margin > 1e-3 {
            assert!(
                !dense,
                "exact rejects {x}, which stays inside at every dense pose"
            );
        }
        if traced {
            assert!(
                dense,
                "sphere tracing admits {x}, but a dense pose leaves the envelope"
            );
        }
        n_exact += exact as usize;
        n_dense += dense as usize;
        n_traced += traced as usize;
    }
    eprintln!("admitted: exact {n_exact}, dense {n_dense}, traced {n_traced}");
    assert!(n_exact > 20 && n_traced > 10);
}

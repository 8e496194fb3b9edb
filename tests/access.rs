//! 2.5D fixture accessibility (FFT) against the analytic answer and direct mesh–mesh tests;
//! Minkowski containment against the exact erosion by a ball.
#![allow(clippy::needless_range_loop)]

mod common;

use common::cuboid_mesh;
use feasible::geom::{Cuboid, GridSpec, Occupancy};
use feasible::prune::access::{Body, FixtureAccessibility, MinkowskiContainment};
use feasible::prune::{Domain, Mode, PointwiseConstraint};
use glam::DVec3;

fn fb(min: [f64; 3], max: [f64; 3]) -> Cuboid {
    Cuboid::new(DVec3::from_array(min), DVec3::from_array(max)).unwrap()
}

/// Clamps around a 40 x 30 plate; the head is a 6 x 6 block above the plate (z 5..8) that the
/// clamps (up to z = 6) stop.
fn setup() -> (FixtureAccessibility, Vec<Cuboid>, Cuboid) {
    let clamps = vec![
        fb([5.0, -4.0, 0.0], [15.0, 1.0, 6.0]),
        fb([25.0, 26.0, 0.0], [35.0, 34.0, 6.0]),
        fb([-4.0, 12.0, 0.0], [2.0, 18.0, 6.0]),
    ];
    let head = fb([-3.0, -3.0, 5.0], [3.0, 3.0, 8.0]);
    let meshes: Vec<_> = clamps.iter().map(cuboid_mesh).collect();
    (
        FixtureAccessibility::new("clamps", &cuboid_mesh(&head), &meshes, &[0.0]).unwrap(),
        clamps,
        head,
    )
}

fn analytic_accessible(x: f64, y: f64, clamps: &[Cuboid]) -> bool {
    clamps.iter().all(|c| {
        x + 3.0 <= c.min.x || x - 3.0 >= c.max.x || y + 3.0 <= c.min.y || y - 3.0 >= c.max.y
    })
}

#[test]
fn fft_accessibility_matches_the_analytic_set_and_direct_tests() {
    let (fa, clamps, _) = setup();
    let h = 0.5;
    let domain = Domain::Box {
        min: DVec3::ZERO,
        max: DVec3::new(40.0, 30.0, 2.0),
    };
    let spec = domain.grid(h).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    let ok = fa.classify(&spec, Mode::Center, &cells.cells).unwrap();
    let slab = spec.dims[0] * spec.dims[1];
    let (mut wrong, mut near, mut direct_wrong) = (0, 0, 0);
    for i in 0..slab {
        let c = spec.center_of(i);
        let truth = analytic_accessible(c.x, c.y, &clamps);
        // Distance (in the max norm) from the centre to the boundary of the accessible set.
        let margin = clamps
            .iter()
            .map(|b| {
                let dx = (b.min.x - 3.0 - c.x).max(c.x - b.max.x - 3.0);
                let dy = (b.min.y - 3.0 - c.y).max(c.y - b.max.y - 3.0);
                dx.max(dy).abs().min(if dx > 0.0 && dy > 0.0 {
                    dx.min(dy)
                } else {
                    f64::INFINITY
                })
            })
            .fold(f64::INFINITY, f64::min);
        if ok[i] != truth {
            // Centre mode is exact at centres: only ties (the head touching a clamp) may differ.
            wrong += 1;
            assert!(margin <= 1e-9, "centre mode wrong at {c} (margin {margin})");
        }
        if margin <= h {
            near += 1;
        }
        if i % 7 == 0 && fa.admits(c, 0.0) != truth {
            direct_wrong += 1;
        }
        // All layers of the 2.5D solid agree.
        for k in 1..spec.dims[2] {
            assert_eq!(ok[i + k * slab], ok[i]);
        }
    }
    eprintln!(
        "centre mode vs analytic: {wrong} of {slab} positions differ, all ties ({near} positions within a voxel of the boundary); direct tests: {direct_wrong} wrong"
    );
    assert_eq!(
        direct_wrong, 0,
        "parry3d direct tests disagree with the analytic set"
    );
    // Inner mode is a subset.
    let inner = fa
        .classify(&spec, Mode::Inner, &domain.cells(spec, Mode::Center).cells)
        .unwrap();
    assert!(inner.iter().zip(&ok).all(|(&i, &c)| !i || c));
    for i in 0..slab {
        if inner[i] {
            let c = spec.center_of(i);
            for (dx, dy) in [(-0.25, -0.25), (0.25, 0.25), (-0.25, 0.25), (0.25, -0.25)] {
                assert!(
                    analytic_accessible(c.x + dx, c.y + dy, &clamps),
                    "inner cell at {c} has a blocked corner"
                );
            }
        }
    }
}

#[test]
fn rotating_the_head_opens_more_positions() {
    let (_, clamps, _) = setup();
    let long_head = fb([-6.0, -1.0, 5.0], [6.0, 1.0, 8.0]);
    let meshes: Vec<_> = clamps.iter().map(cuboid_mesh).collect();
    let fixed = FixtureAccessibility::new("h0", &cuboid_mesh(&long_head), &meshes, &[0.0]).unwrap();
    let turning =
        FixtureAccessibility::new("h", &cuboid_mesh(&long_head), &meshes, &[0.0, 90.0]).unwrap();
    let spec = GridSpec::covering(DVec3::ZERO, DVec3::new(40.0, 30.0, 0.0), 0.5).unwrap();
    let a = fixed.accessible_xy(&spec, false).unwrap();
    let b = turning.accessible_xy(&spec, false).unwrap();
    assert!(
        a.iter().zip(&b).all(|(&x, &y)| !x || y),
        "more rotations can only add positions"
    );
    assert!(b.iter().filter(|&&v| v).count() > a.iter().filter(|&&v| v).count());
}

#[test]
fn minkowski_containment_by_fft_matches_the_exact_ball_erosion() {
    let env = cuboid_mesh(&fb([0.0, 0.0, 0.0], [10.0, 8.0, 6.0]));
    let ball = feasible::geom::polygon::Polygon::new(
        (0..48)
            .map(|i| {
                let t = i as f64 / 48.0 * std::f64::consts::TAU;
                glam::DVec2::new(1.5 * t.cos(), 1.5 * t.sin())
            })
            .collect(),
    )
    .unwrap();
    // A disc-shaped body (extruded polygon, thickness 2): x + B ⊆ E.
    let disc = feasible::geom::polygon::Extrusion::new(ball, 2, -1.0, 1.0)
        .unwrap()
        .to_mesh()
        .unwrap();
    let by_mesh = MinkowskiContainment::new("disc", &env, Body::Mesh(disc.clone())).unwrap();
    let domain = Domain::Box {
        min: DVec3::ZERO,
        max: DVec3::new(10.0, 8.0, 6.0),
    };
    let spec = domain.grid(0.25).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    let fft = by_mesh.classify(&spec, Mode::Center, &cells.cells).unwrap();
    // Exact answer: |x - 5| ≤ 5 - 1.5·cos-ish (polygon inscribed in r = 1.5), z in [1, 5].
    let mut wrong_far = 0;
    for i in 0..spec.len() {
        let c = spec.center_of(i);
        let exact = by_mesh.admits(c, 0.0);
        let truth_margin = (c.x - 1.5)
            .min(8.5 - c.x)
            .min(c.y - 1.5)
            .min(6.5 - c.y)
            .min(c.z - 1.0)
            .min(5.0 - c.z);
        if fft[i] != exact && truth_margin.abs() > 0.5 {
            wrong_far += 1;
        }
    }
    assert_eq!(
        wrong_far, 0,
        "FFT erosion differs from the pointwise test away from the boundary"
    );
    let exact = 7.0 * 5.0 * 4.0;
    let v_center = Occupancy { spec, cells: fft }.volume();
    // Inner (conservative voxelization of B, surface cells of E count as outside) is certified.
    let inner = by_mesh.classify(&spec, Mode::Inner, &cells.cells).unwrap();
    for i in 0..spec.len() {
        if inner[i] {
            let c = spec.center_of(i);
            assert!(
                by_mesh.admits(c, 0.0),
                "inner cell at {c} is not admitted pointwise"
            );
        }
    }
    let v_inner = Occupancy { spec, cells: inner }.volume();
    eprintln!(
        "Minkowski erosion of a box by a disc: inner {v_inner}, exact {exact}, center {v_center}"
    );
    assert!(
        v_inner <= exact && exact <= v_center * 1.02,
        "{v_inner} <= {exact} <= {v_center}"
    );
    assert!(v_center / exact < 1.25 && v_inner / exact > 0.6);
    // A ball body is exact: the erosion of the box by r.
    let b = MinkowskiContainment::new("ball", &env, Body::Ball(1.5)).unwrap();
    assert!(b.admits(DVec3::new(5.0, 4.0, 3.0), 0.0) && !b.admits(DVec3::new(1.4, 4.0, 3.0), 0.0));
}

/// A prism: the polygon `pts` in the xy plane, shifted by `shift`, between heights `z0` and `z1`.
fn prism(pts: &[(f64, f64)], shift: (f64, f64), z0: f64, z1: f64) -> feasible::geom::TriMesh {
    let poly = feasible::geom::polygon::Polygon::new(
        pts.iter()
            .map(|&(x, y)| glam::DVec2::new(x + shift.0, y + shift.1))
            .collect(),
    )
    .unwrap();
    feasible::geom::polygon::Extrusion::new(poly, 2, z0, z1)
        .unwrap()
        .to_mesh()
        .unwrap()
}

/// For a box envelope E, x + B ⊆ E exactly when x lies in the box [E.min − B.min, E.max − B.max]
/// of B's bounds: the exact maximal element at cell centres, with a count of centres within
/// `tol` of its boundary (ties that rounding may decide either way).
fn box_erosion(
    spec: &GridSpec,
    mask: &[bool],
    e: (DVec3, DVec3),
    b: (DVec3, DVec3),
) -> (Vec<bool>, Vec<bool>) {
    let (lo, hi) = (e.0 - b.0, e.1 - b.1);
    let tol = 1e-9;
    let exact = (0..spec.len())
        .map(|i| {
            let c = spec.center_of(i);
            mask[i] && c.cmpge(lo - tol).all() && c.cmple(hi + tol).all()
        })
        .collect();
    let tie = (0..spec.len())
        .map(|i| {
            let c = spec.center_of(i);
            (0..3).any(|a| (c[a] - lo[a]).abs() < 1e-6 || (c[a] - hi[a]).abs() < 1e-6)
        })
        .collect();
    (exact, tie)
}

#[test]
fn center_minkowski_with_a_unit_cube_body_keeps_exactly_the_81_of_the_exact_set() {
    // Issue 13: E = [0,10]²×[0,2], B = the unit cube about the origin, voxel 0.1: the exact
    // set is [0.5, 9.5]²×[0.5, 1.5] (volume 81); the lattice-sampled body gave 91.09.
    let env = cuboid_mesh(&fb([0.0, 0.0, 0.0], [10.0, 10.0, 2.0]));
    let cube = cuboid_mesh(&fb([-0.5, -0.5, -0.5], [0.5, 0.5, 0.5]));
    let c = MinkowskiContainment::new("cube", &env, Body::Mesh(cube)).unwrap();
    let domain = Domain::Box {
        min: DVec3::splat(-1.0),
        max: DVec3::new(11.0, 11.0, 3.0),
    };
    let spec = domain.grid(0.1).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    let got = c.classify(&spec, Mode::Center, &cells.cells).unwrap();
    let (exact, _) = box_erosion(
        &spec,
        &cells.cells,
        (DVec3::ZERO, DVec3::new(10.0, 10.0, 2.0)),
        (DVec3::splat(-0.5), DVec3::splat(0.5)),
    );
    let v = Occupancy {
        spec,
        cells: got.clone(),
    }
    .volume();
    assert!((v - 81.0).abs() < 1e-9, "centre-mode volume {v}, exact 81");
    let wrong = (0..spec.len()).filter(|&i| got[i] != exact[i]).count();
    assert_eq!(wrong, 0, "cells that differ from the exact set");
}

#[test]
fn center_minkowski_with_an_l_shaped_and_an_off_grid_box_body_equals_the_exact_set() {
    let (emin, emax) = (DVec3::ZERO, DVec3::new(6.0, 5.0, 3.0));
    let env = cuboid_mesh(&fb(emin.to_array(), emax.to_array()));
    let l_shape = prism(
        &[
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 0.5),
            (0.5, 0.5),
            (0.5, 1.5),
            (0.0, 1.5),
        ],
        (-0.33, -0.21),
        -0.37,
        0.61,
    );
    let off_grid = cuboid_mesh(&fb([-0.41, -0.17, -0.52], [0.63, 0.29, 0.08]));
    let domain = Domain::Box {
        min: DVec3::splat(-0.5),
        max: DVec3::new(6.5, 5.5, 3.5),
    };
    let spec = domain.grid(0.25).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    for (name, body) in [("L-shape", l_shape), ("off-grid box", off_grid)] {
        let bb = body.bounds();
        let c = MinkowskiContainment::new(name, &env, Body::Mesh(body)).unwrap();
        let got = c.classify(&spec, Mode::Center, &cells.cells).unwrap();
        let (exact, tie) = box_erosion(&spec, &cells.cells, (emin, emax), (bb.min, bb.max));
        let wrong: Vec<DVec3> = (0..spec.len())
            .filter(|&i| got[i] != exact[i] && !tie[i])
            .map(|i| spec.center_of(i))
            .collect();
        assert!(
            wrong.is_empty(),
            "{name}: {} cells differ, e.g. {:?}",
            wrong.len(),
            wrong.first()
        );
        assert!(
            exact.iter().any(|&e| e),
            "{name}: the exact set is not empty"
        );
        // The exact test at centres (brute force) agrees on every cell.
        for i in (0..spec.len()).filter(|&i| cells.cells[i] && !tie[i]) {
            assert_eq!(
                c.admits(spec.center_of(i), 0.0),
                exact[i],
                "{name}: admits at {}",
                spec.center_of(i)
            );
        }
    }
}

/// Dense samples of a cell of `spec` around centre `c`: a 3-point lattice per axis (corners,
/// edge and face midpoints, centre).
fn cell_samples(spec: &GridSpec, c: DVec3) -> Vec<DVec3> {
    let h = spec.spacing;
    let mut v = Vec::new();
    for a in [-0.5, 0.0, 0.5] {
        for b in [-0.5, 0.0, 0.5] {
            for z in [-0.5, 0.0, 0.5] {
                v.push(c + DVec3::new(a, b, z) * h);
            }
        }
    }
    v
}

#[test]
fn inner_minkowski_with_asymmetric_bodies_keeps_only_cells_whose_every_point_qualifies() {
    // Non-convex envelope (an L-shaped prism) and asymmetric bodies: every sample of every
    // kept cell, corners included, must satisfy x + B ⊆ E (the exact test at points).
    let env = prism(
        &[
            (0.0, 0.0),
            (6.0, 0.0),
            (6.0, 2.5),
            (2.5, 2.5),
            (2.5, 5.0),
            (0.0, 5.0),
        ],
        (0.0, 0.0),
        0.0,
        3.0,
    );
    let l_shape = prism(
        &[
            (0.0, 0.0),
            (1.6, 0.0),
            (1.6, 0.4),
            (0.4, 0.4),
            (0.4, 1.2),
            (0.0, 1.2),
        ],
        (-0.33, -0.21),
        -0.37,
        0.41,
    );
    let off_grid = cuboid_mesh(&fb([-0.41, -0.17, -0.52], [0.63, 0.29, 0.08]));
    let domain = Domain::Box {
        min: DVec3::splat(-0.5),
        max: DVec3::new(6.5, 5.5, 3.5),
    };
    let spec = domain.grid(0.25).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    for (name, body) in [("L-shape", l_shape), ("off-grid box", off_grid)] {
        let c = MinkowskiContainment::new(name, &env, Body::Mesh(body)).unwrap();
        let inner = c.classify(&spec, Mode::Inner, &cells.cells).unwrap();
        let center = c.classify(&spec, Mode::Center, &cells.cells).unwrap();
        let kept: Vec<usize> = (0..spec.len()).filter(|&i| inner[i]).collect();
        let bad: Vec<DVec3> = kept
            .iter()
            .flat_map(|&i| cell_samples(&spec, spec.center_of(i)))
            .filter(|&p| !c.admits(p, 0.0))
            .collect();
        assert!(
            bad.is_empty(),
            "{name}: {} samples of certified cells violate, e.g. {:?}",
            bad.len(),
            bad.first()
        );
        assert!(kept.iter().all(|&i| center[i]), "{name}: inner ⊆ center");
        let (n_in, n_c) = (kept.len(), center.iter().filter(|&&v| v).count());
        eprintln!("{name}: inner {n_in} cells, center {n_c}");
        assert!(
            n_in as f64 > 0.25 * n_c as f64,
            "{name}: inner {n_in} vs center {n_c}"
        );
    }
}

/// An L-shaped head above the stock (z 1.5..3), its tool point at a corner of the L, rotated by
/// `deg` about z and shifted by `shift` from the tool point: an asymmetric head.
fn l_head(shift: (f64, f64), arm: f64) -> feasible::geom::TriMesh {
    prism(
        &[
            (0.0, 0.0),
            (arm, 0.0),
            (arm, 0.3),
            (0.3, 0.3),
            (0.3, 0.8 * arm),
            (0.0, 0.8 * arm),
        ],
        shift,
        1.5,
        3.0,
    )
}

/// Every certified (inner) column of the stock [0, side]² must clear the clamps at every point of
/// its footprint: a 5 × 5 lattice of tool positions per cell, corners included, each tested by
/// the direct head–fixture test. Returns the violating positions.
fn inner_access_violations(fa: &FixtureAccessibility, h: f64, side: f64) -> (usize, Vec<DVec3>) {
    let domain = Domain::Box {
        min: DVec3::ZERO,
        max: DVec3::new(side, side, 1.0),
    };
    let spec = domain.grid(h).unwrap();
    let slab = spec.dims[0] * spec.dims[1];
    let mask = vec![true; slab];
    let flat = GridSpec {
        dims: [spec.dims[0], spec.dims[1], 1],
        ..spec
    };
    let inner = fa.classify(&flat, Mode::Inner, &mask).unwrap();
    let mut bad = Vec::new();
    for i in (0..slab).filter(|&i| inner[i]) {
        let c = flat.center_of(i);
        for a in 0..5 {
            for b in 0..5 {
                let p = c + DVec3::new(a as f64 / 4.0 - 0.5, b as f64 / 4.0 - 0.5, 0.0) * h;
                if fa.collides_at(p.x, p.y) {
                    bad.push(p);
                }
            }
        }
    }
    (inner.iter().filter(|&&v| v).count(), bad)
}

#[test]
fn inner_accessibility_certifies_the_corner_cells_beside_a_clamp_just_outside_the_stock() {
    // A clamp 0.06 outside a corner of the stock [0, 3]² (voxel 0.5), an off-centre head whose
    // corner reaches 0.065 from the tool point toward it: the head collides at the stock's
    // corner, but the lattice position of the corner cell's centre is clear even with the
    // conservative voxelization (the head's cell beyond is 0.435 > 0.433 from the head, the
    // clamp's cells 0.438 from the clamp). Only the lattice position outside the domain is
    // blocked: the erosion used to skip it and certify the corner cell.
    let (u, g) = (0.065, 0.06);
    for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)] {
        let corner = |x: f64, y: f64| (1.5 + 1.5 * sx * x, 1.5 + 1.5 * sy * y);
        let (a, b) = (
            corner(1.0 + g / 1.5, 1.0 + g / 1.5),
            corner(1.0 + 1.0 / 1.5, 1.0 + 1.0 / 1.5),
        );
        let clamp = fb(
            [a.0.min(b.0), a.1.min(b.1), 0.0],
            [a.0.max(b.0), a.1.max(b.1), 2.5],
        );
        let (h0, h1) = ((sx * u, sy * u), (-sx * 0.4, -sy * 0.4));
        let head = fb(
            [h0.0.min(h1.0), h0.1.min(h1.1), 1.5],
            [h0.0.max(h1.0), h0.1.max(h1.1), 3.0],
        );
        let fa = FixtureAccessibility::new(
            "corner clamp",
            &cuboid_mesh(&head),
            &[cuboid_mesh(&clamp)],
            &[0.0],
        )
        .unwrap();
        let (x, y) = corner(1.0, 1.0);
        assert!(
            fa.collides_at(x, y),
            "the head collides at the stock's corner"
        );
        let (kept, bad) = inner_access_violations(&fa, 0.5, 3.0);
        assert!(kept > 0);
        assert!(
            bad.is_empty(),
            "corner ({sx}, {sy}): {} footprint points of certified cells collide, e.g. {:?}",
            bad.len(),
            bad[0]
        );
    }
}

#[test]
fn inner_accessibility_certifies_whole_footprints_beside_clamps_on_every_side() {
    // Clamps just outside the stock [0, 6]² on every side (gaps 0 to 0.3 of a 0.5 voxel), an
    // asymmetric L-shaped head, one rotation and several: no point of a certified footprint
    // collides (5 × 5 samples per footprint, direct head–fixture tests).
    let mut failures = Vec::new();
    let mut kept_total = 0;
    for (n, gap) in [0.02, 0.11, 0.2, 0.29].into_iter().enumerate() {
        let clamps = [
            fb([6.0 + gap, 1.0, 0.0], [7.5, 4.0, 2.5]),
            fb([-1.5, 2.0, 0.0], [-gap, 5.0, 2.5]),
            fb([2.0, 6.0 + gap, 0.0], [4.5, 7.0, 2.5]),
            fb([0.5, -1.0, 0.0], [3.0, -gap, 2.5]),
        ];
        let meshes: Vec<_> = clamps.iter().map(cuboid_mesh).collect();
        let shift = (-0.07 * n as f64, 0.05 * n as f64 - 0.1);
        for rotations in [vec![0.0], vec![0.0, 90.0], vec![30.0, 120.0, 210.0, 300.0]] {
            let head = l_head(shift, 0.9 + 0.1 * n as f64);
            let fa = FixtureAccessibility::new("clamps", &head, &meshes, &rotations).unwrap();
            let (kept, bad) = inner_access_violations(&fa, 0.5, 6.0);
            kept_total += kept;
            if !bad.is_empty() {
                failures.push(format!(
                    "gap {gap}, rotations {rotations:?}: {} footprint points collide, e.g. {:?}",
                    bad.len(),
                    bad[0]
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert!(kept_total > 0, "inner keeps some cells");
}

#[test]
fn inner_accessibility_needs_one_rotation_per_point_not_one_per_corner() {
    // A long bar head that fits between two clamps only along y (rotation 90) at the left of a
    // cell and only along x (rotation 0) at the right: the corners are cleared by different
    // rotations; points between them by neither. Dense footprint samples decide.
    let mut failures = Vec::new();
    for (k, off) in [0.0, 0.13, 0.26, 0.39].into_iter().enumerate() {
        let clamps = [
            fb([2.0 + off, 3.4, 0.0], [2.6 + off, 4.2, 2.5]),
            fb([3.4 + off, 2.0, 0.0], [4.2 + off, 2.6, 2.5]),
            fb([1.0, 1.0 + off, 0.0], [1.6, 1.5 + off, 2.5]),
        ];
        let meshes: Vec<_> = clamps.iter().map(cuboid_mesh).collect();
        let head = prism(
            &[(0.0, 0.0), (1.3, 0.0), (1.3, 0.2), (0.0, 0.2)],
            (-0.1 - 0.05 * k as f64, -0.1),
            1.5,
            3.0,
        );
        let fa =
            FixtureAccessibility::new("bars", &head, &meshes, &[0.0, 90.0, 180.0, 270.0]).unwrap();
        let (_, bad) = inner_access_violations(&fa, 0.5, 6.0);
        if !bad.is_empty() {
            failures.push(format!(
                "offset {off}: {} points, e.g. {:?}",
                bad.len(),
                bad[0]
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Deterministic pseudo-random numbers in [0, 1) (xorshift).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

/// The layered 2D correlation (sum over layers of 2D correlations, only the head's layers
/// voxelized on the fixture side) gives exactly the lattices and classifications of the
/// previous path (the full 3D convolution read on one slice), on random fixture problems:
/// rotated boxes and prisms as fixtures and head, several head rotations, odd and even grids.
#[test]
fn layered_accessibility_equals_the_3d_convolution_path_on_random_problems() {
    use feasible::prune::access::Cover;
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    for case in 0..8 {
        let side = (rng.range(6.0, 12.0), rng.range(5.0, 11.0));
        let h = rng.range(0.3, 0.7);
        let mut fixtures = Vec::new();
        for _ in 0..1 + case % 3 {
            let (cx, cy) = (rng.range(-1.0, side.0 + 1.0), rng.range(-1.0, side.1 + 1.0));
            let (w, d) = (rng.range(0.5, 3.0), rng.range(0.5, 3.0));
            let top = rng.range(1.0, 6.0);
            let m = prism(&[(-w, -d), (w, -d), (w, d), (-w, d)], (0.0, 0.0), 0.0, top).transformed(
                &(glam::DAffine3::from_translation(DVec3::new(cx, cy, 0.0))
                    * glam::DAffine3::from_rotation_z(rng.range(0.0, 3.0))),
            );
            fixtures.push(m);
        }
        // A head: a triangle-ish prism or an L, off the tool point, starting at some height.
        let z0 = rng.range(0.5, 4.0);
        let head = if case % 2 == 0 {
            prism(
                &[(-1.2, -0.7), (1.5, -0.4), (0.2, 1.3)],
                (rng.range(-0.5, 0.5), rng.range(-0.5, 0.5)),
                z0,
                z0 + rng.range(0.5, 3.0),
            )
        } else {
            l_head(
                (rng.range(-1.0, 0.0), rng.range(-1.0, 0.0)),
                rng.range(1.0, 2.5),
            )
        };
        let rotations: Vec<f64> = (0..1 + case % 2).map(|_| rng.range(0.0, 360.0)).collect();
        let fa = FixtureAccessibility::new("random", &head, &fixtures, &rotations).unwrap();
        let spec = GridSpec::covering(DVec3::ZERO, DVec3::new(side.0, side.1, 0.0), h).unwrap();
        for cover in [Cover::Grown, Cover::Shrunk] {
            let new = fa.clear_lattices(&spec, cover).unwrap();
            let old = fa.clear_lattices_reference(&spec, cover).unwrap();
            assert_eq!(new, old, "case {case}: {cover:?} lattices differ");
        }
        for conservative in [false, true] {
            let new = fa.accessible_xy(&spec, conservative).unwrap();
            let old = fa.accessible_xy_reference(&spec, conservative).unwrap();
            assert_eq!(
                new, old,
                "case {case}: classification differs (inner {conservative})"
            );
            let open = new.iter().filter(|&&v| v).count();
            eprintln!(
                "case {case}: lattice {:?}, inner {conservative}: {open} of {} positions accessible",
                spec.dims,
                new.len()
            );
        }
    }
}

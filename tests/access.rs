//! 2.5D fixture accessibility (FFT) against the analytic answer and direct mesh–mesh tests;
//! Minkowski containment against the exact erosion by a ball.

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
    (FixtureAccessibility::new("clamps", &cuboid_mesh(&head), &meshes, &[0.0]).unwrap(), clamps, head)
}

fn analytic_accessible(x: f64, y: f64, clamps: &[Cuboid]) -> bool {
    clamps.iter().all(|c| x + 3.0 <= c.min.x || x - 3.0 >= c.max.x || y + 3.0 <= c.min.y || y - 3.0 >= c.max.y)
}

#[test]
fn fft_accessibility_matches_the_analytic_set_and_direct_tests() {
    let (fa, clamps, _) = setup();
    let h = 0.5;
    let domain = Domain::Box { min: DVec3::ZERO, max: DVec3::new(40.0, 30.0, 2.0) };
    let spec = domain.grid(h).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    let ok = fa.classify(&spec, Mode::Center, &cells.cells);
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
                dx.max(dy).abs().min(if dx > 0.0 && dy > 0.0 { dx.min(dy) } else { f64::INFINITY })
            })
            .fold(f64::INFINITY, f64::min);
        if ok[i] != truth {
            wrong += 1;
            assert!(margin <= h + 1e-9, "FFT wrong at {c} (margin {margin})");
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
    eprintln!("FFT vs analytic: {wrong} of {slab} positions differ, all within one voxel of the boundary ({near} such positions); direct tests: {direct_wrong} wrong");
    assert_eq!(direct_wrong, 0, "parry3d direct tests disagree with the analytic set");
    // Inner mode is a subset.
    let inner = fa.classify(&spec, Mode::Inner, &domain.cells(spec, Mode::Center).cells);
    assert!(inner.iter().zip(&ok).all(|(&i, &c)| !i || c));
    for i in 0..slab {
        if inner[i] {
            let c = spec.center_of(i);
            for (dx, dy) in [(-0.25, -0.25), (0.25, 0.25), (-0.25, 0.25), (0.25, -0.25)] {
                assert!(analytic_accessible(c.x + dx, c.y + dy, &clamps), "inner cell at {c} has a blocked corner");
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
    let turning = FixtureAccessibility::new("h", &cuboid_mesh(&long_head), &meshes, &[0.0, 90.0]).unwrap();
    let spec = GridSpec::covering(DVec3::ZERO, DVec3::new(40.0, 30.0, 0.0), 0.5).unwrap();
    let a = fixed.accessible_xy(&spec, false).unwrap();
    let b = turning.accessible_xy(&spec, false).unwrap();
    assert!(a.iter().zip(&b).all(|(&x, &y)| !x || y), "more rotations can only add positions");
    assert!(b.iter().filter(|&&v| v).count() > a.iter().filter(|&&v| v).count());
}

#[test]
fn minkowski_containment_by_fft_matches_the_exact_ball_erosion() {
    let env = cuboid_mesh(&fb([0.0, 0.0, 0.0], [10.0, 8.0, 6.0]));
    let ball = feasible::geom::polygon::Polygon::new(
        (0..48).map(|i| { let t = i as f64 / 48.0 * std::f64::consts::TAU; glam::DVec2::new(1.5 * t.cos(), 1.5 * t.sin()) }).collect(),
    )
    .unwrap();
    // A disc-shaped body (extruded polygon, thickness 2): x + B ⊆ E.
    let disc = feasible::geom::polygon::Extrusion::new(ball, 2, -1.0, 1.0).unwrap().to_mesh().unwrap();
    let by_mesh = MinkowskiContainment::new("disc", &env, Body::Mesh(disc.clone())).unwrap();
    let domain = Domain::Box { min: DVec3::ZERO, max: DVec3::new(10.0, 8.0, 6.0) };
    let spec = domain.grid(0.25).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    let fft = by_mesh.classify(&spec, Mode::Center, &cells.cells);
    // Exact answer: |x - 5| ≤ 5 - 1.5·cos-ish (polygon inscribed in r = 1.5), z in [1, 5].
    let mut wrong_far = 0;
    for i in 0..spec.len() {
        let c = spec.center_of(i);
        let exact = by_mesh.admits(c, 0.0);
        let truth_margin = (c.x - 1.5).min(8.5 - c.x).min(c.y - 1.5).min(6.5 - c.y).min(c.z - 1.0).min(5.0 - c.z);
        if fft[i] != exact && truth_margin.abs() > 0.5 {
            wrong_far += 1;
        }
    }
    assert_eq!(wrong_far, 0, "FFT erosion differs from the pointwise test away from the boundary");
    let exact = 7.0 * 5.0 * 4.0;
    let v_center = Occupancy { spec, cells: fft }.volume();
    // Inner (conservative voxelization of B, surface cells of E count as outside) is certified.
    let inner = by_mesh.classify(&spec, Mode::Inner, &cells.cells);
    for i in 0..spec.len() {
        if inner[i] {
            let c = spec.center_of(i);
            assert!(by_mesh.admits(c, 0.0), "inner cell at {c} is not admitted pointwise");
        }
    }
    let v_inner = Occupancy { spec, cells: inner }.volume();
    eprintln!("Minkowski erosion of a box by a disc: inner {v_inner}, exact {exact}, center {v_center}");
    assert!(v_inner <= exact && exact <= v_center * 1.02, "{v_inner} <= {exact} <= {v_center}");
    assert!(v_center / exact < 1.25 && v_inner / exact > 0.6);
    // A ball body is exact: the erosion of the box by r.
    let b = MinkowskiContainment::new("ball", &env, Body::Ball(1.5)).unwrap();
    assert!(b.admits(DVec3::new(5.0, 4.0, 3.0), 0.0) && !b.admits(DVec3::new(1.4, 4.0, 3.0), 0.0));
}

//! What `mode = "inner"` promises, tried on random problems: every point of every certified cell
//! satisfies the constraint. Also the independent checks of the building blocks that the
//! certificates and exploration stand on (element energy density, the arc–triangle test) and the
//! design-grid checks of the FEA input.
#![allow(clippy::needless_range_loop)]

mod common;

use common::{Rng, cuboid_mesh};
use feasible::fea::{Face, Load, LoadKind, Material, Model, Region, SolverOptions, Support};
use feasible::geom::motion::Motion;
use feasible::geom::pmc::PmcMethod;
use feasible::geom::polygon::{Extrusion, Polygon};
use feasible::geom::trajectory::Arc;
use feasible::geom::{Cuboid, GridSpec, MeshSolid, Occupancy, TriMesh};
use feasible::prune::access::{Body, FixtureAccessibility, MinkowskiContainment};
use feasible::prune::certify::Certifier;
use feasible::prune::{
    ContainmentUnderMotion, Domain, KeepRegion, Mode, PointwiseConstraint, Side, TrajectoryTest,
};
use glam::{DVec2, DVec3};

fn cuboid(min: DVec3, max: DVec3) -> Cuboid {
    Cuboid::new(min, max).unwrap()
}

/// A prism over the polygon `pts` between heights `z0` and `z1`.
fn prism(pts: &[DVec2], z0: f64, z1: f64) -> TriMesh {
    Extrusion::new(Polygon::new(pts.to_vec()).unwrap(), 2, z0, z1)
        .unwrap()
        .to_mesh()
        .unwrap()
}

/// A random L-shaped polygon in the box `[x0, x0 + w] × [y0, y0 + d]` (the notch at a random
/// corner-free fraction of each side).
fn l_polygon(rng: &mut Rng, x0: f64, y0: f64, w: f64, d: f64) -> Vec<DVec2> {
    let (a, b) = (0.3 + 0.4 * rng.next_f64(), 0.3 + 0.4 * rng.next_f64());
    [
        (0.0, 0.0),
        (w, 0.0),
        (w, b * d),
        (a * w, b * d),
        (a * w, d),
        (0.0, d),
    ]
    .iter()
    .map(|&(x, y)| DVec2::new(x0 + x, y0 + y))
    .collect()
}

/// A random envelope: a box or an L-shaped prism inside about [0, 6] × [0, 5] × [0, 3].
fn random_envelope(rng: &mut Rng) -> TriMesh {
    let (w, d, t) = (
        4.0 + 2.0 * rng.next_f64(),
        3.5 + 1.5 * rng.next_f64(),
        1.5 + 1.5 * rng.next_f64(),
    );
    if rng.next_f64() < 0.5 {
        cuboid_mesh(&cuboid(DVec3::ZERO, DVec3::new(w, d, t)))
    } else {
        prism(&l_polygon(rng, 0.0, 0.0, w, d), 0.0, t)
    }
}

/// A random small body about the origin: an off-centre box or an L-shaped prism.
fn random_body(rng: &mut Rng) -> TriMesh {
    let lo = DVec3::new(
        -0.2 - 0.4 * rng.next_f64(),
        -0.2 - 0.4 * rng.next_f64(),
        -0.1 - 0.4 * rng.next_f64(),
    );
    let size = DVec3::new(
        0.3 + 0.7 * rng.next_f64(),
        0.3 + 0.7 * rng.next_f64(),
        0.2 + 0.5 * rng.next_f64(),
    );
    if rng.next_f64() < 0.5 {
        cuboid_mesh(&cuboid(lo, lo + size))
    } else {
        prism(
            &l_polygon(rng, lo.x, lo.y, size.x, size.y),
            lo.z,
            lo.z + size.z,
        )
    }
}

/// A random rigid motion of kind `kind` (mod 5): a rotation about a random axis through a
/// random pivot, a translation along a random two-segment path, a sequence of both (the later
/// part from where the earlier ended), a screw about a random axis, or a sequence of a rotation
/// and a screw about one line (the screw's pivot elsewhere on it).
fn random_motion(rng: &mut Rng, kind: usize) -> Motion {
    let axis = |rng: &mut Rng| {
        DVec3::new(
            rng.next_f64() - 0.5,
            rng.next_f64() - 0.5,
            1.0 + rng.next_f64(),
        )
        .normalize()
    };
    let pivot = |rng: &mut Rng| rng.point_in(DVec3::ZERO, DVec3::new(5.0, 4.0, 2.0));
    let angle = |rng: &mut Rng| 25.0 * (2.0 * rng.next_f64() - 1.0);
    let rotation = |rng: &mut Rng| {
        let (a, p) = (axis(rng), pivot(rng));
        Motion::rotation_deg(a, p, 0.0, angle(rng)).unwrap()
    };
    let screw = |rng: &mut Rng, a: DVec3, p: DVec3| {
        let from = 10.0 * rng.next_f64();
        Motion::screw_deg(a, p, from, angle(rng), 0.6 * (rng.next_f64() - 0.5)).unwrap()
    };
    let translation = |rng: &mut Rng| {
        let a = rng.point_in(DVec3::splat(-0.4), DVec3::splat(0.4));
        let b = a + rng.point_in(DVec3::splat(-0.4), DVec3::splat(0.4));
        Motion::translation(vec![DVec3::ZERO, a, b]).unwrap()
    };
    match kind % 5 {
        0 => rotation(rng),
        1 => translation(rng),
        2 => Motion::Sequence(vec![rotation(rng), translation(rng)]),
        3 => {
            let (a, p) = (axis(rng), pivot(rng));
            screw(rng, a, p)
        }
        _ => {
            let (a, p) = (axis(rng), pivot(rng));
            let first = Motion::rotation_deg(a, p, 0.0, 0.5 * angle(rng)).unwrap();
            let along = p + a * (2.0 * rng.next_f64() - 1.0);
            Motion::Sequence(vec![first, screw(rng, a, along)])
        }
    }
}

/// A unit axis in no grid plane (every component at least 0.2 in size).
fn oblique_axis(rng: &mut Rng) -> DVec3 {
    let c = |rng: &mut Rng| {
        let v = 0.2 + 0.8 * rng.next_f64();
        if rng.next_f64() < 0.5 { -v } else { v }
    };
    DVec3::new(c(rng), c(rng), 1.0 + rng.next_f64()).normalize()
}

/// The motions of the oblique trials, one kind per `kind`: a rotation about an oblique axis, a
/// screw about one, a sequence of rotations about two oblique axes, a screw then a translation
/// out of every grid plane, keyframes turning about an oblique axis through the origin while
/// moving along it (screws in their own frame), and keyframes that turn while they translate
/// across their axis (the ball test's motions).
fn oblique_motion(rng: &mut Rng, kind: usize) -> Motion {
    let pivot = |rng: &mut Rng| rng.point_in(DVec3::ZERO, DVec3::new(5.0, 4.0, 2.0));
    let angle = |rng: &mut Rng| 25.0 * (2.0 * rng.next_f64() - 1.0);
    match kind % 6 {
        0 => Motion::rotation_deg(oblique_axis(rng), pivot(rng), 0.0, angle(rng)).unwrap(),
        1 => Motion::screw_deg(
            oblique_axis(rng),
            pivot(rng),
            5.0,
            angle(rng),
            0.4 * (rng.next_f64() - 0.5),
        )
        .unwrap(),
        2 => Motion::Sequence(vec![
            Motion::rotation_deg(oblique_axis(rng), pivot(rng), 0.0, 0.6 * angle(rng)).unwrap(),
            Motion::rotation_deg(oblique_axis(rng), pivot(rng), 0.0, 0.6 * angle(rng)).unwrap(),
        ]),
        3 => Motion::Sequence(vec![
            Motion::screw_deg(oblique_axis(rng), pivot(rng), 0.0, angle(rng), 0.1).unwrap(),
            Motion::translation(vec![
                DVec3::ZERO,
                rng.point_in(DVec3::splat(-0.3), DVec3::splat(0.3)),
            ])
            .unwrap(),
        ]),
        4 => {
            let a = oblique_axis(rng);
            let t0 = rng.point_in(DVec3::splat(-0.2), DVec3::splat(0.2));
            let th = angle(rng).to_radians() / 2.0;
            let key = |i: f64| {
                glam::DAffine3::from_rotation_translation(
                    glam::DQuat::from_axis_angle(a, i * th),
                    t0 + a * (0.3 * i),
                )
            };
            Motion::keyframes(vec![key(0.0), key(1.0), key(2.0)]).unwrap()
        }
        _ => {
            let q = glam::DQuat::from_axis_angle(oblique_axis(rng), angle(rng).to_radians() / 2.0);
            Motion::keyframes(vec![
                glam::DAffine3::IDENTITY,
                glam::DAffine3::from_rotation_translation(q, DVec3::new(0.2, -0.1, 0.1)),
            ])
            .unwrap()
        }
    }
}

/// Whether `p` stays inside the envelope at `n` evenly spaced poses of the motion.
fn inside_at_poses(env: &feasible::geom::MeshSolid, poses: &[glam::DAffine3], p: DVec3) -> bool {
    use feasible::geom::Solid;
    poses.iter().all(|q| env.contains(q.transform_point3(p)))
}

#[test]
fn no_certified_cell_under_an_oblique_rotation_screw_or_keyframes_has_a_violating_point() {
    // Twelve more containment problems, two of each oblique kind: every sample of every
    // certified cell (corners, edge and face midpoints, centre, and random interior points)
    // stays inside at 120 poses and passes the exact (or sphere-traced) trajectory test. The
    // swept-slab certificate serves all but the last kind (with the polar unsweep for the
    // boundary cells of the oblique rotations), the ball the last.
    let mut rng = Rng(2027);
    let (mut kept_total, mut samples) = (0usize, 0usize);
    let mut failures = Vec::new();
    let mut tests = std::collections::BTreeMap::new();
    let mut caught = 0;
    for trial in 0..12 {
        let env = random_envelope(&mut rng);
        let eb = env.bounds();
        let motion = oblique_motion(&mut rng, trial);
        let c = ContainmentUnderMotion::new("motion", &env, motion.clone(), TrajectoryTest::Exact)
            .unwrap();
        let domain = Domain::Box {
            min: eb.min - 0.3,
            max: eb.max + 0.3,
        };
        let spec = domain.grid(0.45).unwrap();
        let cells = domain.cells(spec, Mode::Inner);
        let got = c
            .classify_volumes(&spec, Mode::Inner, &cells.cells)
            .unwrap();
        let test =
            feasible::prune::certify::Certifier::test_for(c.envelope(), &motion, spec.is_planar());
        *tests.entry(test).or_insert(0usize) += 1;
        let poses = motion.sample(120);
        let mut kept = 0;
        for i in (0..spec.len()).filter(|&i| got.cells[i]) {
            kept += 1;
            let mut pts = cell_samples(&spec, i, false);
            let c0 = spec.center_of(i);
            for _ in 0..8 {
                pts.push(c0 + (rng.point_in(DVec3::splat(-0.5), DVec3::splat(0.5))) * spec.spacing);
            }
            for p in pts {
                samples += 1;
                if !inside_at_poses(c.envelope(), &poses, p) || !c.admits(p, 0.0) {
                    failures.push(format!("trial {trial} ({motion}, {test}): {p}"));
                    break;
                }
            }
        }
        kept_total += kept;
        assert!(kept > 0, "trial {trial} ({motion}) certifies nothing");
        if trial < 4 {
            // The same samples catch centre cells that are not certified: the check can fail.
            let centre = c.classify(&spec, Mode::Center, &cells.cells).unwrap();
            caught += (0..spec.len())
                .filter(|&i| centre[i] && !got.cells[i])
                .filter(|&i| {
                    cell_samples(&spec, i, false)
                        .into_iter()
                        .any(|p| !inside_at_poses(c.envelope(), &poses, p))
                })
                .count();
        }
    }
    assert!(caught > 0, "the dense sampling never catches a centre cell");
    eprintln!("{kept_total} certified cells, {samples} samples, tests {tests:?}");
    assert!(
        failures.is_empty(),
        "{} certified cells hold a violating point: {:#?}",
        failures.len(),
        &failures[..failures.len().min(10)]
    );
    assert_eq!(tests.get("swept_slab"), Some(&4), "{tests:?}");
    assert_eq!(tests.get("swept_slab_polar"), Some(&6), "{tests:?}");
    assert_eq!(tests.get("swept_ball"), Some(&2), "{tests:?}");
}

/// Dense samples of a closed cell: a 3-point lattice per axis (corners, edge and face
/// midpoints, centre), or per footprint axis in 2.5D (`flat`).
fn cell_samples(spec: &GridSpec, i: usize, flat: bool) -> Vec<DVec3> {
    let (c, h) = (spec.center_of(i), spec.spacing);
    let zs: &[f64] = if flat { &[0.0] } else { &[-0.5, 0.0, 0.5] };
    let mut v = Vec::new();
    for a in [-0.5, -0.25, 0.0, 0.25, 0.5] {
        for b in [-0.5, -0.25, 0.0, 0.25, 0.5] {
            for &z in zs {
                v.push(c + DVec3::new(a, b, z) * h);
            }
        }
    }
    v
}

#[test]
fn no_certified_cell_of_a_random_problem_has_a_violating_point() {
    // Twenty problems, four of each constraint kind plus a fifth motion (one of each motion
    // kind: rotation, translation, rotation then translation, screw, rotation then screw about
    // one line). Every sample of every certified cell (corners, edge and face midpoints,
    // centre; under a motion also random interior points, at 120 poses) satisfies the
    // constraint.
    let mut rng = Rng(2026);
    let (mut kept_total, mut samples) = (0usize, 0usize);
    let mut failures = Vec::new();
    let mut tests = std::collections::BTreeMap::new();
    for trial in 0..20 {
        let env = random_envelope(&mut rng);
        let eb = env.bounds();
        let mut motion = None;
        let (c, flat): (Box<dyn PointwiseConstraint>, bool) = match trial % 4 {
            0 => {
                let m = random_motion(&mut rng, trial / 4);
                motion = Some(m.clone());
                (
                    Box::new(
                        ContainmentUnderMotion::new("motion", &env, m, TrajectoryTest::Exact)
                            .unwrap(),
                    ),
                    false,
                )
            }
            1 => (
                Box::new(
                    MinkowskiContainment::new("body", &env, Body::Mesh(random_body(&mut rng)))
                        .unwrap(),
                ),
                false,
            ),
            2 => (
                Box::new(
                    KeepRegion::new(
                        "region",
                        &env,
                        if rng.next_f64() < 0.5 {
                            Side::In
                        } else {
                            Side::Out
                        },
                    )
                    .unwrap(),
                ),
                false,
            ),
            _ => {
                // Clamps beside and just outside the stock (the envelope's box), an asymmetric
                // head above it, random rotations.
                let mut clamps = Vec::new();
                for _ in 0..3 {
                    let p = rng.point_in(
                        DVec3::new(eb.min.x - 1.0, eb.min.y - 1.0, 0.0),
                        DVec3::new(eb.max.x + 0.2, eb.max.y + 0.2, 0.0),
                    );
                    let s = DVec3::new(0.4 + rng.next_f64(), 0.4 + rng.next_f64(), 0.0);
                    clamps.push(cuboid_mesh(&cuboid(
                        DVec3::new(p.x, p.y, 0.0),
                        DVec3::new(p.x + s.x, p.y + s.y, eb.max.z + 1.0),
                    )));
                }
                let body = random_body(&mut rng);
                let head = body.transformed(&glam::DAffine3::from_translation(DVec3::new(
                    0.0,
                    0.0,
                    eb.max.z + 0.7 - body.bounds().min.z,
                )));
                let n = 1 + (rng.next_f64() * 3.0) as usize;
                let rot: Vec<f64> = (0..n).map(|_| 360.0 * rng.next_f64()).collect();
                (
                    Box::new(FixtureAccessibility::new("clamps", &head, &clamps, &rot).unwrap()),
                    true,
                )
            }
        };
        let domain = Domain::Box {
            min: eb.min - 0.3,
            max: eb.max + 0.3,
        };
        let spec = domain.grid(0.45).unwrap();
        let cells = domain.cells(spec, Mode::Inner);
        let inner = c.classify(&spec, Mode::Inner, &cells.cells).unwrap();
        // Under a motion: its poses and the envelope as a solid, for the dense pose sampling.
        let poses = motion.as_ref().map(|m| {
            let e = MeshSolid::new(&env, PmcMethod::Auto).unwrap();
            let test = Certifier::test_for(&e, m, spec.is_planar());
            *tests.entry(test).or_insert(0usize) += 1;
            (m.sample(120), e)
        });
        let mut kept = 0;
        for i in (0..spec.len()).filter(|&i| inner[i]) {
            kept += 1;
            let mut pts = cell_samples(&spec, i, flat);
            if poses.is_some() {
                let c0 = spec.center_of(i);
                for _ in 0..8 {
                    pts.push(
                        c0 + rng.point_in(DVec3::splat(-0.5), DVec3::splat(0.5)) * spec.spacing,
                    );
                }
            }
            for p in pts {
                samples += 1;
                let at_poses = poses.as_ref().is_none_or(|(q, e)| inside_at_poses(e, q, p));
                if !at_poses || !c.admits(p, 0.0) {
                    failures.push(format!("trial {trial} ({}): {p}", c.kind()));
                    break;
                }
            }
        }
        kept_total += kept;
        if motion.is_some() {
            assert!(kept > 0, "trial {trial} ({motion:?}) certifies nothing");
        }
    }
    eprintln!("{kept_total} certified cells, {samples} samples, tests {tests:?}");
    // The rotation, the screw and the sequence about one line are certified by the polar
    // unsweep; the other two motions by the swept slab.
    assert_eq!(tests.get("swept_slab_polar"), Some(&3), "{tests:?}");
    assert_eq!(tests.get("swept_slab"), Some(&2), "{tests:?}");
    assert!(
        failures.is_empty(),
        "{} certified cells hold a violating point: {:#?}",
        failures.len(),
        &failures[..failures.len().min(10)]
    );
    assert!(kept_total > 1000, "the trials certify cells");
}

fn block_model(dims: [usize; 3], material: Material) -> Model {
    let grid = GridSpec::new(DVec3::new(0.3, -0.2, 0.1), 0.5, dims).unwrap();
    let support = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("x-").unwrap()),
        fix: [true; 3],
    };
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Face(Face::parse("x+").unwrap()),
        kind: LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
    };
    Model::new(
        grid,
        material,
        &[support],
        &[load],
        SolverOptions::default(),
    )
    .unwrap()
}

#[test]
fn element_energy_density_and_von_mises_equal_the_analytic_values_of_a_linear_field() {
    // u = G x has the constant strain ε = sym(G); the energy density is ½ σ:ε with Hooke's law,
    // computed here from Lamé's constants (3D) or the plane-stress matrix (2D), not by the
    // element routines. A scale s multiplies the energy density and the stress.
    let g = glam::DMat3::from_cols_array(&[0.3, -0.1, 0.05, 0.2, -0.15, 0.07, -0.04, 0.11, 0.25]);
    let (e, nu) = (210.0, 0.28);
    for dims in [[3, 2, 2], [4, 3, 1]] {
        let material = Material {
            youngs_modulus: e,
            poisson_ratio: nu,
            ..Material::default()
        };
        let m = block_model(dims, material);
        let d = m.dim();
        let mut u = vec![0.0; m.num_dofs()];
        for n in 0..u.len() / d {
            let x = m.node_position(n);
            let v = g * x;
            for a in 0..d {
                u[d * n + a] = v[a];
            }
        }
        let eps = |i: usize, j: usize| 0.5 * (g.col(j)[i] + g.col(i)[j]);
        let (sed, vm) = if d == 3 {
            let lam = e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu));
            let mu = e / (2.0 * (1.0 + nu));
            let tr = eps(0, 0) + eps(1, 1) + eps(2, 2);
            let s = |i: usize, j: usize| 2.0 * mu * eps(i, j) + if i == j { lam * tr } else { 0.0 };
            let mut w = 0.0;
            for i in 0..3 {
                for j in 0..3 {
                    w += 0.5 * s(i, j) * eps(i, j);
                }
            }
            let vm = (0.5
                * ((s(0, 0) - s(1, 1)).powi(2)
                    + (s(1, 1) - s(2, 2)).powi(2)
                    + (s(2, 2) - s(0, 0)).powi(2))
                + 3.0 * (s(0, 1).powi(2) + s(1, 2).powi(2) + s(0, 2).powi(2)))
            .sqrt();
            (w, vm)
        } else {
            let k = e / (1.0 - nu * nu);
            let (ex, ey, gxy) = (eps(0, 0), eps(1, 1), 2.0 * eps(0, 1));
            let (sx, sy, txy) = (
                k * (ex + nu * ey),
                k * (ey + nu * ex),
                k * 0.5 * (1.0 - nu) * gxy,
            );
            let w = 0.5 * (sx * ex + sy * ey + txy * gxy);
            (w, (sx * sx - sx * sy + sy * sy + 3.0 * txy * txy).sqrt())
        };
        let scale: Vec<f64> = (0..u.len())
            .take(m.lattice.num_elems())
            .map(|i| if i % 3 == 1 { 0.5 } else { 1.0 })
            .collect();
        let f = feasible::fea::element_fields(&m, &scale, &u);
        for (i, s) in scale.iter().enumerate() {
            let (a, b) = (f.strain_energy_density[i], s * sed);
            assert!(
                (a - b).abs() <= 1e-9 * b.abs(),
                "{dims:?} element {i}: energy density {a}, analytic {b}"
            );
            let (a, b) = (f.von_mises[i], s * vm);
            assert!(
                (a - b).abs() <= 1e-9 * b.abs(),
                "{dims:?} element {i}: von Mises {a}, analytic {b}"
            );
        }
    }
}

#[test]
fn a_design_on_a_grid_with_another_origin_or_spacing_is_refused() {
    let m = block_model([4, 2, 2], Material::default());
    let grid = m.grid;
    let same = Occupancy::filled(grid, true);
    assert!(m.element_scales(Some(&same)).is_ok());
    for (what, spec) in [
        (
            "origin",
            GridSpec {
                origin: grid.origin + DVec3::new(0.25, 0.0, 0.0),
                ..grid
            },
        ),
        (
            "spacing",
            GridSpec {
                spacing: 2.0 * grid.spacing,
                ..grid
            },
        ),
    ] {
        let err = m
            .element_scales(Some(&Occupancy::filled(spec, true)))
            .expect_err(what)
            .to_string();
        assert!(err.contains(what), "{what}: {err}");
    }
}

fn write_vti(
    dir: &tempfile::TempDir,
    extent: &str,
    origin: &str,
    spacing: &str,
) -> std::path::PathBuf {
    let p = dir.path().join("d.vti");
    let cells = vec!["1"; 4 * 2 * 2].join(" ");
    std::fs::write(
        &p,
        format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\">\n  <ImageData WholeExtent=\"{extent}\" Origin=\"{origin}\" Spacing=\"{spacing}\">\n    <Piece Extent=\"{extent}\">\n      <CellData>\n        <DataArray type=\"Float64\" Name=\"design\" format=\"ascii\">{cells}</DataArray>\n      </CellData>\n    </Piece>\n  </ImageData>\n</VTKFile>\n"
        ),
    )
    .unwrap();
    p
}

#[test]
fn a_vti_design_with_a_reversed_extent_or_another_lattice_is_an_error_not_a_panic() {
    let grid = GridSpec::new(DVec3::new(0.3, -0.2, 0.1), 0.5, [4, 2, 2]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let read = |p: &std::path::Path| feasible::fea::vtk::read_design_vti(p, &grid);
    let good = write_vti(&dir, "0 4 0 2 0 2", "0.3 -0.2 0.1", "0.5 0.5 0.5");
    assert_eq!(read(&good).unwrap().count(), 16);
    // A 2D grid: one layer, zero z extent; the plane's z is not compared.
    let flat = GridSpec::new(DVec3::new(0.3, -0.2, 0.1), 0.5, [4, 4, 1]).unwrap();
    let p = write_vti(&dir, "0 4 0 4 0 0", "0.3 -0.2 0", "0.5 0.5 0.5");
    assert_eq!(
        feasible::fea::vtk::read_design_vti(&p, &flat)
            .unwrap()
            .count(),
        16
    );
    for (extent, origin, spacing, needle) in [
        ("4 0 0 2 0 2", "0.3 -0.2 0.1", "0.5 0.5 0.5", "WholeExtent"),
        ("0 4 0 2 0 2", "0 0 0", "0.5 0.5 0.5", "Origin"),
        ("0 4 0 2 0 2", "0.3 -0.2 0.1", "1 1 1", "Spacing"),
    ] {
        let p = write_vti(&dir, extent, origin, spacing);
        let r = std::panic::catch_unwind(|| read(&p));
        let err = r
            .unwrap_or_else(|_| panic!("{extent} / {origin} / {spacing}: panicked"))
            .expect_err(needle)
            .to_string();
        assert!(
            err.contains(needle) && err.contains("d.vti"),
            "{needle}: {err}"
        );
    }
}

/// Whether the arc meets the closed triangle, by brute force: 20 000 samples of the arc, each
/// sign change of the distance to the triangle's plane refined by bisection and its crossing
/// tested against the triangle. `None` when the answer is within rounding of either (a crossing
/// within 1e-7 of an edge, or the arc within 1e-4 of the plane over the triangle without a
/// crossing found).
fn arc_meets_triangle_by_sampling(arc: &Arc, t: &[DVec3; 3]) -> Option<bool> {
    let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
    let f = |phi: f64| n.dot(arc.at(phi) - t[0]);
    // Signed distance of the plane point p to the triangle's edges (≥ 0 inside), relative.
    let inside = |p: DVec3| {
        (0..3)
            .map(|k| {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let e = b - a;
                n.cross(e).normalize().dot(p - a)
            })
            .fold(f64::INFINITY, f64::min)
    };
    let steps = 20_000;
    let mut ambiguous = false;
    let mut prev = (0.0, f(0.0));
    for s in 1..=steps {
        let phi = arc.sweep * s as f64 / steps as f64;
        let cur = (phi, f(phi));
        if prev.1 == 0.0 || prev.1.signum() != cur.1.signum() {
            let (mut lo, mut hi) = (prev.0, cur.0);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if f(mid).signum() == f(lo).signum() && f(lo) != 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let m = inside(arc.at(0.5 * (lo + hi)));
            if m > 1e-7 {
                return Some(true);
            }
            ambiguous |= m > -1e-7;
        } else if cur.1.abs() < 1e-4 {
            let p = arc.at(cur.0) - n * cur.1;
            ambiguous |= inside(p) > -1e-4;
        }
        prev = cur;
    }
    if ambiguous { None } else { Some(false) }
}

#[test]
fn arc_meets_triangle_agrees_with_brute_force_sampling_of_the_arc() {
    let mut rng = Rng(99);
    let (mut hits, mut misses, mut undecided) = (0, 0, 0);
    for _ in 0..600 {
        let axis =
            (rng.point_in(DVec3::splat(-1.0), DVec3::splat(1.0)) + DVec3::Z * 0.1).normalize();
        let pivot = rng.point_in(DVec3::splat(-1.0), DVec3::splat(1.0));
        let start = rng.point_in(DVec3::splat(-2.0), DVec3::splat(2.0));
        let delta = (rng.next_f64() - 0.3) * 5.0;
        let Some(arc) = Arc::new(start, axis, pivot, delta) else {
            continue;
        };
        // A triangle in a plane through a point of the arc (or of its full circle): the point
        // inside it with positive barycentric weights, or outside (one weight negative).
        let p = arc.at(rng.next_f64() * std::f64::consts::TAU.min(1.5 * arc.sweep));
        let v = [
            rng.point_in(DVec3::splat(-1.0), DVec3::splat(1.0)),
            rng.point_in(DVec3::splat(-1.0), DVec3::splat(1.0)),
            rng.point_in(DVec3::splat(-1.0), DVec3::splat(1.0)),
        ];
        let mut w = [rng.next_f64(), rng.next_f64(), rng.next_f64()];
        if rng.next_f64() < 0.4 {
            w[0] = -w[0];
        }
        let sum = w[0] + w[1] + w[2];
        let q = (v[0] * w[0] + v[1] * w[1] + v[2] * w[2]) / sum;
        let t = [v[0] + p - q, v[1] + p - q, v[2] + p - q];
        if (t[1] - t[0]).cross(t[2] - t[0]).length() < 1e-3 || sum.abs() < 0.1 {
            continue;
        }
        let got = arc.meets_triangle(&t);
        match arc_meets_triangle_by_sampling(&arc, &t) {
            Some(want) => {
                assert_eq!(got, want, "arc {arc:?}, triangle {t:?}");
                if want { hits += 1 } else { misses += 1 }
            }
            None => undecided += 1,
        }
    }
    eprintln!("arc-triangle: {hits} hits, {misses} misses, {undecided} within rounding");
    assert!(hits > 100 && misses > 100, "{hits} hits, {misses} misses");
    assert!(undecided < 20);
}

#[test]
fn every_forward_check_fails_on_a_design_that_violates_its_constraint() {
    // The whole domain as the design violates each constraint below; each kind's check must say
    // so (ok = false, failures > 0), and the containment check says it sampled 720 poses.
    let env = cuboid_mesh(&cuboid(DVec3::ZERO, DVec3::new(4.0, 3.0, 2.0)));
    let region = cuboid_mesh(&cuboid(DVec3::splat(1.0), DVec3::new(3.0, 2.0, 1.5)));
    let head = cuboid_mesh(&cuboid(
        DVec3::new(-0.3, -0.3, 3.0),
        DVec3::new(0.6, 0.3, 4.0),
    ));
    let clamp = cuboid_mesh(&cuboid(
        DVec3::new(1.5, 1.0, 0.0),
        DVec3::new(2.5, 2.0, 3.5),
    ));
    let motion = Motion::rotation_deg(DVec3::Z, DVec3::new(2.0, 1.5, 0.0), 0.0, 30.0).unwrap();
    let cs: Vec<Box<dyn PointwiseConstraint>> = vec![
        Box::new(
            ContainmentUnderMotion::new("swing", &env, motion, TrajectoryTest::Exact).unwrap(),
        ),
        Box::new(KeepRegion::new("in", &region, Side::In).unwrap()),
        Box::new(KeepRegion::new("out", &region, Side::Out).unwrap()),
        Box::new(
            MinkowskiContainment::new(
                "body",
                &env,
                Body::Mesh(cuboid_mesh(&cuboid(DVec3::splat(-0.2), DVec3::splat(0.3)))),
            )
            .unwrap(),
        ),
        Box::new(FixtureAccessibility::new("clamp", &head, &[clamp], &[0.0, 45.0]).unwrap()),
    ];
    let domain = Domain::Box {
        min: DVec3::ZERO,
        max: DVec3::new(4.0, 3.0, 2.0),
    };
    let spec = domain.grid(0.25).unwrap();
    let design = domain.cells(spec, Mode::Center);
    for mode in [Mode::Center, Mode::Inner] {
        for c in &cs {
            let chk = c
                .check(&design, mode)
                .expect("every kind has a forward check");
            assert!(
                !chk.ok && chk.failures > 0 && chk.first_failure.is_some(),
                "{} ({mode:?}): {chk:?}",
                c.kind()
            );
            if c.kind() == "containment_under_motion" {
                assert!(!chk.exact && chk.poses == Some(720), "{chk:?}");
            } else {
                assert!(chk.exact && chk.poses.is_none(), "{chk:?}");
            }
            // The maximal element of the constraint passes its check.
            let ok = c.classify(&spec, mode, &design.cells).unwrap();
            let max = Occupancy { spec, cells: ok };
            let chk = c.check(&max, mode).unwrap();
            assert!(
                chk.ok,
                "{} ({mode:?}) fails on its own maximal element: {chk:?}",
                c.kind()
            );
        }
    }
}

#[test]
fn a_maximal_element_that_touches_the_envelope_passes_its_own_check() {
    // Issue 13's example at a coarser voxel: E = [0, 4]² × [0, 2], the unit cube about the
    // origin; the exact set [0.5, 3.5]² × [0.5, 1.5] is aligned with the cells, so inner cells
    // put the moved body on ∂E. Touching is inside (closed sets): only a point outside by more
    // than rounding fails a check.
    let e = cuboid_mesh(&cuboid(DVec3::ZERO, DVec3::new(4.0, 4.0, 2.0)));
    let cube = cuboid_mesh(&cuboid(DVec3::splat(-0.5), DVec3::splat(0.5)));
    let shift = Motion::translation(vec![DVec3::ZERO, DVec3::new(1.0, 0.0, 0.0)]).unwrap();
    let cs: Vec<Box<dyn PointwiseConstraint>> = vec![
        Box::new(MinkowskiContainment::new("cube", &e, Body::Mesh(cube)).unwrap()),
        Box::new(KeepRegion::new("in", &e, Side::In).unwrap()),
        Box::new(ContainmentUnderMotion::new("shift", &e, shift, TrajectoryTest::Exact).unwrap()),
    ];
    let domain = Domain::Box {
        min: DVec3::splat(-1.0),
        max: DVec3::new(5.0, 5.0, 3.0),
    };
    let spec = domain.grid(0.25).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    for mode in [Mode::Center, Mode::Inner] {
        for c in &cs {
            let cells = c.classify(&spec, mode, &cells.cells).unwrap();
            let max = Occupancy { spec, cells };
            assert!(max.count() > 0);
            let chk = c.check(&max, mode).unwrap();
            assert!(chk.ok, "{} ({mode:?}): {chk:?}", c.kind());
        }
    }
    let cube = cuboid_mesh(&cuboid(DVec3::splat(-0.5), DVec3::splat(0.5)));
    let m = MinkowskiContainment::new("cube", &e, Body::Mesh(cube)).unwrap();
    let v = Occupancy {
        spec,
        cells: m.classify(&spec, Mode::Inner, &cells.cells).unwrap(),
    }
    .volume();
    assert!(
        (v - 9.0).abs() < 1e-9,
        "inner keeps the exact 3 × 3 × 1, got {v}"
    );
}

//! Solver validation: MG-PCG against the direct reference, patch tests, MBB beam, robustness.

use feasible::fea::{
    Face, Load, LoadKind, Material, Method, Model, Region, Solver, SolverOptions, Support,
    solve_with,
};
use feasible::geom::GridSpec;
use glam::DVec3;

fn opts(method: Method, tol: f64) -> SolverOptions {
    SolverOptions {
        method,
        tolerance: tol,
        ..SolverOptions::default()
    }
}

fn cantilever(dims: [usize; 3]) -> Model {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).unwrap();
    let support = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("x-").unwrap()),
        fix: [true; 3],
    };
    let f = if dims[2] == 1 {
        DVec3::new(0.0, -1.0, 0.0)
    } else {
        DVec3::new(0.0, 0.0, -1.0)
    };
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Face(Face::parse("x+").unwrap()),
        kind: LoadKind::Force(f),
    };
    Model::new(
        grid,
        Material::default(),
        &[support],
        &[load],
        SolverOptions::default(),
    )
    .unwrap()
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt();
    let den: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    num / den
}

#[test]
fn multigrid_matches_direct_2d_and_3d() {
    for dims in [[40, 12, 1], [33, 10, 1], [16, 6, 6], [13, 7, 5]] {
        let m = cantilever(dims);
        let s = m.element_scales(None).unwrap();
        let d = solve_with(&m, &s, None, &opts(Method::Direct, 1e-12)).unwrap();
        let mut o = opts(Method::Multigrid, 1e-12);
        o.multigrid.max_coarse_dofs = 200;
        let g = solve_with(&m, &s, None, &o).unwrap();
        let e = rel(
            g.cases[0].displacement.to_box(),
            d.cases[0].displacement.to_box(),
        );
        eprintln!(
            "{dims:?}: levels {} iterations {} rel {e:e} compliance {}",
            g.levels, g.cases[0].iterations, d.cases[0].compliance
        );
        assert!(e < 1e-8, "{dims:?}: {e}");
        assert!(g.levels > 1);
    }
}

#[test]
fn an_interior_support_on_an_odd_grid_does_not_break_the_coarse_level() {
    // Five layers coarsen to three: the last coarse node lies beyond the grid. With the pin
    // fixing fine layers 1..4, two coarse nodes of a column then reach the same free fine
    // nodes (layer 5) only, and the Galerkin operator is singular there: the coarse solve must
    // cope without losing the hierarchy, since the fine problem is well posed.
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [16, 10, 5]).unwrap();
    let pin = support(
        "pin",
        Region::Box {
            min: DVec3::new(2.5, 2.5, 1.0),
            max: DVec3::new(5.5, 5.5, 4.0),
        },
        [true; 3],
    );
    let push = load(
        "push",
        "default",
        Region::Face(Face::parse("x+").unwrap()),
        LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
    );
    let m = Model::new(
        grid,
        Material::default(),
        &[pin],
        &[push],
        SolverOptions::default(),
    )
    .unwrap();
    let s = m.element_scales(None).unwrap();
    let d = solve_with(&m, &s, None, &opts(Method::Direct, 1e-12)).unwrap();
    let mut o = opts(Method::Multigrid, 1e-12);
    o.multigrid.max_coarse_dofs = 2000;
    let g = solve_with(&m, &s, None, &o).unwrap();
    assert_eq!(g.levels, 2, "the coarse level was dropped");
    assert!(g.cases[0].iterations < 40, "{}", g.cases[0].iterations);
    let e = rel(
        g.cases[0].displacement.to_box(),
        d.cases[0].displacement.to_box(),
    );
    assert!(e < 1e-8, "{e}");
}

fn support(name: &str, region: Region, fix: [bool; 3]) -> Support {
    Support {
        name: name.into(),
        region,
        fix,
    }
}

fn load(name: &str, case: &str, region: Region, kind: LoadKind) -> Load {
    Load {
        name: name.into(),
        case: case.into(),
        region,
        kind,
    }
}

fn face(s: &str) -> Region {
    Region::Face(Face::parse(s).unwrap())
}

/// A design with holes, 50% void: circular holes (cylinders along y in 3D) of diameter 0.8 p on a
/// square lattice of period p = height / 2, in the x–y (2D) or x–z (3D) plane; the geometry is fixed
/// in physical units, so refining the grid resolves the same design.
fn holes_design(model: &Model) -> Vec<f64> {
    let g = &model.grid;
    let planar = g.is_planar();
    let height = if planar { g.dims[1] } else { g.dims[2] } as f64 * g.spacing;
    let p = height / 2.0;
    (0..model.lattice.num_elems())
        .map(|e| {
            let c = g.center_of(e) - g.origin;
            let (x, y) = if planar { (c.x, c.y) } else { (c.x, c.z) };
            let dx = x - p * ((x / p).floor() + 0.5);
            let dy = y - p * ((y / p).floor() + 0.5);
            if (dx * dx + dy * dy).sqrt() < 0.4 * p {
                model.material.void_scale
            } else {
                1.0
            }
        })
        .collect()
}

/// The fast 3D path (element-parallel fine kernel, compact single-precision coarse stencils on
/// the levels between the fine and the coarsest ones, uniform-block coarse assembly) solves a
/// design with voids to the direct solution within what the solver tolerance allows.
#[test]
fn the_fast_multigrid_path_matches_direct_on_a_design_with_voids() {
    let m = cantilever([32, 16, 16]);
    let s = holes_design(&m);
    let d = solve_with(&m, &s, None, &opts(Method::Direct, 1e-12)).unwrap();
    for tol in [1e-6, 1e-10] {
        let mut o = opts(Method::Multigrid, tol);
        o.multigrid.max_coarse_dofs = 200;
        let g = solve_with(&m, &s, None, &o).unwrap();
        let e = rel(
            g.cases[0].displacement.to_box(),
            d.cases[0].displacement.to_box(),
        );
        let ce = (g.compliance() / d.compliance() - 1.0).abs();
        eprintln!(
            "tol {tol:e}: levels {} iterations {} rel {e:e} compliance {ce:e}",
            g.levels, g.cases[0].iterations
        );
        assert!(g.levels >= 4, "{} levels", g.levels);
        assert!(
            g.cases[0].relative_residual <= tol,
            "{}",
            g.cases[0].relative_residual
        );
        assert!(e < tol, "tol {tol:e}: displacement {e}");
        assert!(ce < tol, "tol {tol:e}: compliance {ce}");
    }
}

/// Patch test: uniaxial tension by a pressure on the + faces, rollers on the − faces. The exact
/// solution is linear, so every nodal displacement must be exact (2D plane stress and strain, 3D).
#[test]
fn patch_test_uniform_tension_is_exact() {
    for (dims, plane) in [
        ([7, 5, 1], feasible::fea::Plane::Stress),
        ([7, 5, 1], feasible::fea::Plane::Strain),
        ([5, 4, 3], feasible::fea::Plane::Stress),
    ] {
        let h = 0.5;
        let grid = GridSpec::new(DVec3::new(1.0, -2.0, 0.5), h, dims).unwrap();
        let dim = if dims[2] == 1 { 2 } else { 3 };
        let mat = Material {
            youngs_modulus: 200.0,
            poisson_ratio: 0.3,
            plane,
            thickness: 2.0,
            ..Material::default()
        };
        let sup: Vec<Support> = ["x-", "y-", "z-"][..dim]
            .iter()
            .enumerate()
            .map(|(a, f)| {
                let mut fix = [false; 3];
                fix[a] = true;
                support(f, face(f), fix)
            })
            .collect();
        let p = 3.0; // tension along x: a negative pressure on x+
        let loads = [load("pull", "default", face("x+"), LoadKind::Pressure(-p))];
        let m = Model::new(grid, mat, &sup, &loads, SolverOptions::default()).unwrap();
        let s = m.element_scales(None).unwrap();
        for method in [Method::Direct, Method::Multigrid] {
            let mut o = opts(method, 1e-13);
            o.multigrid.max_coarse_dofs = 50;
            let sol = solve_with(&m, &s, None, &o).unwrap();
            let u = sol.cases[0].displacement.to_box();
            let (e, nu) = (mat.youngs_modulus, mat.poisson_ratio);
            // Strains of the exact solution.
            let (exx, elat) = if dim == 2 && plane == feasible::fea::Plane::Strain {
                ((1.0 - nu * nu) * p / e, -nu * (1.0 + nu) * p / e)
            } else {
                (p / e, -nu * p / e)
            };
            let mut worst: f64 = 0.0;
            for n in 0..m.lattice.num_nodes() {
                let x = m.node_position(n) - grid.origin;
                let exact = [exx * x.x, elat * x.y, elat * x.z];
                for a in 0..dim {
                    worst = worst.max((u[dim * n + a] - exact[a]).abs());
                }
            }
            let scale = exx * grid.spacing * dims[0] as f64;
            assert!(
                worst < 1e-9 * scale,
                "{dims:?} {plane:?} {method:?}: error {worst:e}"
            );
        }
    }
}

/// Patch test on the operator: any linear displacement field gives zero nodal force at interior
/// nodes (constant stress is in equilibrium) and the exact constant strain in every element.
#[test]
fn patch_test_linear_field_is_in_equilibrium() {
    for dims in [[6, 5, 1], [4, 5, 3]] {
        let dim = if dims[2] == 1 { 2 } else { 3 };
        let grid = GridSpec::new(DVec3::ZERO, 0.25, dims).unwrap();
        let m = Model::new(
            grid,
            Material::default(),
            &[support("all", face("x-"), [true; 3])],
            &[],
            SolverOptions::default(),
        )
        .unwrap();
        let a = [[0.3, -0.2, 0.1], [0.05, 0.4, -0.3], [0.2, 0.1, -0.15]];
        let mut u = vec![0.0; m.num_dofs()];
        for n in 0..m.lattice.num_nodes() {
            let x = m.node_position(n);
            for r in 0..dim {
                u[dim * n + r] = (0..dim).map(|c| a[r][c] * x[c]).sum::<f64>() + 0.01 * r as f64;
            }
        }
        let op = feasible::fea::operator::FineOperator {
            lat: m.lattice,
            ke: &m.element.stiffness,
            scale: &vec![1.0; m.lattice.num_elems()],
            fixed: &[],
        };
        let mut ku = vec![0.0; u.len()];
        op.apply_free(&u, &mut ku);
        let nodes = m.lattice.nodes_per_axis();
        for n in 0..m.lattice.num_nodes() {
            let c = m.lattice.node_coords(n);
            let interior = (0..dim).all(|ax| c[ax] > 0 && c[ax] + 1 < nodes[ax]);
            if interior {
                for r in 0..dim {
                    assert!(
                        ku[dim * n + r].abs() < 1e-12,
                        "{dims:?} node {c:?}: {}",
                        ku[dim * n + r]
                    );
                }
            }
        }
        // Element strain equals sym(A) in Voigt order.
        let sym = |i: usize, j: usize| a[i][j] + a[j][i];
        let want: Vec<f64> = if dim == 2 {
            vec![a[0][0], a[1][1], sym(0, 1)]
        } else {
            vec![a[0][0], a[1][1], a[2][2], sym(1, 2), sym(0, 2), sym(0, 1)]
        };
        let en = m.lattice.elem_nodes(1, 1, 0);
        let ue: Vec<f64> = (0..dim << dim)
            .map(|l| u[dim * en[l / dim] + l % dim])
            .collect();
        let eps = m.element.strain(&ue);
        for (g, w) in eps.iter().zip(&want) {
            assert!(
                (g - w).abs() < 1e-12,
                "{dims:?}: strain {eps:?} vs {want:?}"
            );
        }
    }
}

/// top88's MBB half-beam, 60 × 20, full solid: multigrid compliance equals the direct solve to 1e-10.
#[test]
fn mbb_full_solid_compliance_matches_direct() {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [60, 20, 1]).unwrap();
    let sup = [
        support("symmetry", face("x-"), [true, false, false]),
        support(
            "roller",
            Region::Point(DVec3::new(60.0, 0.0, 0.0)),
            [false, true, false],
        ),
    ];
    let loads = [load(
        "F",
        "default",
        Region::Point(DVec3::new(0.0, 20.0, 0.0)),
        LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
    )];
    let m = Model::new(
        grid,
        Material::default(),
        &sup,
        &loads,
        SolverOptions::default(),
    )
    .unwrap();
    let s = m.element_scales(None).unwrap();
    let d = solve_with(&m, &s, None, &opts(Method::Direct, 1e-14)).unwrap();
    let mut o = opts(Method::Multigrid, 1e-13);
    o.multigrid.max_coarse_dofs = 100;
    let g = solve_with(&m, &s, None, &o).unwrap();
    assert!(g.levels >= 3);
    let (cd, cg) = (d.compliance(), g.compliance());
    eprintln!(
        "MBB 60x20 full solid: compliance direct {cd:.12} multigrid {cg:.12} ({} iterations)",
        g.iterations()
    );
    assert!(((cd - cg) / cd).abs() < 1e-10, "{cd} vs {cg}");
    // Reactions balance the load.
    let r = feasible::fea::reactions(&m, &s, 0, g.cases[0].displacement.to_box());
    let tot = feasible::fea::post::total(&m, &r, None);
    assert!((tot.y - 1.0).abs() < 1e-9 && tot.x.abs() < 1e-9, "{tot}");
}

/// Iteration counts stay flat as the grid is refined, solid and 50% void (small version of the bench).
#[test]
fn multigrid_iterations_do_not_grow_with_resolution() {
    for void in [false, true] {
        let mut counts = Vec::new();
        for n in [32, 64, 128] {
            let m = cantilever([n, n / 2, 1]);
            let s = if void {
                holes_design(&m)
            } else {
                m.element_scales(None).unwrap()
            };
            let mut o = opts(Method::Multigrid, 1e-8);
            o.multigrid.max_coarse_dofs = 300;
            let sol = solve_with(&m, &s, None, &o).unwrap();
            counts.push(sol.iterations());
        }
        eprintln!("2D cantilever void={void}: iterations {counts:?}");
        assert!(
            counts[2] as f64 <= 1.3 * counts[0] as f64 + 1.0,
            "void={void}: {counts:?}"
        );
    }
    let mut counts = Vec::new();
    for n in [8, 16, 32] {
        let m = cantilever([2 * n, n, n]);
        let mut o = opts(Method::Multigrid, 1e-8);
        o.multigrid.max_coarse_dofs = 300;
        counts.push(
            solve_with(&m, &m.element_scales(None).unwrap(), None, &o)
                .unwrap()
                .iterations(),
        );
    }
    eprintln!("3D cantilever: iterations {counts:?}");
    assert!(
        counts[2] as f64 <= 1.3 * counts[0] as f64 + 1.0,
        "{counts:?}"
    );
}

/// A warm start from a nearby design's solution needs fewer iterations and gives the same answer.
#[test]
fn warm_start_saves_iterations() {
    let m = cantilever([64, 16, 1]);
    let s1 = holes_design(&m);
    // The next design of an exploration step: a few solid elements removed.
    let mut s2 = s1.clone();
    let mut removed = 0;
    for (e, v) in s2.iter_mut().enumerate() {
        if *v == 1.0 && e % 37 == 5 && removed < 12 {
            *v = m.material.void_scale;
            removed += 1;
        }
    }
    let mut o = opts(Method::Multigrid, 1e-6);
    o.multigrid.max_coarse_dofs = 100;
    let a = solve_with(&m, &s1, None, &o).unwrap();
    let cold = solve_with(&m, &s2, None, &o).unwrap();
    let warm = solve_with(&m, &s2, Some(&a), &o).unwrap();
    eprintln!(
        "cold {} warm {} iterations",
        cold.iterations(),
        warm.iterations()
    );
    assert!(
        warm.iterations() < cold.iterations(),
        "cold {} warm {}",
        cold.iterations(),
        warm.iterations()
    );
    assert!(((warm.compliance() - cold.compliance()) / cold.compliance()).abs() < 1e-5);
}

/// Several load cases in one model; each balances its reactions.
#[test]
fn load_cases_and_reactions_balance() {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [12, 4, 4]).unwrap();
    let loads = [
        load(
            "down",
            "bend",
            face("x+"),
            LoadKind::Force(DVec3::new(0.0, 0.0, -2.0)),
        ),
        load(
            "pull",
            "axial",
            Region::Box {
                min: DVec3::new(12.0, 0.0, 0.0),
                max: DVec3::new(12.0, 4.0, 4.0),
            },
            LoadKind::Force(DVec3::new(5.0, 0.0, 0.0)),
        ),
        load(
            "weight",
            "bend",
            face("x+"),
            LoadKind::Gravity(DVec3::new(0.0, 0.0, -9.81)),
        ),
    ];
    let mat = Material {
        density: 0.01,
        ..Material::default()
    };
    let m = Model::new(
        grid,
        mat,
        &[support("wall", face("x-"), [true; 3])],
        &loads,
        SolverOptions::default(),
    )
    .unwrap();
    assert_eq!(m.cases.len(), 2);
    let s = m.element_scales(None).unwrap();
    let sol = solve_with(&m, &s, None, &opts(Method::Multigrid, 1e-11)).unwrap();
    for (c, cs) in sol.cases.iter().enumerate() {
        let r = feasible::fea::post::total(
            &m,
            &feasible::fea::reactions(&m, &s, c, cs.displacement.to_box()),
            None,
        );
        let f = feasible::fea::post::total(&m, &m.force(c, &s), None);
        assert!(
            (r + f).length() < 1e-8 * f.length(),
            "case {}: {r} vs {f}",
            cs.name
        );
    }
    // Gravity: 12*4*4 cells * 0.01 * 9.81 = 18.8352 extra downward.
    let f = feasible::fea::post::total(&m, &m.force(0, &s), None);
    assert!((f.z + 2.0 + 18.8352).abs() < 1e-9, "{f}");
}

/// Bad input gives clear errors or warnings, never NaN.
#[test]
fn robustness_errors_and_warnings() {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [10, 4, 1]).unwrap();
    let tip = || {
        load(
            "tip",
            "default",
            face("x+"),
            LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
        )
    };
    let mk = |sup: &[Support], loads: &[Load]| {
        Model::new(
            grid,
            Material::default(),
            sup,
            loads,
            SolverOptions::default(),
        )
    };
    // No supports.
    let e = mk(&[], &[tip()]).err().unwrap().to_string();
    assert!(e.contains("mechanism"), "{e}");
    // Only x fixed on one face: y translation is free.
    let e = mk(
        &[support("wall", face("x-"), [true, false, false])],
        &[tip()],
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("translation along y"), "{e}");
    // A single pinned node: rotation is free.
    let e = mk(
        &[support("pin", Region::Point(DVec3::ZERO), [true; 3])],
        &[tip()],
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("rotation"), "{e}");
    // A region that selects nothing.
    let empty = Region::Box {
        min: DVec3::new(0.2, 0.2, 0.0),
        max: DVec3::new(0.4, 0.4, 0.0),
    };
    let e = mk(&[support("tiny", empty, [true; 3])], &[tip()])
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("tiny") && e.contains("selects no grid node"),
        "{e}"
    );
    // NaN force and NaN material.
    let bad = load(
        "nanload",
        "default",
        face("x+"),
        LoadKind::Force(DVec3::new(f64::NAN, 0.0, 0.0)),
    );
    let e = mk(&[support("wall", face("x-"), [true; 3])], &[bad])
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("nanload"), "{e}");
    let mat = Material {
        poisson_ratio: f64::NAN,
        ..Material::default()
    };
    let e = Model::new(
        grid,
        mat,
        &[support("wall", face("x-"), [true; 3])],
        &[tip()],
        SolverOptions::default(),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("poisson_ratio"), "{e}");

    let m = mk(&[support("wall", face("x-"), [true; 3])], &[tip()]).unwrap();
    // NaN and zero element scales name the element.
    let mut s = vec![1.0; 40];
    s[13] = f64::NAN;
    let e = feasible::fea::solve(&m, &s, None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("element 13"), "{e}");
    s[13] = 0.0;
    assert!(feasible::fea::solve(&m, &s, None).is_err());
    // Load on void and a floating island: warnings, finite output.
    let mut s = vec![1.0; 40];
    for j in 0..4 {
        s[m.lattice.elem(9, j, 0)] = 1e-6; // last column void: the tip load sits on void
        s[m.lattice.elem(5, j, 0)] = 1e-6; // cut: columns 6..8 float
    }
    for method in [Method::Direct, Method::Multigrid] {
        let sol = solve_with(&m, &s, None, &opts(method, 1e-10)).unwrap();
        assert!(
            sol.warnings
                .iter()
                .any(|w| w.contains("load 'tip'") && w.contains("void")),
            "{:?}",
            sol.warnings
        );
        assert!(
            sol.warnings
                .iter()
                .any(|w| w.contains("island") && w.contains("not connected")),
            "{:?}",
            sol.warnings
        );
        assert!(
            sol.cases[0]
                .displacement
                .to_box()
                .iter()
                .all(|v| v.is_finite())
        );
    }
}

#[test]
fn a_case_max_displacement_is_over_the_nodes_of_solid_elements_only() {
    // A 2D cantilever 40 × 12 whose top half beyond x = 20 is void: the void nodes swing with
    // the tip and move further than the part does.
    let m = cantilever([40, 12, 1]);
    let mut s = m.element_scales(None).unwrap();
    for j in 6..12 {
        for i in 20..40 {
            s[i + 40 * j] = 1e-6;
        }
    }
    let sol = solve_with(&m, &s, None, &opts(Method::Direct, 1e-10)).unwrap();
    let c = &sol.cases[0];
    let solid = feasible::fea::post::max_solid_displacement(&m, &s, c.displacement.to_box());
    let all = c
        .displacement
        .to_box()
        .chunks(2)
        .map(|v| (v[0] * v[0] + v[1] * v[1]).sqrt())
        .fold(0.0, f64::max);
    assert!(
        all > solid * 1.01,
        "void nodes move more: all {all}, solid {solid}"
    );
    assert_eq!(c.max_displacement, solid);
}

/// A solver kept across designs (hierarchy refreshed in place: element products, coarse matrix
/// pattern and factorisation, work vectors reused) gives the displacement of a fresh solve, for
/// multigrid with several levels and for the direct method, in 2D and 3D.
#[test]
fn a_reused_hierarchy_solves_like_a_fresh_one() {
    for dims in [[48, 16, 1], [12, 6, 6]] {
        let m = cantilever(dims);
        let void = m.material.void_scale;
        // Scattered void elements (the structure stays connected), then a different scatter.
        let design = |k: usize| -> Vec<f64> {
            (0..m.lattice.num_elems())
                .map(|e| if (e * k) % 13 < 3 { void } else { 1.0 })
                .collect()
        };
        let (first, second) = (design(5), design(7));
        for method in [Method::Multigrid, Method::Direct] {
            let mut o = opts(method, 1e-10);
            o.multigrid.max_coarse_dofs = 150;
            let mut solver = Solver::new(&m);
            let a = solver.solve(&first, None, &o).unwrap();
            let reused = solver.solve(&second, Some(&a), &o).unwrap();
            let fresh = solve_with(&m, &second, Some(&a), &o).unwrap();
            if method == Method::Multigrid {
                assert!(reused.levels >= 3, "{dims:?}: {} levels", reused.levels);
                assert_eq!(solver.builds(), 1);
                assert_eq!(reused.iterations(), fresh.iterations(), "{dims:?}");
            }
            let e = rel(
                reused.cases[0].displacement.to_box(),
                fresh.cases[0].displacement.to_box(),
            );
            assert!(e < 1e-12, "{dims:?} {method:?}: reused vs fresh {e:e}");
            // And back to the first design: the same as its own fresh solve.
            let again = solver.solve(&first, None, &o).unwrap();
            let e = rel(
                again.cases[0].displacement.to_box(),
                a.cases[0].displacement.to_box(),
            );
            assert!(e < 1e-12, "{dims:?} {method:?}: first design again {e:e}");
        }
    }
}

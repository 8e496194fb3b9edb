//! The sparse active grid solves the same system as the dense box, on the active cells only.

use feasible::fea::active::{ActiveSystem, BrickSet};
use feasible::fea::{
    Layout, Load, LoadKind, Material, Method, Model, Region, SolverOptions, Support, solve_with,
};
use feasible::geom::GridSpec;
use feasible::problem::Problem;
use glam::DVec3;
use std::path::Path;

fn layout(o: SolverOptions, layout: Layout) -> SolverOptions {
    SolverOptions {
        layout,
        method: Method::Multigrid,
        tolerance: 1e-12,
        ..o
    }
}

/// Largest displacement difference on the model's nodes over the largest displacement.
fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let m = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / m
}

/// Solve `model` with both layouts; returns (dense, sparse) compliance, iterations and the
/// relative displacement difference.
fn both(model: &Model, scale: &[f64]) -> (f64, f64, usize, usize, f64) {
    let d = solve_with(model, scale, None, &layout(model.options, Layout::Dense)).unwrap();
    let s = solve_with(model, scale, None, &layout(model.options, Layout::Sparse)).unwrap();
    let diff = max_rel_diff(
        d.cases[0].displacement.to_box(),
        s.cases[0].displacement.to_box(),
    );
    (
        d.compliance(),
        s.compliance(),
        d.iterations(),
        s.iterations(),
        diff,
    )
}

/// A 2D L-shape (three quarters of a 64×64 box) and a 3D L-shaped bracket: the sparse and the
/// dense layouts give the same compliance to 1e-9 and the same displacements to 1e-8 of the
/// largest (both solved to 1e-12), the sparse solve taking at most 10% more iterations (the
/// same V-cycle; the dense one keeps some levels in single precision). A third of the design
/// at void stiffness, in 4-cell blocks, changes nothing. The box without an active set (its
/// outside at the void stiffness 1e-6 instead of absent) differs by the void's stiffness: below
/// 1e-4 (1.2e-9 in 2D, 1.2e-5 in 3D), and over 100× the layouts' difference, so the comparison
/// sees that change of model. The sparse coarse matrices stored in f64 instead of f32 give the
/// same compliance and displacements, the f32 ones taking at most 10% more iterations.
#[test]
fn sparse_and_dense_layouts_agree_on_an_l_shape_in_2d_and_3d() {
    for dims in [[64usize, 64, 1], [24, 24, 12]] {
        let dim = if dims[2] == 1 { 2 } else { 3 };
        let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).unwrap();
        let ne = dims[0] * dims[1] * dims[2];
        let active: Vec<bool> = (0..ne)
            .map(|e| {
                let (i, j) = (e % dims[0], (e / dims[0]) % dims[1]);
                i < dims[0] / 2 || j < dims[1] / 2
            })
            .collect();
        let support = Support {
            name: "wall".into(),
            region: Region::Face(feasible::fea::Face::parse("y-").unwrap()),
            fix: [true; 3],
        };
        let load = Load {
            name: "tip".into(),
            case: "default".into(),
            region: Region::Box {
                min: DVec3::new(0.0, dims[1] as f64 - 1.5, -1.0),
                max: DVec3::new(2.0, dims[1] as f64 + 1.0, dims[2] as f64 + 1.0),
            },
            kind: LoadKind::Force(DVec3::new(1.0, -0.5, 0.0)),
        };
        let mut material = Material::default();
        if dim == 2 {
            material.thickness = 1.0;
        }
        let model = Model::on_cells(
            grid,
            material,
            &[support],
            &[load],
            SolverOptions::default(),
            Some(&active),
        )
        .unwrap();
        let mut scale = vec![1.0; ne];
        for (e, s) in scale.iter_mut().enumerate() {
            let (i, j) = (e % dims[0], (e / dims[0]) % dims[1]);
            if (i / 4 + j / 4) % 3 == 0 && j > 3 {
                *s = 1e-6;
            }
        }
        let (cd, cs, itd, its, diff) = both(&model, &scale);
        eprintln!("{dim}D L-shape: dense {cd} ({itd} it), sparse {cs} ({its} it), diff {diff:e}");
        assert!((cd - cs).abs() / cd < 1e-9, "{cd} vs {cs}");
        assert!(diff < 1e-8, "{diff}");
        assert!(10 * its <= 11 * itd, "{itd} vs {its}");

        // Coarse matrices stored in f64 (the reference for the default f32): the same
        // compliance and displacements, and the f32 hierarchy within 10% of its iterations.
        let mut o64 = layout(model.options, Layout::Sparse);
        o64.multigrid.coarse_precision = feasible::fea::multigrid::Precision::Double;
        let s64 = solve_with(&model, &scale, None, &o64).unwrap();
        let s32 = solve_with(&model, &scale, None, &layout(model.options, Layout::Sparse)).unwrap();
        let d64 = max_rel_diff(
            s64.cases[0].displacement.to_box(),
            s32.cases[0].displacement.to_box(),
        );
        eprintln!(
            "  coarse f64: {} ({} it) against f32 {} ({} it), displacements {d64:e}",
            s64.compliance(),
            s64.iterations(),
            s32.compliance(),
            s32.iterations()
        );
        assert!((s64.compliance() - s32.compliance()).abs() / cs < 1e-9);
        assert!(d64 < 1e-8, "{d64}");
        assert!(10 * s32.iterations() <= 11 * s64.iterations());

        // The box without an active set: its outside is void, not absent.
        let boxed = Model::on_cells(
            grid,
            Material::default(),
            &model_supports(dims),
            &[model_load(dims)],
            SolverOptions::default(),
            None,
        )
        .unwrap();
        let sb: Vec<f64> = scale
            .iter()
            .zip(&active)
            .map(|(&s, &a)| if a { s } else { 1e-6 })
            .collect();
        let cb = solve_with(&boxed, &sb, None, &layout(boxed.options, Layout::Dense))
            .unwrap()
            .compliance();
        eprintln!(
            "  the box with void outside: {cb} ({:e} off)",
            (cb - cd).abs() / cd
        );
        let void_effect = (cb - cd).abs() / cd;
        assert!(void_effect < 1e-4, "{cb} vs {cd}");
        assert!(
            void_effect > 100.0 * (cd - cs).abs() / cd,
            "{cb} vs {cd} vs {cs}"
        );
    }
}

fn model_supports(_dims: [usize; 3]) -> Vec<Support> {
    vec![Support {
        name: "wall".into(),
        region: Region::Face(feasible::fea::Face::parse("y-").unwrap()),
        fix: [true; 3],
    }]
}

fn model_load(dims: [usize; 3]) -> Load {
    Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Box {
            min: DVec3::new(0.0, dims[1] as f64 - 1.5, -1.0),
            max: DVec3::new(2.0, dims[1] as f64 + 1.0, dims[2] as f64 + 1.0),
        },
        kind: LoadKind::Force(DVec3::new(1.0, -0.5, 0.0)),
    }
}

/// The rocker arm at 2 mm as a mesh domain (27% of its box): the same compliance and
/// displacements with both layouts, and the sparse system holds only the part's cells.
#[test]
fn sparse_and_dense_layouts_agree_on_the_rocker_arm() {
    let p = Problem::read(Path::new("data/rocker/rocker.toml")).unwrap();
    let model = p.model().unwrap();
    let design = p.domain_design().unwrap();
    let scale = model.element_scales(design.as_ref()).unwrap();
    let (cd, cs, itd, its, diff) = both(&model, &scale);
    eprintln!("rocker: dense {cd} ({itd} it), sparse {cs} ({its} it), diff {diff:e}");
    assert!((cd - cs).abs() / cd < 1e-9, "{cd} vs {cs}");
    assert!(diff < 1e-8, "{diff}");
    assert!(itd.abs_diff(its) <= 2, "{itd} vs {its}");
    let sys = ActiveSystem::new(&model, &model.options.multigrid).unwrap();
    let active = model.active.as_ref().unwrap();
    assert_eq!(
        sys.hierarchy().fine().num_elems(),
        active.iter().filter(|&&a| a).count()
    );
}

/// The cow as a mesh domain: its edge-joined legs make the sparse coarsest operator only
/// semidefinite (the factorisation fails without the diagonal raise; dense keeps that level
/// as a smoothed one). Both layouts give the same compliance and displacements.
#[test]
fn the_sparse_layout_solves_the_cow_whose_coarsest_operator_is_semidefinite() {
    let p = Problem::read(Path::new("data/meshdomains/cow.toml")).unwrap();
    let model = p.model().unwrap();
    let design = p.domain_design().unwrap();
    let scale = model.element_scales(design.as_ref()).unwrap();
    let (cd, cs, itd, its, diff) = both(&model, &scale);
    eprintln!("cow: dense {cd} ({itd} it), sparse {cs} ({its} it), diff {diff:e}");
    assert!((cd - cs).abs() / cd < 1e-9, "{cd} vs {cs}");
    assert!(diff < 1e-8, "{diff}");
    assert!(its <= itd, "{itd} vs {its}");
}

/// A thin diagonal strut (3% of a 48×48×48 box): the sparse solve takes at most 2× the
/// iterations of the solid box, and its index holds a few bricks per cell layer.
#[test]
fn a_thin_strut_in_a_big_box_does_not_blow_up_the_iterations() {
    let n = 48usize;
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [n, n, n]).unwrap();
    let ne = n * n * n;
    let strut: Vec<bool> = (0..ne)
        .map(|e| {
            let (i, j, k) = (e % n, (e / n) % n, e / (n * n));
            let p = DVec3::new(i as f64, j as f64, k as f64) + 0.5;
            let axis = DVec3::ONE.normalize();
            (p - axis * p.dot(axis)).length() <= 3.3
        })
        .collect();
    let frac = strut.iter().filter(|&&a| a).count() as f64 / ne as f64;
    let support = Support {
        name: "base".into(),
        region: Region::Box {
            min: DVec3::splat(-1.0),
            max: DVec3::splat(2.5),
        },
        fix: [true; 3],
    };
    let load = |at: f64| Load {
        name: "top".into(),
        case: "default".into(),
        region: Region::Box {
            min: DVec3::splat(at - 2.5),
            max: DVec3::splat(at + 1.0),
        },
        kind: LoadKind::Force(DVec3::new(1.0, -1.0, 0.0)),
    };
    let model = Model::on_cells(
        grid,
        Material::default(),
        std::slice::from_ref(&support),
        &[load(n as f64)],
        SolverOptions::default(),
        Some(&strut),
    )
    .unwrap();
    let s = solve_with(
        &model,
        &vec![1.0; ne],
        None,
        &layout(model.options, Layout::Sparse),
    )
    .unwrap();
    let solid = Model::new(
        grid,
        Material::default(),
        &[Support {
            region: Region::Face(feasible::fea::Face::parse("z-").unwrap()),
            ..support
        }],
        &[Load {
            region: Region::Face(feasible::fea::Face::parse("z+").unwrap()),
            ..load(n as f64)
        }],
        SolverOptions::default(),
    )
    .unwrap();
    let b = solve_with(
        &solid,
        &vec![1.0; ne],
        None,
        &layout(solid.options, Layout::Dense),
    )
    .unwrap();
    eprintln!(
        "strut {:.1}%: {} iterations; solid box {}",
        100.0 * frac,
        s.iterations(),
        b.iterations()
    );
    assert!((0.02..0.04).contains(&frac), "{frac}");
    assert!(
        s.iterations() <= 2 * b.iterations(),
        "{} vs {}",
        s.iterations(),
        b.iterations()
    );
    let set = BrickSet::from_mask(3, [n, n, n], model.active.as_ref().unwrap());
    assert!(set.num_bricks() <= n * 4, "{} bricks", set.num_bricks());
}

/// Sizes of the components of `solid` (cells joined by a face, an edge or a corner) that
/// touch no cell with `x == 0` (the supported face), by breadth-first search: the reference
/// for the islands the solver reports.
fn unsupported_piece_sizes(dims: [usize; 3], solid: &[bool]) -> Vec<usize> {
    let idx = |c: [usize; 3]| c[0] + dims[0] * (c[1] + dims[1] * c[2]);
    let mut seen = vec![false; solid.len()];
    let mut sizes = Vec::new();
    for start in 0..solid.len() {
        if !solid[start] || seen[start] {
            continue;
        }
        let (mut queue, mut size, mut supported) = (vec![start], 0, false);
        seen[start] = true;
        while let Some(e) = queue.pop() {
            let c = [
                e % dims[0],
                (e / dims[0]) % dims[1],
                e / (dims[0] * dims[1]),
            ];
            size += 1;
            supported |= c[0] == 0;
            for dz in -1i64..=1 {
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let n = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
                        if (0..3).any(|a| n[a] < 0 || n[a] >= dims[a] as i64) {
                            continue;
                        }
                        let o = idx([n[0] as usize, n[1] as usize, n[2] as usize]);
                        if solid[o] && !seen[o] {
                            seen[o] = true;
                            queue.push(o);
                        }
                    }
                }
            }
        }
        if !supported {
            sizes.push(size);
        }
    }
    sizes.sort_unstable();
    sizes
}

/// A mesh-domain-like model (an active set with a notch) under its own weight and a point
/// load on a detached block, with uneven element scales: the sparse layout, which touches only
/// the active cells, reports the dense layout's islands word for word (their load shares
/// counting the supported nodes' loads), the same force vector bit for bit (the weights added
/// in the box's element order; in any other order some bits differ), the same largest
/// displacement and compliance. The
/// islands' sizes are those of a breadth-first search; cells outside the model are no material
/// even at scale 1 (they would otherwise join the detached blocks to the beam).
#[test]
fn the_sparse_layout_reports_the_dense_layouts_islands_forces_and_largest_displacement() {
    let dims = [16usize, 8, 8];
    let ne = dims[0] * dims[1] * dims[2];
    let cell = |e: usize| {
        [
            e % dims[0],
            (e / dims[0]) % dims[1],
            e / (dims[0] * dims[1]),
        ]
    };
    // The model: the box less a notch x in 6..8, y ≥ 3 (two cells wide: no node is shared).
    let active: Vec<bool> = (0..ne)
        .map(|e| {
            let c = cell(e);
            !((6..8).contains(&c[0]) && c[1] >= 3)
        })
        .collect();
    // The design: a beam along x at y < 3; a block beyond the notch (x ≥ 8, y ≥ 4: it shares
    // nodes with the notch's cells, outside the model, but none with the beam); a small loose
    // block at the far end; everything outside the model at scale 1 (so the notch's cells
    // would join the block to the beam if they counted as material).
    let scale: Vec<f64> = (0..ne)
        .map(|e| {
            let c = cell(e);
            let solid = c[1] < 3
                || (c[0] >= 8 && c[0] < 13 && c[1] >= 4)
                || (c[0] >= 14 && c[1] >= 5 && c[2] < 2);
            // Uneven scales, so that the order of each node's weight sums shows in its bits.
            if !active[e] {
                1.0
            } else if solid {
                0.55 + 0.045 * ((e * 37) % 11) as f64
            } else {
                1e-6 * (1.0 + (e % 7) as f64 / 3.0)
            }
        })
        .collect();
    // The model: `notched`'s (the same notch, supports, loads and material).
    let model = notched().model;
    assert_eq!(model.active.as_deref(), Some(&active[..]));
    assert!(model.cases[0].gravity != DVec3::ZERO);
    let d = solve_with(&model, &scale, None, &layout(model.options, Layout::Dense)).unwrap();
    let s = solve_with(&model, &scale, None, &layout(model.options, Layout::Sparse)).unwrap();
    assert_eq!(s.errors, d.errors);
    assert_eq!(s.warnings, d.warnings);
    // Both blocks carry load: the pushed one, and the loose one its own weight.
    assert_eq!(d.errors.len(), 2, "{:?}", d.errors);
    assert!(
        d.errors[0].contains("of the load of case 'default'"),
        "{}",
        d.errors[0]
    );
    let solid: Vec<bool> = (0..ne).map(|e| active[e] && scale[e] >= 1e-3).collect();
    let reported: Vec<usize> = d
        .errors
        .iter()
        .chain(&d.warnings)
        .filter_map(|m| m.strip_prefix("material island of "))
        .map(|m| m.split(' ').next().unwrap().parse().unwrap())
        .collect();
    let mut reported_sorted = reported.clone();
    reported_sorted.sort_unstable();
    assert_eq!(reported_sorted, unsupported_piece_sizes(dims, &solid));
    assert_eq!(reported.len(), 2, "{reported:?}");
    assert!(
        s.cases[0].force.active_nodes().is_some() && d.cases[0].force.active_nodes().is_none(),
        "the sparse solve keeps its fields on the active nodes, the dense one on the box"
    );
    assert_eq!(
        s.cases[0].force.to_box(),
        d.cases[0].force.to_box(),
        "forces differ in some bit"
    );
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    assert!(rel(s.compliance(), d.compliance()) < 1e-9);
    assert!(rel(s.cases[0].max_displacement, d.cases[0].max_displacement) < 1e-9);
    assert!(
        max_rel_diff(
            d.cases[0].displacement.to_box(),
            s.cases[0].displacement.to_box()
        ) < 1e-8
    );
}

/// A 16×8×8 box less a notch (x in 6..8, y ≥ 3), clamped at x = 0, carrying its own weight and
/// a push near the far top: the model, its cells, uneven element scales on them (1 outside),
/// and what the post-processing test needs to rebuild it without an active set.
struct Notched {
    model: Model,
    active: Vec<bool>,
    scale: Vec<f64>,
    grid: GridSpec,
    material: Material,
    supports: Vec<Support>,
    loads: Vec<Load>,
}

fn notched() -> Notched {
    let dims = [16usize, 8, 8];
    let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).unwrap();
    let ne = dims[0] * dims[1] * dims[2];
    let cell = |e: usize| {
        [
            e % dims[0],
            (e / dims[0]) % dims[1],
            e / (dims[0] * dims[1]),
        ]
    };
    let active: Vec<bool> = (0..ne)
        .map(|e| {
            let c = cell(e);
            !((6..8).contains(&c[0]) && c[1] >= 3)
        })
        .collect();
    let scale: Vec<f64> = (0..ne)
        .map(|e| match active[e] {
            true => 0.55 + 0.045 * ((e * 37) % 11) as f64,
            false => 1.0,
        })
        .collect();
    let supports = vec![Support {
        name: "wall".into(),
        region: Region::Face(feasible::fea::Face::parse("x-").unwrap()),
        fix: [true; 3],
    }];
    let loads = vec![
        Load {
            name: "weight".into(),
            case: "default".into(),
            region: Region::Face(feasible::fea::Face::parse("x-").unwrap()),
            kind: LoadKind::Gravity(DVec3::new(0.0, -9810.0, 0.0)),
        },
        Load {
            name: "push".into(),
            case: "default".into(),
            region: Region::Box {
                min: DVec3::new(10.0, 7.5, -1.0),
                max: DVec3::new(12.0, 9.0, 9.0),
            },
            kind: LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
        },
    ];
    let material = Material {
        density: 1e-6,
        ..Material::default()
    };
    let model = Model::on_cells(
        grid,
        material,
        &supports,
        &loads,
        SolverOptions::default(),
        Some(&active),
    )
    .unwrap();
    Notched {
        model,
        active,
        scale,
        grid,
        material,
        supports,
        loads,
    }
}

/// `analyze`'s post-processing of a sparse solve reads its displacements on the active nodes
/// (no box vector is built) and gives what the box gives: on a box less a notch, carrying its
/// own weight at uneven scales plus a push, with every cell outside the model at scale 1,
/// - the reactions (each fixed dof's row summed from its elements) equal `K u − f` by the box
///   operator over the whole box (the former method, an independent path) to 1e-12 on the same
///   displacements, and the sparse field's to 1e-8 (the solver's tolerance); they balance the
///   applied load, whose total (`Model::total_load`) is the sum of `Model::force` to 1e-12;
/// - the element fields and the largest displacement agree between the layouts to 1e-8;
/// - the notch's cells, outside the model, carry no stress: their fields are 0 although their
///   scale is 1, and the former rule (the scale as given) would have reported a von Mises
///   stress there of over a tenth of the part's largest.
#[test]
fn post_processing_reads_the_sparse_field_and_matches_the_box_operator_with_nothing_outside() {
    use feasible::fea::operator::FineOperator;
    use feasible::fea::post::{element_fields, max_solid_displacement, reactions, total};
    let Notched {
        model,
        active,
        scale,
        grid,
        material,
        supports,
        loads,
    } = notched();
    let ne = active.len();
    let d = solve_with(&model, &scale, None, &layout(model.options, Layout::Dense)).unwrap();
    let s = solve_with(&model, &scale, None, &layout(model.options, Layout::Sparse)).unwrap();
    let (ud, us) = (&d.cases[0].displacement, &s.cases[0].displacement);
    assert!(us.active_nodes().is_some() && ud.active_nodes().is_none());

    // The reference reactions: the box operator over every element, at the system's scales.
    let sys_scale = model.system_scale(&scale);
    let op = FineOperator {
        lat: model.lattice,
        ke: &model.element.stiffness,
        scale: &sys_scale,
        fixed: &model.fixed,
    };
    let mut ku = vec![0.0; model.num_dofs()];
    op.apply_free(ud.to_box(), &mut ku);
    let f = model.force(0, &scale);
    let r_box = reactions(&model, &scale, 0, ud.to_box());
    let r_sparse = reactions(&model, &scale, 0, us);
    assert!(
        !us.box_built(),
        "the reactions read the active field as it is"
    );
    let big = model.fixed.iter().fold(0.0f64, |m, &g| m.max(ku[g].abs()));
    for &g in &model.fixed {
        let want = ku[g] - f[g];
        assert!(
            (r_box[g] - want).abs() <= 1e-12 * big,
            "dof {g}: {} vs {want}",
            r_box[g]
        );
        assert!(
            (r_sparse[g] - want).abs() <= 1e-8 * big,
            "dof {g}: {} vs {want}",
            r_sparse[g]
        );
    }
    let applied = model.total_load(0, &scale);
    let summed = total(&model, &f, None);
    assert!(
        (applied - summed).length() <= 1e-12 * summed.length(),
        "{applied} vs {summed}"
    );
    let reacted = total(&model, &r_sparse, Some(&model.fixed));
    assert!(
        (applied + reacted).length() < 1e-8 * applied.length(),
        "{applied} vs {reacted}"
    );

    let fd = element_fields(&model, &scale, ud.to_box());
    let fs = element_fields(&model, &scale, us);
    assert!(!us.box_built(), "the fields read the active field as it is");
    assert!(max_rel_diff(&fd.von_mises, &fs.von_mises) < 1e-8);
    assert!(max_rel_diff(&fd.strain_energy_density, &fs.strain_energy_density) < 1e-8);
    let (md, ms) = (
        max_solid_displacement(&model, &scale, ud.to_box()),
        max_solid_displacement(&model, &scale, us),
    );
    assert!((md - ms).abs() < 1e-8 * md, "{md} vs {ms}");
    let solved = s.cases[0].max_displacement;
    assert!(
        (ms - solved).abs() <= 1e-12 * ms,
        "{ms} vs the solve's {solved}"
    );
    let stresses = feasible::fea::element_stresses(&model, &scale, us);
    let nv = model.element.nv;
    for e in 0..ne {
        let s_e = &stresses[nv * e..nv * (e + 1)];
        match active[e] {
            false => assert!(s_e.iter().all(|&v| v == 0.0), "cell {e}: {s_e:?}"),
            true => assert!(s_e.iter().any(|&v| v != 0.0), "cell {e}"),
        }
    }
    let part_max = fs.von_mises.iter().fold(0.0f64, |m, &v| m.max(v));
    assert!(part_max > 0.0);
    // Outside the model: nothing, and the former rule would have shown something. The former
    // rule is the fields at the scale as given on every cell: those of the same grid without
    // an active set.
    let unmasked = Model::on_cells(
        grid,
        material,
        &supports,
        &loads,
        SolverOptions::default(),
        None,
    )
    .unwrap();
    let former = element_fields(&unmasked, &scale, ud.to_box()).von_mises;
    let mut former_max = 0.0f64;
    for e in (0..ne).filter(|&e| !active[e]) {
        assert_eq!(
            (fs.von_mises[e], fs.strain_energy_density[e]),
            (0.0, 0.0),
            "cell {e}"
        );
        assert_eq!(
            (fd.von_mises[e], fd.strain_energy_density[e]),
            (0.0, 0.0),
            "cell {e}"
        );
        former_max = former_max.max(former[e]);
    }
    assert!(former_max > 0.1 * part_max, "{former_max} vs {part_max}");
}

/// A design given on the model's cells only (`Design::Cells`, ascending box order) is the box
/// design restricted to them: on the notched box, with uneven scales, the sparse solve gives
/// the same bits (compliance, displacements, forces) as from the box design, and so does the
/// dense one; a push on cells made void gives the same warning from the active level's
/// incidence as from the box; a design of the wrong length is refused with both counts.
#[test]
fn a_design_on_the_models_cells_solves_as_the_box_design_does_bit_for_bit() {
    use feasible::fea::{Design, Solver, solve_cells};
    let Notched {
        model,
        active,
        mut scale,
        ..
    } = notched();
    // The push's cells (x 10..12, y ≥ 7) void: its nodes touch only void elements.
    let ne = active.len();
    for e in 0..ne {
        let c = [e % 16, (e / 16) % 8, e / 128];
        if (9..13).contains(&c[0]) && c[1] >= 6 && active[e] {
            scale[e] = 1e-6;
        }
    }
    let cells: Vec<f64> = (0..ne).filter(|&e| active[e]).map(|e| scale[e]).collect();
    assert_eq!(cells.len(), model.num_cells());
    for lay in [Layout::Sparse, Layout::Dense] {
        let o = layout(model.options, lay);
        let from_box = solve_with(&model, &scale, None, &o).unwrap();
        let from_cells = solve_cells(&model, &cells, None, &o).unwrap();
        assert_eq!(
            from_box.compliance().to_bits(),
            from_cells.compliance().to_bits(),
            "{lay:?}"
        );
        assert_eq!(
            from_box.cases[0].displacement.to_box(),
            from_cells.cases[0].displacement.to_box(),
            "{lay:?}"
        );
        assert_eq!(
            from_box.cases[0].force.to_box(),
            from_cells.cases[0].force.to_box(),
            "{lay:?}"
        );
        let void: Vec<&String> = from_cells
            .warnings
            .iter()
            .filter(|w| w.contains("touch only void"))
            .collect();
        assert_eq!(void.len(), 1, "{lay:?}: {:?}", from_cells.warnings);
        assert_eq!(from_box.warnings, from_cells.warnings, "{lay:?}");
    }
    // The active level's warning is the box's, word for word.
    let sparse = solve_cells(&model, &cells, None, &layout(model.options, Layout::Sparse)).unwrap();
    assert_eq!(
        sparse
            .warnings
            .iter()
            .filter(|w| w.contains("touch only void"))
            .collect::<Vec<_>>(),
        feasible::fea::post::void_load_warnings(&model, &scale)
            .iter()
            .collect::<Vec<_>>()
    );
    let err = Solver::new(&model)
        .solve_design(Design::Cells(&cells[1..]), None, &model.options)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&format!(
            "has {} values but the model has {} cells",
            cells.len() - 1,
            cells.len()
        )),
        "{err}"
    );
}

/// `analyze`'s post-processing on the model's cells (a design one scale per cell, fields per
/// cell, reactions and the largest displacement through [`feasible::fea::CellList`]) gives the
/// box path's numbers to the bit at every cell: on the notched model, with its own weight and
/// uneven scales.
#[test]
fn post_processing_on_the_models_cells_gives_the_box_paths_bits() {
    use feasible::fea::CellList;
    use feasible::fea::post::{
        OnCells, cell_fields, element_fields, max_solid_displacement, max_solid_displacement_cells,
        reaction_rows, reaction_total, total,
    };
    let model = notched().model;
    let ne = model.lattice.num_elems();
    let scale: Vec<f64> = (0..ne)
        .map(|e| match e % 5 {
            0 => 1e-6,
            _ => 0.4 + 0.05 * ((e * 37) % 13) as f64,
        })
        .collect();
    let cells = CellList::of(&model);
    assert!(!cells.is_whole_box() && cells.len() < ne);
    let cell_scale: Vec<f64> = cells.iter().map(|e| scale[e]).collect();
    let sol = feasible::fea::solve_cells(&model, &cell_scale, None, &model.options).unwrap();
    let u = &sol.cases[0].displacement;
    let box_fields = element_fields(&model, &scale, u);
    let fields = cell_fields(&model, &cells, &cell_scale, u);
    for (i, e) in cells.iter().enumerate() {
        assert_eq!(fields.von_mises[i], box_fields.von_mises[e], "cell {i}");
        assert_eq!(
            fields.strain_energy_density[i], box_fields.strain_energy_density[e],
            "cell {i}"
        );
    }
    let on_cells = OnCells {
        cells: &cells,
        scale: &cell_scale,
    };
    let rows = reaction_rows(&model, &on_cells, 0, u);
    assert_eq!(rows, reaction_rows(&model, &scale, 0, u));
    let boxed = feasible::fea::reactions(&model, &scale, 0, u);
    assert!(rows.iter().any(|r| r.abs() > 1e-3), "the supports react");
    for s in &model.supports {
        assert_eq!(
            reaction_total(&model, &rows, Some(&s.dofs)),
            total(&model, &boxed, Some(&s.dofs))
        );
    }
    assert_eq!(
        reaction_total(&model, &rows, None),
        total(&model, &boxed, Some(&model.fixed))
    );
    assert_eq!(
        max_solid_displacement_cells(&model, &cells, &cell_scale, u),
        max_solid_displacement(&model, &scale, u)
    );
    assert_eq!(
        model.total_load_cells(0, &cell_scale),
        model.total_load(0, &scale)
    );
}

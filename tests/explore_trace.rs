//! PareTO tracing against independent references (top88 SIMP, a PareTO run in Octave) and its invariants.

use feasible::Error;
use feasible::explore::{self, ParetoFront, Settings, Start, StopReason};
use feasible::fea::{Face, Load, LoadKind, Material, Model, Region, SolverOptions, Support};
use feasible::geom::{GridSpec, MeshReport, Occupancy};
use glam::DVec3;

fn support(name: &str, region: Region, fix: [bool; 3]) -> Support {
    Support {
        name: name.into(),
        region,
        fix,
    }
}

fn force(at: DVec3, f: DVec3) -> Load {
    Load {
        name: "load".into(),
        case: "default".into(),
        region: Region::Point(at),
        kind: LoadKind::Force(f),
    }
}

fn face(s: &str) -> Region {
    Region::Face(Face::parse(s).unwrap())
}

/// top88's MBB half-beam: load down at the top-left node, x fixed on the left edge (symmetry),
/// y fixed at the bottom-right node.
fn mbb(nx: usize, ny: usize) -> Model {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [nx, ny, 1]).unwrap();
    let supports = [
        support("symmetry", face("x-"), [true, false, false]),
        support(
            "roller",
            Region::Point(DVec3::new(nx as f64, 0.0, 0.0)),
            [false, true, false],
        ),
    ];
    let load = force(DVec3::new(0.0, ny as f64, 0.0), DVec3::new(0.0, -1.0, 0.0));
    Model::new(
        grid,
        Material::default(),
        &supports,
        &[load],
        SolverOptions::default(),
    )
    .unwrap()
}

/// A cantilever clamped on its left face, unit load down at the middle of the right edge.
fn cantilever(dims: [usize; 3]) -> Model {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).unwrap();
    let planar = dims[2] == 1;
    let (at, f) = if planar {
        (
            DVec3::new(dims[0] as f64, dims[1] as f64 / 2.0, 0.0),
            DVec3::new(0.0, -1.0, 0.0),
        )
    } else {
        (
            DVec3::new(dims[0] as f64, dims[1] as f64 / 2.0, dims[2] as f64 / 2.0),
            DVec3::new(0.0, 0.0, -1.0),
        )
    };
    Model::new(
        grid,
        Material::default(),
        &[support("wall", face("x-"), [true; 3])],
        &[force(at, f)],
        SolverOptions::default(),
    )
    .unwrap()
}

fn run(model: &Model, start: &Start, settings: &Settings) -> ParetoFront {
    explore::trace(model, start, settings, &mut [], &[], &mut |_| {}).unwrap()
}

fn print(front: &ParetoFront) {
    let c0 = front.points[0].compliance;
    for p in &front.points {
        println!(
            "vf {:.4}  C {:10.4}  C/C0 {:.4}  inner {:2}  solves {:2}  conv {}",
            p.volume_fraction,
            p.compliance,
            p.compliance / c0,
            p.inner_iterations,
            p.solves,
            p.converged
        );
    }
    println!("stop: {:?}", front.stop_reason);
}

#[test]
fn the_mbb_beam_at_half_volume_lands_within_ten_percent_of_top88() {
    let model = mbb(60, 20);
    let settings = Settings {
        min_volume_fraction: 0.5,
        max_step: 0.025,
        ..Settings::default()
    };
    let front = run(&model, &Start::domain(&model), &settings);
    print(&front);
    let last = front.points.last().unwrap();
    assert!((last.volume_fraction - 0.5).abs() < 1e-3);
    let top88 = 203.19;
    let rel = last.compliance / top88 - 1.0;
    println!(
        "MBB at vf 0.5: {:.3} vs top88 {top88}: {rel:+.4}",
        last.compliance
    );
    assert!(
        rel.abs() <= 0.10,
        "compliance {} vs top88 {top88}",
        last.compliance
    );
    assert_eq!(front.stop_reason, StopReason::MinVolumeFraction);
}

#[test]
fn the_cantilever_front_is_no_more_than_five_percent_above_the_pareto_reference() {
    let model = cantilever([60, 30, 1]);
    let settings = Settings {
        min_volume_fraction: 0.3,
        step: 0.025,
        max_step: 0.025,
        designs_at: vec![0.9, 0.7, 0.5],
        ..Settings::default()
    };
    let front = run(&model, &Start::domain(&model), &settings);
    print(&front);
    let c0 = front.points[0].compliance;
    for (vf, reference) in [(0.9, 1.026), (0.7, 1.199), (0.5, 1.581), (0.3, 2.717)] {
        let p = front.point_at(vf).unwrap();
        assert!((p.volume_fraction - vf).abs() < 1e-3, "no point at {vf}");
        let ratio = p.compliance / c0;
        println!(
            "vf {vf}: C/C0 {ratio:.4} vs reference {reference} ({:+.4})",
            ratio / reference - 1.0
        );
        assert!(ratio <= 1.05 * reference, "vf {vf}: {ratio} vs {reference}");
    }
}

/// An L-bracket start set inside a 48 × 48 domain: the top-right 28 × 28 block is not
/// available; clamped on the top of the vertical arm, loaded at the tip of the horizontal arm,
/// with a preserved block in the vertical arm.
fn l_bracket() -> (Model, Start) {
    let n = 48;
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [n, n, 1]).unwrap();
    let top = Region::Box {
        min: DVec3::new(0.0, n as f64, 0.0),
        max: DVec3::new(20.0, n as f64, 0.0),
    };
    let model = Model::new(
        grid,
        Material::default(),
        &[support("top", top, [true; 3])],
        &[force(
            DVec3::new(n as f64, 10.0, 0.0),
            DVec3::new(0.0, -1.0, 0.0),
        )],
        SolverOptions::default(),
    )
    .unwrap();
    let mut occ = Occupancy::filled(grid, true);
    let mut preserved = vec![false; grid.len()];
    for (e, (cell, keep)) in occ.cells.iter_mut().zip(&mut preserved).enumerate() {
        let [i, j, _] = grid.coords(e);
        *cell = i < 20 || j < 20;
        *keep = (4..10).contains(&i) && (28..34).contains(&j);
    }
    (
        model,
        Start {
            occupancy: occ,
            preserved,
        },
    )
}

#[test]
fn every_design_stays_inside_an_l_shaped_start_set_and_keeps_its_frozen_elements() {
    let (model, start) = l_bracket();
    let settings = Settings {
        min_volume_fraction: 0.4,
        designs_at: vec![0.8, 0.6],
        ..Settings::default()
    };
    let front = run(&model, &start, &settings);
    print(&front);
    assert_eq!(front.designs.len(), 4, "start, 0.8, 0.6 and the last");
    let lat = model.lattice;
    for d in &front.designs {
        for e in 0..lat.num_elems() {
            let [i, j, _] = lat.elem_coords(e);
            if !start.occupancy.cells[e] {
                assert_eq!(
                    d.density[e], 0.0,
                    "element {e} outside the start set has material"
                );
            }
            // Preserved, touching the support (y = 48, x ≤ 20) or the load node (48, 10).
            let frozen =
                start.preserved[e] || (j == 47 && i < 20) || (i == 47 && (j == 9 || j == 10));
            if frozen {
                assert_eq!(
                    d.density[e], 1.0,
                    "frozen element ({i}, {j}) lost material at vf {}",
                    d.volume_fraction
                );
            }
        }
    }
    let last = front.designs.last().unwrap();
    assert!((last.volume_fraction - 0.4).abs() < 1e-3);
    // The removed material is not just outside the L: at vf 0.4 of the L, most of it went.
    let used: f64 = last.density.iter().sum();
    let l_cells = start.occupancy.count() as f64;
    assert!((used / l_cells - 0.4).abs() < 1e-3);
}

#[test]
fn the_front_is_monotone_as_the_volume_drops() {
    let model = cantilever([60, 30, 1]);
    let settings = Settings {
        min_volume_fraction: 0.3,
        ..Settings::default()
    };
    let front = run(&model, &Start::domain(&model), &settings);
    print(&front);
    for w in front.points.windows(2) {
        assert!(w[1].volume_fraction < w[0].volume_fraction);
        assert!(
            w[1].compliance >= w[0].compliance,
            "compliance fell from {} to {} between vf {} and {}",
            w[0].compliance,
            w[1].compliance,
            w[0].volume_fraction,
            w[1].volume_fraction
        );
    }
    assert!((front.points.last().unwrap().volume_fraction - 0.3).abs() < 1e-3);
}

#[test]
fn one_topology_jump_at_the_smallest_step_is_accepted_and_flagged_and_a_second_stops_the_trace() {
    // A low jump exponent makes the steep end of the cantilever front count as jumps: each is
    // retried down to the smallest step, then accepted once.
    let model = cantilever([48, 24, 1]);
    let settings = Settings {
        min_volume_fraction: 0.3,
        jump_exponent: 1.2,
        ..Settings::default()
    };
    let front = run(&model, &Start::domain(&model), &settings);
    print(&front);
    let jumps: Vec<usize> = (0..front.points.len())
        .filter(|&i| front.points[i].jump.is_some())
        .collect();
    assert!(!jumps.is_empty(), "no jump on this front");
    for &i in &jumps {
        let p = &front.points[i];
        let r = p.jump.unwrap();
        assert!(p.step <= settings.min_step * (1.0 + 1e-9), "{}", p.step);
        assert!(r > 1.0 && r <= settings.max_jump_ratio, "{r}");
        // The flagged ratio is the recorded compliance ratio.
        let c = p.compliance / front.points[i - 1].compliance;
        assert!((c - r).abs() < 1e-12, "{c} vs {r}");
        assert!(front.points[i - 1].jump.is_none(), "two jumps in a row");
    }
    // With no jump allowed the trace stops at the first one, and says why.
    let strict = Settings {
        max_jump_ratio: 1.0,
        ..settings.clone()
    };
    let stopped = run(&model, &Start::domain(&model), &strict);
    let first = &front.points[jumps[0]];
    assert!(stopped.points.iter().all(|p| p.jump.is_none()));
    match &stopped.stop_reason {
        StopReason::CannotRecover { why } => assert!(why.contains("jumped"), "{why}"),
        r => panic!("{r:?}"),
    }
    assert!(stopped.points.last().unwrap().volume_fraction > first.volume_fraction - 1e-9);
}

#[test]
fn a_3d_cantilever_front_reaches_a_third_of_the_volume() {
    let model = cantilever([24, 12, 6]);
    let settings = Settings {
        min_volume_fraction: 0.3,
        designs_at: vec![0.5],
        ..Settings::default()
    };
    let front = run(&model, &Start::domain(&model), &settings);
    print(&front);
    let last = front.points.last().unwrap();
    assert_eq!(front.stop_reason, StopReason::MinVolumeFraction);
    assert!((last.volume_fraction - 0.3).abs() < 1e-3);
    let c0 = front.points[0].compliance;
    assert!(
        last.compliance > c0 && last.compliance < 4.0 * c0,
        "{}",
        last.compliance / c0
    );
    for w in front.points.windows(2) {
        assert!(w[1].compliance >= w[0].compliance * (1.0 - 1e-3));
    }
    // The exported design is closed and holds about the analysed volume.
    let d = front.design_at(0.5).unwrap();
    let mesh = d.mesh(&model, 2).unwrap();
    let report = MeshReport::of(&mesh);
    assert!(report.is_watertight(), "{}", report.summary());
    let analysed: f64 = d.density.iter().sum();
    let rel = mesh.signed_volume() / analysed - 1.0;
    println!(
        "mesh volume {:.2} vs analysed {analysed:.2} ({rel:+.4})",
        mesh.signed_volume()
    );
    assert!(rel.abs() < 0.05);
}

#[test]
fn a_displacement_bound_stops_the_trace_where_it_is_crossed_and_no_delivered_design_exceeds_it() {
    let model = cantilever([40, 20, 1]);
    let full = run(
        &model,
        &Start::domain(&model),
        &Settings {
            min_volume_fraction: 0.95,
            ..Settings::default()
        },
    );
    let bound = 1.5 * full.points[0].max_displacement;
    let settings = Settings {
        min_volume_fraction: 0.2,
        max_displacement: Some(bound),
        ..Settings::default()
    };
    let front = run(&model, &Start::domain(&model), &settings);
    print(&front);
    assert!(
        matches!(front.stop_reason, StopReason::MaxDisplacement { exceeded } if exceeded > bound)
    );
    // Measured on the delivered cells (fraction >= 1/2) by an independent solve.
    for d in &front.designs {
        let occ = Occupancy {
            spec: model.grid,
            cells: d.density.iter().map(|&x| x >= 0.5).collect(),
        };
        let scale = model.element_scales(Some(&occ)).unwrap();
        let u = feasible::fea::solve(&model, &scale, None).unwrap().cases[0].max_displacement;
        assert!(
            u <= bound * (1.0 + 1e-6),
            "vf {}: {u} > {bound}",
            d.volume_fraction
        );
    }
    assert!(
        front
            .points
            .iter()
            .all(|p| p.design_max_displacement.unwrap() <= bound)
    );
    let last = front.points.last().unwrap();
    assert!(last.volume_fraction < 0.9 && last.volume_fraction > 0.2);
}

/// A 40 × 20 cantilever of density 2: full mass 2 × 800 = 1600.
fn heavy_cantilever() -> Model {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [40, 20, 1]).unwrap();
    let material = Material {
        density: 2.0,
        ..Material::default()
    };
    Model::new(
        grid,
        material,
        &[support("wall", face("x-"), [true; 3])],
        &[force(
            DVec3::new(40.0, 10.0, 0.0),
            DVec3::new(0.0, -1.0, 0.0),
        )],
        SolverOptions::default(),
    )
    .unwrap()
}

#[test]
fn a_mass_limit_delivers_only_the_designs_within_it_starting_with_one_at_the_limit() {
    let model = heavy_cantilever();
    // A limit of 960 is volume fraction 0.6; the trace goes on to 0.3.
    let settings = Settings {
        mass_limit: Some(960.0),
        designs_at: vec![0.8, 0.5],
        ..Settings::default()
    };
    let front = run(&model, &Start::domain(&model), &settings);
    print(&front);
    assert_eq!(front.stop_reason, StopReason::MinVolumeFraction);
    assert!((front.points.last().unwrap().volume_fraction - 0.3).abs() < 1e-3);
    // The heavier points were traced but are not delivered.
    assert!(front.undelivered.len() >= 3);
    assert!(
        front
            .undelivered
            .iter()
            .all(|u| u.above_mass_limit && u.point.mass.unwrap() > 960.0)
    );
    // Every delivered design weighs at most the limit, counted cell by cell (fraction >= 1/2).
    let mass = |d: &explore::Design| 2.0 * d.density.iter().filter(|&&x| x >= 0.5).count() as f64;
    assert!(front.designs.len() >= 2);
    assert!(
        front.designs.iter().all(|d| mass(d) <= 960.0),
        "{:?}",
        front.designs.iter().map(mass).collect::<Vec<_>>()
    );
    assert!(front.points.iter().all(|p| p.mass.unwrap() <= 960.0));
    // The first delivered design sits at the limit (within 2%), and it is kept.
    let first = &front.designs[0];
    assert!(mass(first) > 0.98 * 960.0, "{}", mass(first));
    assert_eq!(first.volume_fraction, front.points[0].volume_fraction);
    assert!(front.designs.iter().all(|d| d.volume_fraction < 0.62));
}

#[test]
fn limits_that_no_traced_design_meets_are_errors_naming_the_constraint() {
    let model = heavy_cantilever();
    let start = Start::domain(&model);
    let mass = Settings {
        mass_limit: Some(100.0),
        min_volume_fraction: 0.6,
        ..Settings::default()
    };
    match explore::trace(&model, &start, &mass, &mut [], &[], &mut |_| {}) {
        Err(Error::Infeasible(m)) => {
            assert!(
                m.contains("no feasible design exists: constraint `mass limit`"),
                "{m}"
            );
            assert!(m.contains("min_volume_fraction"), "{m}");
        }
        other => panic!(
            "expected infeasible, got {:?}",
            other.map(|f| f.points.len())
        ),
    }
    let full = run(
        &model,
        &start,
        &Settings {
            min_volume_fraction: 0.95,
            ..Settings::default()
        },
    );
    let disp = Settings {
        max_displacement: Some(0.5 * full.points[0].max_displacement),
        min_volume_fraction: 0.8,
        ..Settings::default()
    };
    match explore::trace(&model, &start, &disp, &mut [], &[], &mut |_| {}) {
        Err(Error::Infeasible(m)) => {
            assert!(
                m.contains("no feasible design exists: constraint `max displacement`"),
                "{m}"
            );
        }
        other => panic!(
            "expected infeasible, got {:?}",
            other.map(|f| f.points.len())
        ),
    }
}

#[test]
fn bad_settings_are_errors_that_name_the_key() {
    let model = cantilever([20, 10, 1]);
    let start = Start::domain(&model);
    let bad = [
        (
            Settings {
                step: 1.5,
                ..Settings::default()
            },
            "explore.step",
        ),
        (
            Settings {
                min_volume_fraction: 0.0,
                ..Settings::default()
            },
            "explore.min_volume_fraction",
        ),
        (
            Settings {
                mass_limit: Some(1.0),
                ..Settings::default()
            },
            "material.density",
        ),
        (
            Settings {
                case_weights: [("nope".to_string(), 1.0)].into_iter().collect(),
                ..Settings::default()
            },
            "nope",
        ),
    ];
    for (s, key) in bad {
        match explore::trace(&model, &start, &s, &mut [], &[], &mut |_| {}) {
            Err(Error::Invalid(m)) => assert!(m.contains(key), "{m}"),
            other => panic!(
                "expected an error naming {key}, got {:?}",
                other.map(|f| f.stop_reason)
            ),
        }
    }
    let empty = Start::occupancy(Occupancy::filled(model.grid, false));
    assert!(matches!(
        explore::trace(
            &model,
            &empty,
            &Settings::default(),
            &mut [],
            &[],
            &mut |_| {}
        ),
        Err(Error::Infeasible(_))
    ));
}

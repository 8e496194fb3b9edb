//! Real parts as mesh domains: the multigrid converges on any geometry, and the model holds only the part's cells.

use feasible::explore::{self, Settings, Start};
use feasible::fea::multigrid::Smoother;
use feasible::fea::{Load, LoadKind, Material, Model, Region, SolverOptions, Support, solve_with};
use feasible::geom::GridSpec;
use feasible::problem::Problem;
use glam::DVec3;
use std::path::Path;

fn rocker() -> Problem {
    Problem::read(Path::new("data/rocker/rocker.toml")).unwrap()
}

fn with_smoother(o: SolverOptions, smoother: Smoother, sweeps: usize) -> SolverOptions {
    let mut o = o;
    o.multigrid.smoother = smoother;
    o.multigrid.sweeps = sweeps;
    o
}

/// The rocker arm at 2 mm (42.6k cells, 27% of its box): the first front steps take at most 25
/// CG iterations per solve (a solid box of the same size takes 12). Damped Jacobi, the smoother
/// before, needs over 3× as many on the first solve: the part's spectrum of D⁻¹A reaches 3.8,
/// where ω = 0.6 amplifies instead of smoothing.
#[test]
fn the_rocker_arm_front_converges_in_few_cg_iterations_per_solve() {
    let p = rocker();
    let model = p.model().unwrap();
    let design = p.domain_design().unwrap();
    let opts = model.options;
    let scale = model.element_scales(design.as_ref()).unwrap();
    let cheb = solve_with(&model, &scale, None, &opts).unwrap();
    let jacobi = solve_with(
        &model,
        &scale,
        None,
        &with_smoother(opts, Smoother::Jacobi, 1),
    )
    .unwrap();
    eprintln!(
        "rocker 2 mm: Chebyshev {} CG iterations, Jacobi {}",
        cheb.iterations(),
        jacobi.iterations()
    );
    assert!(cheb.iterations() <= 25, "Chebyshev: {}", cheb.iterations());
    assert!(
        jacobi.iterations() >= 3 * cheb.iterations(),
        "Jacobi {} vs Chebyshev {}",
        jacobi.iterations(),
        cheb.iterations()
    );
    let rel = (cheb.compliance() - jacobi.compliance()).abs() / cheb.compliance();
    assert!(rel < 1e-7, "{rel}");

    let start = Start::occupancy(design.unwrap());
    let settings = Settings {
        min_volume_fraction: 0.85,
        ..Settings::default()
    };
    let front = explore::trace(&model, &start, &settings, &mut [], &[], &mut |_| {}).unwrap();
    assert!(front.points.len() >= 4, "{} points", front.points.len());
    for pt in &front.points {
        assert!(
            pt.cg_iterations <= 25 * pt.solves,
            "vf {}: {} CG iterations over {} solves",
            pt.volume_fraction,
            pt.cg_iterations,
            pt.solves
        );
    }
}

/// The model of a mesh domain holds only the part's cells. Against the whole box with void
/// cells at 1e-9 E (supports and a point load on the same part nodes), the compliance agrees to
/// 1e-6 and the part's displacements to 1e-5 of the largest: the difference is the void's
/// stiffness. At 1e-3 E (the wrong model for a part in free space) they differ by over 1e-4.
#[test]
fn a_mesh_domain_model_matches_the_box_model_with_vanishing_void() {
    let p = rocker();
    let mut opts = p.solver_options().unwrap();
    opts.tolerance = 1e-11;
    let grid = p.grid().unwrap();
    let cells = p.domain_design().unwrap().unwrap();
    let supports = p.supports().unwrap();
    // A load point on the part: the centre of its highest cell's top face corner.
    let top = (0..cells.cells.len())
        .filter(|&e| cells.cells[e])
        .max_by_key(|&e| (e / (grid.dims[0] * grid.dims[1]), e))
        .unwrap();
    let c = grid.center_of(top) + DVec3::splat(0.5 * grid.spacing);
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Point(c),
        kind: LoadKind::Force(DVec3::new(0.0, -1000.0, 0.0)),
    };
    let material = p.material().unwrap();
    let part = Model::on_cells(
        grid,
        material,
        &supports,
        std::slice::from_ref(&load),
        opts,
        Some(&cells.cells),
    )
    .unwrap();
    let sp = solve_with(
        &part,
        &part.element_scales(Some(&cells)).unwrap(),
        None,
        &opts,
    )
    .unwrap();
    for (void, agrees) in [(1e-9, true), (1e-3, false)] {
        let m = Material {
            void_scale: void,
            ..material
        };
        let boxed = Model::new(grid, m, &supports, std::slice::from_ref(&load), opts).unwrap();
        let sb = solve_with(
            &boxed,
            &boxed.element_scales(Some(&cells)).unwrap(),
            None,
            &opts,
        )
        .unwrap();
        let rel = (sp.compliance() - sb.compliance()).abs() / sp.compliance();
        let (up, ub) = (
            sp.cases[0].displacement.to_box(),
            sb.cases[0].displacement.to_box(),
        );
        let umax = up.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let held = part.fixed_mask();
        let dmax = up
            .iter()
            .zip(ub)
            .enumerate()
            .filter(|(d, _)| !held[*d])
            .fold(0.0f64, |a, (_, (x, y))| a.max((x - y).abs()));
        eprintln!(
            "void {void}: compliance {rel:e}, displacement {:e}",
            dmax / umax
        );
        if agrees {
            assert!(rel < 1e-6, "void {void}: compliance {rel}");
            assert!(
                dmax < 1e-5 * umax,
                "void {void}: displacement {dmax} of {umax}"
            );
        } else {
            assert!(rel > 1e-4, "void {void}: compliance {rel}");
        }
    }
}

/// A load whose region holds no node of the part's cells cannot act: an error that says so,
/// not a force on the ersatz void.
#[test]
fn a_load_beside_a_mesh_domain_is_an_error() {
    let text = std::fs::read_to_string("data/rocker/rocker.toml")
        .unwrap()
        .replace("min = [-20, -30, 94]", "min = [-20, 22, 94]");
    let p = Problem::parse(&text, Path::new("data/rocker/rocker.toml")).unwrap();
    let e = p.model().err().unwrap().to_string();
    assert!(
        e.contains("load 'top'") && e.contains("cannot act on the part"),
        "{e}"
    );
}

/// A thin diagonal strut, 3% of a 28³ box, clamped at the bottom and pushed sideways at the top:
/// multigrid on the strut's cells alone needs at most 3× the iterations of the solid box.
#[test]
fn a_thin_diagonal_strut_in_a_big_box_keeps_the_iteration_count_flat() {
    let n = 28;
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [n, n, n]).unwrap();
    let mut strut = vec![false; n * n * n];
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let (di, dj) = (i.abs_diff(k), j.abs_diff(k));
                strut[i + n * (j + n * k)] = di <= 2 && dj <= 2;
            }
        }
    }
    let frac = strut.iter().filter(|&&s| s).count() as f64 / strut.len() as f64;
    assert!((0.025..0.035).contains(&frac), "{frac}");
    let support = Support {
        name: "floor".into(),
        region: Region::Box {
            min: DVec3::new(0.0, 0.0, 0.0),
            max: DVec3::new(n as f64, n as f64, 0.0),
        },
        fix: [true; 3],
    };
    let load = Load {
        name: "push".into(),
        case: "default".into(),
        region: Region::Box {
            min: DVec3::new(0.0, 0.0, n as f64),
            max: DVec3::new(n as f64, n as f64, n as f64),
        },
        kind: LoadKind::Force(DVec3::new(1.0, 0.0, 0.0)),
    };
    let opts = SolverOptions {
        method: feasible::fea::Method::Multigrid,
        max_iterations: 500,
        ..Default::default()
    };
    let (sup, ld) = (std::slice::from_ref(&support), std::slice::from_ref(&load));
    let m = Model::on_cells(grid, Material::default(), sup, ld, opts, Some(&strut)).unwrap();
    let s = solve_with(&m, &vec![1.0; strut.len()], None, &opts).unwrap();
    let b = Model::new(grid, Material::default(), sup, ld, opts).unwrap();
    let sb = solve_with(&b, &vec![1.0; strut.len()], None, &opts).unwrap();
    eprintln!(
        "strut ({:.1}%): {} CG iterations, box {}",
        100.0 * frac,
        s.iterations(),
        sb.iterations()
    );
    assert!(
        s.iterations() <= 3 * sb.iterations(),
        "strut {} vs box {}",
        s.iterations(),
        sb.iterations()
    );
}

/// The rocker arm at 1 mm as its front left it at vf 0.70 without the minimum member
/// thickness (`data/rocker/rocker-1mm-vf0.70.grid`, written by `feasible explore` with
/// `clear_thin = false`): its one-cell-thick skins and the pieces they hold make the solve
/// need 788 CG iterations. Clearing the thin members and then what floats
/// (`explore::thin::clear_thin`, `connect::clear_floating`, as the tracer does) brings it to
/// at most 60, 5× the solid box's 12; the floating pieces alone (198 iterations) do not. The
/// compliance moves by the removed cells' share only (under 3%).
#[test]
fn clearing_one_cell_thick_members_bounds_the_cg_iterations_on_a_real_part_design() {
    use feasible::explore::connect::clear_floating;
    use feasible::explore::start::Roles;
    use feasible::explore::thin::clear_thin;
    let text = std::fs::read_to_string("data/rocker/rocker.toml")
        .unwrap()
        .replace("voxel = 2.0", "voxel = 1.0");
    let p = Problem::parse(&text, Path::new("data/rocker/rocker.toml")).unwrap();
    let model = p.model().unwrap();
    let design = feasible::cli::analyze::read_design(
        Path::new("data/rocker/rocker-1mm-vf0.70.grid"),
        &model,
    )
    .unwrap();
    let roles = Roles::new(&model, &Start::domain(&model)).unwrap();
    let lat = &model.lattice;
    let density: Vec<f64> = design
        .cells
        .iter()
        .map(|&c| f64::from(u8::from(c)))
        .collect();
    let solve = |density: &[f64], max_iterations: usize| {
        let occ = feasible::geom::Occupancy {
            spec: design.spec,
            cells: density.iter().map(|&d| d >= 0.5).collect(),
        };
        let scale = model.element_scales(Some(&occ)).unwrap();
        let opts = SolverOptions {
            max_iterations,
            ..model.options
        };
        solve_with(&model, &scale, None, &opts)
    };
    // Without the rule, after clearing only what floats: far above the bound.
    let mut floating = density.clone();
    clear_floating(lat, &roles, &mut floating);
    assert!(
        solve(&floating, 150).is_err(),
        "the floating pieces alone converge in 150"
    );
    // With it.
    let mut cleared = density.clone();
    let n = clear_thin(lat, &roles, &mut cleared);
    clear_floating(lat, &roles, &mut cleared);
    let solid = |d: &[f64]| d.iter().filter(|&&v| v >= 0.5).count();
    eprintln!(
        "cleared {n} thin or dust cells; {} -> {} solid",
        solid(&density),
        solid(&cleared)
    );
    assert!(n > 500, "{n}");
    let with = solve(&cleared, 2000).unwrap();
    eprintln!("with the rule: {} CG iterations", with.iterations());
    assert!(with.iterations() <= 60, "{}", with.iterations());
    let reference = solve(&floating, 2000).unwrap();
    let rel = (with.compliance() - reference.compliance()) / reference.compliance();
    assert!((0.0..0.03).contains(&rel), "compliance moved by {rel}");
}

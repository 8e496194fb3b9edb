//! Solver validation: MG-PCG against the direct reference, patch tests, MBB beam, robustness.

use feasible::fea::{
    Face, Load, LoadKind, Material, Method, Model, Region, SolverOptions, Support, solve_with,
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
    let f = if dims[2] == 1 { DVec3::new(0.0, -1.0, 0.0) } else { DVec3::new(0.0, 0.0, -1.0) };
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Face(Face::parse("x+").unwrap()),
        kind: LoadKind::Force(f),
    };
    Model::new(grid, Material::default(), &[support], &[load], SolverOptions::default()).unwrap()
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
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
        let e = rel(&g.cases[0].displacement, &d.cases[0].displacement);
        eprintln!(
            "{dims:?}: levels {} iterations {} rel {e:e} compliance {}",
            g.levels, g.cases[0].iterations, d.cases[0].compliance
        );
        assert!(e < 1e-8, "{dims:?}: {e}");
        assert!(g.levels > 1);
    }
}

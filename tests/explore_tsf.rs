//! The compliance topological sensitivity against finite differences: punch small holes, compare ΔJ with 𝒯·|hole|.

use feasible::explore::tsf;
use feasible::fea::{
    Face, Load, LoadKind, Material, Method, Model, Region, SolverOptions, Support,
    element_stresses, solve,
};
use feasible::geom::GridSpec;
use glam::DVec3;

/// A cantilever clamped at x = 0 and loaded at the middle of the far face.
fn cantilever(dims: [usize; 3]) -> Model {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).unwrap();
    let planar = dims[2] == 1;
    let wall = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("x-").unwrap()),
        fix: [true; 3],
    };
    let (at, f) = if planar {
        (
            DVec3::new(dims[0] as f64, dims[1] as f64 / 2.0, 0.0),
            DVec3::new(0.0, -1.0, 0.0),
        )
    } else {
        (
            DVec3::new(dims[0] as f64, dims[1] as f64 / 2.0, dims[2] as f64 / 2.0),
            DVec3::new(0.0, 0.3, -1.0),
        )
    };
    // Spread the load over a small patch so that no hole sees a point-load singularity.
    let h = 2.0;
    let tip = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Box {
            min: at - DVec3::new(0.0, h, h),
            max: at + DVec3::new(0.0, h, h),
        },
        kind: LoadKind::Force(f),
    };
    let opts = SolverOptions {
        method: Method::Multigrid,
        tolerance: 1e-10,
        ..SolverOptions::default()
    };
    Model::new(grid, Material::default(), &[wall], &[tip], opts).unwrap()
}

/// Elements whose centre lies within `r` of `c`.
fn ball(model: &Model, c: DVec3, r: f64) -> Vec<usize> {
    (0..model.lattice.num_elems())
        .filter(|&e| {
            let mut d = model.grid.center_of(e) - c;
            if model.dim() == 2 {
                d.z = 0.0;
            }
            d.length() <= r
        })
        .collect()
}

struct Probe {
    /// Finite-difference compliance change.
    dj: f64,
    /// Predicted by the formula: Σ over the hole's elements of 𝒯 × element volume.
    predicted: f64,
    /// Predicted by the 2D formula with the full stress (what some codes do in 3D).
    predicted_2d: f64,
}

fn probe(model: &Model, centres: &[DVec3], r: f64) -> Vec<Probe> {
    let ne = model.lattice.num_elems();
    let full = vec![1.0; ne];
    let sol = solve(model, &full, None).unwrap();
    let j0 = sol.compliance();
    let sigma = element_stresses(model, &full, sol.cases[0].displacement.to_box());
    let mut t = vec![0.0; ne];
    tsf::element_tsf(model, &full, std::slice::from_ref(&sigma), &[1.0], &mut t);
    let nv = model.element.nv;
    let e_mod = model.material.youngs_modulus;
    centres
        .iter()
        .map(|&c| {
            let hole = ball(model, c, r);
            let mut scale = full.clone();
            hole.iter()
                .for_each(|&e| scale[e] = model.material.void_scale);
            let j = solve(model, &scale, Some(&sol)).unwrap().compliance();
            let v = model.element.volume;
            Probe {
                dj: j - j0,
                predicted: hole.iter().map(|&e| t[e] * v).sum(),
                predicted_2d: hole
                    .iter()
                    .map(|&e| {
                        let s = &sigma[e * nv..(e + 1) * nv];
                        let ss: f64 = s[..3].iter().map(|x| x * x).sum::<f64>()
                            + 2.0 * s[3..].iter().map(|x| x * x).sum::<f64>();
                        let tr: f64 = s[..3].iter().sum();
                        (4.0 * ss - tr * tr) / e_mod * v
                    })
                    .sum(),
            }
        })
        .collect()
}

/// The order of the indices of `v`, by value.
fn ranking(v: &[f64]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    idx
}

fn check(probes: &[Probe], tol: f64, what: &str) {
    for (i, p) in probes.iter().enumerate() {
        let err = p.dj / p.predicted - 1.0;
        println!(
            "{what} hole {i}: dJ {:.6e}, T|hole| {:.6e}, rel error {err:+.4}, 2D formula {:+.4}",
            p.dj,
            p.predicted,
            p.dj / p.predicted_2d - 1.0
        );
    }
    for (i, p) in probes.iter().enumerate() {
        let err = p.dj / p.predicted - 1.0;
        assert!(err.abs() <= tol, "{what} hole {i}: relative error {err}");
    }
    let by_fd: Vec<f64> = probes.iter().map(|p| p.dj).collect();
    let by_t: Vec<f64> = probes.iter().map(|p| p.predicted).collect();
    assert_eq!(ranking(&by_fd), ranking(&by_t), "{what}: rankings differ");
}

#[test]
fn plane_stress_sensitivity_predicts_the_compliance_change_of_small_holes() {
    let model = cantilever([120, 60, 1]);
    let centres = [
        DVec3::new(20.0, 30.0, 0.0),
        DVec3::new(60.0, 42.0, 0.0),
        DVec3::new(50.0, 15.0, 0.0),
        DVec3::new(40.0, 48.0, 0.0),
        DVec3::new(30.0, 12.0, 0.0),
    ];
    // A disc of radius 3.5 voxels (about 40 elements): smaller staircase discs overshoot in shear.
    let probes = probe(&model, &centres, 3.5);
    check(&probes, 0.15, "2D");
}

#[test]
fn spherical_cavity_sensitivity_predicts_the_compliance_change_in_3d_and_the_2d_formula_does_not() {
    let model = cantilever([40, 20, 20]);
    let centres = [
        DVec3::new(10.0, 10.0, 4.5),
        DVec3::new(14.0, 12.0, 15.0),
        DVec3::new(24.0, 10.0, 15.5),
        DVec3::new(10.0, 10.0, 10.0),
        DVec3::new(30.0, 10.0, 16.5),
    ];
    let probes = probe(&model, &centres, 2.2);
    check(&probes, 0.15, "3D");
    let worst_2d = probes
        .iter()
        .map(|p| (p.dj / p.predicted_2d - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(
        worst_2d > 0.15,
        "the 2D formula should miss in 3D, worst error {worst_2d}"
    );
}

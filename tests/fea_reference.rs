//! Cross-validation of the voxel FEA against scikit-fem (Python) on identical grids and boundary
//! conditions, and of a 3D cantilever against Timoshenko beam theory.
//!
//! The scikit-fem side is tests/reference/skfem_elasticity.py (needs `scikit-fem scipy numpy`,
//! see tests/reference/requirements.txt). Set `FEASIBLE_SKIP_PYTHON=1` to skip it.

mod common;

use std::path::Path;
use std::process::Command;

use feasible::fea::{
    Face, Load, LoadKind, Material, Method, Model, Plane, Region, SolverOptions, Support,
    solve_with,
};
use feasible::geom::GridSpec;
use glam::DVec3;

fn skfem(spec: &serde_json::Value, dir: &Path) -> serde_json::Value {
    let path = dir.join("spec.json");
    std::fs::write(&path, spec.to_string()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/skfem_elasticity.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&path)
        .output()
        .expect("python3 not found: install Python 3 and tests/reference/requirements.txt, or set FEASIBLE_SKIP_PYTHON=1");
    assert!(
        out.status.success(),
        "skfem_elasticity.py failed (pip install -r tests/reference/requirements.txt):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap()).unwrap()
}

fn bx(min: DVec3, max: DVec3) -> Region {
    Region::Box { min, max }
}

/// One problem on both sides: clamped at x = 0, a total force on the x = max face, optionally a
/// roller box and a design with holes given as per-cell scales.
fn compare(dims: [usize; 3], h: f64, plane: Plane, holes: bool) {
    let dim = if dims[2] == 1 { 2 } else { 3 };
    let origin = DVec3::new(-1.0, 0.5, 2.0);
    let grid = GridSpec::new(origin, h, dims).unwrap();
    let max = grid.max();
    let hi = if dim == 2 {
        DVec3::new(max.x, max.y, origin.z)
    } else {
        max
    };
    let mat = Material {
        youngs_modulus: 210.0,
        poisson_ratio: 0.3,
        plane,
        thickness: 0.7,
        ..Material::default()
    };
    let force = if dim == 2 {
        DVec3::new(0.3, -1.0, 0.0)
    } else {
        DVec3::new(0.3, -0.5, -1.0)
    };
    let sup = [
        Support {
            name: "clamp".into(),
            region: bx(origin, DVec3::new(origin.x, hi.y, hi.z)),
            fix: [true; 3],
        },
        Support {
            name: "roller".into(),
            region: bx(
                DVec3::new(origin.x + 0.5 * (max.x - origin.x), origin.y, origin.z),
                DVec3::new(max.x, origin.y, hi.z),
            ),
            fix: [false, true, false],
        },
    ];
    let load_region = bx(DVec3::new(max.x, origin.y, origin.z), hi);
    let loads = [Load {
        name: "tip".into(),
        case: "default".into(),
        region: load_region,
        kind: LoadKind::Force(force),
    }];
    let m = Model::new(grid, mat, &sup, &loads, SolverOptions::default()).unwrap();
    let scale: Vec<f64> = (0..m.lattice.num_elems())
        .map(|e| {
            let c = grid.center_of(e) - origin;
            let r = (c.x % (8.0 * h) - 4.0 * h).hypot(c.y % (8.0 * h) - 4.0 * h);
            if holes && r < 2.5 * h {
                mat.void_scale
            } else {
                1.0
            }
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let scales_path = dir.path().join("scales.txt");
    std::fs::write(
        &scales_path,
        scale
            .iter()
            .map(|v| format!("{v:e}"))
            .collect::<Vec<_>>()
            .join("\n"),
    )
    .unwrap();
    let o = |v: DVec3| -> Vec<f64> { v.to_array()[..dim].to_vec() };
    let axes: Vec<usize> = (0..dim).collect();
    let spec = serde_json::json!({
        "dims": &dims[..dim], "h": h, "origin": o(origin), "E": mat.youngs_modulus, "nu": mat.poisson_ratio,
        "plane": if plane == Plane::Stress { "stress" } else { "strain" }, "thickness": mat.thickness,
        "fixed": [
            {"box": [o(origin), o(DVec3::new(origin.x, hi.y, hi.z))], "axes": axes},
            {"box": [o(DVec3::new(origin.x + 0.5 * (max.x - origin.x), origin.y, origin.z)), o(DVec3::new(max.x, origin.y, hi.z))], "axes": [1]},
        ],
        "loads": [{"box": [o(DVec3::new(max.x, origin.y, origin.z)), o(hi)], "force": o(force)}],
        "scales": scales_path.to_str().unwrap(),
    });
    let reference = skfem(&spec, dir.path());
    let c_ref = reference["compliance"].as_f64().unwrap();
    assert_eq!(reference["dofs"].as_u64().unwrap() as usize, m.num_dofs());
    for method in [Method::Direct, Method::Multigrid] {
        let mut opts = SolverOptions {
            method,
            tolerance: 1e-12,
            ..SolverOptions::default()
        };
        opts.multigrid.max_coarse_dofs = 500;
        let sol = solve_with(&m, &scale, None, &opts).unwrap();
        let c = sol.compliance();
        let rel = ((c - c_ref) / c_ref).abs();
        eprintln!(
            "{dims:?} {plane:?} holes={holes} {method:?}: ours {c:.12e} scikit-fem {c_ref:.12e} rel {rel:.1e}"
        );
        assert!(rel < 1e-6, "{dims:?} {method:?}: {c} vs {c_ref}");
        let umax = reference["max_displacement"].as_f64().unwrap();
        assert!(((sol.cases[0].max_displacement - umax) / umax).abs() < 1e-6);
    }
}

#[test]
fn compliance_matches_scikit_fem_2d_and_3d() {
    if common::skip_python("the scikit-fem comparison in tests/fea_reference.rs") {
        return;
    }
    compare([40, 16, 1], 0.25, Plane::Stress, false);
    compare([40, 16, 1], 0.25, Plane::Strain, true);
    compare([24, 8, 8], 0.5, Plane::Stress, false);
    compare([24, 8, 8], 0.5, Plane::Stress, true);
}

/// Tip deflection of a clamped square beam (L = 10 b) under an end load, mean over the tip face.
fn cantilever_tip(n: usize) -> f64 {
    let (b, l) = (1.0, 10.0);
    let h = b / n as f64;
    let grid = GridSpec::new(DVec3::ZERO, h, [10 * n, n, n]).unwrap();
    let sup = [Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("x-").unwrap()),
        fix: [true; 3],
    }];
    let loads = [Load {
        name: "P".into(),
        case: "default".into(),
        region: Region::Face(Face::parse("x+").unwrap()),
        kind: LoadKind::Force(DVec3::new(0.0, 0.0, -1.0)),
    }];
    let m = Model::new(
        grid,
        Material {
            youngs_modulus: 1000.0,
            ..Material::default()
        },
        &sup,
        &loads,
        SolverOptions {
            method: Method::Multigrid,
            tolerance: 1e-10,
            ..SolverOptions::default()
        },
    )
    .unwrap();
    let sol = solve_with(&m, &m.element_scales(None).unwrap(), None, &m.options).unwrap();
    let u = sol.cases[0].displacement.to_box();
    let tip: Vec<f64> = (0..m.lattice.num_nodes())
        .filter(|&v| (m.node_position(v).x - l).abs() < 1e-9)
        .map(|v| -u[3 * v + 2])
        .collect();
    tip.iter().sum::<f64>() / tip.len() as f64
}

fn timoshenko() -> f64 {
    let (e, nu, b, l, p) = (1000.0f64, 0.3f64, 1.0f64, 10.0f64, 1.0f64);
    let i = b.powi(4) / 12.0;
    let g = e / (2.0 * (1.0 + nu));
    let kappa = 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu);
    p * l.powi(3) / (3.0 * e * i) + p * l / (kappa * g * b * b)
}

/// Convergence of the H8 tip deflection towards Timoshenko theory on coarse grids (2 and 4
/// elements through the depth; the fine grid is the ignored test below). Trilinear hexes are too
/// stiff in bending and converge from below, at about second order.
#[test]
fn cantilever_converges_towards_timoshenko() {
    let t = timoshenko();
    let d: Vec<f64> = [2, 4].iter().map(|&n| cantilever_tip(n)).collect();
    let ratio = (t - d[0]) / (t - d[1]);
    eprintln!(
        "Timoshenko {t:.6}; H8 n=2,4: {d:?}; error ratio {ratio:.2} (order {:.2})",
        ratio.log2()
    );
    assert!(d[0] < d[1] && d[1] < t);
    assert!(ratio > 2.5, "error ratio {ratio}");
}

/// The fine grid (8 elements through the depth, 80 × 8 × 8) is within 2% of Timoshenko theory.
#[test]
#[ignore = "about 10 s in the dev profile; run with --ignored"]
fn cantilever_matches_timoshenko_within_two_percent() {
    let t = timoshenko();
    let d: Vec<f64> = [2, 4, 8].iter().map(|&n| cantilever_tip(n)).collect();
    let order = ((d[1] - d[0]) / (d[2] - d[1])).log2();
    let extrapolated = d[2] + (d[2] - d[1]) / (2f64.powf(order) - 1.0);
    eprintln!(
        "Timoshenko {t:.6}; H8 n=2,4,8: {d:?}; errors {:?}; observed order {order:.2}; Richardson {extrapolated:.6} ({:+.3}%)",
        d.iter().map(|x| (x - t) / t).collect::<Vec<_>>(),
        100.0 * (extrapolated - t) / t
    );
    assert!(((d[2] - t) / t).abs() < 0.02, "{} vs {t}", d[2]);
}

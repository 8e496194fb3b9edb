//! The `feasible analyze` command end to end: problem files, designs, JSON and VTK output, errors.

use std::path::Path;
use std::process::Command;

fn analyze(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_feasible"))
        .arg("analyze")
        .args(args)
        .output()
        .unwrap()
}

fn data(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data/fea")
        .join(name)
        .display()
        .to_string()
}

#[test]
fn analyze_mbb_writes_json_and_vti() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = analyze(&[
        &data("mbb2d.toml"),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("analysis.json")).unwrap()).unwrap();
    for k in [
        "compliance",
        "max_displacement",
        "dofs",
        "iterations",
        "seconds",
    ] {
        assert!(j.get(k).is_some(), "missing {k}");
    }
    let c = j["compliance"].as_f64().unwrap();
    assert!((c - 125.877763472821).abs() < 1e-8 * c, "{c}");
    assert_eq!(j["dofs"].as_u64().unwrap(), 2 * 61 * 21);
    assert!(j["cases"][0]["force_imbalance"].as_f64().unwrap() < 1e-9);
    let vti = std::fs::read_to_string(out.join("analysis.vti")).unwrap();
    assert!(vti.contains("WholeExtent=\"0 60 0 20 0 0\"") && vti.contains("Name=\"displacement\""));

    // The written .vti is a valid design: analyse it again with half the beam void.
    let grid = feasible::geom::GridSpec::new(glam::DVec3::ZERO, 1.0, [60, 20, 1]).unwrap();
    let design: Vec<f64> = (0..grid.len())
        .map(|e| {
            if grid.coords(e)[1] < 10 || grid.coords(e)[0] < 5 {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let path = dir.path().join("design.vti");
    feasible::fea::vtk::write_vti(
        &path,
        &grid,
        &[],
        &[feasible::fea::vtk::Field {
            name: "design",
            components: 1,
            values: &design,
        }],
    )
    .unwrap();
    let out2 = dir.path().join("out2");
    let o = analyze(&[
        &data("mbb2d.toml"),
        "--design",
        path.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("analysis.json")).unwrap())
            .unwrap();
    assert!(j2["compliance"].as_f64().unwrap() > c);
    assert_eq!(
        j2["solid_elements"].as_u64().unwrap() as usize,
        design.iter().filter(|&&v| v > 0.5).count()
    );
}

#[test]
fn analyze_3d_with_load_cases() {
    let dir = tempfile::tempdir().unwrap();
    let o = analyze(&[
        &data("cantilever3d.toml"),
        "--out",
        dir.path().to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("analysis.json")).unwrap())
            .unwrap();
    let cases = j["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 2);
    for c in cases {
        let f = c["applied_force"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap().abs())
            .fold(0.0, f64::max);
        assert!(c["force_imbalance"].as_f64().unwrap() < 1e-6 * f, "{c}");
    }
    let vti = std::fs::read_to_string(dir.path().join("analysis.vti")).unwrap();
    assert!(vti.contains("displacement_bending") && vti.contains("von_mises_torsion"));
}

#[test]
fn analyze_reports_unknown_keys_and_mechanisms() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.toml");
    std::fs::write(&p, "[domain]\nbox = { min = [0, 0], max = [4, 2] }\nvoxel = 1.0\n[material]\nyoungs_modulus = 1.0\npoisson_ratio = 0.3\nyoung = 2\n").unwrap();
    let o = analyze(&[p.to_str().unwrap(), "--out", dir.path().to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("young") && err.contains("bad.toml"),
        "{err}"
    );
    std::fs::write(&p, "[domain]\nbox = { min = [0, 0], max = [4, 2] }\nvoxel = 1.0\n[material]\nyoungs_modulus = 1.0\npoisson_ratio = 0.3\n[[support]]\nregion = { face = \"x-\" }\nfix = [\"x\"]\n[[load]]\nregion = { face = \"x+\" }\nforce = [1, 0]\n").unwrap();
    let o = analyze(&[p.to_str().unwrap(), "--out", dir.path().to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("translation along y"),
        "{err}"
    );
}

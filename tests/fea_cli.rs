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

/// A closed OBJ box (outward-facing triangles).
fn obj_box(min: [f64; 3], max: [f64; 3]) -> String {
    let mut s = String::new();
    for k in 0..8 {
        let p = [
            if k & 1 == 0 { min[0] } else { max[0] },
            if k & 2 == 0 { min[1] } else { max[1] },
            if k & 4 == 0 { min[2] } else { max[2] },
        ];
        s += &format!("v {} {} {}\n", p[0], p[1], p[2]);
    }
    // Faces as quads (1-based), counter-clockwise seen from outside.
    for q in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        s += &format!(
            "f {} {} {}\nf {} {} {}\n",
            q[0], q[1], q[2], q[0], q[2], q[3]
        );
    }
    s
}

/// Mesh-selected supports and a mesh design give the same answer as the equivalent box and grid.
#[test]
fn analyze_with_mesh_region_and_mesh_design() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("wall.obj"),
        obj_box([-0.5, -0.5, -0.5], [0.5, 4.5, 4.5]),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("part.obj"),
        obj_box([0.0, 0.0, 0.0], [12.0, 4.0, 2.0]),
    )
    .unwrap();
    let base = "[domain]\nbox = { min = [0, 0, 0], max = [12, 4, 4] }\nvoxel = 1.0\n[material]\nyoungs_modulus = 100.0\npoisson_ratio = 0.3\n";
    let tail =
        "[[load]]\nregion = { box = { min = [12, 0, 0], max = [12, 4, 2] } }\nforce = [0, 0, -1]\n";
    let with_mesh = format!("{base}[[support]]\nregion = {{ mesh = \"wall.obj\" }}\n{tail}");
    let with_box = format!(
        "{base}[[support]]\nregion = {{ box = {{ min = [0, 0, 0], max = [0, 4, 4] }} }}\n{tail}"
    );
    let mut results = Vec::new();
    for (name, text) in [("mesh.toml", with_mesh), ("box.toml", with_box)] {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        let out = dir.path().join(format!("out_{name}"));
        let design = dir.path().join("part.obj");
        let o = analyze(&[
            p.to_str().unwrap(),
            "--design",
            design.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("analysis.json")).unwrap())
                .unwrap();
        assert_eq!(j["solid_elements"].as_u64().unwrap(), 12 * 4 * 2);
        // The wall's nodes on the part (the design's cells are the model): 5 × 3 of its 5 × 5.
        assert_eq!(j["fixed_dofs"].as_u64().unwrap(), 5 * 3 * 3);
        results.push(j["compliance"].as_f64().unwrap());
    }
    assert!(
        (results[0] - results[1]).abs() < 1e-12 * results[1],
        "{results:?}"
    );
}

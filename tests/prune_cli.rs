//! `feasible prune` end to end: outputs, report keys, grid round trip, and clear errors for bad
//! problem files.

use std::process::Command;

use feasible::geom::{MeshReport, Occupancy, load_mesh};

fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_feasible"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const LATCH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.obj");

fn problem(dir: &tempfile::TempDir, body: &str) -> String {
    let p = dir.path().join("p.toml");
    std::fs::write(&p, body).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn prune_writes_meshes_grid_image_and_report() {
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        &d,
        &format!(
            r#"
[domain]
box = {{ min = [0, 0, 0], max = [60, 40, 5] }}
voxel = 1.0

[[constraint]]
name = "swing"
kind = "containment_under_motion"
envelope = "{LATCH}"
motion = {{ kind = "rotation", axis = [0, 0, 1], pivot = [6, 6, 0], from_deg = 0, to_deg = -21 }}
mode = "inner"

[[constraint]]
kind = "keep_out"
region = {{ box = {{ min = [2, 2, 0], max = [4, 4, 5] }} }}
"#
        ),
    );
    let out = d.path().join("out");
    let (code, err) = run(&["prune", &p, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{err}");
    for f in [
        "maximal.stl",
        "maximal.glb",
        "maximal.grid",
        "report.json",
        "section.png",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["domain_volume"], 12000.0);
    let v = r["maximal_volume"].as_f64().unwrap();
    assert!(v > 500.0 && v < 1842.6, "{v}");
    let cs = r["constraints"].as_array().unwrap();
    assert_eq!(cs.len(), 2);
    for c in cs {
        for k in ["name", "kind", "class", "removed_volume", "seconds"] {
            assert!(!c[k].is_null(), "report misses {k}");
        }
        assert_eq!(c["class"], "pointwise");
    }
    assert_eq!(r["checks"][0]["exits"], 0);
    let (occ, _) = Occupancy::read_grid(&out.join("maximal.grid")).unwrap();
    assert!((occ.volume() - v).abs() < 1e-9);
    for f in ["maximal.stl", "maximal.glb"] {
        let rep = MeshReport::of(&load_mesh(out.join(f)).unwrap());
        assert!(rep.is_watertight(), "{f}: {}", rep.summary());
    }
}

#[test]
fn bad_problem_files_name_the_key_or_file() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("o");
    let o = out.to_str().unwrap();
    let cases: Vec<(String, Vec<&str>)> = vec![
        ("[domain]\nbox = { min = [0,0,0], max = [1,1,1] }\nvoxel = 0.1\ncolour = 3\n".into(), vec!["colour"]),
        ("[domain]\nbox = { min = [0,0,0], max = [1,1,1] }\nvoxel = nan\n".into(), vec!["voxel"]),
        ("[domain]\nbox = { min = [0,0,0], max = [1,1] }\nvoxel = 0.1\n".into(), vec!["[domain] box"]),
        (
            "[domain]\nbox = { min = [0,0,0], max = [1,1,1] }\nvoxel = 0.1\n[[constraint]]\nkind = \"containment_under_motion\"\nenvelope = \"missing.obj\"\nmotion = { kind = \"rotation\", axis = [0,0,1], pivot = [0,0,0], to_deg = 10 }\n".into(),
            vec!["missing.obj"],
        ),
        (
            format!("[domain]\nbox = {{ min = [0,0,0], max = [1,1,1] }}\nvoxel = 0.1\n[[constraint]]\nkind = \"containment_under_motion\"\nenvelope = \"{}\"\nmotion = {{ kind = \"rotation\", axis = [0,0,1], pivot = [0,0,0], to_deg = 10 }}\n",
                concat!(env!("CARGO_MANIFEST_DIR"), "/data/meshes/stanford-bunny.obj")),
            vec!["not closed"],
        ),
        ("[domain]\nbox = { min = [0,0,0], max = [1,1,1] }\nvoxel = 0.1\n[[constraint]]\nkind = \"teleport\"\n".into(), vec!["teleport"]),
        (
            format!("[domain]\nbox = {{ min = [100,100,100], max = [101,101,101] }}\nvoxel = 0.25\n[[constraint]]\nkind = \"keep_in\"\nregion = {{ mesh = \"{LATCH}\" }}\n"),
            vec!["no material"],
        ),
        ("[domain]\nbox = { min = [0,0,0], max = [1,1,1] }\nvoxel = 0.1\n[[constraint]]\nkind = \"keep_out\"\n".into(), vec!["region"]),
    ];
    for (body, needles) in cases {
        let p = problem(&d, &body);
        let (code, err) = run(&["prune", &p, "--out", o, "--quiet"]);
        assert_eq!(code, 1, "{body}\n{err}");
        assert!(!err.contains("panicked"), "{err}");
        for n in needles {
            assert!(err.contains(n), "error `{err}` does not name `{n}`");
        }
    }
}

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
    assert_eq!(r["checks"][0]["failures"], 0);
    assert_eq!(r["checks"][0]["ok"], true);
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

/// The shipped latch problem at a coarse voxel (same keys, envelope path made absolute).
fn coarse_latch(dir: &tempfile::TempDir, voxel: f64) -> String {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.toml"))
        .unwrap()
        .replace("voxel = 0.25", &format!("voxel = {voxel}"))
        .replace(
            "envelope = \"latch.obj\"",
            &format!("envelope = \"{LATCH}\""),
        );
    assert!(text.contains(&format!("voxel = {voxel}")));
    problem(dir, &text)
}

#[test]
fn prune_and_analyze_run_on_the_same_latch_file() {
    let d = tempfile::tempdir().unwrap();
    let p = coarse_latch(&d, 0.5);
    let a = d.path().join("A");
    let (code, err) = run(&["prune", &p, "--out", a.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{err}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["checks_ok"], true);
    assert_eq!(report["grid"]["dims"], serde_json::json!([120, 80, 10]));
    let b = d.path().join("B");
    let grid = a.join("maximal.grid");
    let (code, err) = run(&[
        "analyze",
        &p,
        "--design",
        grid.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let analysis: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("analysis.json")).unwrap()).unwrap();
    // The same grid block in both reports.
    assert_eq!(analysis["grid"], report["grid"]);
    let solid = analysis["solid_elements"].as_f64().unwrap();
    let cell = 0.5f64.powi(3);
    assert!((solid * cell - report["maximal_volume"].as_f64().unwrap()).abs() < 1e-9);
    let c = analysis["compliance"].as_f64().unwrap();
    assert!(c.is_finite() && c > 0.0, "{analysis}");
    // Both loads act on the part: the reaction balances the applied force.
    let case = &analysis["cases"][0];
    let imbalance = case["force_imbalance"].as_f64().unwrap();
    assert!(imbalance < 1e-6 * 100.0, "{case}");
}

#[test]
fn a_mesh_domain_is_accepted_by_prune_and_analyze() {
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        &d,
        &format!(
            r#"
material = "Al6061"
[domain]
mesh = "{LATCH}"
voxel = 1.0

[[constraint]]
kind = "keep_out"
region = {{ box = {{ min = [30, 0, 0], max = [36, 3, 5] }} }}

[[support]]
region = {{ box = {{ min = [0, 0, 0], max = [0, 40, 5] }} }}

[[load]]
region = {{ box = {{ min = [60, 0, 0], max = [60, 20, 5] }} }}
force = [0, -10, 0]
"#
        ),
    );
    let a = d.path().join("A");
    let (code, err) = run(&["prune", &p, "--out", a.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{err}");
    let b = d.path().join("B");
    let (code, err) = run(&["analyze", &p, "--out", b.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{err}");
    let analysis: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("analysis.json")).unwrap()).unwrap();
    // Without --design a mesh domain analyses the cells inside the mesh (5300 of 12000).
    assert_eq!(
        analysis["solid_elements"].as_u64(),
        Some(5300),
        "{analysis}"
    );
}

/// The preserved cells of a problem text (paths relative to `dir`).
fn preserved_cells(dir: &std::path::Path, text: &str) -> feasible::Result<usize> {
    let p = feasible::problem::Problem::parse(text, &dir.join("p.toml"))?;
    let spec = p.grid()?;
    let (domain, _) = p.domain()?;
    let cells = domain.cells(spec, p.default_mode());
    Ok(p.preserved(&cells)?
        .map_or(0, |v| v.iter().filter(|&&c| c).count()))
}

#[test]
fn a_preserved_box_inside_one_cell_preserves_exactly_that_cell() {
    let d = tempfile::tempdir().unwrap();
    let n = preserved_cells(
        d.path(),
        r#"
[domain]
box = { min = [0, 0, 0], max = [2, 2, 2] }
voxel = 0.1
[[preserve]]
region = { box = { min = [1.01, 1.01, 1.01], max = [1.02, 1.02, 1.02] } }
"#,
    )
    .unwrap();
    assert_eq!(n, 1);
}

#[test]
fn the_latch_pivot_box_preserves_exactly_the_1728_cells_it_overlaps() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.toml"))
        .unwrap()
        .replace(
            "envelope = \"latch.obj\"",
            &format!("envelope = \"{LATCH}\""),
        );
    // [4.5, 7.5]² × [1, 4] at voxel 0.25: 12 × 12 × 12 cells (the old rule took 14³ = 2744).
    assert_eq!(preserved_cells(d.path(), &text).unwrap(), 12 * 12 * 12);
}

#[test]
fn a_preserved_mesh_takes_the_cells_it_meets_like_the_same_box() {
    let d = tempfile::tempdir().unwrap();
    let (min, max) = ([0.33, 0.71, 0.52], [1.27, 1.04, 1.49]);
    let mesh = feasible::geom::Cuboid::new(glam::DVec3::from(min), glam::DVec3::from(max))
        .unwrap()
        .mesh();
    feasible::geom::save_mesh(&mesh, d.path().join("r.obj")).unwrap();
    let head = "[domain]\nbox = { min = [0, 0, 0], max = [2, 2, 2] }\nvoxel = 0.1\n[[preserve]]\n";
    let by_box = preserved_cells(
        d.path(),
        &format!("{head}region = {{ box = {{ min = {min:?}, max = {max:?} }} }}\n"),
    )
    .unwrap();
    let by_mesh = preserved_cells(
        d.path(),
        &format!("{head}region = {{ mesh = \"r.obj\" }}\n"),
    )
    .unwrap();
    // x: cells 3..=12 (10), y: 7..=10 (4), z: 5..=14 (10).
    assert_eq!(by_box, 10 * 4 * 10);
    assert_eq!(by_mesh, by_box);
    let tiny = feasible::geom::Cuboid::new(glam::DVec3::splat(1.01), glam::DVec3::splat(1.02))
        .unwrap()
        .mesh();
    feasible::geom::save_mesh(&tiny, d.path().join("t.obj")).unwrap();
    let n = preserved_cells(
        d.path(),
        &format!("{head}region = {{ mesh = \"t.obj\" }}\n"),
    )
    .unwrap();
    assert_eq!(n, 1);
}

#[test]
fn a_preserved_region_outside_the_domain_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let e = preserved_cells(
        d.path(),
        r#"
[domain]
box = { min = [0, 0, 0], max = [2, 2, 2] }
voxel = 0.1
[[preserve]]
name = "far"
region = { box = { min = [5, 5, 5], max = [6, 6, 6] } }
"#,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("far") && e.contains("meets no cell of the domain"),
        "{e}"
    );
}

#[test]
fn a_3d_box_one_voxel_thick_stays_3d_in_prune_and_analyze() {
    // [0,0,0]..[10,10,0.5] at voxel 0.5: 20 × 20 × 1 cells of volume 0.125 = 50 (not an area of 100).
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        &d,
        r#"
material = "unit"
[domain]
box = { min = [0, 0, 0], max = [10, 10, 0.5] }
voxel = 0.5
[[constraint]]
kind = "keep_in"
region = { box = { min = [-1, -1, -1], max = [11, 11, 1] } }
[[support]]
region = { face = "x-" }
[[load]]
region = { face = "x+" }
force = [0, 0, -1]
"#,
    );
    let out = d.path().join("out");
    let (code, err) = run(&["prune", &p, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{err}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let v = report["domain_volume"].as_f64().unwrap();
    assert!((v - 50.0).abs() < 1e-9, "domain_volume {v}");
    // The grid file keeps the dimension: analyze on the pruned design is 3D too.
    let grid = out.join("maximal.grid");
    let (occ, _) = Occupancy::read_grid(&grid).unwrap();
    assert!(!occ.spec.is_planar() && occ.spec.dims == [20, 20, 1]);
    for design in [None, Some(grid.to_str().unwrap())] {
        let b = d.path().join("fea");
        let mut args = vec!["analyze", &p, "--out", b.to_str().unwrap(), "--quiet"];
        if let Some(g) = design {
            args.extend(["--design", g]);
        }
        let (code, err) = run(&args);
        assert_eq!(code, 0, "{err}");
        let a: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(b.join("analysis.json")).unwrap())
                .unwrap();
        let c = a["compliance"].as_f64().unwrap();
        assert!(
            c.is_finite() && c > 0.0,
            "the z force bends the plate: compliance {c}"
        );
    }
}

#[test]
fn a_zero_extent_with_three_coordinates_and_a_z_load_on_a_2d_problem_are_errors() {
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        &d,
        "[domain]\nbox = { min = [0, 0, 0], max = [10, 10, 0] }\nvoxel = 0.5\n",
    );
    let out = d.path().join("out");
    let (code, err) = run(&["prune", &p, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("zero extent along z") && err.contains("[domain] box"),
        "{err}"
    );
    let p = problem(
        &d,
        r#"
material = "unit"
[domain]
box = { min = [0, 0], max = [10, 10] }
voxel = 0.5
[[support]]
region = { face = "x-" }
[[load]]
region = { face = "x+" }
force = [0, 0, -1]
"#,
    );
    let (code, err) = run(&["analyze", &p, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_ne!(code, 0);
    assert!(err.contains("force") && err.contains("2D"), "{err}");
}

fn swing_problem(d: &tempfile::TempDir, keys: &str) -> String {
    problem(
        d,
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
{keys}
"#
        ),
    )
}

#[test]
fn inner_mode_with_a_sampled_test_is_an_error_that_says_why() {
    let d = tempfile::tempdir().unwrap();
    let p = swing_problem(&d, "mode = \"inner\"\ntest = \"sampled\"\nposes = 32");
    let out = d.path().join("out");
    let (code, err) = run(&["prune", &p, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("swing") && err.contains("sampled") && err.contains("cannot certify"),
        "{err}"
    );
}

#[test]
fn the_report_records_the_trajectory_test_and_a_sampled_check_with_exits_fails() {
    let d = tempfile::tempdir().unwrap();
    // Two poses (the ends) miss the swing between them: the 720-pose forward check finds exits.
    let p = swing_problem(&d, "test = \"sampled\"\nposes = 2");
    let out = d.path().join("out");
    let (code, err) = run(&["prune", &p, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_ne!(code, 0, "a failed check fails the command");
    assert!(err.contains("forward check"), "{err}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let c = &report["constraints"][0];
    assert_eq!(c["test"], "sampled");
    assert_eq!(c["poses"], 2);
    let check = &report["checks"][0];
    assert!(check["failures"].as_u64().unwrap() > 0, "{check}");
    assert_eq!(check["ok"], false);
    assert_eq!(report["checks_ok"], false);
    let (code, err) = run(&[
        "prune",
        &p,
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--allow-failed-checks",
    ]);
    assert_eq!(code, 0, "{err}");
    for (keys, test) in [("", "exact"), ("mode = \"inner\"", "swept_slab_polar")] {
        let p = swing_problem(&d, keys);
        let (code, err) = run(&["prune", &p, "--out", out.to_str().unwrap(), "--quiet"]);
        assert_eq!(code, 0, "{err}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        let k = &report["constraints"][0];
        assert_eq!(k["test"], test);
        assert!(k.get("poses").is_none());
        if test == "swept_slab_polar" {
            // The certified volume is the polar sectors' (or the kept cells', if larger): at
            // least the kept cells, and with the undecided volume it bounds the centre-mode
            // volume's limit from above; the report says the polar split.
            assert_eq!(k["refinement"]["polar_split"], 18, "{k}");
            let (cert, und) = (
                k["certified_volume"].as_f64().unwrap(),
                k["undecided_volume"].as_f64().unwrap(),
            );
            assert!(
                cert >= report["maximal_volume"].as_f64().unwrap() - 1e-9,
                "{k}"
            );
            assert!(und > 0.0, "{k}");
        }
        assert_eq!(report["checks"][0]["ok"], true);
    }
}

#[test]
fn a_preserved_region_that_a_constraint_removes_is_infeasible_and_the_message_names_it() {
    // The keep-out box covers the preserved bore: no design can hold both.
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        &d,
        r#"
[domain]
box = { min = [0, 0], max = [10, 10] }
voxel = 0.5
[[constraint]]
name = "clamp"
kind = "keep_out"
region = { box = { min = [0, 0], max = [5, 5] } }
[[preserve]]
name = "bore"
region = { box = { min = [1, 1], max = [2, 2] } }
"#,
    );
    let out = d.path().join("out");
    let (code, text) = run(&["prune", &p, "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains("no feasible design exists") && text.contains("`clamp`"),
        "{text}"
    );
}

#[test]
fn smooth_export_is_a_closed_manifold_inside_the_cells_export() {
    let d = tempfile::tempdir().unwrap();
    let p = swing_problem(&d, "mode = \"inner\"");
    let mut volumes = Vec::new();
    for smooth in [false, true] {
        let out = d.path().join(format!("out{smooth}"));
        let mut args = vec!["prune", &p, "--out", out.to_str().unwrap(), "--quiet"];
        if smooth {
            args.push("--smooth");
        }
        let (code, err) = run(&args);
        assert_eq!(code, 0, "{err}");
        let mesh = load_mesh(out.join("maximal.stl")).unwrap();
        let r = MeshReport::of(&mesh);
        assert!(r.closed && r.manifold && r.consistently_oriented, "{r:?}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(report["surface"]["smooth"], smooth);
        volumes.push(r.signed_volume);
    }
    // Inner mode: the zero level of margin + half-diagonal lies inside the kept cells' boundary.
    assert!(volumes[1] > 0.0 && volumes[1] < volumes[0], "{volumes:?}");
}

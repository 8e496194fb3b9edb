//! `feasible plan` and `feasible check` end to end on a coarse copy of the hood latch: classes
//! and phases, the maximal element passes every requirement, the maximal element scaled up 1.3×
//! fails containment (exit status 1), a design without the preserved bore fails, bad input is a
//! clear error.

use std::path::{Path, PathBuf};

mod common;
use common::feasible as run;

use feasible::geom::{Cuboid, Occupancy, TriMesh, load_mesh, save_mesh};
use glam::{DAffine3, DVec3};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data");

/// data/latch.toml at voxel 1 (inner cells, as the original), the envelope by absolute path, a
/// direct solver (small), its own mass limit (no deflection limit), a support term, a tool
/// term; `extra` is appended.
fn latch(dir: &Path, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(format!("{DATA}/latch.toml")).unwrap();
    assert!(text.contains("voxel = 0.25") && text.contains("envelope = \"latch.obj\""));
    // Its own [explore] limits replace the file's (the last table).
    let text = text[..text.find("\n[explore]").unwrap_or(text.len())].to_string();
    let tool = dir.join("tool.stl");
    let bar = Cuboid::new(DVec3::new(-0.4, -0.4, 0.0), DVec3::new(0.4, 0.4, 20.0))
        .unwrap()
        .mesh();
    save_mesh(&bar, &tool).unwrap();
    let text = text.replace("voxel = 0.25", "voxel = 1.0").replace(
        "envelope = \"latch.obj\"",
        &format!("envelope = \"{DATA}/latch.obj\""),
    );
    let text = format!(
        r#"{text}
[solver]
method = "direct"

[explore]
mass_limit = 1e-4

[[explore.term]]
name = "print support"
kind = "support"
build_direction = "+z"

[[explore.term]]
name = "drill access"
kind = "tool"
mesh = "{}"
{extra}"#,
        tool.display()
    );
    let p = dir.join("latch.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn json(s: &str) -> serde_json::Value {
    serde_json::from_str(s).unwrap_or_else(|e| panic!("{e}: {s}"))
}

fn row<'a>(report: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    report["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == name)
        .unwrap_or_else(|| panic!("no row `{name}` in {report:#}"))
}

/// The mesh's volume centroid (divergence theorem over the triangles' tetrahedra).
fn centroid(m: &TriMesh) -> DVec3 {
    let (mut c, mut v) = (DVec3::ZERO, 0.0);
    for t in 0..m.triangles.len() {
        let [a, b, d] = m.corners(t);
        let w = a.dot(b.cross(d)) / 6.0;
        c += w * (a + b + d) / 4.0;
        v += w;
    }
    c / v
}

#[test]
fn plan_classifies_the_latch_containment_as_pointwise_the_tool_as_local_and_support_as_global() {
    let d = tempfile::tempdir().unwrap();
    let p = latch(d.path(), "");
    let (code, out, err) = run(&["plan", p.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let plan = json(&out);
    let class = |name: &str| {
        plan["requirements"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == name)
            .unwrap_or_else(|| panic!("no `{name}`"))["class"]
            .clone()
    };
    assert_eq!(class("swing clearance"), "pointwise");
    assert_eq!(class("clamp"), "pointwise");
    assert_eq!(class("pivot bore"), "pointwise");
    assert_eq!(class("drill access"), "local");
    assert_eq!(class("print support"), "global");
    assert_eq!(class("mass limit"), "global");
    assert_eq!(class("compliance"), "objective");
    let phases: Vec<&str> = plan["phases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(phases, ["prune", "explore", "check"]);
    let prune = &plan["phases"][0];
    assert!(
        prune["summary"]
            .as_str()
            .unwrap()
            .contains("order is irrelevant")
    );
    let pruned: Vec<&str> = prune["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["requirement"].as_str().unwrap())
        .collect();
    assert!(pruned.contains(&"swing clearance") && !pruned.contains(&"drill access"));
    let explored: Vec<(&str, &str)> = plan["phases"][1]["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["requirement"].as_str().unwrap(),
                s["action"].as_str().unwrap(),
            )
        })
        .collect();
    assert!(
        explored
            .iter()
            .any(|(n, a)| *n == "drill access" && a.contains("penalises"))
    );
    assert!(
        explored
            .iter()
            .any(|(n, a)| *n == "print support" && a.contains("augments"))
    );
    assert!(
        explored
            .iter()
            .any(|(n, a)| *n == "mass limit" && a.contains("delivered"))
    );

    let (code, text, err) = run(&["plan", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(text.contains("§4.3") && text.contains("§4.5"), "{text}");
}

#[test]
fn check_passes_the_maximal_element_and_fails_it_scaled_up_1_3_times_about_its_centroid() {
    let d = tempfile::tempdir().unwrap();
    let p = latch(d.path(), "");
    let ps = p.to_str().unwrap();
    let out = d.path().join("prune");
    let (code, _, err) = run(&["prune", ps, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{err}");

    let maximal = out.join("maximal.stl");
    let report_path = d.path().join("ok.json");
    let (code, text, err) = run(&[
        "check",
        ps,
        maximal.to_str().unwrap(),
        "--out",
        report_path.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text}\n{err}");
    assert!(
        text.contains("swing clearance") && text.contains("pass"),
        "{text}"
    );
    let r = json(&std::fs::read_to_string(&report_path).unwrap());
    assert_eq!(r["all_ok"], true);
    let swing = row(&r, "swing clearance");
    assert_eq!(swing["ok"], true);
    // Certified cells may lie on the envelope's flat top and bottom faces (touching is inside):
    // the least margin is then zero up to rounding, far within the 1e-9-of-size contact
    // tolerance (60 mm latch).
    assert!(swing["margin"].as_f64().unwrap() >= -1e-9 * 60.0, "{swing}");
    assert_eq!(row(&r, "pivot bore")["ok"], true);
    assert_eq!(row(&r, "mass limit")["ok"], true);
    assert!(
        row(&r, "compliance")["ok"].is_null(),
        "compliance is a value"
    );
    assert!(row(&r, "compliance")["value"].as_f64().unwrap() > 0.0);

    // Scaled up 1.3× about its centroid: it now sweeps out of the envelope.
    let mesh = load_mesh(&maximal).unwrap();
    let c = centroid(&mesh);
    let t = DAffine3::from_translation(c)
        * DAffine3::from_scale(DVec3::splat(1.3))
        * DAffine3::from_translation(-c);
    let scaled = d.path().join("scaled.stl");
    save_mesh(&mesh.transformed(&t), &scaled).unwrap();
    let (code, out, err) = run(&["check", ps, scaled.to_str().unwrap(), "--json"]);
    assert_eq!(
        code, 1,
        "a design that breaks containment must exit 1: {err}"
    );
    let r = json(&out);
    assert_eq!(r["all_ok"], false);
    let swing = row(&r, "swing clearance");
    assert_eq!(swing["ok"], false, "{swing}");
    assert!(swing["margin"].as_f64().unwrap() < 0.0, "{swing}");
    assert!(swing["worst_point"].is_array(), "{swing}");
    assert_eq!(row(&r, "domain")["ok"], false);

    // The table says which requirement fails and where.
    let (code, text, _) = run(&["check", ps, scaled.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(
        text.contains("FAIL") && text.contains("worst point"),
        "{text}"
    );
    assert!(
        text.lines().last().unwrap().contains("swing clearance"),
        "{text}"
    );
}

#[test]
fn a_design_without_the_preserved_bore_fails_and_a_mass_limit_below_its_mass_fails() {
    let d = tempfile::tempdir().unwrap();
    let p = latch(d.path(), "");
    let out = d.path().join("prune");
    let (code, _, err) = run(&[
        "prune",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let (occ, preserved) = Occupancy::read_grid(&out.join("maximal.grid")).unwrap();
    let preserved = preserved.unwrap();
    let mut holed = occ.clone();
    for (c, &p) in holed.cells.iter_mut().zip(&preserved) {
        *c &= !p;
    }
    let path = d.path().join("holed.grid");
    holed.write_grid(None, &path).unwrap();
    let (code, out_json, err) = run(&[
        "check",
        p.to_str().unwrap(),
        path.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 1, "{err}");
    let r = json(&out_json);
    let bore = row(&r, "pivot bore");
    assert_eq!(bore["ok"], false, "{bore}");
    let missing = preserved.iter().filter(|&&p| p).count() as f64;
    assert_eq!(
        bore["value"].as_f64().unwrap(),
        missing * occ.spec.cell_volume()
    );
    let w = bore["worst_point"].as_array().unwrap();
    let x = w[0].as_f64().unwrap();
    assert!((4.0..8.0).contains(&x), "{bore}");

    // The same maximal element with a mass limit below its mass: only the mass fails.
    let mass = occ.volume() * 8.0e-9;
    let tight = latch(d.path(), "");
    let text = std::fs::read_to_string(&tight)
        .unwrap()
        .replace("mass_limit = 1e-4", &format!("mass_limit = {}", 0.9 * mass));
    std::fs::write(&tight, text).unwrap();
    let grid = out.join("maximal.grid");
    let (code, out_json, err) = run(&[
        "check",
        tight.to_str().unwrap(),
        grid.to_str().unwrap(),
        "--json",
        "-q",
    ]);
    assert_eq!(code, 1, "{err}");
    let r = json(&out_json);
    let m = row(&r, "mass limit");
    assert_eq!(m["ok"], false, "{m}");
    assert!(
        (m["value"].as_f64().unwrap() - mass).abs() < 1e-9 * mass,
        "{m}"
    );
    assert_eq!(r["failed"], 1, "{r:#}");
}

#[test]
fn check_errors_name_the_file_and_what_to_do() {
    let d = tempfile::tempdir().unwrap();
    let p = latch(d.path(), "");
    let ps = p.to_str().unwrap();
    let (code, _, err) = run(&["check", ps, "/nonexistent/part.stl"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("error:") && err.contains("/nonexistent/part.stl"),
        "{err}"
    );
    let txt = d.path().join("part.txt");
    std::fs::write(&txt, "not a mesh").unwrap();
    let (code, _, err) = run(&["check", ps, txt.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("part.txt") && err.contains(".stl"), "{err}");
    // A design far from the domain.
    let far = d.path().join("far.stl");
    let m = Cuboid::new(DVec3::splat(1000.0), DVec3::splat(1001.0))
        .unwrap()
        .mesh();
    save_mesh(&m, &far).unwrap();
    let (code, _, err) = run(&["check", ps, far.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(
        err.contains("far.stl") && err.contains("no solid cell"),
        "{err}"
    );
    // A bad key in the problem names it.
    let bad = d.path().join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&p)
            .unwrap()
            .replace("mass_limit", "mass_limt"),
    )
    .unwrap();
    let (code, _, err) = run(&["plan", bad.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(
        err.contains("bad.toml") && err.contains("mass_limt"),
        "{err}"
    );
}

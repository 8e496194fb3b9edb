//! `feasible run`: the whole workflow on the 2D hood latch at a coarse voxel — every output
//! written, every design checked and passing, `check` standing on the copied problem alone,
//! reruns byte-identical, and the HTML report rendered by a real browser (headless Chromium).

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::feasible;

const LATCH2D: &str = include_str!("../data/latch2d.toml");
const ENVELOPE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch2d.obj");

/// The built-in latch at voxel 0.5 in its own folder with its envelope.
fn coarse_latch(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir.join("in")).unwrap();
    std::fs::copy(ENVELOPE, dir.join("in/latch2d.obj")).unwrap();
    let text = LATCH2D
        .replace("voxel = 0.25", "voxel = 0.5")
        .replace(
            "designs_at = [0.7, 0.6, 0.5, 0.4]",
            "designs_at = [0.7, 0.5]",
        )
        .replace("min_volume_fraction = 0.3", "min_volume_fraction = 0.4");
    assert!(text.contains("voxel = 0.5") && text.contains("designs_at = [0.7, 0.5]"));
    assert!(text.contains("mass_limit = 2.0e-6") && text.contains("max_displacement = 0.065"));
    let p = dir.join("in/latch.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .map(|b| Path::new("/usr/bin").join(b))
        .find(|p| p.exists())
}

#[test]
fn run_writes_the_whole_report_checks_every_design_and_reruns_identically() {
    let d = tempfile::tempdir().unwrap();
    let problem = coarse_latch(d.path());
    let out = d.path().join("out");
    let (code, _, err) = feasible(&[
        "run",
        problem.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    for f in [
        "report.json",
        "index.html",
        "pareto.csv",
        "pareto.svg",
        "pareto.png",
        "problem.toml",
        "latch2d.obj",
        "maximal.stl",
        "maximal.grid",
        "section.png",
        "front.3mf",
    ] {
        assert!(out.join(f).is_file(), "{f} missing; {err}");
    }
    assert!(!d.path().join(".out.partial").exists());
    // Every kept design is feasible, with one column per checked requirement.
    let csv = std::fs::read_to_string(out.join("pareto.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for col in [
        "swing_clearance_feasible",
        "clamp_feasible",
        "pivot_bore_feasible",
        "mass_limit_feasible",
        "max_displacement_feasible",
        "all_feasible",
    ] {
        assert!(header.contains(&col), "{header:?}");
    }
    assert!(
        !header.contains(&"seconds"),
        "timings belong in report.json"
    );
    let all = header.iter().position(|h| *h == "all_feasible").unwrap();
    let checked: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(all).unwrap_or(""))
        .filter(|v| !v.is_empty())
        .collect();
    assert!(checked.len() >= 3, "{checked:?}");
    assert!(checked.iter().all(|v| *v == "true"), "{checked:?}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["all_ok"], true);
    let designs = report["designs"].as_array().unwrap();
    assert_eq!(designs.len(), checked.len());
    // The limits bind: every delivered point and design is within both (the CSV's own values
    // and `check`'s), some traced designs were heavier (not delivered), and the trace stopped
    // where the deflection would exceed its limit.
    let (mass_limit, disp_limit) = (2.0e-6, 0.065);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (mc, dc) = (col("mass"), col("design_max_displacement"));
    for l in csv.lines().skip(1) {
        let v: Vec<&str> = l.split(',').collect();
        assert!(v[mc].parse::<f64>().unwrap() <= mass_limit, "{l}");
        assert!(v[dc].parse::<f64>().unwrap() <= disp_limit, "{l}");
    }
    for d in designs {
        let rows = d["check"]["rows"].as_array().unwrap();
        for (name, limit) in [("mass limit", mass_limit), ("max displacement", disp_limit)] {
            let r = rows.iter().find(|r| r["name"] == name).unwrap();
            assert_eq!(r["ok"], true, "{name}: {r}");
            assert!(r["value"].as_f64().unwrap() <= limit);
        }
    }
    // Each delivered mesh was checked itself, beside its grid, and passes; every mesh of the run
    // (the maximal set's and the designs', in every format) is the one thickness, 1 mm, and the
    // mass is area × thickness × density.
    let density = 8.0e-9; // SS304, t/mm³
    let maximal = feasible::geom::load_mesh(out.join("maximal.stl")).unwrap();
    let z_extent = |m: &feasible::geom::TriMesh| {
        let b = m.bounds();
        (b.min.z, b.max.z)
    };
    assert_eq!(z_extent(&maximal), (0.0, 1.0));
    for d in designs {
        let mesh_rows = d["check"]["mesh_rows"].as_array().unwrap();
        for name in ["swing clearance", "clamp"] {
            let r = mesh_rows.iter().find(|r| r["name"] == name).unwrap();
            assert_eq!(r["ok"], true, "{name} (mesh): {r}");
            assert!(r["margin"].as_f64().unwrap() >= 0.0, "{r}");
            assert!(r["worst_point"].is_array(), "{r}");
        }
        assert!(d["check"]["mesh"].as_str().unwrap().ends_with(".stl"));
        let f = &d["files"];
        let stl = feasible::geom::load_mesh(out.join(f["stl"].as_str().unwrap())).unwrap();
        let threemf = feasible::geom::load_mesh(out.join(f["threemf"].as_str().unwrap())).unwrap();
        assert_eq!(z_extent(&threemf), (0.0, 1.0));
        assert_eq!(z_extent(&stl), (0.0, 1.0));
        // The same surface (the STL in f32, so its vertices are renumbered by its weld).
        assert_eq!(stl.triangles.len(), threemf.triangles.len());
        let (vs, v3) = (stl.signed_volume(), threemf.signed_volume());
        assert!((vs - v3).abs() <= 1e-5 * v3, "{vs} vs {v3}");
        // The grid's area × 1 mm × density is the mass `check` reports.
        let (grid, _) =
            feasible::geom::Occupancy::read_grid(&out.join(f["grid"].as_str().unwrap())).unwrap();
        let rows = d["check"]["rows"].as_array().unwrap();
        let mass = rows.iter().find(|r| r["name"] == "mass limit").unwrap()["value"]
            .as_f64()
            .unwrap();
        let expected = grid.volume() * 1.0 * density;
        assert!(
            (mass - expected).abs() <= 1e-9 * expected,
            "{mass} vs {expected}"
        );
    }
    // front.3mf: every design as its own object, side by side, the same triangles in all.
    let front = feasible::geom::load_mesh(out.join("front.3mf")).unwrap();
    let total: usize = designs
        .iter()
        .map(|d| d["files"]["triangles"].as_u64().unwrap() as usize)
        .sum();
    assert_eq!(front.triangles.len(), total);
    assert_eq!(z_extent(&front), (0.0, 1.0));
    assert_eq!(report["front_3mf"], "front.3mf");
    // `check` on the delivered 3MF stands alone and checks the mesh itself.
    let last_3mf = designs.last().unwrap()["files"]["threemf"]
        .as_str()
        .unwrap();
    let (code3, stdout3, err3) = feasible(&[
        "check",
        out.join("problem.toml").to_str().unwrap(),
        out.join(last_3mf).to_str().unwrap(),
        "--json",
    ]);
    let r: serde_json::Value = serde_json::from_str(&stdout3).unwrap_or_default();
    assert!(code3 == 0 || code3 == 1, "{err3}");
    let mesh_rows = r["mesh_rows"].as_array().unwrap();
    assert_eq!(mesh_rows.len(), 2, "{r}");
    assert!(mesh_rows.iter().all(|x| x["ok"] == true), "{r}");
    // Its cells (the mesh voxelised at the cell centres, at mid-thickness) pass every pointwise
    // requirement too. (The FEA rows are of those cells, which differ from the design's grid by
    // the isosurface's deviation, so they are not asserted here.)
    for row in r["rows"].as_array().unwrap() {
        if row["class"] == "pointwise" {
            assert_eq!(row["ok"], true, "{row}");
        }
    }
    let undelivered = report["undelivered"].as_array().unwrap();
    let heavier = undelivered
        .iter()
        .filter(|u| u["above_mass_limit"] == true)
        .count();
    assert!(heavier >= 2, "{undelivered:?}");
    assert_eq!(
        report["stop_reason"]["reason"], "max_displacement",
        "{}",
        report["stop_text"]
    );
    assert!(err.contains("above the mass limit"), "{err}");
    // The maximal element is feasible for every pointwise constraint but too heavy: `check`
    // fails it on mass (exit status 1), and on nothing pointwise.
    let (code, stdout, err) = feasible(&[
        "check",
        out.join("problem.toml").to_str().unwrap(),
        out.join("maximal.grid").to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 1, "{stdout}\n{err}");
    let r: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let failed: Vec<&str> = r["rows"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["ok"] == false)
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert!(failed.contains(&"mass limit"), "{failed:?}");
    assert!(
        !failed.contains(&"swing clearance") && !failed.contains(&"clamp"),
        "{failed:?}"
    );
    // `check` stands on the copied problem alone, and agrees.
    let last = designs.last().unwrap()["files"]["grid"].as_str().unwrap();
    let (code, stdout, err) = feasible(&[
        "check",
        out.join("problem.toml").to_str().unwrap(),
        out.join(last).to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{err}");
    // A rerun writes the same front and designs, byte for byte.
    let again = d.path().join("again");
    let (code, _, err) = feasible(&[
        "run",
        problem.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        csv,
        std::fs::read_to_string(again.join("pareto.csv")).unwrap()
    );
    for d in designs {
        let g = d["files"]["grid"].as_str().unwrap();
        assert_eq!(
            std::fs::read(out.join(g)).unwrap(),
            std::fs::read(again.join(g)).unwrap(),
            "{g}"
        );
    }

    // The page, in a real browser.
    let Some(browser) = chromium() else {
        eprintln!("SKIPPED: the browser test of index.html (no chromium in /usr/bin)");
        return;
    };
    let url = format!("file://{}", out.join("index.html").display());
    let dom = Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=5000",
            "--dump-dom",
            &url,
        ])
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&dom.stdout);
    assert!(
        dom.contains("data-viewer=\"ready\""),
        "the 3D view did not draw"
    );
    assert!(
        dom.contains("<svg") && dom.contains("volume fraction"),
        "no plot"
    );
    let rows = dom.matches("<tr class=\"check\">").count();
    assert!(rows >= 4, "{rows} check rows");
    let mesh_rows = dom.matches("<tr class=\"check mesh\">").count();
    assert_eq!(
        mesh_rows, 2,
        "the two pointwise constraints on each delivered mesh"
    );
    assert!(dom.contains("swing clearance (mesh)") && dom.contains("front.3mf"));
    assert!(dom.contains("swing clearance"));
    let shot = d.path().join("page.png");
    let st = Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1280,2400",
            &format!("--screenshot={}", shot.display()),
            &url,
        ])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let png = std::fs::read(&shot).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(png.len() > 20_000, "a blank page? {} bytes", png.len());
}

#[test]
fn run_refuses_to_replace_the_problems_own_folder() {
    let d = tempfile::tempdir().unwrap();
    let problem = coarse_latch(d.path());
    let (code, _, err) = feasible(&[
        "run",
        problem.to_str().unwrap(),
        "--out",
        d.path().join("in").to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("problem's folder"), "{err}");
    assert!(problem.exists());
}

#[test]
fn a_run_whose_limits_no_traced_design_meets_ends_naming_the_constraint() {
    let d = tempfile::tempdir().unwrap();
    let problem = coarse_latch(d.path());
    let text = std::fs::read_to_string(&problem)
        .unwrap()
        .replace("mass_limit = 2.0e-6", "mass_limit = 2.0e-7")
        .replace("min_volume_fraction = 0.4", "min_volume_fraction = 0.8");
    std::fs::write(&problem, text).unwrap();
    let out = d.path().join("out");
    let (code, _, err) = feasible(&[
        "run",
        problem.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("no feasible design exists: constraint `mass limit`"),
        "{err}"
    );
    assert!(err.contains("latch.toml"), "{err}");
    assert!(!out.exists());
}

/// A 10 × 10 plate whose keep-out box removes the preserved bore: infeasible at pruning.
const BORE_REMOVED: &str = r#"
name = "bore"
material = "unit"
[domain]
box = { min = [0, 0], max = [10, 10] }
voxel = 0.5
[[support]]
name = "wall"
region = { face = "x-" }
[[load]]
name = "tip"
region = { point = [10, 5] }
force = [0, -1]
[[constraint]]
name = "clamp"
kind = "keep_out"
region = { box = { min = [0, 0], max = [5, 5] } }
[[preserve]]
name = "bore"
region = { box = { min = [1, 1], max = [2, 2] } }
"#;

#[test]
fn a_failed_run_keeps_the_library_errors_kind_and_names_the_users_file() {
    let d = tempfile::tempdir().unwrap();
    let problem = d.path().join("in/bore.toml");
    std::fs::create_dir_all(problem.parent().unwrap()).unwrap();
    std::fs::write(&problem, BORE_REMOVED).unwrap();
    let out = d.path().join("out");
    let e = feasible::cli::run::run_source(
        BORE_REMOVED,
        &problem,
        problem.parent().unwrap(),
        true,
        Some(out.clone()),
        true,
        std::time::Instant::now(),
        &mut |_, _| std::ops::ControlFlow::Continue(()),
    )
    .unwrap_err();
    let message = feasible::cli::error_chain(&e);
    assert!(
        matches!(
            e.downcast_ref::<feasible::Error>(),
            Some(feasible::Error::Infeasible(_))
        ),
        "{e:?}"
    );
    assert!(
        message.contains("clamp") && message.contains("bore"),
        "{message}"
    );
    assert!(
        message.contains(&problem.display().to_string()),
        "{message}"
    );
    assert!(!message.contains("partial"), "{message}");
    // Nothing is left: neither the folder nor its staging copy.
    let left: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("in")]);
    // The command prints the same message.
    let (code, _, err) = feasible(&[
        "run",
        problem.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains(&message), "{err}\n{message}");
}

//! `feasible explore` end to end: the front, its CSV and plot, the designs' files, and problem-file terms and filters.

use std::process::Command;

use feasible::geom::{MeshReport, Occupancy, load_mesh};

fn explore(problem: &str, out: &std::path::Path) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_feasible"))
        .args([
            "explore",
            problem,
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn rows(csv: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = csv.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

#[test]
fn the_cantilever_front_is_written_with_csv_plot_and_closed_design_meshes() {
    let d = tempfile::tempdir().unwrap();
    let problem = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/explore/cantilever2d.toml"
    );
    let (code, err) = explore(problem, d.path());
    assert_eq!(code, 0, "{err}");
    let csv = std::fs::read_to_string(d.path().join("pareto.csv")).unwrap();
    let (header, rows) = rows(&csv);
    for k in [
        "volume_fraction",
        "compliance",
        "max_displacement",
        "inner_iterations",
        "solves",
        "seconds",
    ] {
        assert!(header.iter().any(|h| h == k), "pareto.csv lacks {k}");
    }
    let vf: Vec<f64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    let c: Vec<f64> = rows.iter().map(|r| r[2].parse().unwrap()).collect();
    assert_eq!(vf[0], 1.0);
    assert!((vf.last().unwrap() - 0.3).abs() < 1e-9, "{vf:?}");
    assert!(c.windows(2).all(|w| w[1] >= w[0] * (1.0 - 1e-9)), "{c:?}");
    // The PareTO reference (Octave, Δv = 0.025): C/C(1) = 2.717 at vf 0.3; no more than 5% above.
    assert!(c.last().unwrap() / c[0] < 2.717 * 1.05, "{c:?}");
    let svg = std::fs::read_to_string(d.path().join("pareto.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("volume fraction"));
    assert_eq!(png_size(&d.path().join("pareto.png")), (720, 480));
    let start = Occupancy::filled(
        Occupancy::read_grid(&d.path().join("designs/vf_1.000.grid"))
            .unwrap()
            .0
            .spec,
        true,
    );
    for vf in ["0.700", "0.500", "0.300"] {
        let (occ, _) =
            Occupancy::read_grid(&d.path().join(format!("designs/vf_{vf}.grid"))).unwrap();
        assert_eq!(occ.spec, start.spec);
        let frac = occ.count() as f64 / start.count() as f64;
        let want: f64 = vf.parse().unwrap();
        assert!((frac - want).abs() < 0.03, "{vf}: {frac}");
        let mesh = load_mesh(d.path().join(format!("designs/vf_{vf}.stl"))).unwrap();
        let rep = MeshReport::of(&mesh);
        assert!(rep.is_watertight(), "{vf}: {}", rep.summary());
        assert!(d.path().join(format!("designs/vf_{vf}.png")).exists());
    }
    let front: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("front.json")).unwrap())
            .unwrap();
    assert_eq!(front["stop_reason"]["reason"], "min_volume_fraction");
}

/// Width and height of a PNG file (its IHDR chunk).
fn png_size(path: &std::path::Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[1..4], b"PNG", "{} is not a PNG", path.display());
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

#[test]
fn a_3d_design_is_pictured_by_its_three_middle_sections() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("c3.toml");
    std::fs::write(
        &p,
        r#"
material = "unit"
[domain]
box = { min = [0, 0, 0], max = [12, 6, 4] }
voxel = 1.0
[[support]]
region = { face = "x-" }
[[load]]
region = { point = [12, 3, 2] }
force = [0, 0, -1]
[explore]
min_volume_fraction = 0.7
"#,
    )
    .unwrap();
    let (code, err) = explore(p.to_str().unwrap(), &d.path().join("out"));
    assert_eq!(code, 0, "{err}");
    // z-section 12×6, y-section 12×4, x-section 6×4 side by side with 2-cell gaps, 8 px a cell.
    let (w, h) = png_size(&d.path().join("out/designs/vf_0.700.png"));
    assert_eq!((w, h), ((12 + 12 + 6 + 4) * 8, 6 * 8));
    assert_eq!(png_size(&d.path().join("out/pareto.png")), (720, 480));
}

#[test]
fn a_mirror_filter_and_a_support_term_from_the_problem_file_shape_the_front() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("mbb.toml");
    // A simply supported beam, symmetric about x = 20, loaded at the top middle.
    std::fs::write(
        &p,
        r#"
material = "unit"
[domain]
box = { min = [0, 0], max = [40, 10] }
voxel = 1.0
[[support]]
region = { point = [0, 0] }
[[support]]
region = { point = [40, 0] }
fix = ["y"]
[[load]]
region = { point = [20, 10] }
force = [0, -1]
[explore]
min_volume_fraction = 0.5
[[explore.filter]]
kind = "mirror"
axis = "x"
at = 20.0
[[explore.term]]
kind = "support"
name = "print support"
build_direction = "+y"
"#,
    )
    .unwrap();
    let (code, err) = explore(p.to_str().unwrap(), &d.path().join("out"));
    assert_eq!(code, 0, "{err}");
    let csv = std::fs::read_to_string(d.path().join("out/pareto.csv")).unwrap();
    let (header, rows) = rows(&csv);
    assert!(
        header.iter().any(|h| h == "print_support_value"),
        "{header:?}"
    );
    assert!(rows.len() > 5);
    let (occ, _) = Occupancy::read_grid(&d.path().join("out/designs/vf_0.500.grid")).unwrap();
    let [nx, ny, _] = occ.spec.dims;
    for j in 0..ny {
        for i in 0..nx {
            assert_eq!(occ.get(i, j, 0), occ.get(nx - 1 - i, j, 0), "cell {i},{j}");
        }
    }
}

//! `feasible analyze` on the model's cells: `--vtk vtu` writes them alone as a VTK
//! UnstructuredGrid (checked against the `.vti` image of the same analysis and against the
//! grid's geometry computed here), and the memory guard counts the cells the solve holds.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use base64::Engine as _;
use feasible::geom::Occupancy;

const LATCH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.obj");
const MBB: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/fea/mbb2d.toml");

/// The arrays of a VTK XML file written by `feasible` (inline binary, UInt64 headers): name →
/// (type, values as f64).
fn arrays(path: &Path) -> HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = HashMap::new();
    for piece in text.split("<DataArray").skip(1) {
        let head = piece.split_once('>').unwrap().0;
        let attr = |k: &str| {
            head.split(&format!("{k}=\""))
                .nth(1)
                .map(|s| s.split('"').next().unwrap().to_string())
        };
        let (name, ty) = (attr("Name").unwrap(), attr("type").unwrap());
        assert_eq!(attr("format").as_deref(), Some("binary"), "{name}");
        let body = piece.split_once('>').unwrap().1.split('<').next().unwrap();
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(body.split_whitespace().collect::<String>())
            .unwrap();
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let data = &bytes[8..];
        assert_eq!(
            n,
            data.len(),
            "{name}: the header counts the bytes that follow"
        );
        let values: Vec<f64> = match ty.as_str() {
            "Float64" => data
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                .collect(),
            "Int64" => data
                .chunks_exact(8)
                .map(|c| i64::from_le_bytes(c.try_into().unwrap()) as f64)
                .collect(),
            "UInt8" => data.iter().map(|&b| b as f64).collect(),
            t => panic!("{name}: unexpected type {t}"),
        };
        out.insert(name, values);
    }
    out
}

/// The integer after `key="` in the file.
fn count(text: &str, key: &str) -> usize {
    text.split(&format!("{key}=\""))
        .nth(1)
        .unwrap()
        .split('"')
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

fn analyze(problem: &Path, out: &Path, vtk: &str) {
    let o = Command::new(env!("CARGO_BIN_EXE_feasible"))
        .args([
            "analyze",
            problem.to_str().unwrap(),
            "--quiet",
            "--vtk",
            vtk,
        ])
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The corners of cell (i, j, k) in VTK's hexahedron order (quad: the first four), written out
/// here from VTK's documentation rather than taken from the writer.
fn vtk_corners(i: usize, j: usize, k: usize) -> [[usize; 3]; 8] {
    [
        [i, j, k],
        [i + 1, j, k],
        [i + 1, j + 1, k],
        [i, j + 1, k],
        [i, j, k + 1],
        [i + 1, j, k + 1],
        [i + 1, j + 1, k + 1],
        [i, j + 1, k + 1],
    ]
}

/// Check `vtu` against `vti` (the same analysis as an image of the box; its grid read from
/// it): every cell is a hexahedron (quad) on the right corners, its cell arrays are the
/// image's at its box cell, its points' displacements the image's at their nodes, and its cells
/// are exactly the image's nonzero `design` cells. Returns the number of cells.
fn compare(vtu: &Path, vti: &Path) -> usize {
    let image = std::fs::read_to_string(vti).unwrap();
    let numbers = |key: &str| -> Vec<f64> {
        image
            .split(&format!("{key}=\""))
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap()
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect()
    };
    let ext = numbers("WholeExtent");
    let dims = [ext[1] as usize, ext[3] as usize, (ext[5] as usize).max(1)];
    let (origin, h) = (numbers("Origin"), numbers("Spacing")[0]);
    let text = std::fs::read_to_string(vtu).unwrap();
    let (np, nc) = (
        count(&text, "NumberOfPoints"),
        count(&text, "NumberOfCells"),
    );
    let u = arrays(vtu);
    let b = arrays(vti);
    let planar = ext[5] == 0.0;
    let (corners, ty) = if planar { (4, 9.0) } else { (8, 12.0) };
    let (px, py) = (dims[0] + 1, dims[1] + 1);
    let points = &u["Points"];
    assert_eq!(points.len(), 3 * np);
    assert_eq!(u["connectivity"].len(), corners * nc);
    assert_eq!(u["types"], vec![ty; nc]);
    let offsets: Vec<f64> = (1..=nc).map(|c| (corners * c) as f64).collect();
    assert_eq!(u["offsets"], offsets);
    // Every point on a grid node; the box node of each.
    let node_of = |p: usize| -> usize {
        let q: Vec<usize> = (0..3)
            .map(|a| {
                let t = (points[3 * p + a] - origin[a]) / h;
                assert!((t - t.round()).abs() < 1e-9, "point {p} is on no grid node");
                t.round() as usize
            })
            .collect();
        q[0] + px * (q[1] + if planar { 0 } else { py * q[2] })
    };
    let box_cells = &u["box_cell"];
    assert_eq!(box_cells.len(), nc);
    let mut listed = vec![false; b["design"].len()];
    for c in 0..nc {
        let e = box_cells[c] as usize;
        listed[e] = true;
        let (i, j, k) = (
            e % dims[0],
            (e / dims[0]) % dims[1],
            e / (dims[0] * dims[1]),
        );
        for (l, want) in vtk_corners(i, j, k)[..corners].iter().enumerate() {
            let p = u["connectivity"][corners * c + l] as usize;
            let got = node_of(p);
            let want = want[0] + px * (want[1] + if planar { 0 } else { py * want[2] });
            assert_eq!(got, want, "cell {c} (box {e}) corner {l}");
        }
        for name in ["design", "von_mises", "strain_energy_density"] {
            assert_eq!(u[name][c], b[name][e], "{name} at cell {c} (box {e})");
        }
    }
    for (e, &l) in listed.iter().enumerate() {
        assert_eq!(l, b["design"][e] != 0.0, "box cell {e}: listed {l}");
    }
    for p in 0..np {
        let n = node_of(p);
        for a in 0..3 {
            assert_eq!(
                u["displacement"][3 * p + a],
                b["displacement"][3 * n + a],
                "point {p}"
            );
        }
    }
    nc
}

/// The latch mesh as the domain at 0.5 mm (42,400 cells of its 96,000-cell box), with `extra`
/// appended to the file.
fn latch(dir: &Path, extra: &str) -> std::path::PathBuf {
    let problem = dir.join("latch.toml");
    std::fs::write(
        &problem,
        format!(
            r#"
material = "SS304"
[domain]
mesh = "{LATCH}"
voxel = 0.5
[[support]]
name = "pivot pin"
region = {{ box = {{ min = [4.5, 4.5, 1], max = [7.5, 7.5, 4] }} }}
[[load]]
name = "pin contact"
region = {{ box = {{ min = [20, 8.5, 0.5], max = [24, 9.5, 4.5] }} }}
force = [0, -100, 0]
{extra}
"#
        ),
    )
    .unwrap();
    problem
}

/// The memory guard costs the solve by the cells it holds: under a 100 MiB budget the latch's
/// 42,400 cells fit on the sparse layout (about 88 MiB), while the dense layout's 96,000 box
/// cells (about 119 MiB) are refused with the estimate and a voxel that fits.
#[test]
fn the_memory_guard_counts_the_parts_cells_on_the_sparse_layout_and_the_boxs_on_the_dense() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &str| {
        let problem = latch(dir.path(), extra);
        Command::new(env!("CARGO_BIN_EXE_feasible"))
            .args([
                "analyze",
                problem.to_str().unwrap(),
                "-q",
                "--max-memory",
                "100MiB",
            ])
            .arg("--out")
            .arg(dir.path().join("out"))
            .output()
            .unwrap()
    };
    let sparse = run("");
    assert!(
        sparse.status.success(),
        "{}",
        String::from_utf8_lossy(&sparse.stderr)
    );
    let dense = run("[solver]\nlayout = \"dense\"");
    let err = String::from_utf8_lossy(&dense.stderr);
    assert!(!dense.status.success(), "the dense layout fits 100 MiB?");
    assert!(
        err.contains("96000 cells") && err.contains("use a voxel of at least"),
        "{err}"
    );
}

/// The latch mesh as the domain: its 0.5 mm model is an active set of its box, so the `.vtu`
/// lists the part's cells alone, and they agree with the box image to the bit.
#[test]
fn a_mesh_domains_vtu_lists_the_parts_cells_on_their_corners_with_the_images_values() {
    let dir = tempfile::tempdir().unwrap();
    let problem = latch(dir.path(), "");
    let (a, b) = (dir.path().join("vtu"), dir.path().join("vti"));
    analyze(&problem, &a, "vtu");
    analyze(&problem, &b, "vti");
    assert!(!a.join("analysis.vti").exists() && !b.join("analysis.vtu").exists());
    let json = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("analysis.json")).unwrap()).unwrap()
    };
    assert_eq!(json(&a)["compliance"], json(&b)["compliance"]);
    let nc = compare(&a.join("analysis.vtu"), &b.join("analysis.vti"));
    let boxed = arrays(&b.join("analysis.vti"))["design"].len();
    // The part is well inside its box: the file lists far fewer cells.
    assert!(nc > 1000 && 10 * nc < 6 * boxed, "{nc} of {boxed}");
}

/// A 2D box problem (the MBB beam): quads on every cell of the box.
#[test]
fn a_2d_boxs_vtu_lists_every_cell_as_a_quad_with_the_images_values() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("vtu"), dir.path().join("vti"));
    analyze(Path::new(MBB), &a, "vtu");
    analyze(Path::new(MBB), &b, "auto");
    let nc = compare(&a.join("analysis.vtu"), &b.join("analysis.vti"));
    assert_eq!(nc, 60 * 20);
}

/// A `.vtu` that `analyze` wrote reads back as a design (`--design analysis.vtu`): the MBB beam
/// with half its cells void gives the same compliance again, to the bit, and the latch's all-
/// solid part its own; a `.vtu` from another grid is refused with the cell and the fix.
#[test]
fn a_written_vtu_reads_back_as_the_same_design_and_one_from_another_grid_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let compliance = |d: &Path| -> f64 {
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("analysis.json")).unwrap())
                .unwrap();
        j["compliance"].as_f64().unwrap()
    };
    let run = |problem: &Path, design: Option<&Path>, out: &Path| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_feasible"));
        c.args(["analyze", problem.to_str().unwrap(), "-q", "--vtk", "vtu"])
            .arg("--out")
            .arg(out);
        if let Some(d) = design {
            c.arg("--design").arg(d);
        }
        c.output().unwrap()
    };
    // The MBB beam, its right half above y = 10 void, given as a .vti image.
    let grid = feasible::geom::GridSpec::new(glam::DVec3::ZERO, 1.0, [60, 20, 1]).unwrap();
    let design: Vec<f64> = (0..grid.len())
        .map(|e| {
            let [i, j, _] = grid.coords(e);
            if j < 10 || i < 30 { 1.0 } else { 0.0 }
        })
        .collect();
    let image = dir.path().join("half.vti");
    feasible::fea::vtk::write_vti(
        &image,
        &grid,
        &[],
        &[feasible::fea::vtk::Field {
            name: "design",
            components: 1,
            values: &design,
        }],
    )
    .unwrap();
    let (first, again) = (dir.path().join("first"), dir.path().join("again"));
    for (design, out) in [(&image, &first), (&first.join("analysis.vtu"), &again)] {
        let o = run(Path::new(MBB), Some(design), out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert_eq!(compliance(&again), compliance(&first));
    let full = dir.path().join("full");
    assert!(run(Path::new(MBB), None, &full).status.success());
    assert!(
        compliance(&first) > 1.1 * compliance(&full),
        "half the cells are void"
    );
    // The latch part, all solid, read back from its own .vtu.
    let latch_toml = latch(dir.path(), "");
    let (l1, l2) = (dir.path().join("l1"), dir.path().join("l2"));
    assert!(run(&latch_toml, None, &l1).status.success());
    let o = run(&latch_toml, Some(&l1.join("analysis.vtu")), &l2);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(compliance(&l2), compliance(&l1));
    // The MBB's file on the latch's grid: refused, naming the file and the fix.
    let o = run(
        &latch_toml,
        Some(&first.join("analysis.vtu")),
        &dir.path().join("bad"),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "another grid's .vtu accepted");
    assert!(
        err.contains("analysis.vtu") && err.contains("use the same domain and voxel"),
        "{err}"
    );
}

/// The MBB beam's problem with `design` (`solid(i, j)` on its 60 × 20 grid), as the library
/// reads it: the problem and the design's occupancy.
fn mbb_design(solid: impl Fn(usize, usize) -> bool) -> (feasible::problem::Problem, Occupancy) {
    let problem = feasible::problem::Problem::read(Path::new(MBB)).unwrap();
    let spec = problem.grid().unwrap();
    let cells = (0..spec.len())
        .map(|e| {
            let [i, j, _] = spec.coords(e);
            solid(i, j)
        })
        .collect();
    (problem, Occupancy { spec, cells })
}

/// `analyze --design` solves on the design's cells alone: its dofs are the design's nodes,
/// and its compliance is that of the design on the box's model (void cells at 1e-6 around
/// it, an independent assembly of the same design) to the void stiffness's effect, bounded
/// here by 1e-4 and positive (the void only stiffens). The box's model gives the
/// same compliance only where the design is the whole box.
#[test]
fn analyze_with_a_design_solves_on_its_cells_and_agrees_with_the_box_model_to_the_void_stiffness() {
    use feasible::cli::analyze::{analyze, model_for};
    // The MBB beam, its right half above y = 10 void (x ≥ 30, y ≥ 10).
    let (problem, design) = mbb_design(|i, j| j < 10 || i < 30);
    let model = model_for(&problem, Some(&design)).unwrap();
    let solid = design.cells.iter().filter(|&&c| c).count();
    assert_eq!(model.num_cells(), solid);
    let got = analyze(&problem, &model, Some(&design), None)
        .unwrap()
        .report;
    // The design's nodes: 61 × 11 below y = 10, and 31 × 10 above it.
    assert_eq!(got.dofs, 2 * (61 * 11 + 31 * 10));
    assert!(got.errors.is_empty() && got.warnings.is_empty(), "{got:?}");
    let on_box = problem.model().unwrap();
    let scale = on_box.element_scales(Some(&design)).unwrap();
    let reference = feasible::fea::solve(&on_box, &scale, None)
        .unwrap()
        .compliance();
    let rel = (got.compliance - reference) / reference;
    eprintln!(
        "design cells {} / box {reference}: {rel:.3e}",
        got.compliance
    );
    assert!(rel > 0.0 && rel < 1e-4, "{rel:e}");
    // The whole box as a design: the box's model, the same compliance.
    let (_, whole) = mbb_design(|_, _| true);
    let model = model_for(&problem, Some(&whole)).unwrap();
    let full = analyze(&problem, &model, Some(&whole), None)
        .unwrap()
        .report;
    let none = analyze(&problem, &on_box, None, None).unwrap().report;
    assert_eq!(full.compliance, none.compliance);
    assert_eq!(full.dofs, none.dofs);
}

/// The MBB beam's problem with its load `F` (1 N down) on `region` instead (a TOML inline
/// table), written to `dir/name`.
fn mbb_loaded(dir: &Path, name: &str, region: &str) -> feasible::problem::Problem {
    let text = std::fs::read_to_string(MBB).unwrap().replace(
        "region = { point = [0, 20] }",
        &format!("region = {region}"),
    );
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    feasible::problem::Problem::read(&path).unwrap()
}

/// What the design's model leaves out is reported, never dropped silently. The part: the
/// beam's lower left (x < 30, y < 10) and lower strip (y < 9), which hold both supports, and a
/// 4 × 4 block B (30..34 × 10..14) that touches the part at the corner (30, 10) only, so no
/// face joins it to a support. A load on the box 26..34 × 10..14 (45 grid nodes; 29 on the
/// design, 24 of them B's alone) is an error that names B's 24 nodes, and a warning names
/// the 16 on void. A load on a block that touches nothing is a numerical error that names the
/// island and its share of the load.
#[test]
fn the_design_models_left_out_pieces_and_void_loaded_nodes_are_reported() {
    use feasible::cli::analyze::{analyze, model_for};
    let dir = tempfile::tempdir().unwrap();
    let part = |i: usize, j: usize| (i < 30 && j < 10) || j < 9;
    let problem = mbb_loaded(
        dir.path(),
        "corner.toml",
        "{ box = { min = [26, 10], max = [34, 14] } }",
    );
    let (_, design) =
        mbb_design(|i, j| part(i, j) || ((30..34).contains(&i) && (10..14).contains(&j)));
    let model = model_for(&problem, Some(&design)).unwrap();
    assert_eq!(model.num_cells(), 30 * 10 + 30 * 9, "B is left out");
    let report = analyze(&problem, &model, Some(&design), None)
        .unwrap()
        .report;
    assert_eq!(report.errors.len(), 1, "{:?}", report.errors);
    assert!(
        report.errors[0].contains("load 'F'") && report.errors[0].contains("24 of its 29 nodes"),
        "{}",
        report.errors[0]
    );
    let void = report
        .warnings
        .iter()
        .find(|w| w.contains("touch no cell of the design"));
    assert!(
        void.is_some_and(|w| w.contains("16 of the 45 nodes")),
        "{:?}",
        report.warnings
    );
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("16 of the model's cells")),
        "the left-out cells: {:?}",
        report.warnings
    );
    // A load on B alone: an input error (not an island's numerical one: a corner holds B)
    // that says B is left out and why, not only that the load selects no node.
    let on_b = mbb_loaded(
        dir.path(),
        "on-corner.toml",
        "{ box = { min = [31, 11], max = [33, 13] } }",
    );
    let Err(err) = model_for(&on_b, Some(&design)) else {
        panic!("a load on a corner-joined block alone was analysed");
    };
    let text = err.to_string();
    assert!(!matches!(err, feasible::Error::Numerical(_)), "{text}");
    assert!(
        text.contains("on-corner.toml")
            && text.contains("load 'F'")
            && text.contains("lies wholly on cells left out of the model")
            && text.contains("9 grid node(s)")
            && text.contains("16 cell(s) in 1 piece(s)")
            && text.contains("edges or corners only"),
        "{text}"
    );
    // Without B the same load is no error: its nodes on the part are held.
    let (_, without) = mbb_design(part);
    let model = model_for(&problem, Some(&without)).unwrap();
    let report = analyze(&problem, &model, Some(&without), None)
        .unwrap()
        .report;
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    // A loaded block that touches nothing.
    let problem = mbb_loaded(
        dir.path(),
        "island.toml",
        "{ box = { min = [40, 14], max = [44, 18] } }",
    );
    let (_, design) =
        mbb_design(|i, j| part(i, j) || ((40..44).contains(&i) && (14..18).contains(&j)));
    let Err(err) = model_for(&problem, Some(&design)) else {
        panic!("a loaded block that touches nothing was analysed");
    };
    let text = err.to_string();
    assert!(matches!(err, feasible::Error::Numerical(_)), "{text}");
    assert!(
        text.contains("island.toml")
            && text.contains("island of 16 elements")
            && text.contains("not connected to any support")
            && text.contains("100.0%"),
        "{text}"
    );
}

//! `feasible check PROBLEM DESIGN.stl|.obj|.glb|.3mf` checks the delivered mesh itself: a mesh
//! that pokes out of the envelope by a tenth of a voxel (between the cell centres and corners
//! the grid rows test) fails, the same mesh pulled back a tenth of a voxel passes, and every
//! mesh format gives the same verdict.

use std::path::{Path, PathBuf};

use glam::DVec3;

mod common;
use common::feasible;

/// A 10 mm cube envelope; the design must stay inside it while it moves 1 mm along +x, so its
/// feasible set is x in [0, 9]. Voxel 1, `inner` mode.
fn problem(dir: &Path) -> PathBuf {
    let env = feasible::geom::Cuboid::new(DVec3::ZERO, DVec3::splat(10.0))
        .unwrap()
        .mesh();
    feasible::geom::save_mesh(&env, dir.join("envelope.obj")).unwrap();
    let text = r#"name = "poke"
[domain]
box = { min = [0, 0, 0], max = [10, 10, 10] }
voxel = 1.0
mode = "inner"

[[constraint]]
name = "slide"
kind = "containment_under_motion"
envelope = "envelope.obj"
motion = { kind = "translation", by = [1, 0, 0] }

[[constraint]]
name = "keep"
kind = "keep_in"
region = { box = { min = [0, 0, 0], max = [10, 10, 10] } }
"#;
    let p = dir.join("poke.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A box design reaching `x_max` along x, written as `name`.
fn design(dir: &Path, x_max: f64, name: &str) -> PathBuf {
    let m = feasible::geom::Cuboid::new(DVec3::new(2.0, 2.0, 2.0), DVec3::new(x_max, 8.0, 8.0))
        .unwrap()
        .mesh();
    let p = dir.join(name);
    feasible::geom::save_mesh(&m, &p).unwrap();
    p
}

fn check_json(problem: &Path, design: &Path) -> (i32, serde_json::Value) {
    let (code, stdout, err) = feasible(&[
        "check",
        problem.to_str().unwrap(),
        design.to_str().unwrap(),
        "--json",
    ]);
    let v = serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}\n{err}"));
    (code, v)
}

fn row<'a>(r: &'a serde_json::Value, key: &str, name: &str) -> &'a serde_json::Value {
    r[key]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["name"] == name)
        .unwrap_or_else(|| panic!("no {key} row {name}: {r}"))
}

#[test]
fn a_mesh_poking_out_of_the_envelope_by_a_tenth_of_a_voxel_fails_check_though_its_cells_pass() {
    let d = tempfile::tempdir().unwrap();
    let p = problem(d.path());
    for ext in ["stl", "obj", "glb", "3mf"] {
        let poke = design(d.path(), 9.1, &format!("poke.{ext}"));
        let (code, r) = check_json(&p, &poke);
        assert_eq!(code, 1, "{ext}: {r}");
        // The cells (centres up to 8.5, corners up to 9) and the bounding box pass …
        assert_eq!(row(&r, "rows", "slide")["ok"], true, "{ext}: {r}");
        assert_eq!(row(&r, "rows", "domain")["ok"], true, "{ext}: {r}");
        // … the mesh itself does not, with its margin and worst point.
        let m = row(&r, "mesh_rows", "slide");
        assert_eq!(m["ok"], false, "{ext}: {m}");
        let margin = m["margin"].as_f64().unwrap();
        assert!((margin + 0.1).abs() < 0.02, "{ext}: margin {margin}");
        let worst = m["worst_point"].as_array().unwrap();
        assert!(worst[0].as_f64().unwrap() > 9.0, "{ext}: {worst:?}");
        // Keep-in of the whole cube holds for the mesh: margin = the least clearance, 0.9.
        let k = row(&r, "mesh_rows", "keep");
        assert_eq!(k["ok"], true, "{ext}: {k}");
        assert!((k["margin"].as_f64().unwrap() - 0.9).abs() < 1e-6, "{k}");
        assert_eq!(r["all_ok"], false);
    }
}

#[test]
fn the_same_mesh_a_tenth_of_a_voxel_inside_passes_with_that_margin() {
    let d = tempfile::tempdir().unwrap();
    let p = problem(d.path());
    let inside = design(d.path(), 8.9, "inside.3mf");
    let (code, r) = check_json(&p, &inside);
    assert_eq!(code, 0, "{r}");
    let m = row(&r, "mesh_rows", "slide");
    assert_eq!(m["ok"], true, "{m}");
    assert!((m["margin"].as_f64().unwrap() - 0.1).abs() < 0.02, "{m}");
    assert!(m["worst_point"].is_array());
    assert!(
        m["method"]
            .as_str()
            .unwrap()
            .contains("exact trajectory test")
    );
    // The table shows the mesh rows too.
    let (_, text, _) = feasible(&["check", p.to_str().unwrap(), inside.to_str().unwrap()]);
    assert!(text.contains("slide (mesh)"), "{text}");
}

/// A design's mesh on a start set whose elements meet only at corners and edges (where samples
/// at element centres let the isosurface cut into the element between): every point of the
/// mesh lies in the closed union of the start elements, and the mesh still fills them.
#[test]
fn a_design_mesh_never_leaves_its_start_set_even_where_start_elements_meet_at_a_corner() {
    for dim in [2, 3] {
        let (box_, support, load) = if dim == 2 {
            ("{ min = [0, 0], max = [4, 4] }", "x-", "[1, 0]")
        } else {
            ("{ min = [0, 0, 0], max = [4, 4, 4] }", "x-", "[1, 0, 0]")
        };
        let text = format!(
            r#"name = "corners"
material = "unit"
[domain]
box = {box_}
voxel = 1.0
[[support]]
region = {{ face = "{support}" }}
[[load]]
region = {{ face = "x+" }}
force = {load}
"#
        );
        let problem = feasible::problem::Problem::parse(&text, Path::new("corners.toml")).unwrap();
        let model = problem.model().unwrap();
        let g = model.grid;
        let lat = model.lattice;
        // Start: a diagonal of elements (corner contacts), plus an edge-only contact in 3D.
        let mut start = vec![false; lat.num_elems()];
        let mut keep = vec![[0, 0, 0], [1, 1, 0], [2, 2, 0], [3, 1, 0]];
        if dim == 3 {
            keep = vec![[0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 2], [2, 1, 1]];
        }
        for [i, j, k] in &keep {
            start[lat.elem(*i, *j, *k)] = true;
        }
        let design = feasible::explore::Design {
            volume_fraction: 1.0,
            density: vec![1.0; lat.num_elems()],
            nodal_field: vec![1.0; lat.num_nodes()],
            tau: 0.5,
            start: start.clone(),
            frozen: vec![false; lat.num_elems()],
        };
        let mesh = design.mesh(&model, 2).unwrap();
        assert!(feasible::geom::MeshReport::of(&mesh).is_watertight());
        let samples = feasible::workflow::mesh_check::MeshSamples::new(&mesh, &g);
        let h = g.spacing;
        let outside = |p: DVec3| -> f64 {
            // Distance from p to the closed union of start elements (2D: in the plane).
            (0..lat.num_elems())
                .filter(|&e| start[e])
                .map(|e| {
                    let [i, j, k] = lat.elem_coords(e);
                    let lo = g.origin + DVec3::new(i as f64, j as f64, k as f64) * h;
                    let mut d = (lo - p).max(p - (lo + DVec3::splat(h))).max(DVec3::ZERO);
                    if dim == 2 {
                        d.z = 0.0;
                    }
                    d.length()
                })
                .fold(f64::INFINITY, f64::min)
        };
        let worst = samples
            .points
            .iter()
            .map(|&p| outside(p))
            .fold(0.0, f64::max);
        assert!(
            worst <= 1e-12,
            "{dim}D: a mesh point is {worst} outside the start set"
        );
        // It fills most of the start elements: the clamp costs at most half a sample square at a
        // convex corner of the start set (here every element is such a corner, four times).
        let cell = if dim == 2 { h * h * 1.0 } else { h * h * h };
        let full = keep.len() as f64 * cell;
        let v = mesh.signed_volume();
        assert!(
            v > 0.5 * full && v <= full * (1.0 + 1e-12),
            "{dim}D: {v} of {full}"
        );
    }
}

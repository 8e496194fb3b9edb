//! Cross-validation of the geometry core against libigl, CGAL, manifold3d and trimesh (Python).
//!
//! Needs the packages in tests/reference/requirements.txt (`.ci/run` installs them). Set
//! `FEASIBLE_SKIP_PYTHON=1` to skip these tests on a machine without them (the skip is printed).

mod common;

use std::path::Path;
use std::process::Command;

use common::{CLOSED, OPEN, Rng, distance_to_mesh, shared_mesh};
use feasible::geom::{MeshReport, MeshSolid, PmcMethod, Solid, load_mesh, save_mesh};

fn python_available() -> bool {
    !common::skip_python("the reference comparison in tests/cross_validation.rs")
}

fn reference(script: &str, args: &[&str]) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference")
        .join(script);
    let out = Command::new("python3")
        .arg(&path)
        .args(args)
        .output()
        .expect("python3 not found: install Python 3 and tests/reference/requirements.txt, or set FEASIBLE_SKIP_PYTHON=1");
    assert!(
        out.status.success(),
        "{script} failed (install tests/reference/requirements.txt):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Ours vs libigl (winding number) and CGAL (Side_of_triangle_mesh) on 10^5 random points in the box.
#[test]
fn point_membership_agrees_with_libigl_and_cgal() {
    if !python_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let n = 100_000;
    let mut summary = Vec::new();
    for name in CLOSED.iter().chain(OPEN.iter()) {
        let path = shared_mesh(name);
        let mesh = load_mesh(&path).unwrap();
        let solid = MeshSolid::new(&mesh, PmcMethod::Auto).unwrap();
        let b = solid.bounds();
        let diag = b.size().length();
        let mut rng = Rng(2024);
        let pts: Vec<_> = (0..n).map(|_| rng.point_in(b.min, b.max)).collect();
        let csv = dir.path().join(format!("{name}.csv"));
        let body: String = pts
            .iter()
            .map(|p| format!("{},{},{}\n", p.x, p.y, p.z))
            .collect();
        std::fs::write(&csv, format!("x,y,z\n{body}")).unwrap();
        let out = dir.path().join(format!("{name}.ref.csv"));
        reference(
            "pmc_reference.py",
            &[
                path.to_str().unwrap(),
                csv.to_str().unwrap(),
                out.to_str().unwrap(),
            ],
        );
        let refs: Vec<(i8, i8)> = std::fs::read_to_string(&out)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[1].parse().unwrap(), f[2].parse().unwrap())
            })
            .collect();
        assert_eq!(refs.len(), n);
        let ours = solid.classify(&pts);
        let closed = CLOSED.contains(name);
        let (mut d_igl, mut d_cgal, mut far) = (0usize, 0usize, 0.0f64);
        for ((p, &o), &(igl, cgal)) in pts.iter().zip(&ours).zip(&refs) {
            let wrong_igl = o != (igl == 1);
            let wrong_cgal = cgal >= 0 && o != (cgal == 1);
            d_igl += wrong_igl as usize;
            d_cgal += wrong_cgal as usize;
            if wrong_igl || wrong_cgal {
                far = far.max(distance_to_mesh(&mesh, *p) / diag);
            }
        }
        let agree_igl = 1.0 - d_igl as f64 / n as f64;
        let agree_cgal = 1.0 - d_cgal as f64 / n as f64;
        summary.push(format!(
            "{name:20} {:8} agree libigl {:.5}%  CGAL {}  farthest disagreement {:.2e} x diag",
            solid.method().to_string(),
            100.0 * agree_igl,
            if closed {
                format!("{:.5}%", 100.0 * agree_cgal)
            } else {
                "n/a (open)".into()
            },
            far
        ));
        let need = if closed { 0.9999 } else { 0.995 };
        assert!(
            agree_igl >= need,
            "{name}: {agree_igl} agreement with libigl"
        );
        if closed {
            assert!(
                agree_cgal >= 0.9999,
                "{name}: {agree_cgal} agreement with CGAL"
            );
            // Disagreements only in the thin self-intersecting sliver of cow (w = 2) or at the surface.
            assert!(
                far <= 2e-3,
                "{name}: a disagreement lies {far} x diagonal from the surface"
            );
        } else {
            assert!(
                far <= 5e-2,
                "{name}: a disagreement lies {far} x diagonal from the surface"
            );
        }
    }
    eprintln!("{}", summary.join("\n"));
}

/// Our volumes vs manifold3d, to 1e-9 relative; exports read back closed by trimesh/manifold3d.
#[test]
fn volumes_match_manifold3d_and_exports_round_trip() {
    if !python_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for name in CLOSED {
        let path = shared_mesh(name);
        let mesh = load_mesh(&path).unwrap();
        let ours = MeshReport::of(&mesh);
        let r: serde_json::Value = serde_json::from_str(&reference(
            "mesh_reference.py",
            &[path.to_str().unwrap(), "--json"],
        ))
        .unwrap();
        let v_ref = r["manifold3d"]["volume"].as_f64().unwrap();
        let rel = (ours.signed_volume - v_ref).abs() / v_ref;
        assert!(
            rel < 1e-9,
            "{name}: volume {} vs manifold3d {v_ref} ({rel:e})",
            ours.signed_volume
        );
        for ext in ["stl", "obj", "glb"] {
            let out = dir.path().join(format!("{name}.{ext}"));
            save_mesh(&mesh, &out).unwrap();
            // Our own reader.
            let back = MeshReport::of(&load_mesh(&out).unwrap());
            // STL and GLB store f32: compare against the volume of the f32-rounded mesh.
            // OBJ and 3MF carry full f64 coordinates; STL and GLB f32.
            let tol = if ext == "obj" || ext == "3mf" {
                1e-12
            } else {
                1e-6
            };
            assert!(
                back.closed && back.consistently_oriented && back.manifold == ours.manifold,
                "{name}.{ext}: topology changed in the round trip\n{}",
                back.summary()
            );
            assert!(
                (back.signed_volume - v_ref).abs() / v_ref < tol,
                "{name}.{ext}: volume {}",
                back.signed_volume
            );
            // Theirs.
            let r: serde_json::Value = serde_json::from_str(&reference(
                "mesh_reference.py",
                &[out.to_str().unwrap(), "--json"],
            ))
            .unwrap();
            assert_eq!(
                r["is_watertight"], true,
                "{name}.{ext}: trimesh says not watertight"
            );
            let v = r["manifold3d"]["volume"].as_f64().unwrap();
            assert!(
                (v - v_ref).abs() / v_ref < tol,
                "{name}.{ext}: manifold3d reads volume {v}"
            );
        }
    }
}

/// Isosurfaces we export (voxelized shared meshes) read back closed by trimesh and manifold3d, with
/// our volume.
#[test]
fn exported_isosurfaces_are_closed_for_manifold3d() {
    if !python_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for name in ["fandisk.obj", "rocker-arm.obj"] {
        let mesh = load_mesh(shared_mesh(name)).unwrap();
        let solid = MeshSolid::new(&mesh, PmcMethod::Auto).unwrap();
        let b = solid.bounds();
        let h = b.size().max_element() / 64.0;
        let spec = feasible::geom::GridSpec::covering(b.min - h, b.max + h, h).unwrap();
        let surface = feasible::geom::isosurface::occupancy_surface(
            &feasible::geom::grid::voxelize(&solid, spec),
        )
        .unwrap();
        let ours = MeshReport::of(&surface);
        assert!(ours.is_watertight(), "{name}: {}", ours.summary());
        for ext in ["stl", "glb", "obj", "3mf"] {
            let out = dir.path().join(format!("{name}.iso.{ext}"));
            save_mesh(&surface, &out).unwrap();
            let r: serde_json::Value = serde_json::from_str(&reference(
                "mesh_reference.py",
                &[out.to_str().unwrap(), "--json"],
            ))
            .unwrap();
            assert_eq!(r["is_watertight"], true, "{name}.{ext}");
            assert_eq!(r["manifold3d"]["status"], "NoError", "{name}.{ext}");
            let v = r["manifold3d"]["volume"].as_f64().unwrap();
            let tol = if ext == "obj" { 1e-12 } else { 1e-6 };
            assert!(
                (v - ours.signed_volume).abs() / v < tol,
                "{name}.{ext}: {v} vs {}",
                ours.signed_volume
            );
        }
    }
}

/// A 3MF package of several objects (as `front.3mf`) reads back in trimesh as that many closed
/// bodies with our volumes, side by side where we placed them.
#[test]
fn a_multi_object_3mf_reads_back_in_trimesh_as_closed_bodies_with_our_volume() {
    if !python_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let a = load_mesh(shared_mesh("fandisk.obj")).unwrap();
    let mut b = feasible::geom::Cuboid::new(glam::DVec3::ZERO, glam::DVec3::new(1.0, 2.0, 3.0))
        .unwrap()
        .mesh();
    let shift = a.bounds().max.x + 1.0;
    for p in &mut b.vertices {
        p.x += shift;
    }
    let bytes = feasible::geom::io::write_3mf_objects(&[("fandisk", &a), ("box", &b)]).unwrap();
    let out = dir.path().join("two.3mf");
    std::fs::write(&out, bytes).unwrap();
    let r: serde_json::Value = serde_json::from_str(&reference(
        "mesh_reference.py",
        &[out.to_str().unwrap(), "--json"],
    ))
    .unwrap();
    assert_eq!(r["is_watertight"], true, "{r}");
    assert_eq!(r["bodies_face"], 2, "{r}");
    assert_eq!(r["manifold3d"]["status"], "NoError", "{r}");
    let ours = a.signed_volume() + b.signed_volume();
    let v = r["trimesh_volume"].as_f64().unwrap();
    assert!((v - ours).abs() / ours < 1e-12, "{v} vs {ours}");
    let max_x = r["bbox_max"][0].as_f64().unwrap();
    assert!((max_x - (shift + 1.0)).abs() < 1e-12, "{r}");
}

/// The latch unsweep against manifold3d's intersection of N rotated copies, run side by side:
/// our exact `center` result at voxel 0.1 must lie within 0.2% of manifold3d's first-order
/// extrapolation N → ∞, and manifold3d's volumes must fall toward it.
#[test]
fn latch_unsweep_agrees_with_manifold3d_batch_intersection() {
    if !python_available() {
        return;
    }
    use feasible::geom::motion::Motion;
    use feasible::prune::{
        ContainmentUnderMotion, Domain, Mode, PointwiseConstraint, TrajectoryTest,
    };
    use glam::DVec3;
    let latch = concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.obj");
    let out = reference(
        "unsweep_reference.py",
        &[
            "--envelope",
            latch,
            "--axis",
            "0",
            "0",
            "1",
            "--pivot",
            "6",
            "6",
            "0",
            "--from-deg",
            "0",
            "--to-deg",
            "-21",
            "--n",
            "22",
            "43",
            "85",
            "169",
        ],
    );
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    let v_inf = r["v_inf"].as_f64().unwrap();
    let vols: Vec<f64> = r["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["volume"].as_f64().unwrap())
        .collect();
    assert!(
        vols.windows(2).all(|w| w[1] < w[0]),
        "manifold3d volumes must fall with N: {vols:?}"
    );
    let motion = Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0).unwrap();
    let c = ContainmentUnderMotion::new(
        "swing",
        &load_mesh(latch).unwrap(),
        motion,
        TrajectoryTest::Exact,
    )
    .unwrap();
    // The answer is a prism: one layer at mid-height, times the height 5.
    let domain = Domain::Box {
        min: DVec3::new(0.0, 0.0, 2.5),
        max: DVec3::new(60.0, 40.0, 2.5),
    };
    let spec = domain.grid(0.1).unwrap();
    let cells = domain.cells(spec, Mode::Center);
    let ok = c.classify(&spec, Mode::Center, &cells.cells).unwrap();
    let ours = ok.iter().filter(|&&k| k).count() as f64 * spec.cell_volume() * 5.0;
    let err = (ours - v_inf) / v_inf;
    eprintln!(
        "latch: ours {ours:.3}, manifold3d {vols:.3?} -> V∞ {v_inf:.4} ({:+.4}%)",
        100.0 * err
    );
    assert!(err.abs() < 2e-3, "ours {ours} vs manifold3d limit {v_inf}");
    assert!(
        ours < vols[0],
        "ours must be below manifold3d's N=22 volume (which misses exits between poses)"
    );
}

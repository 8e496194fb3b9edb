//! Shared helpers of the integration tests: the `feasible` binary, paths to the test meshes, the Python switch, a small seeded RNG.
#![allow(dead_code)]

use std::io::Write;
use std::path::PathBuf;

use glam::DVec3;

/// `data/meshes/NAME` in the repository (see data/meshes/README.md for sources and licences).
pub fn shared_mesh(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join("meshes")
        .join(name);
    assert!(
        p.exists(),
        "test mesh {} is missing from the repository",
        p.display()
    );
    p
}

/// Whether the Python reference comparisons are switched off: `FEASIBLE_SKIP_PYTHON=1` (or
/// `true`, `yes`) skips them, unset or `0` runs them. A skip is printed straight to the
/// terminal (not captured by the test harness), so it shows in `cargo test`'s output.
pub fn skip_python(what: &str) -> bool {
    let skip = std::env::var("FEASIBLE_SKIP_PYTHON")
        .map(|v| matches!(v.trim().to_ascii_lowercase().as_str(), "1" | "true" | "yes"))
        .unwrap_or(false);
    if skip {
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED (FEASIBLE_SKIP_PYTHON is set): {what}"
        );
    }
    skip
}

/// The closed shared meshes.
pub const CLOSED: [&str; 4] = ["fandisk.obj", "rocker-arm.obj", "spot.obj", "cow.obj"];
/// The open (and self-intersecting) shared meshes.
pub const OPEN: [&str; 2] = ["stanford-bunny.obj", "teapot.obj"];

/// SplitMix64: a tiny deterministic generator for test points.
pub struct Rng(pub u64);

impl Rng {
    /// Next value in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// A uniform point in the box.
    pub fn point_in(&mut self, min: DVec3, max: DVec3) -> DVec3 {
        DVec3::new(
            min.x + (max.x - min.x) * self.next_f64(),
            min.y + (max.y - min.y) * self.next_f64(),
            min.z + (max.z - min.z) * self.next_f64(),
        )
    }
}

/// Unsigned distance from `p` to the nearest triangle of `mesh` (brute force).
pub fn distance_to_mesh(mesh: &feasible::geom::TriMesh, p: DVec3) -> f64 {
    (0..mesh.triangles.len())
        .map(|t| {
            let [a, b, c] = mesh.corners(t);
            feasible::geom::distance::point_triangle_distance(p, a, b, c)
        })
        .fold(f64::INFINITY, f64::min)
}

/// A closed, outward-oriented mesh of an axis-aligned box.
pub fn cuboid_mesh(b: &feasible::geom::Cuboid) -> feasible::geom::TriMesh {
    b.mesh()
}

/// Run the `feasible` binary with `args`: exit code, stdout, stderr.
pub fn feasible(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_feasible"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

//! Shared helpers of the integration tests: paths to the shared meshes, a small seeded RNG.
#![allow(dead_code)]

use std::path::PathBuf;

use glam::DVec3;

/// `../shared/meshes/NAME` beside the repository.
pub fn shared_mesh(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("shared")
        .join("meshes")
        .join(name);
    assert!(
        p.exists(),
        "test mesh {} is missing: the tests need ../shared/meshes beside the repository",
        p.display()
    );
    p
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
            point_triangle_distance(p, a, b, c)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Distance from `p` to triangle `abc` (Ericson, Real-Time Collision Detection 5.1.5).
pub fn point_triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length();
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + v * ab)).length();
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + w * ac)).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + w * (c - b))).length();
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (p - (a + ab * v + ac * w)).length()
}

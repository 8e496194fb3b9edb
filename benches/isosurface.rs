//! Bench: isosurface extraction (`cargo bench --bench isosurface [-- N]`, default N = 256).
//!
//! Extracts a sphere's signed distance, a gyroid sheet (much surface) and a voxelised sphere
//! on an N^3 grid; prints time, mesh size and peak memory.

mod common;

use common::{args, peak_rss_mib, timed};
use feasible::geom::isosurface::{isosurface, occupancy_surface};
use feasible::geom::{GridSpec, ScalarField};
use glam::DVec3;

fn field(n: usize, f: impl Fn(DVec3) -> f64 + Sync) -> ScalarField {
    use rayon::prelude::*;
    let spec = GridSpec::new(DVec3::splat(-1.0), 2.0 / n as f64, [n, n, n]).expect("valid grid");
    let values = (0..spec.len())
        .into_par_iter()
        .map(|i| f(spec.center_of(i)))
        .collect();
    ScalarField { spec, values }
}

fn main() {
    let n: usize = args().first().and_then(|a| a.parse().ok()).unwrap_or(256);
    println!(
        "threads: {} (rayon), grid {n}^3",
        rayon::current_num_threads()
    );
    let sphere = field(n, |p| 0.8 - p.length());
    let gyroid = field(n, |p| {
        let q = p * 3.0 * std::f64::consts::PI;
        0.3 - (q.x.sin() * q.y.cos() + q.y.sin() * q.z.cos() + q.z.sin() * q.x.cos()).abs()
    });
    for (name, f) in [("sphere sdf", &sphere), ("gyroid sheet", &gyroid)] {
        let (m, t) = timed(|| isosurface(f, 0.0).expect("valid field"));
        println!(
            "{name}: {t:.2} s, {} vertices, {} triangles, volume {:.5}; peak RSS {:.0} MiB",
            m.vertices.len(),
            m.triangles.len(),
            m.signed_volume(),
            peak_rss_mib()
        );
    }
    let occ = sphere.threshold(0.0);
    let (m, t) = timed(|| occupancy_surface(&occ).expect("valid occupancy"));
    println!(
        "voxel sphere: {t:.2} s, {} vertices, {} triangles, volume {:.5} (voxels {:.5}); peak RSS {:.0} MiB",
        m.vertices.len(),
        m.triangles.len(),
        m.signed_volume(),
        occ.volume(),
        peak_rss_mib()
    );
}

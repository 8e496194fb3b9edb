//! Point-membership bench, Rust side: build phases and query throughput on a UV sphere and the
//! shared meshes. `cargo bench --bench pmc_phases [-- POINTS]`. The side-by-side comparison with
//! libigl, CGAL and trimesh is `benches/pmc_bench.py`.
//!
//! `cargo bench --bench pmc_phases -- build MESH [RUNS]`: the whole [`MeshSolid::new`] (weld,
//! report, BVH, index) of one mesh file, `RUNS` times in one process (default 9), each time and
//! the median printed; with `FEASIBLE_PHASES=1`, the phases of every run too.

use std::time::Instant;

use feasible::geom::bvh::TriangleBvh;
use feasible::geom::{MeshReport, MeshSolid, PmcMethod, Solid, TriMesh, load_mesh};
use glam::DVec3;

fn uv_sphere(n_lat: usize, n_lon: usize) -> TriMesh {
    let mut v = vec![DVec3::Z];
    for i in 1..n_lat {
        let th = std::f64::consts::PI * i as f64 / n_lat as f64;
        for j in 0..n_lon {
            let ph = 2.0 * std::f64::consts::PI * j as f64 / n_lon as f64;
            v.push(DVec3::new(
                th.sin() * ph.cos(),
                th.sin() * ph.sin(),
                th.cos(),
            ));
        }
    }
    v.push(-DVec3::Z);
    let s = |i: usize, j: usize| (1 + (i - 1) * n_lon + j % n_lon) as u32;
    let mut t = Vec::new();
    for j in 0..n_lon {
        t.push([0, s(1, j), s(1, j + 1)]);
    }
    for i in 1..n_lat - 1 {
        for j in 0..n_lon {
            t.push([s(i, j), s(i + 1, j), s(i + 1, j + 1)]);
            t.push([s(i, j), s(i + 1, j + 1), s(i, j + 1)]);
        }
    }
    let last = (v.len() - 1) as u32;
    for j in 0..n_lon {
        t.push([last, s(n_lat - 1, j + 1), s(n_lat - 1, j)]);
    }
    TriMesh::new(v, t).unwrap()
}

fn points(n: usize, lo: DVec3, hi: DVec3) -> Vec<DVec3> {
    let mut s = 0x1234_5678_9abc_def0u64;
    let mut r = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| lo + (hi - lo) * DVec3::new(r(), r(), r()))
        .collect()
}

fn bench(name: &str, mesh: &TriMesh, n: usize) {
    let t = Instant::now();
    let report = MeshReport::of(mesh);
    let t_report = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let (w, _) = mesh.welded(report.weld_tolerance);
    let t_weld = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let _bvh = TriangleBvh::new(&w);
    let t_bvh = t.elapsed().as_secs_f64();
    println!(
        "{name}: {} triangles; report {:.3}s, weld {:.3}s, BVH {:.3}s ({:.3}s per 1e5 triangles)",
        mesh.triangles.len(),
        t_report,
        t_weld,
        t_bvh,
        t_bvh * 1e5 / mesh.triangles.len() as f64
    );
    for method in [PmcMethod::Parity, PmcMethod::Winding] {
        if method == PmcMethod::Parity && !report.parity_ok() {
            continue;
        }
        let t = Instant::now();
        let solid = MeshSolid::with_report(mesh, &report, method).unwrap();
        let build = t.elapsed().as_secs_f64();
        let b = solid.bounds();
        let pts = points(n, b.min, b.max);
        let t = Instant::now();
        let inside = solid.classify(&pts);
        let q = t.elapsed().as_secs_f64();
        let frac = inside.iter().filter(|&&x| x).count() as f64 / n as f64;
        println!(
            "  {method:8} build {build:.3}s  query {q:.3}s  {:.3} M points/s (query), {:.3} M/s (build+query)  inside {:.3}",
            n as f64 / q / 1e6,
            n as f64 / (q + build) / 1e6,
            frac
        );
        if method == PmcMethod::Winding {
            // The same points one by one (no octree cells), for the batching gain.
            let t = Instant::now();
            let w = solid.winding_numbers(&pts);
            let q1 = t.elapsed().as_secs_f64();
            let same = w
                .iter()
                .zip(&inside)
                .filter(|(w, i)| (**w > 0.5) == **i)
                .count();
            println!(
                "  pointwise query {q1:.3}s  {:.3} M points/s; batched is {:.1}x faster, {:.4}% equal",
                n as f64 / q1 / 1e6,
                q1 / q,
                100.0 * same as f64 / n as f64
            );
        }
    }
}

/// Time [`MeshSolid::new`] on the mesh file `path`, `runs` times.
fn build_runs(path: &str, runs: usize) {
    let mesh = load_mesh(path).expect("the mesh file loads");
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        let solid = MeshSolid::new(&mesh, PmcMethod::Auto).expect("the mesh indexes");
        times.push(t.elapsed().as_secs_f64());
        std::hint::black_box(&solid);
        drop(solid);
    }
    let all: Vec<String> = times.iter().map(|t| format!("{t:.4}")).collect();
    times.sort_by(f64::total_cmp);
    println!(
        "{path}: {} triangles; build median {:.4} s, min {:.4} s over {runs} runs ({})",
        mesh.triangles.len(),
        times[runs / 2],
        times[0],
        all.join(" ")
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(at) = args.iter().position(|a| a == "build") {
        let path = args.get(at + 1).expect("build MESH [RUNS]");
        let runs = args.get(at + 2).and_then(|r| r.parse().ok()).unwrap_or(9);
        build_runs(path, runs.max(1));
        return;
    }
    let n: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    bench("UV sphere", &uv_sphere(159, 318), n);
    let shared = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/meshes");
    for m in ["rocker-arm.obj", "stanford-bunny.obj"] {
        if let Ok(mesh) = load_mesh(shared.join(m)) {
            bench(m, &mesh, n / 4);
        }
    }
}

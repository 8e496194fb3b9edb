//! Bench: `feasible prune --smooth` against the plain export on the latch (`cargo bench --bench
//! smooth [-- VOXEL] [runs=N] [ref] [only|only=plain]`, default voxel 0.1 and 5 runs; `data/latch.toml`,
//! inner).
//!
//! Prunes once, then runs the plain export (the boundary of the occupied cells) and the smooth
//! surface (the zero level of the margins) alternately `N` times each and prints the medians of
//! their wall and CPU times and the ratio. `ref` also runs the reference path
//! ([`feasible::prune::surface::smooth_surface_reference`], every margin of every band cell in
//! full) once and compares the meshes. `only` runs the smooth surface alone `N` times, and
//! `only=plain` the plain export (for a profiler: nothing else runs but the pruning).

mod common;

use common::{args, cpu_seconds, peak_rss_mib, timed};
use feasible::geom::isosurface::occupancy_surface;
use feasible::problem::Problem;
use feasible::prune::smooth_surface;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let a = args();
    let voxel: f64 = a.iter().find_map(|s| s.parse().ok()).unwrap_or(0.1);
    let runs: usize = a
        .iter()
        .find_map(|s| s.strip_prefix("runs=")?.parse().ok())
        .unwrap_or(5);
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.toml");
    let mut problem = Problem::read(std::path::Path::new(path)).expect("latch problem");
    problem.file.domain.voxel = voxel;
    let ((max, constraints), t_max) =
        timed(|| problem.maximal_element(|_, _, _| {}).expect("prune"));
    let spec = max.occupancy.spec;
    println!(
        "latch, voxel {voxel}: {} cells ({:?}), {} occupied; prune {t_max:.2} s; {} threads, {runs} runs each",
        spec.len(),
        spec.dims,
        max.occupancy.count(),
        rayon::current_num_threads()
    );
    if a.iter().any(|s| s == "only") {
        for _ in 0..runs {
            let (m, t) = timed(|| smooth_surface(&max, &constraints).expect("smooth"));
            println!("smooth: {t:.3} s, {} triangles", m.triangles.len());
        }
        return;
    }
    if a.iter().any(|s| s == "only=plain") {
        for _ in 0..runs {
            let (m, t) = timed(|| occupancy_surface(&max.occupancy).expect("surface"));
            println!("plain export: {t:.3} s, {} triangles", m.triangles.len());
        }
        return;
    }
    let (mut wall, mut cpu) = ([Vec::new(), Vec::new()], [Vec::new(), Vec::new()]);
    let (mut plain, mut smooth) = (None, None);
    for _ in 0..runs {
        let c = cpu_seconds();
        let (m, t) = timed(|| occupancy_surface(&max.occupancy).expect("surface"));
        wall[0].push(t);
        cpu[0].push(cpu_seconds() - c);
        plain = Some(m);
        let c = cpu_seconds();
        let (m, t) = timed(|| smooth_surface(&max, &constraints).expect("smooth"));
        wall[1].push(t);
        cpu[1].push(cpu_seconds() - c);
        smooth = Some(m);
    }
    let (plain, smooth) = (plain.expect("a run"), smooth.expect("a run"));
    let [wp, ws] = wall.map(median);
    let [cp, cs] = cpu.map(median);
    println!(
        "plain export: median {wp:.3} s ({cp:.2} s CPU), {} triangles, volume {:.4}",
        plain.triangles.len(),
        plain.signed_volume()
    );
    println!(
        "smooth: median {ws:.3} s ({cs:.2} s CPU) = {:.2}× plain ({:.2}× in CPU), {} triangles, volume {:.4}; peak RSS {:.0} MiB",
        ws / wp,
        cs / cp,
        smooth.triangles.len(),
        smooth.signed_volume(),
        peak_rss_mib()
    );
    if a.iter().any(|s| s == "ref") {
        let (old, t_old) = timed(|| {
            feasible::prune::surface::smooth_surface_reference(&max, &constraints)
                .expect("reference")
        });
        let dv = smooth
            .vertices
            .iter()
            .zip(&old.vertices)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        println!(
            "reference (every margin of the band in full): {t_old:.2} s ({:.1}× plain, {:.1}× the fast path), {} triangles, volume {:.4}; same triangles: {}, largest vertex difference {dv:.1e}",
            t_old / wp,
            t_old / ws,
            old.triangles.len(),
            old.signed_volume(),
            old.triangles == smooth.triangles
        );
    }
}

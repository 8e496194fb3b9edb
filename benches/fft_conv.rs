//! Bench: FFT convolution of voxel grids and the fixture-accessibility correlation
//! (`cargo bench --bench fft_conv [-- CASE]`).
//!
//! Cases: `small` (256^3 grid with a 32^3 kernel), `full` (two 256^3 grids), `2d` (2048^2 with
//! 64^2), `direct` (FFT against direct summation on 64^3 with 8^3), `all` (default: all of
//! them, `full` last, so each peak-memory figure is that case's or an earlier, smaller one's).
//!
//! Comparisons, each side in its own child process (so each peak RSS is its own), alternating,
//! medians over `REPS` runs (default 5):
//! - `compare-full`: `full` (this code) against `full-old` (the previous convolver, kept in
//!   `benches/fft_old`) and `full-scipy` (`scipy.signal.fftconvolve` on the same grids, default
//!   single worker) and `full-scipy2` (scipy with `workers=-1`).
//! - `compare-access`: `access` against `access-old`: 2.5D fixture accessibility
//!   (`accessible_xy`, centre mode, two head rotations) on a 256 x 256 plate lattice with
//!   fixtures and head 256 layers tall (fixture grid about 300 x 300 x 258), the layered 2D
//!   correlation against the previous full 3D convolution; the two classifications must match.
//!
//! Threads: rayon's default (all cores; set `RAYON_NUM_THREADS` to pin).

mod common;
mod fft_old;

use common::{args, cpu_seconds, peak_rss_mib, timed};
use feasible::geom::fft::{Convolver, convolve_direct};
use feasible::geom::{Cuboid, GridSpec};
use feasible::prune::access::FixtureAccessibility;
use glam::DVec3;

/// A ball-ish 0/1 grid of dims `n` (radius 0.4 n), and a noisy field for the kernel.
fn ball(n: [usize; 3]) -> Vec<f64> {
    let c = n.map(|d| 0.5 * d as f64);
    let r2 = 0.16 * (n[0] * n[0]) as f64;
    let mut v = Vec::with_capacity(n[0] * n[1] * n[2]);
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let d = [i as f64 - c[0], j as f64 - c[1], k as f64 - c[2]];
                v.push(((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) <= r2) as u8 as f64);
            }
        }
    }
    v
}

fn run(name: &str, a_dims: [usize; 3], b_dims: [usize; 3]) {
    let a = ball(a_dims);
    let b = ball(b_dims);
    let c0 = cpu_seconds();
    let (conv, t_plan) = timed(|| Convolver::new(&b, b_dims, a_dims).expect("valid dims"));
    let (out, t_conv) = timed(|| conv.convolve(&a).expect("valid input"));
    let cpu = cpu_seconds() - c0;
    let total: f64 = out.iter().sum();
    drop(out);
    let (_, t_again) = timed(|| conv.convolve(&a).expect("valid input"));
    let expect: f64 = a.iter().sum::<f64>() * b.iter().sum::<f64>();
    println!(
        "{name}: {a_dims:?} * {b_dims:?} -> full {:?}, padded {:?}; kernel held {:.0} MiB; \
         plan+kernel {t_plan:.2} s, convolve {t_conv:.2} s (again {t_again:.2} s); \
         sum check {:.1e}; peak RSS so far {:.0} MiB",
        conv.full_dims(),
        conv.padded_dims(),
        conv.spectrum_bytes() as f64 / (1 << 20) as f64,
        (total - expect).abs() / expect,
        peak_rss_mib()
    );
    println!(
        "RESULT end_to_end={:.3} plan={t_plan:.3} convolve={t_conv:.3} again={t_again:.3} cpu={cpu:.2} rss={:.0}",
        t_plan + t_conv,
        peak_rss_mib()
    );
}

/// `full` on the previous convolver (the output of the first call is dropped before the
/// second, as in [`run`]).
fn run_old(a_dims: [usize; 3], b_dims: [usize; 3]) {
    let a = ball(a_dims);
    let b = ball(b_dims);
    let c0 = cpu_seconds();
    let (conv, t_plan) = timed(|| fft_old::Convolver::new(&b, b_dims, a_dims).expect("valid"));
    let (out, t_conv) = timed(|| conv.convolve(&a).expect("valid input"));
    let cpu = cpu_seconds() - c0;
    let total: f64 = out.iter().sum();
    drop(out);
    let (_, t_again) = timed(|| conv.convolve(&a).expect("valid input"));
    let expect: f64 = a.iter().sum::<f64>() * b.iter().sum::<f64>();
    println!(
        "full-old: plan+kernel {t_plan:.2} s, convolve {t_conv:.2} s (again {t_again:.2} s); \
         sum check {:.1e}; peak RSS so far {:.0} MiB",
        (total - expect).abs() / expect,
        peak_rss_mib()
    );
    println!(
        "RESULT end_to_end={:.3} plan={t_plan:.3} convolve={t_conv:.3} again={t_again:.3} cpu={cpu:.2} rss={:.0}",
        t_plan + t_conv,
        peak_rss_mib()
    );
}

/// `scipy.signal.fftconvolve` on the same two 256^3 balls (numpy's C order, z slowest).
fn run_scipy(workers: &str) {
    let script = format!(
        r#"
import time, resource, numpy as np, scipy, scipy.fft, scipy.signal
n = 256
k, j, i = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
c = 0.5 * n
a = (((i - c) ** 2 + (j - c) ** 2 + (k - c) ** 2) <= 0.16 * n * n).astype(np.float64)
b = a.copy()
del i, j, k
t, c = time.perf_counter(), time.process_time()
with scipy.fft.set_workers({workers}):
    out = scipy.signal.fftconvolve(a, b)
t, c = time.perf_counter() - t, time.process_time() - c
err = abs(out.sum() - a.sum() * b.sum()) / (a.sum() * b.sum())
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"full-scipy (scipy {{scipy.__version__}}, workers={workers}): {{t:.2f}} s, sum check {{err:.1e}}, peak RSS {{rss:.0f}} MiB")
print(f"RESULT end_to_end={{t:.3f}} cpu={{c:.2f}} rss={{rss:.0f}}")
"#
    );
    let out = std::process::Command::new("python3")
        .args(["-c", &script])
        .output();
    match out {
        Ok(o) if o.status.success() => print!("{}", String::from_utf8_lossy(&o.stdout)),
        Ok(o) => println!(
            "full-scipy: python3 failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => println!("full-scipy: python3 not available ({e})"),
    }
}

fn direct() {
    let (ad, bd) = ([64, 64, 64], [8, 8, 8]);
    let a = ball(ad);
    let b = ball(bd);
    let (fast, t_fft) = timed(|| {
        let c = Convolver::new(&b, bd, ad).expect("valid dims");
        c.convolve(&a).expect("valid input")
    });
    let ((slow, _), t_direct) = timed(|| convolve_direct(&a, ad, &b, bd).expect("valid dims"));
    let err = fast
        .iter()
        .zip(&slow)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    println!(
        "direct: {ad:?} * {bd:?}: FFT {t_fft:.3} s, direct sum {t_direct:.3} s, max abs diff {err:.1e}"
    );
}

/// The 256-layer fixture case: a 64 x 64 plate at voxel 0.25 (256 x 256 lattice), clamps,
/// locating blocks and a tall column up to z = 64 (256 layers), a 12 x 12 x 58 head (the
/// spindle housing above the tool point, z 1..59) at rotations 0 and 30 degrees.
fn access_problem() -> (FixtureAccessibility, GridSpec) {
    let b = |min: [f64; 3], max: [f64; 3]| {
        Cuboid::new(DVec3::from_array(min), DVec3::from_array(max))
            .expect("a valid box")
            .mesh()
    };
    let fixtures = vec![
        b([-6.0, 10.0, 0.0], [2.0, 22.0, 64.0]),
        b([62.0, 40.0, 0.0], [70.0, 52.0, 40.0]),
        b([20.0, -6.0, 0.0], [34.0, 1.5, 64.0]),
        b([36.0, 63.0, 0.0], [50.0, 70.0, 48.0]),
        b([30.0, 30.0, 0.0], [34.0, 34.0, 64.0]),
        b([-4.0, -4.0, 0.0], [3.0, 3.0, 20.0]),
    ];
    let head = b([-6.0, -6.0, 1.0], [6.0, 6.0, 59.0]);
    let fa =
        FixtureAccessibility::new("bench", &head, &fixtures, &[0.0, 30.0]).expect("closed meshes");
    let spec = GridSpec::covering(DVec3::ZERO, DVec3::new(64.0, 64.0, 0.0), 0.25).expect("grid");
    (fa, spec)
}

fn run_access(old: bool) {
    let (fa, spec) = access_problem();
    let c0 = cpu_seconds();
    let (ok, t) = timed(|| {
        if old {
            fa.accessible_xy_reference(&spec, false)
        } else {
            fa.accessible_xy(&spec, false)
        }
        .expect("accessibility")
    });
    let (inner, t_inner) = timed(|| {
        if old {
            fa.accessible_xy_reference(&spec, true)
        } else {
            fa.accessible_xy(&spec, true)
        }
        .expect("accessibility")
    });
    // A checksum of both classifications, to compare the two paths across processes.
    let hash = ok
        .iter()
        .chain(&inner)
        .fold(0xcbf2_9ce4_8422_2325u64, |h, &v| {
            (h ^ v as u64).wrapping_mul(0x0100_0000_01b3)
        });
    let name = if old { "access-old" } else { "access" };
    println!(
        "{name}: lattice {:?}, centre {t:.2} s ({} of {} accessible), inner {t_inner:.2} s ({}), \
         classification hash {hash:016x}, peak RSS {:.0} MiB",
        spec.dims,
        ok.iter().filter(|&&v| v).count(),
        ok.len(),
        inner.iter().filter(|&&v| v).count(),
        peak_rss_mib()
    );
    println!(
        "RESULT centre={t:.3} inner={t_inner:.3} total={:.3} cpu={:.2} rss={:.0} hash={hash:016x}",
        t + t_inner,
        cpu_seconds() - c0,
        peak_rss_mib()
    );
}

/// Run this bench with `case` in a child process; its `RESULT` fields.
fn child(case: &str) -> Vec<(String, String)> {
    let exe = std::env::current_exe().expect("own path");
    let out = std::process::Command::new(exe)
        .arg(case)
        .output()
        .expect("child bench");
    let text = String::from_utf8_lossy(&out.stdout);
    for l in text.lines().filter(|l| !l.starts_with("RESULT")) {
        println!("  {l}");
    }
    text.lines()
        .filter_map(|l| l.strip_prefix("RESULT "))
        .flat_map(|l| l.split_whitespace())
        .filter_map(|kv| kv.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Alternating child runs of `cases`, then the median of each numeric field per case.
fn compare(cases: &[&str]) {
    let reps: usize = std::env::var("REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let mut runs: Vec<Vec<Vec<(String, String)>>> = vec![Vec::new(); cases.len()];
    for rep in 0..reps {
        println!("run {}/{reps}", rep + 1);
        for (c, case) in cases.iter().enumerate() {
            runs[c].push(child(case));
        }
    }
    println!("medians over {reps} alternating runs:");
    for (case, rs) in cases.iter().zip(&runs) {
        let Some(first) = rs.first() else { continue };
        let mut line = format!("  {case}:");
        for (k, v) in first {
            if v.parse::<f64>().is_ok() {
                let vals: Vec<f64> = rs
                    .iter()
                    .filter_map(|r| r.iter().find(|(kk, _)| kk == k)?.1.parse().ok())
                    .collect();
                let (lo, hi) = vals
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                        (a.min(x), b.max(x))
                    });
                line += &format!(" {k} {:.3} ({lo:.3}-{hi:.3})", median(vals));
            } else {
                let same = rs
                    .iter()
                    .all(|r| r.iter().any(|(kk, vv)| kk == k && vv == v));
                line += &format!(" {k} {v}{}", if same { "" } else { " (varies!)" });
            }
        }
        println!("{line}");
    }
}

fn main() {
    println!("threads: {} (rayon)", rayon::current_num_threads());
    let which = args().first().cloned().unwrap_or_else(|| "all".into());
    let all = which == "all";
    match which.as_str() {
        "full-old" => return run_old([256; 3], [256; 3]),
        "full-scipy" => return run_scipy("1"),
        "full-scipy2" => return run_scipy("-1"),
        "access" => return run_access(false),
        "access-old" => return run_access(true),
        "compare-full" => return compare(&["full", "full-old", "full-scipy", "full-scipy2"]),
        "compare-access" => return compare(&["access", "access-old"]),
        _ => {}
    }
    if all || which == "direct" {
        direct();
    }
    if all || which == "2d" {
        run("2d", [2048, 2048, 1], [64, 64, 1]);
    }
    if all || which == "small" {
        run("small", [256, 256, 256], [32, 32, 32]);
    }
    if all || which == "full" {
        run("full", [256, 256, 256], [256, 256, 256]);
    }
}

//! Bench: FFT convolution of voxel grids (`cargo bench --bench fft_conv [-- CASE]`).
//!
//! Cases: `small` (256^3 grid with a 32^3 kernel), `full` (two 256^3 grids), `2d` (2048^2 with
//! 64^2), `direct` (FFT against direct summation on 64^3 with 8^3), `all` (default: all of
//! them, `full` last, so each peak-memory figure is that case's or an earlier, smaller one's).
//! Threads: rayon's default (all cores; set `RAYON_NUM_THREADS` to pin).

mod common;

use common::{args, peak_rss_mib, timed};
use feasible::geom::fft::{Convolver, convolve_direct};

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
    let (conv, t_plan) = timed(|| Convolver::new(&b, b_dims, a_dims).expect("valid dims"));
    let (out, t_conv) = timed(|| conv.convolve(&a).expect("valid input"));
    let (_, t_again) = timed(|| conv.convolve(&a).expect("valid input"));
    let total: f64 = out.iter().sum();
    let expect: f64 = a.iter().sum::<f64>() * b.iter().sum::<f64>();
    println!(
        "{name}: {a_dims:?} * {b_dims:?} -> full {:?}, padded {:?}; spectrum {:.0} MiB; \
         plan+kernel {t_plan:.2} s, convolve {t_conv:.2} s (again {t_again:.2} s); \
         sum check {:.1e}; peak RSS so far {:.0} MiB",
        conv.full_dims(),
        conv.padded_dims(),
        conv.spectrum_bytes() as f64 / (1 << 20) as f64,
        (total - expect).abs() / expect,
        peak_rss_mib()
    );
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

fn main() {
    println!("threads: {} (rayon)", rayon::current_num_threads());
    let which = args().first().cloned().unwrap_or_else(|| "all".into());
    let all = which == "all";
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

//! Sparse active grid benchmark: cost follows the material, not the box.
//!
//! `cargo bench --bench sparse_grid -- [tube] [big] [big-model] [kernel] [--scale N]`.
//!
//! `kernel`: one fine-level `y = K x` on the tube (scale N) and on a solid box of about the
//! same cell count, per element and apply: the coloured element kernel in each instruction set
//! this CPU runs, the node-gather formulation it replaced (written here, the reference), and
//! the dense structured AVX-512/AVX2 operator on the solid box, all in the same run.
//!
//! `tube`: a hollow tube (outer radius 12,
//! inner 9, length 48 voxels; 10k cells) placed in boxes of 1×, 8× and 64× its bounding box,
//! solved with the sparse layout (the design on the tube's cells, [`solve_cells`]), and with the
//! dense layout (the design on the box) in the same run for reference. Each
//! row prints the solve time (the least of three for the sparse layout), CG iterations,
//! multigrid levels, the sparse hierarchy's bytes
//! and the peak RSS of the solve (the model's box-sized vectors included).
//!
//! `big`: a spherical shell (outer radius 200 voxels, 10 thick: 5.0×10^6 cells) in a 464³
//! box (10^8 cells), built with [`ActiveSystem::from_parts`] (no box-sized vector at all),
//! clamped below
//! z = 40 and pulled down above z = 424; one solve to 1e-8, its time, iterations and peak RSS.
//! Run on the target machine (2 cores).
//!
//! `big-model`: the same shell and boundary conditions through the public path, a [`Model`] on
//! the box with the shell as its active set and one `solve_cells` (the design on the shell's
//! cells in, the displacements and forces out on its nodes, [`feasible::fea::NodalField`]).

mod common;

use feasible::fea::active::{ActiveLevel, ActiveSystem, BrickSet};
use feasible::fea::lattice::Lattice;
use feasible::fea::{
    Layout, Load, LoadKind, Material, Method, Model, Region, SolverOptions, Support, solve_cells,
    solve_with,
};
use feasible::geom::GridSpec;
use glam::DVec3;
use rayon::prelude::*;

/// The tube model in a box of `m` times its bounding box per axis (`m` = 1, 2, 4 → volume 1×,
/// 8×, 64×), the tube in the box's middle; `s` scales the tube.
fn tube(m: usize, s: usize) -> Model {
    let (len, r_out, r_in) = (48 * s, 12.0 * s as f64, 9.0 * s as f64);
    let bb = [len, 2 * r_out as usize, 2 * r_out as usize];
    let dims = [bb[0] * m, bb[1] * m, bb[2] * m];
    let off = [
        (dims[0] - bb[0]) / 2,
        (dims[1] - bb[1]) / 2,
        (dims[2] - bb[2]) / 2,
    ];
    let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).expect("grid");
    let ne = dims[0] * dims[1] * dims[2];
    let c = DVec3::new(0.0, off[1] as f64 + r_out, off[2] as f64 + r_out);
    let active: Vec<bool> = (0..ne)
        .map(|e| {
            let (i, j, k) = (
                e % dims[0],
                (e / dims[0]) % dims[1],
                e / (dims[0] * dims[1]),
            );
            let r = ((j as f64 + 0.5 - c.y).powi(2) + (k as f64 + 0.5 - c.z).powi(2)).sqrt();
            i >= off[0] && i < off[0] + bb[0] && r <= r_out && r >= r_in
        })
        .collect();
    let x0 = off[0] as f64;
    let support = Support {
        name: "end".into(),
        region: Region::Box {
            min: DVec3::new(x0 - 0.5, -1.0, -1.0),
            max: DVec3::new(x0 + 0.5, dims[1] as f64 + 1.0, dims[2] as f64 + 1.0),
        },
        fix: [true; 3],
    };
    let x1 = x0 + len as f64;
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Box {
            min: DVec3::new(x1 - 0.5, -1.0, -1.0),
            max: DVec3::new(x1 + 0.5, dims[1] as f64 + 1.0, dims[2] as f64 + 1.0),
        },
        kind: LoadKind::Force(DVec3::new(0.0, 0.0, -1.0)),
    };
    Model::on_cells(
        grid,
        Material::default(),
        &[support],
        &[load],
        SolverOptions {
            method: Method::Multigrid,
            ..SolverOptions::default()
        },
        Some(&active),
    )
    .expect("tube model")
}

/// Cells per axis of the 10^8-cell box of [`big`] and [`big_model`].
const BIG_N: usize = 464;

/// Whether cell `[i, j, k]` of the big box is in the spherical shell (outer radius 200 voxels,
/// inner 190, centred in the box).
fn in_shell(c: [usize; 3]) -> bool {
    let p = c.map(|v| v as f64 + 0.5 - BIG_N as f64 / 2.0);
    let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    (190.0..=200.0).contains(&r)
}

/// The 10^8-cell box with a 5×10^6-cell shell, solved once on its active cells only.
fn big() {
    let n = BIG_N;
    let (t0, cells) = (std::time::Instant::now(), {
        let cells: Vec<[usize; 3]> = (0..n * n)
            .into_par_iter()
            .flat_map_iter(|row| {
                let (j, k) = (row % n, row / n);
                (0..n).filter_map(move |i| in_shell([i, j, k]).then_some([i, j, k]))
            })
            .collect();
        cells
    });
    let count = cells.len();
    let lat = Lattice::new(3, [n, n, n]);
    let level = ActiveLevel::new(lat, BrickSet::from_cells(3, cells)).expect("level");
    let fixed: Vec<bool> = (0..level.num_dofs())
        .map(|i| level.node_cells[i / 3][2] <= 40)
        .collect();
    let top: Vec<usize> = (0..level.num_nodes())
        .filter(|&m| level.node_cells[m][2] >= 424)
        .collect();
    let mut f = vec![0.0; level.num_dofs()];
    for &m in &top {
        f[3 * m + 2] = -1.0 / top.len() as f64;
    }
    let ke = feasible::fea::Element::new(&Material::default(), 3, 1.0).stiffness;
    let opts = SolverOptions::default();
    let mut sys = ActiveSystem::from_parts(level, &ke, fixed, &opts.multigrid).expect("system");
    let index_s = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    sys.set_compact_design(&vec![1.0; count]).expect("design");
    let setup_s = t1.elapsed().as_secs_f64();
    let (u, it, rel) = sys.solve_compact(&f, None, &opts).expect("solve");
    let solve_s = t1.elapsed().as_secs_f64();
    let compliance: f64 = f.iter().zip(&u).map(|(a, b)| a * b).sum();
    println!(
        "| 464³ = {} box cells, shell {} cells ({:.1}%) | index + levels {:.1} s | set-up {:.1} s | set-up + solve {:.1} s | {} CG it, residual {:.1e} | {} levels | hierarchy {:.0} MiB | peak RSS {:.0} MiB | compliance {:.6e} |",
        n * n * n,
        count,
        100.0 * count as f64 / (n * n * n) as f64,
        index_s,
        setup_s,
        solve_s,
        it,
        rel,
        sys.num_levels(),
        sys.hierarchy().bytes() as f64 / 1048576.0,
        common::peak_rss_mib(),
        compliance
    );
}

/// The same shell as [`big`] through the public path: a [`Model`] on the 10^8-cell box with the
/// shell as its active set (the supports and the load as regions), and one [`solve_cells`]
/// from scales on the shell's cells. Prints the model's build time and peak RSS, then the solve's (peak
/// RSS reset in between), and the compliance, which must be [`big`]'s.
fn big_model() {
    let n = BIG_N;
    let t0 = std::time::Instant::now();
    let active: Vec<bool> = (0..n * n * n)
        .into_par_iter()
        .map(|e| in_shell([e % n, (e / n) % n, e / (n * n)]))
        .collect();
    let count = active.iter().filter(|&&a| a).count();
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [n, n, n]).expect("grid");
    let support = Support {
        name: "base".into(),
        region: Region::Box {
            min: DVec3::splat(-1.0),
            max: DVec3::new(n as f64 + 1.0, n as f64 + 1.0, 40.0),
        },
        fix: [true; 3],
    };
    let load = Load {
        name: "top".into(),
        case: "default".into(),
        region: Region::Box {
            min: DVec3::new(-1.0, -1.0, 424.0),
            max: DVec3::splat(n as f64 + 1.0),
        },
        kind: LoadKind::Force(DVec3::new(0.0, 0.0, -1.0)),
    };
    let opts = SolverOptions {
        layout: Layout::Sparse,
        method: Method::Multigrid,
        ..SolverOptions::default()
    };
    let model = Model::on_cells(
        grid,
        Material::default(),
        &[support],
        &[load],
        opts,
        Some(&active),
    )
    .expect("model");
    drop(active);
    let model_s = t0.elapsed().as_secs_f64();
    let model_rss = common::peak_rss_mib();
    common::reset_peak_rss();
    let scale = vec![1.0; count];
    let t1 = std::time::Instant::now();
    let sol = solve_cells(&model, &scale, None, &opts).expect("solve");
    println!(
        "| Model on the 464³ box, shell {count} cells | model built {model_s:.1} s, peak RSS {model_rss:.0} MiB | solve {:.1} s (set-up {:.1} s) | {} CG it, residual {:.1e} | {} levels | solve's peak RSS {:.0} MiB (the design on the shell's cells) | compliance {:.6e} |",
        t1.elapsed().as_secs_f64(),
        sol.setup_seconds,
        sol.iterations(),
        sol.cases[0].relative_residual,
        sol.levels,
        common::peak_rss_mib(),
        sol.compliance()
    );
}

/// The node-gather formulation of `y = K x` with a shared scaled matrix (the sparse kernel
/// before the coloured element kernel): per node, per incident element, the element's values
/// gathered and the node's rows applied.
fn apply_gather(level: &ActiveLevel, ke: &[f64], scale: &[f64], x: &[f64], y: &mut [f64]) {
    y.par_chunks_mut(3 * 2048).enumerate().for_each(|(c, ys)| {
        let first = c * 2048;
        let mut xe = [0.0f64; 24];
        for (i, yn) in ys.chunks_exact_mut(3).enumerate() {
            let n = first + i;
            let mut acc = [[0.0f64; 4]; 3];
            for (l, &e) in level.incidence[n].iter().enumerate() {
                if e == u32::MAX {
                    continue;
                }
                let e = e as usize;
                for (mi, &node) in level.conn[e].iter().enumerate() {
                    for a in 0..3 {
                        xe[3 * mi + a] = scale[e] * x[3 * node as usize + a];
                    }
                }
                for (r, acc_r) in acc.iter_mut().enumerate() {
                    let k = 3 * l + r;
                    for (kc, xc) in ke[k * 24..(k + 1) * 24]
                        .chunks_exact(4)
                        .zip(xe.chunks_exact(4))
                    {
                        for q in 0..4 {
                            acc_r[q] += kc[q] * xc[q];
                        }
                    }
                }
            }
            for (y, a) in yn.iter_mut().zip(&acc) {
                *y = (a[0] + a[1]) + (a[2] + a[3]);
            }
        }
    });
}

/// Seconds per call of `f`: the least of 5 runs of `reps` calls.
fn per_call(reps: usize, mut f: impl FnMut()) -> f64 {
    (0..5)
        .map(|_| {
            let t = std::time::Instant::now();
            for _ in 0..reps {
                f();
            }
            t.elapsed().as_secs_f64() / reps as f64
        })
        .fold(f64::INFINITY, f64::min)
}

/// The kernel table (see the module docs).
fn kernels(s: usize) {
    use feasible::fea::active::kernel::{self, Isa, Matrices};
    let model = tube(1, s);
    let mask = model.active.clone().expect("tube mask");
    let lat = model.lattice;
    let level = ActiveLevel::new(lat, BrickSet::from_mask(3, lat.elems, &mask)).expect("level");
    let ke = model.element.stiffness.clone();
    let ne = level.num_elems();
    let scale: Vec<f64> = (0..ne).map(|e| 1.0 + (e % 7) as f64 * 0.1).collect();
    let x: Vec<f64> = (0..level.num_dofs())
        .map(|i| ((i * 7919) % 1000) as f64 * 1e-3)
        .collect();
    let mut y = vec![0.0; x.len()];
    let reps = (2_000_000 / ne).max(3);
    println!("| kernel | elements | ns per element per apply | vs node gather |");
    println!("|---|---|---|---|");
    let gather = per_call(reps, || apply_gather(&level, &ke, &scale, &x, &mut y));
    let mut reference = y.clone();
    apply_gather(&level, &ke, &scale, &x, &mut reference);
    println!(
        "| sparse node gather (previous) | {ne} | {:.1} | 1.00 |",
        1e9 * gather / ne as f64
    );
    let best = Isa::best();
    for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
        if (isa == Isa::Avx512 && best != Isa::Avx512)
            || (isa == Isa::Avx2 && best == Isa::Portable)
        {
            continue;
        }
        let m = Matrices::Shared {
            ke: &ke,
            scale: &scale,
        };
        let t = per_call(reps, || kernel::apply_with(isa, &level, m, &x, &mut y));
        let err = y
            .iter()
            .zip(&reference)
            .fold(0.0f64, |a, (p, q)| a.max((p - q).abs()));
        println!(
            "| sparse coloured elements, {isa:?} | {ne} | {:.1} | {:.2} (max diff {err:.1e}) |",
            1e9 * t / ne as f64,
            gather / t
        );
    }
    // The dense operator on a solid box of about as many cells.
    let side = (ne as f64).cbrt().round() as usize;
    let dims = [side, side, side];
    let dense = Lattice::new(3, dims);
    let nb = dense.num_elems();
    let scale_b: Vec<f64> = (0..nb).map(|e| 1.0 + (e % 7) as f64 * 0.1).collect();
    let xb: Vec<f64> = (0..dense.num_dofs())
        .map(|i| ((i * 7919) % 1000) as f64 * 1e-3)
        .collect();
    let mut yb = vec![0.0; xb.len()];
    let op = feasible::fea::operator::FineOperator {
        lat: dense,
        ke: &ke,
        scale: &scale_b,
        fixed: &[],
    };
    let t = per_call(reps, || op.apply_free(&xb, &mut yb));
    println!(
        "| dense structured, solid {side}³ box | {nb} | {:.1} | {:.2} |",
        1e9 * t / nb as f64,
        (gather / ne as f64) / (t / nb as f64)
    );
}

fn main() {
    let args = common::args();
    let s = args
        .iter()
        .position(|a| a == "--scale")
        .and_then(|i| args.get(i + 1)?.parse().ok())
        .unwrap_or(1);
    if args.iter().any(|a| a == "kernel") {
        kernels(s);
        if !args.iter().any(|a| a == "tube" || a == "big") {
            return;
        }
    }
    if args.iter().any(|a| a == "big-model") {
        big_model();
        return;
    }
    if args.iter().any(|a| a == "big") {
        big();
        if !args.iter().any(|a| a == "tube") {
            return;
        }
    }
    println!(
        "| box / tube bbox | box cells | tube cells | layout | solve s | CG it | levels | hierarchy MiB | peak RSS MiB |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for m in [1usize, 2, 4] {
        let model = tube(m, s);
        let cells = model
            .active
            .as_ref()
            .map_or(0, |a| a.iter().filter(|&&x| x).count());
        // The sparse layout takes the design on the model's cells (nothing of the box's size);
        // the dense one on the box.
        let cell_scale = vec![1.0; cells];
        for layout in [Layout::Sparse, Layout::Dense] {
            if layout == Layout::Dense && m == 4 && s > 1 {
                continue;
            }
            let box_scale = (layout == Layout::Dense).then(|| vec![1.0; model.lattice.num_elems()]);
            common::reset_peak_rss();
            let opts = SolverOptions {
                layout,
                ..model.options
            };
            // The least of three solves for the sparse layout (one for dense: 64× takes long).
            let runs = if layout == Layout::Sparse { 3 } else { 1 };
            let (sol, t) = (0..runs)
                .map(|_| {
                    common::timed(|| match &box_scale {
                        Some(scale) => solve_with(&model, scale, None, &opts).expect("solve"),
                        None => solve_cells(&model, &cell_scale, None, &opts).expect("solve"),
                    })
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("one run");
            let bytes = if layout == Layout::Sparse {
                let mut sys = ActiveSystem::new(&model, &opts.multigrid).expect("system");
                sys.set_compact_design(&sys.from_box_order(&cell_scale))
                    .expect("design");
                format!("{:.1}", sys.hierarchy().bytes() as f64 / 1048576.0)
            } else {
                "-".into()
            };
            println!(
                "| {}× | {} | {} | {:?} | {:.3} | {} | {} | {} | {:.0} |",
                m * m * m,
                model.lattice.num_elems(),
                cells,
                layout,
                t,
                sol.iterations(),
                sol.levels,
                bytes,
                common::peak_rss_mib()
            );
        }
    }
}

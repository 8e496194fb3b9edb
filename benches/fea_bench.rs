//! FEA benchmark: 3D cantilever solve time, CG iterations and peak memory; multigrid iteration growth;
//! the same problems through scikit-fem + scipy's sparse direct solver and through scikit-fem +
//! pyamg's smoothed-aggregation AMG-preconditioned CG; the 2D 300×100 MBB solve.
//!
//! `cargo bench --bench fea_bench -- [SECTION...] [--no-python] [--quick]` with sections
//! `cantilever`, `iterations`, `scipy`, `pyamg`, `mbb` (default: all). Each 3D size runs in a child
//! process so that its peak memory (VmHWM) is its own. Run on the target machine (2 cores).

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use feasible::fea::{
    Face, Load, LoadKind, Material, Method, Model, Region, SolverOptions, Support, solve,
};
use feasible::geom::GridSpec;
use glam::DVec3;

fn cantilever(dims: [usize; 3], tol: f64) -> Model {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).expect("grid");
    let planar = dims[2] == 1;
    let support = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("x-").expect("face")),
        fix: [true; 3],
    };
    let f = if planar {
        DVec3::new(0.0, -1.0, 0.0)
    } else {
        DVec3::new(0.0, 0.0, -1.0)
    };
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Face(Face::parse("x+").expect("face")),
        kind: LoadKind::Force(f),
    };
    let mut opts = SolverOptions {
        method: Method::Multigrid,
        tolerance: tol,
        ..SolverOptions::default()
    };
    // Overrides for experiments: FEA_SWEEPS, FEA_OMEGA, FEA_COARSE.
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    if let Some(v) = env("FEA_SWEEPS") {
        opts.multigrid.sweeps = v as usize;
    }
    if let Some(v) = env("FEA_OMEGA") {
        opts.multigrid.omega = v;
    }
    if let Some(v) = env("FEA_COARSE") {
        opts.multigrid.max_coarse_dofs = v as usize;
    }
    Model::new(grid, Material::default(), &[support], &[load], opts).expect("model")
}

/// 50% void: holes of diameter 0.8 p on a lattice of period p = height / 2 (cylinders along y in 3D).
fn holes(model: &Model) -> Vec<f64> {
    let g = &model.grid;
    let planar = g.is_planar();
    let height = if planar { g.dims[1] } else { g.dims[2] } as f64 * g.spacing;
    let p = height / 2.0;
    (0..model.lattice.num_elems())
        .map(|e| {
            let c = g.center_of(e) - g.origin;
            let (x, y) = if planar { (c.x, c.y) } else { (c.x, c.z) };
            let dx = x - p * ((x / p).floor() + 0.5);
            let dy = y - p * ((y / p).floor() + 0.5);
            if (dx * dx + dy * dy).sqrt() < 0.4 * p {
                model.material.void_scale
            } else {
                1.0
            }
        })
        .collect()
}

fn vm_hwm_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM"))
                .map(|l| l.to_string())
        })
        .and_then(|l| {
            l.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Child mode: solve one problem, print a JSON line.
fn child(args: &[String]) {
    let d: Vec<usize> = args[..3].iter().map(|a| a.parse().expect("dims")).collect();
    let design = args.get(3).map_or("solid", |s| s.as_str());
    let tol: f64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(1e-6);
    let t0 = Instant::now();
    let m = cantilever([d[0], d[1], d[2]], tol);
    let s = if design == "holes" {
        holes(&m)
    } else {
        m.element_scales(None).expect("scales")
    };
    let build = t0.elapsed().as_secs_f64();
    let sol = solve(&m, &s, None).expect("solve");
    println!(
        "{{\"dofs\": {}, \"model_seconds\": {build}, \"seconds\": {}, \"setup_seconds\": {}, \"iterations\": {}, \"levels\": {}, \"compliance\": {}, \"peak_mib\": {}}}",
        m.num_dofs(),
        sol.seconds,
        sol.setup_seconds,
        sol.iterations(),
        sol.levels,
        sol.compliance(),
        vm_hwm_mib()
    );
}

fn run_child(dims: [usize; 3], design: &str, tol: f64) -> serde_json::Value {
    let exe = std::env::current_exe().expect("exe");
    let out = Command::new(exe)
        .args([
            "--child",
            &dims[0].to_string(),
            &dims[1].to_string(),
            &dims[2].to_string(),
            design,
            &tol.to_string(),
        ])
        .output()
        .expect("child");
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or("{}")).unwrap_or_else(|_| {
        eprintln!("child failed: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::Value::Null
    })
}

/// scikit-fem on the cantilever `dims`: `solver` is `direct` (scipy's SuperLU) or `pyamg`
/// (smoothed-aggregation AMG as the CG preconditioner, to the same 1e-8 tolerance as ours).
fn skfem(dims: [usize; 3], timeout_s: u64, solver: &str) -> Option<serde_json::Value> {
    let planar = dims[2] == 1;
    let (dd, fixed_max, load_min, load_max, force) = if planar {
        (
            vec![dims[0], dims[1]],
            vec![0.0, dims[1] as f64],
            vec![dims[0] as f64, 0.0],
            vec![dims[0] as f64, dims[1] as f64],
            vec![0.0, -1.0],
        )
    } else {
        (
            dims.to_vec(),
            vec![0.0, dims[1] as f64, dims[2] as f64],
            vec![dims[0] as f64, 0.0, 0.0],
            vec![dims[0] as f64, dims[1] as f64, dims[2] as f64],
            vec![0.0, 0.0, -1.0],
        )
    };
    let zero = vec![0.0; dd.len()];
    let axes: Vec<usize> = (0..dd.len()).collect();
    let spec = serde_json::json!({
        "dims": dd, "h": 1.0, "E": 1.0, "nu": 0.3, "plane": "stress",
        "fixed": [{"box": [zero, fixed_max], "axes": axes}],
        "loads": [{"box": [load_min, load_max], "force": force}],
    });
    let dir = std::env::temp_dir().join(format!("fea_bench_{}", std::process::id()));
    std::fs::create_dir_all(&dir).ok()?;
    let path = dir.join("spec.json");
    std::fs::write(&path, spec.to_string()).ok()?;
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/skfem_elasticity.py");
    // Capped at 10 GiB of address space and `timeout_s` seconds, so a large direct solve fails
    // instead of starving the machine. OpenBLAS runs one thread: pyamg and SuperLU do their
    // sparse work on one core anyway, and OpenBLAS's spinning threads made pyamg's small dense
    // coarse solves up to 30x slower whenever the other core was busy.
    let out = Command::new("prlimit")
        .env("OPENBLAS_NUM_THREADS", "1")
        .arg("--as=10737418240")
        .arg("timeout")
        .arg(timeout_s.to_string())
        .arg("python3")
        .arg(script)
        .arg(&path)
        .arg("--solver")
        .arg(solver)
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!(
            "  scikit-fem {dims:?}: failed, out of memory (10 GiB cap) or timed out ({timeout_s} s): {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
        return None;
    }
    serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last()?).ok()
}

/// GNU Octave's top88 (benches/top88.m) on the half MBB beam `nelx`×`nely` for `iterations`
/// iterations: seconds per iteration as top88 itself times them (Octave's start excluded), and
/// the line it prints; or why it did not run.
fn top88_mbb_per_iteration(
    nelx: usize,
    nely: usize,
    iterations: usize,
) -> Result<(f64, String), String> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/benches");
    let script = format!("top88({nelx},{nely},0.5,3,1.5,1,'mbb',{iterations});");
    let out = Command::new("octave-cli")
        .args(["-q", "--no-init-file", "--path", dir, "--eval", &script])
        .output()
        .map_err(|e| format!("octave-cli not found ({e})"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find(|l| l.starts_with("top88"))
        .ok_or_else(|| {
            format!(
                "octave failed: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            )
        })?;
    // "top88 mbb 300x100: N iterations, compliance C, S s"
    let words: Vec<&str> = line.split_whitespace().collect();
    let n: f64 = words
        .get(3)
        .and_then(|w| w.parse().ok())
        .ok_or("no iteration count in top88's output")?;
    let secs: f64 = words
        .iter()
        .rev()
        .nth(1)
        .and_then(|w| w.parse().ok())
        .ok_or("no time in top88's output")?;
    Ok((secs / n.max(1.0), line.to_string()))
}

fn f(v: &serde_json::Value, k: &str) -> f64 {
    v.get(k).and_then(|x| x.as_f64()).unwrap_or(f64::NAN)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(|s| s.as_str()) == Some("--child") {
        child(&args[1..]);
        return;
    }
    let python = !args.iter().any(|a| a == "--no-python");
    let quick = args.iter().any(|a| a == "--quick");
    let sections: Vec<&str> = args
        .iter()
        .filter(|a| !a.starts_with("--"))
        .map(|s| s.as_str())
        .collect();
    let want = |s: &str| sections.is_empty() || sections.contains(&s);
    println!("threads: {}", rayon::current_num_threads());

    if want("kernel") {
        let m = cantilever([64, 32, 32], 1e-6);
        let s = m.element_scales(None).expect("scales");
        let op = feasible::fea::operator::FineOperator {
            lat: m.lattice,
            ke: &m.element.stiffness,
            scale: &s,
            fixed: &m.fixed,
        };
        let x: Vec<f64> = (0..m.num_dofs()).map(|i| (i % 7) as f64).collect();
        let mut y = vec![0.0; x.len()];
        op.apply(&x, &mut y);
        let t = Instant::now();
        for _ in 0..20 {
            op.apply(&x, &mut y);
        }
        let per = t.elapsed().as_secs_f64() / 20.0;
        println!(
            "fine apply 64×32×32: {:.4} s ({:.2} GFLOP/s)",
            per,
            2.0 * 576.0 * m.lattice.num_elems() as f64 / per / 1e9
        );
    }
    if want("cantilever") {
        println!(
            "\n## 3D cantilever (E=1, nu=0.3, clamped x-, unit load on x+), MG-PCG to 1e-6 relative residual"
        );
        println!(
            "| elements | dofs | levels | setup s | solve s (total) | CG iterations | peak MiB | compliance |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        let sizes: &[[usize; 3]] = if quick {
            &[[64, 32, 32]]
        } else {
            // Up to 10^7 and 3×10^7 elements (31M and 93M dofs): one at a time, each in its
            // own process.
            &[
                [64, 32, 32],
                [128, 64, 64],
                [192, 96, 96],
                [400, 160, 160],
                [640, 240, 200],
            ]
        };
        for &d in sizes {
            let r = run_child(d, "solid", 1e-6);
            println!(
                "| {}×{}×{} | {} | {} | {:.2} | {:.2} | {} | {:.0} | {:.6e} |",
                d[0],
                d[1],
                d[2],
                r["dofs"],
                r["levels"],
                f(&r, "setup_seconds"),
                f(&r, "seconds"),
                r["iterations"],
                f(&r, "peak_mib"),
                f(&r, "compliance")
            );
        }
    }
    if want("iterations") {
        println!("\n## Multigrid iteration growth, n³ elements as (2n)×n×(n/2), tolerance 1e-6");
        println!("| n³ | design | dofs | CG iterations | solve s |");
        println!("|---|---|---|---|---|");
        let ns: &[usize] = if quick { &[32, 64] } else { &[32, 64, 128] };
        for design in ["solid", "holes"] {
            let mut counts = Vec::new();
            for &n in ns {
                let r = run_child([2 * n, n, n / 2], design, 1e-6);
                counts.push(r["iterations"].as_u64().unwrap_or(0));
                println!(
                    "| {n}³ | {design} | {} | {} | {:.2} |",
                    r["dofs"],
                    r["iterations"],
                    f(&r, "seconds")
                );
            }
            let growth = *counts.last().unwrap_or(&0) as f64 / counts[0].max(1) as f64 - 1.0;
            println!(
                "| | {design}: growth smallest→largest | | {:+.0}% | |",
                100.0 * growth
            );
        }
    }
    for (section, solver, title) in [
        ("scipy", "direct", "scipy spsolve (SuperLU)"),
        (
            "pyamg",
            "pyamg",
            "pyamg smoothed aggregation as the CG preconditioner (1e-8)",
        ),
    ] {
        if !(want(section) && python) {
            continue;
        }
        println!("\n## Same 3D cantilever: ours (MG-PCG, 1e-8) vs scikit-fem + {title}");
        println!(
            "| elements | dofs | ours s | {section} solve s | assemble s | solve ratio | compliance rel. diff | iterations |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        let sizes: &[[usize; 3]] = if quick {
            &[[32, 16, 16]]
        } else {
            &[[32, 16, 16], [48, 24, 24], [64, 32, 32]]
        };
        for &d in sizes {
            let r = run_child(d, "solid", 1e-8);
            match skfem(d, 900, solver) {
                Some(s) => println!(
                    "| {}×{}×{} | {} | {:.2} | {:.2} | {:.2} | {:.1}× | {:.1e} | {} |",
                    d[0],
                    d[1],
                    d[2],
                    r["dofs"],
                    f(&r, "seconds"),
                    f(&s, "solve_seconds"),
                    f(&s, "assemble_seconds"),
                    f(&s, "solve_seconds") / f(&r, "seconds"),
                    ((f(&r, "compliance") - f(&s, "compliance")) / f(&s, "compliance")).abs(),
                    s.get("iterations")
                        .map_or("—".to_string(), |i| i.to_string())
                ),
                None => println!(
                    "| {}×{}×{} | {} | {:.2} | (failed) | | | | |",
                    d[0],
                    d[1],
                    d[2],
                    r["dofs"],
                    f(&r, "seconds")
                ),
            }
        }
    }
    if want("mbb") {
        println!("\n## 2D 300×100 (top88's grid, 61k dofs): one solve");
        match top88_mbb_per_iteration(300, 100, 5) {
            Ok((per, line)) => println!(
                "- top88 under Octave, same run: {per:.3} s per iteration (assembly, direct solve, filter, OC update; `{line}`)"
            ),
            Err(e) => println!("- top88 skipped: {e}"),
        }
        let grid = GridSpec::new(DVec3::ZERO, 1.0, [300, 100, 1]).expect("grid");
        let sup = [
            Support {
                name: "sym".into(),
                region: Region::Face(Face::parse("x-").expect("f")),
                fix: [true, false, false],
            },
            Support {
                name: "roller".into(),
                region: Region::Point(DVec3::new(300.0, 0.0, 0.0)),
                fix: [false, true, false],
            },
        ];
        let load = Load {
            name: "F".into(),
            case: "default".into(),
            region: Region::Point(DVec3::new(0.0, 100.0, 0.0)),
            kind: LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
        };
        for method in [Method::Multigrid, Method::Direct] {
            let opts = SolverOptions {
                method,
                tolerance: 1e-8,
                ..SolverOptions::default()
            };
            let m = Model::new(
                grid,
                Material::default(),
                &sup,
                std::slice::from_ref(&load),
                opts,
            )
            .expect("model");
            let s = m.element_scales(None).expect("scales");
            let first = solve(&m, &s, None).expect("solve");
            let reps = 5;
            let t = Instant::now();
            let mut sol = first.clone();
            for _ in 0..reps {
                sol = solve(&m, &s, None).expect("solve");
            }
            let per = t.elapsed().as_secs_f64() / reps as f64;
            let warm_t = Instant::now();
            let warm = solve(&m, &s, Some(&first)).expect("solve");
            println!(
                "- {method:?}: {per:.4} s per solve (first {:.4} s), {} iterations, compliance {:.10}; warm start: {:.4} s, {} iterations",
                first.seconds,
                sol.iterations(),
                sol.compliance(),
                warm_t.elapsed().as_secs_f64(),
                warm.iterations()
            );
        }
        if python && let Some(s) = skfem([300, 100, 1], 300, "direct") {
            println!(
                "- scikit-fem + scipy spsolve on the cantilever of the same grid (clamped left edge, load on the right edge; a timing reference, not this problem): assemble {:.3} s, solve {:.3} s, compliance {:.10}",
                f(&s, "assemble_seconds"),
                f(&s, "solve_seconds"),
                f(&s, "compliance")
            );
        }
    }
}

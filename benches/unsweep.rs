//! Unsweep bench, side by side with manifold3d's intersection of N moved copies (one run):
//! `cargo bench --bench unsweep [-- quick] [latch | oblique | screw [advance=A] | keyframes |
//! rocker | levels]
//! [subbox] [vinf=V]`
//! (`subbox`: also the inner mode with boundary cells by sub-box tests where distance balls
//! would decide them, same run). `-- levels [polar] [bracket]`: the rocker arm's (or the oblique
//! bracket's) certified volume and time by sub-cell depth (`polar`: level 0 only), then by the
//! polar unsweep's bands × slabs per cell edge (`standard`: only `Certifier::standard`, what
//! `mode = "inner"` runs; `splits=18x18,18x12`: those bands × slabs instead of the default
//! list). Needs the Python packages of tests/reference.
//! `-- latch05 [center] [inner]` (both by default): the latch at voxel 0.05 (96M cells) alone,
//! without manifold3d: cells per second, peak RSS of each mode and the per-cell arrays held.
//! `vinf=V`: V∞ = V as given (an earlier run's), manifold3d not run (repeated timings).
//! `repeat=N`: first N alternating runs of center and inner mode per case, with the best time
//! of each and their ratio (on a loaded machine the single runs of the table vary by ±20%).
//!
//! For each case: our center and inner results (time, volume, error against manifold3d's
//! extrapolated limit), manifold3d's N-copy results (time, volume), and for every result the
//! number of interior samples whose trajectory leaves the envelope (exact arc test).

mod common;

use std::process::Command;
use std::time::Instant;

use feasible::geom::motion::Motion;
use feasible::geom::trajectory::has_exact_test;
use feasible::geom::{GridSpec, MeshSolid, PmcMethod, Solid, TriMesh, load_mesh};
use feasible::prune::{ContainmentUnderMotion, Domain, Mode, PointwiseConstraint, TrajectoryTest};
use glam::DVec3;

/// manifold3d's intersection of N moved copies for the turn (axis, pivot, from, to, advance)
/// (radians; the advance along the axis, a screw's) at each N of `ns`, in `dir`.
fn manifold3d(
    envelope: &str,
    (axis, pivot, from, to, advance): (DVec3, DVec3, f64, f64, f64),
    ns: &[usize],
    dir: &str,
) -> serde_json::Value {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/reference/unsweep_reference.py"
    );
    let mut cmd = Command::new("python3");
    cmd.arg(script).arg("--envelope").arg(envelope);
    cmd.arg("--axis")
        .args([axis.x, axis.y, axis.z].map(|v| v.to_string()));
    cmd.arg("--pivot")
        .args([pivot.x, pivot.y, pivot.z].map(|v| v.to_string()));
    let t = axis.normalize() * advance;
    cmd.arg("--translate")
        .args([t.x, t.y, t.z].map(|v| v.to_string()));
    cmd.args([
        "--from-deg",
        &from.to_degrees().to_string(),
        "--to-deg",
        &to.to_degrees().to_string(),
        "--out-dir",
        dir,
        "--n",
    ]);
    cmd.args(ns.iter().map(|n| n.to_string()));
    let out = cmd.output().expect("python3");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|_| {
        panic!(
            "unsweep_reference.py failed: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// Interior samples of a solid (cell centres of a lattice) whose exact trajectory leaves E.
fn exits(
    solid: &dyn Solid,
    b: (DVec3, DVec3),
    n: usize,
    c: &ContainmentUnderMotion,
) -> (usize, usize) {
    let h = (b.1 - b.0).max_element() / n as f64;
    let spec = GridSpec::covering(b.0, b.1, h).unwrap();
    let pts: Vec<DVec3> = (0..spec.len()).map(|i| spec.center_of(i)).collect();
    let inside = solid.classify(&pts);
    let inner: Vec<DVec3> = pts
        .into_iter()
        .zip(inside)
        .filter(|(_, k)| *k)
        .map(|(p, _)| p)
        .collect();
    use rayon::prelude::*;
    let bad = inner.par_iter().filter(|&&p| !c.admits(p, 0.0)).count();
    (bad, inner.len())
}

fn case(name: &str, env_path: &str, env: &TriMesh, motion: Motion, voxel: f64, ns: &[usize]) {
    // manifold3d's reference needs one turn (a rotation or a screw); other motions (keyframes)
    // are compared with the centre-mode volume of the same run instead.
    let turn = motion.turn();
    println!(
        "\n## {name}: {} triangles, voxel {voxel}",
        env.triangles.len()
    );
    let c = ContainmentUnderMotion::new(name, env, motion.clone(), TrajectoryTest::Exact).unwrap();
    let b = c.envelope().bounds();
    let domain = Domain::Box {
        min: b.min,
        max: b.max,
    };
    let spec = domain.grid(voxel).unwrap();
    // `vinf=V`: V∞ given (from an earlier run), manifold3d not run (A/B timings).
    let given = std::env::args().find_map(|a| a.strip_prefix("vinf=")?.parse::<f64>().ok());
    let m = match (given, turn) {
        (Some(v), _) => serde_json::json!({ "v_inf": v, "results": [] }),
        (None, Some(turn)) => manifold3d(env_path, turn, ns, &tempfile_dir()),
        (None, None) => serde_json::json!({ "results": [] }),
    };
    let mut v_inf = m["v_inf"].as_f64().unwrap_or(f64::NAN);
    if v_inf.is_nan() {
        println!("no manifold3d reference for this motion: percentages against our center volume");
    } else {
        let whence = if given.is_some() {
            "given"
        } else {
            "manifold3d extrapolated limit"
        };
        println!("{whence} V∞ = {v_inf:.7}");
    }
    // `repeat=N`: N alternating runs of the two modes (centre, inner, centre, …) first, and
    // the best time of each: the ratio a loaded machine's noise leaves least room in.
    if let Some(n) = std::env::args().find_map(|a| a.strip_prefix("repeat=")?.parse::<usize>().ok())
    {
        let mut runs = [Vec::new(), Vec::new()];
        let mut cpus = [Vec::new(), Vec::new()];
        for _ in 0..n {
            for (i, mode) in [Mode::Center, Mode::Inner].into_iter().enumerate() {
                let t = Instant::now();
                let cpu = common::cpu_seconds();
                let cells = domain.cells(spec, Mode::Center);
                let got = c.classify_volumes(&spec, mode, &cells.cells).unwrap();
                std::hint::black_box(&got);
                runs[i].push(t.elapsed().as_secs_f64());
                cpus[i].push(common::cpu_seconds() - cpu);
            }
        }
        let best = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!(
            "{n} alternating runs: center {} s, inner {} s; best center {:.2} s, best inner {:.2} s ({:.2}× center); best CPU seconds center {:.2}, inner {:.2} ({:.2}×)",
            list(&runs[0]),
            list(&runs[1]),
            best(&runs[0]),
            best(&runs[1]),
            best(&runs[1]) / best(&runs[0]),
            best(&cpus[0]),
            best(&cpus[1]),
            best(&cpus[1]) / best(&cpus[0]),
        );
    }
    println!("| method | seconds | volume | error vs V∞ | exits / interior samples |");
    println!("|---|---|---|---|---|");
    let mut center_s = f64::NAN;
    let mut center_cells: Vec<bool> = Vec::new();
    let mut cpu_s = [0.0; 2];
    for mode in [Mode::Center, Mode::Inner] {
        let t = Instant::now();
        let cpu = common::cpu_seconds();
        let cells = domain.cells(spec, Mode::Center);
        let got = c.classify_volumes(&spec, mode, &cells.cells).unwrap();
        let s = t.elapsed().as_secs_f64();
        cpu_s[usize::from(mode == Mode::Inner)] = common::cpu_seconds() - cpu;
        if mode == Mode::Center {
            center_cells = got.cells.clone();
        } else if std::env::args().any(|a| a == "bound") {
            // `bound`: the best any whole-cell certificate could keep, as an upper bound: the
            // kept cells plus the centre cells not kept whose 27 lattice points (corners, edge
            // and face midpoints, centre; 1e-6 of a cell inside) all pass the exact test.
            use rayon::prelude::*;
            let d = (0.5 - 1e-6) * spec.spacing;
            let passing = (0..spec.len())
                .into_par_iter()
                .filter(|&i| center_cells[i] && !got.cells[i])
                .filter(|&i| {
                    let c0 = spec.center_of(i);
                    (0..27).all(|k| {
                        let t = |j: usize| (((k / 3usize.pow(j as u32)) % 3) as f64 - 1.0) * d;
                        c.admits(c0 + DVec3::new(t(0), t(1), t(2)), 0.0)
                    })
                })
                .count();
            let kept = got.cells.iter().filter(|&&k| k).count();
            let bound = (kept + passing) as f64 * spec.cell_volume();
            println!(
                "whole cells: {kept} kept; {passing} more pass all 27 lattice points: no whole-cell set can keep more than {bound:.4} ({:+.3}% of V∞)",
                100.0 * (bound - v_inf) / v_inf
            );
        }
        let occ = feasible::geom::Occupancy {
            spec,
            cells: got.cells,
        };
        let v = occ.volume();
        if v_inf.is_nan() {
            v_inf = v; // the center volume: the reference where manifold3d has none
        }
        // Exits of our cells: every cell centre (center) or corner (inner) along the exact test.
        // Corners are taken 1e-6 of a cell inside the cell: a corner on a flat face of the
        // envelope (inner keeps the cells lying on the latch's top and bottom faces) is on ∂E,
        // where a point test may answer either side.
        let pts = feasible::prune::check::sample_cells(&occ, 1, |_| true);
        let pts: Vec<DVec3> = if mode == Mode::Inner {
            let d = (0.5 - 1e-6) * spec.spacing;
            pts.iter()
                .flat_map(|&c| {
                    (0..8).map(move |k| {
                        let s = |b: usize| if k & b == 0 { -d } else { d };
                        c + DVec3::new(s(1), s(2), s(4))
                    })
                })
                .collect()
        } else {
            pts
        };
        // A screw's test is certified sphere tracing (slower): every k-th point, 200k at most.
        let pts: Vec<DVec3> = if has_exact_test(&motion) {
            pts
        } else {
            let k = pts.len().div_ceil(200_000).max(1);
            pts.into_iter().step_by(k).collect()
        };
        use rayon::prelude::*;
        let bad = pts.par_iter().filter(|&&p| !c.admits(p, 0.0)).count();
        let pct = |x: f64| 100.0 * (x - v_inf) / v_inf;
        let label = match mode {
            Mode::Center => {
                center_s = s;
                format!(
                    "ours center ({} cells, {:.2} M cells/s)",
                    spec.len(),
                    spec.len() as f64 / s / 1e6
                )
            }
            Mode::Inner => format!(
                "ours inner, whole cells kept ({:.2}× center time)",
                s / center_s
            ),
        };
        println!(
            "| {label} | {s:.2} | {v:.7} | {:+.3}% | {bad} / {} |",
            pct(v),
            pts.len()
        );
        if let (Some(cert), Some(und), Some(r)) = (
            got.certified_volume,
            got.undecided_volume,
            got.refinement.filter(|r| r.polar_split > 0),
        ) {
            println!(
                "| ours inner, certified by polar sectors, {} bands and slabs per cell edge (same run) | — | {cert:.7} | {:+.3}% (undecided {und:.4}; V∞ ≤ {:.4}) | — |",
                r.polar_split,
                pct(cert),
                cert + und
            );
            println!(
                "polar unsweep ({}): cells to 1/{} of their edge, {} to 1/{} by the adaptive passes; {} box tests in the first pass, budget {}, spent {}",
                c.test_used(Mode::Inner, &spec)
                    .map(|t| t.0)
                    .unwrap_or_default(),
                1 << r.base_levels,
                r.cells_refined,
                1 << r.depth_reached,
                r.first_pass_tests,
                r.budget_tests,
                r.spent_tests
            );
        } else if let (Some(cert), Some(und)) = (got.certified_volume, got.undecided_volume) {
            let r = got.refinement.unwrap_or_default();
            println!(
                "| ours inner, certified down to 1/{} cells, {} cells to 1/{} (same run) | — | {cert:.7} | {:+.3}% (undecided {und:.4}; V∞ ≤ {:.4}) | — |",
                1 << r.base_levels,
                r.cells_refined,
                1 << r.depth_reached,
                pct(cert),
                cert + und
            );
            println!(
                "refinement ({}): {} tests in the first pass (sub-box tests, or lattice samples for the balls), budget {}, spent {}",
                c.test_used(Mode::Inner, &spec)
                    .map(|t| t.0)
                    .unwrap_or_default(),
                r.first_pass_tests,
                r.budget_tests,
                r.spent_tests
            );
        }
    }
    // CPU time (all threads): steadier than the wall time on a loaded machine.
    println!(
        "CPU seconds: center {:.2}, inner {:.2} ({:.2}× center)",
        cpu_s[0],
        cpu_s[1],
        cpu_s[1] / cpu_s[0]
    );
    if std::env::args().any(|a| a == "subbox") {
        // `-- subbox`: the boundary cells by sub-box tests (the method before the distance
        // balls), same run.
        let cells = domain.cells(spec, Mode::Center);
        let t = Instant::now();
        let got = feasible::prune::certify::Certifier::new(
            c.envelope(),
            &motion,
            feasible::prune::certify::SUBCELL_LEVELS,
        )
        .with_budget(feasible::prune::certify::REFINE_BUDGET)
        .with_sub_boxes()
        .classify(&spec, &cells.cells);
        let s = t.elapsed().as_secs_f64();
        let pct = |x: f64| 100.0 * (x - v_inf) / v_inf;
        let whole = got.cells.iter().filter(|&&k| k).count() as f64 * spec.cell_volume();
        println!(
            "| ours inner by sub-box tests ({:.2}× center time), whole cells kept | {s:.2} | {whole:.7} | {:+.3}% | — |",
            s / center_s,
            pct(whole)
        );
        println!(
            "| ours inner by sub-box tests, certified, {} cells to 1/{} | — | {:.7} | {:+.3}% (undecided {:.4}) | — |",
            got.refinement.cells_refined,
            1 << got.refinement.depth_reached,
            got.certified_volume,
            pct(got.certified_volume),
            got.undecided_volume
        );
    }
    // The interior samples of manifold3d's solids (fewer for a screw's sphere tracing).
    let lattice = if has_exact_test(&motion) { 128 } else { 48 };
    for r in m["results"].as_array().into_iter().flatten() {
        let n = r["n"].as_u64().unwrap_or(0);
        let v = r["volume"].as_f64().unwrap_or(f64::NAN);
        let secs = r["boolean_s"].as_f64().unwrap_or(f64::NAN);
        let (bad, total) = match r["obj"].as_str().map(load_mesh) {
            Some(Ok(mesh)) => match MeshSolid::new(&mesh, PmcMethod::Auto) {
                Ok(s) => exits(&s, (b.min, b.max), lattice, &c),
                Err(_) => (0, 0),
            },
            _ => (0, 0),
        };
        println!(
            "| manifold3d N={n} | {secs:.2} | {v:.7} | {:+.3}% | {bad} / {total} |",
            100.0 * (v - v_inf) / v_inf
        );
    }
}

fn tempfile_dir() -> String {
    let d = std::env::temp_dir().join(format!("feasible-unsweep-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.to_string_lossy().into_owned()
}

/// The latch at voxel 0.05 (96M cells), `modes` only: time, cells per second, volume, peak RSS
/// and the per-cell arrays, and the exits of a strided sample of the kept cells' centres
/// (center) or corners (inner, 1e-6 of a cell inside) along the exact arc test.
fn latch05(modes: &[Mode]) {
    let env = load_mesh(concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.obj")).unwrap();
    let swing = Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0).unwrap();
    let c = ContainmentUnderMotion::new("latch", &env, swing, TrajectoryTest::Exact).unwrap();
    let b = c.envelope().bounds();
    let domain = Domain::Box {
        min: b.min,
        max: b.max,
    };
    let spec = domain.grid(0.05).unwrap();
    let n = spec.len();
    let mib = |bytes: usize| bytes as f64 / (1024.0 * 1024.0);
    println!(
        "\n## latch, voxel 0.05: {n} cells {:?}, {} threads; V∞ = 1842.5275 (manifold3d's extrapolated limit, stored from the voxel-0.1 run)",
        spec.dims,
        rayon::current_num_threads()
    );
    println!(
        "| mode | seconds (CPU) | M cells/s (per CPU s) | volume | error vs V∞ | peak RSS (MiB) | RSS before (MiB) | exits / sampled points |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for &mode in modes {
        common::reset_peak_rss();
        let before = common::rss_mib();
        let cpu = common::cpu_seconds();
        let t = Instant::now();
        let cells = domain.cells(spec, Mode::Center);
        let got = c.classify_volumes(&spec, mode, &cells.cells).unwrap();
        let s = t.elapsed().as_secs_f64();
        let cpu = common::cpu_seconds() - cpu;
        let peak = common::peak_rss_mib();
        drop(cells);
        let occ = feasible::geom::Occupancy {
            spec,
            cells: got.cells,
        };
        let v = occ.volume();
        // Every 97th kept cell, its centre or corners, without collecting them.
        use rayon::prelude::*;
        let d = (0.5 - 1e-6) * spec.spacing;
        let corners = if mode == Mode::Inner { 8 } else { 1 };
        let (bad, pts) = (0..n)
            .into_par_iter()
            .filter(|&i| occ.cells[i] && i % 97 == 0)
            .map(|i| {
                let x = spec.center_of(i);
                let bad = (0..corners)
                    .filter(|&k| {
                        let p = if corners == 1 {
                            x
                        } else {
                            let s = |b: usize| if k & b == 0 { -d } else { d };
                            x + DVec3::new(s(1), s(2), s(4))
                        };
                        !c.admits(p, 0.0)
                    })
                    .count();
                (bad, corners)
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        let label = match mode {
            Mode::Center => "center".to_string(),
            Mode::Inner => format!(
                "inner (certified down to 1/{} cells: {:.4})",
                1 << feasible::prune::certify::SUBCELL_LEVELS,
                got.certified_volume.unwrap_or(f64::NAN)
            ),
        };
        println!(
            "| {label} | {s:.2} ({cpu:.1}) | {:.2} ({:.2}) | {v:.4} | {:+.3}% | {peak:.0} | {before:.0} | {bad} / {pts} |",
            n as f64 / s / 1e6,
            n as f64 / cpu / 1e6,
            100.0 * (v - 1842.5275) / 1842.5275,
        );
    }
    println!(
        "per-cell arrays: the domain's cells and the classification, Vec<bool> of {:.0} MiB each (1 byte a cell; as bits {:.0} MiB each)",
        mib(n),
        mib(n.div_ceil(8))
    );
}

/// The rocker arm's certified volume and time against the number of sub-cell levels, beside
/// center mode in the same run: what each level of refinement buys.
fn levels(quick: bool) {
    let bracket = std::env::args().any(|a| a == "bracket");
    let path = if bracket {
        concat!(env!("CARGO_MANIFEST_DIR"), "/data/bracket.obj")
    } else {
        concat!(env!("CARGO_MANIFEST_DIR"), "/data/meshes/rocker-arm.obj")
    };
    let Ok(rocker) = load_mesh(path) else {
        println!("rocker-arm mesh missing");
        return;
    };
    let b = rocker.bounds();
    let pivot = DVec3::new(
        b.min.x,
        0.5 * (b.min.y + b.max.y),
        0.5 * (b.min.z + b.max.z),
    );
    let motion = if bracket {
        let axis = DVec3::new(0.35, -0.45, 0.82);
        Motion::rotation_deg(axis, 0.5 * (b.min + b.max), 0.0, 25.0).unwrap()
    } else {
        Motion::rotation_deg(DVec3::Z, pivot, 0.0, 30.0).unwrap()
    };
    // The rocker arm at 256 voxels along its longest side (128 with `quick`); the bracket
    // (`-- levels bracket`) at voxel 0.25 (0.5 with `quick`), as in `-- oblique`.
    let n = match (bracket, quick) {
        (true, false) => b.size().max_element() / 0.25,
        (true, true) => b.size().max_element() / 0.5,
        (false, true) => 128.0,
        (false, false) => 256.0,
    };
    let c = ContainmentUnderMotion::new("rocker", &rocker, motion.clone(), TrajectoryTest::Exact)
        .unwrap();
    let domain = Domain::Box {
        min: b.min,
        max: b.max,
    };
    let spec = domain.grid(b.size().max_element() / n).unwrap();
    let mask = domain.cells(spec, Mode::Center).cells;
    // V∞ from manifold3d's extrapolation (`cargo bench --bench unsweep`, stored).
    let v_inf = if bracket { 4963.7443234 } else { 0.0169261 };
    let t = Instant::now();
    let cpu = common::cpu_seconds();
    let centre = c.classify_volumes(&spec, Mode::Center, &mask).unwrap();
    let tc = t.elapsed().as_secs_f64();
    let cpu_c = common::cpu_seconds() - cpu;
    let vc = centre.cells.iter().filter(|&&k| k).count() as f64 * spec.cell_volume();
    println!(
        "\n## {}, {} cells: certified volume by sub-cell levels",
        if bracket {
            "bracket (oblique)"
        } else {
            "rocker-arm"
        },
        spec.len()
    );
    println!("V∞ = {v_inf} (manifold3d's extrapolation, stored from the full bench)");
    println!("| levels | seconds | × center | certified | vs V∞ | undecided |");
    println!("|---|---|---|---|---|---|");
    println!(
        "| center | {tc:.2} | 1 | {vc:.7} | {:+.2}% | — |",
        100.0 * (vc - v_inf) / v_inf
    );
    // `-- levels standard`: the standard certifier only (what `mode = "inner"` runs), its
    // certified, outside and kept whole cells' volumes.
    if std::env::args().any(|a| a == "standard") {
        let t = Instant::now();
        let cpu = common::cpu_seconds();
        let got = feasible::prune::certify::Certifier::standard(c.envelope(), &motion)
            .classify(&spec, &mask);
        let s = t.elapsed().as_secs_f64();
        let cpu = common::cpu_seconds() - cpu;
        let whole = got.cells.iter().filter(|&&k| k).count() as f64 * spec.cell_volume();
        println!(
            "| standard ({}) | {s:.2} | {:.2} | {:.7} | {:+.3}% | {:.7} (outside {:.7}); whole cells kept {:+.3}% |",
            got.test,
            s / tc,
            got.certified_volume,
            100.0 * (got.certified_volume - v_inf) / v_inf,
            got.undecided_volume,
            got.outside_volume,
            100.0 * (whole - v_inf) / v_inf,
        );
        // CPU time (all threads): steadier than the wall time on a loaded machine.
        println!(
            "CPU seconds: center {cpu_c:.2}, standard {cpu:.2} ({:.2}× center)",
            cpu / cpu_c
        );
        return;
    }
    // `-- levels polar`: the polar rows only.
    let sub_levels = if std::env::args().any(|a| a == "polar") {
        0..=0
    } else {
        0..=feasible::prune::certify::SUBCELL_LEVELS
    };
    for levels in sub_levels {
        let t = Instant::now();
        let got = feasible::prune::certify::Certifier::new(c.envelope(), &motion, levels)
            .classify(&spec, &mask);
        let s = t.elapsed().as_secs_f64();
        println!(
            "| {levels} | {s:.2} | {:.1} | {:.7} | {:+.2}% | {:.7} |",
            s / tc,
            got.certified_volume,
            100.0 * (got.certified_volume - v_inf) / v_inf,
            got.undecided_volume
        );
    }
    // The polar unsweep by bands and slabs per cell edge (octree to the cells, then the region).
    println!(
        "| polar bands × slabs per cell edge | seconds | × center | certified | vs V∞ | undecided / whole cells kept |"
    );
    println!("|---|---|---|---|---|---|");
    // `splits=R1xW1,R2xW2,…`: those bands × slabs per cell edge instead.
    let splits: Vec<(u32, u32)> = std::env::args()
        .find_map(|a| {
            a.strip_prefix("splits=").map(|l| {
                l.split(',')
                    .filter_map(|p| {
                        let (r, w) = p.split_once('x')?;
                        Some((r.parse().ok()?, w.parse().ok()?))
                    })
                    .collect()
            })
        })
        .unwrap_or_else(|| vec![(2, 2), (4, 4), (8, 8), (16, 16), (24, 24), (32, 32)]);
    for (split, split_w) in splits {
        let t = Instant::now();
        let got = feasible::prune::certify::Certifier::new(c.envelope(), &motion, 0)
            .with_polar_splits(split, split_w)
            .classify(&spec, &mask);
        let s = t.elapsed().as_secs_f64();
        let whole = got.cells.iter().filter(|&&k| k).count() as f64 * spec.cell_volume();
        println!(
            "| {split} × {split_w} | {s:.2} | {:.1} | {:.7} | {:+.2}% | {:.7} / {:+.2}% ({} box tests) |",
            s / tc,
            got.certified_volume,
            100.0 * (got.certified_volume - v_inf) / v_inf,
            got.undecided_volume,
            100.0 * (whole - v_inf) / v_inf,
            got.refinement.first_pass_tests
        );
    }
}

/// The oblique rotation: data/bracket.obj (a CAD-like bracket with bosses, holes and a slot,
/// tests/reference/make_bracket.py) swung 25° about an axis in no grid plane through its
/// centre, at voxel 0.25 (0.5 with `quick`).
fn oblique(quick: bool) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/bracket.obj");
    let bracket = load_mesh(path).unwrap();
    let b = bracket.bounds();
    let axis = DVec3::new(0.35, -0.45, 0.82);
    let m = Motion::rotation_deg(axis, 0.5 * (b.min + b.max), 0.0, 25.0).unwrap();
    case(
        "bracket, 25° about an oblique axis",
        path,
        &bracket,
        m,
        if quick { 0.5 } else { 0.25 },
        &[22, 43, 85, 169],
    );
}

/// A screw: data/bracket.obj turned 25° about the oblique axis through its centre while it
/// advances 0.5 (two cells; `advance=A` sets it) along it, at voxel 0.25 (0.5 with `quick`).
fn screw(quick: bool) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/bracket.obj");
    let bracket = load_mesh(path).unwrap();
    let b = bracket.bounds();
    let axis = DVec3::new(0.35, -0.45, 0.82);
    let advance = std::env::args()
        .find_map(|a| a.strip_prefix("advance=")?.parse::<f64>().ok())
        .unwrap_or(0.5);
    let m = Motion::screw_deg(axis, 0.5 * (b.min + b.max), 0.0, 25.0, advance).unwrap();
    case(
        &format!("bracket, screw: 25° about an oblique axis, advancing {advance} along it"),
        path,
        &bracket,
        m,
        if quick { 0.5 } else { 0.25 },
        &[22, 43, 85, 169],
    );
}

/// Keyframes with shifts: data/bracket.obj (its centre moved to the origin) turned about the
/// oblique axis through its centre,
/// 15° while it advances 0.5 along the axis, then 10° more while it comes back 0.3 (two keyframe
/// segments, each a screw in the axis' frame; the polar unsweep cuts them into 4 pieces), at
/// voxel 0.25 (0.5 with `quick`). No manifold3d reference: compared with our center volume.
fn keyframes(quick: bool) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/bracket.obj");
    // The bracket with its centre at the origin: a keyframe segment interpolates rotation and
    // translation apart, so it turns about a fixed line only if that line passes the origin.
    let b = load_mesh(path).unwrap().bounds();
    let bracket = load_mesh(path)
        .unwrap()
        .transformed(&glam::DAffine3::from_translation(-0.5 * (b.min + b.max)));
    let axis = DVec3::new(0.35, -0.45, 0.82).normalize();
    let key = |deg: f64, shift: f64| {
        glam::DAffine3::from_rotation_translation(
            glam::DQuat::from_axis_angle(axis, deg.to_radians()),
            axis * shift,
        )
    };
    let m = Motion::keyframes(vec![key(0.0, 0.0), key(15.0, 0.5), key(25.0, 0.2)]).unwrap();
    case(
        "bracket, keyframes: 15° about an oblique axis advancing 0.5, then 10° more coming back 0.3",
        path,
        &bracket,
        m,
        if quick { 0.5 } else { 0.25 },
        &[],
    );
}

fn main() {
    if std::env::args().any(|a| a == "latch05") {
        let mut modes: Vec<Mode> = Vec::new();
        if std::env::args().any(|a| a == "center") {
            modes.push(Mode::Center);
        }
        if std::env::args().any(|a| a == "inner") {
            modes.push(Mode::Inner);
        }
        if modes.is_empty() {
            modes = vec![Mode::Center, Mode::Inner];
        }
        latch05(&modes);
        return;
    }
    let quick = std::env::args().any(|a| a == "quick");
    if std::env::args().any(|a| a == "oblique") {
        oblique(quick); // `-- oblique`: the oblique rotation only
        return;
    }
    if std::env::args().any(|a| a == "screw") {
        screw(quick); // `-- screw`: the oblique screw only
        return;
    }
    if std::env::args().any(|a| a == "keyframes") {
        keyframes(quick); // `-- keyframes`: the oblique keyframes with shifts only
        return;
    }
    let rocker_only = std::env::args().any(|a| a == "rocker");
    let latch_path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.obj");
    let latch = load_mesh(latch_path).unwrap();
    let swing = Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0).unwrap();
    if !rocker_only {
        case(
            "latch",
            latch_path,
            &latch,
            swing,
            if quick { 0.25 } else { 0.1 },
            &[22, 43, 85, 169, 337],
        );
    }
    if std::env::args().any(|a| a == "latch") {
        return; // `-- latch`: the latch case only
    }
    if std::env::args().any(|a| a == "levels") {
        levels(quick); // `-- levels`: the rocker arm's certified volume and time by sub-cell depth
        return;
    }
    if !rocker_only {
        oblique(quick);
        screw(quick);
    }
    let rocker_path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/meshes/rocker-arm.obj");
    if let Ok(rocker) = load_mesh(rocker_path) {
        let b = rocker.bounds();
        let pivot = DVec3::new(
            b.min.x,
            0.5 * (b.min.y + b.max.y),
            0.5 * (b.min.z + b.max.z),
        );
        let m = Motion::rotation_deg(DVec3::Z, pivot, 0.0, 30.0).unwrap();
        let n = if quick { 128.0 } else { 256.0 };
        case(
            "rocker-arm",
            rocker_path,
            &rocker,
            m,
            b.size().max_element() / n,
            &[43, 169],
        );
    }
}

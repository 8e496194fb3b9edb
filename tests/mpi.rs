//! `mpirun -np N feasible prune …` (feature `mpi`) against one process: the same maximal
//! element bit for bit and the same files on 1 to 4 ranks, on a box, a grid whose cells do not
//! divide evenly by the rank count, a mesh domain and a certified (inner, rank-0) constraint;
//! `mpirun -np N feasible analyze …` distributed over 1 to 4 ranks (a sparse box whose cells do
//! not divide by N, a mesh domain) against one process: compliance to 1e-10, every number of
//! analysis.json and every array of analysis.vti to 1e-9; a killed rank (mid-prune, mid-solve)
//! or an error on one rank ends every rank within seconds; and the communicator's collectives,
//! its halo exchange and the distributed sparse solver on 3 ranks (this test binary launched by
//! `mpirun`) against their definitions and the serial solver.
//!
//! Open MPI is kept on this machine: shared memory and self only (`btl = self,vader`, the `ob1`
//! layer, no UCX), its runtime on the loopback interface; `--oversubscribe` lets 3 and 4 ranks
//! share 2 cores. CI runs as root, hence the two `OMPI_ALLOW_RUN_AS_ROOT` variables.
#![cfg(feature = "mpi")]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_feasible");
const LATCH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.obj");

/// `mpirun` on loopback and shared memory only, `np` ranks of `feasible args`.
fn mpirun(np: usize, args: &[&str]) -> Command {
    mpirun_exe(np, Path::new(EXE), args)
}

/// [`mpirun`] of any program `exe`.
fn mpirun_exe(np: usize, exe: &Path, args: &[&str]) -> Command {
    let mut c = Command::new("mpirun");
    c.args([
        "--oversubscribe",
        "--bind-to",
        "none",
        "-np",
        &np.to_string(),
    ])
    .arg(exe)
    .args(args)
    .env("OMPI_MCA_btl", "self,vader")
    .env("OMPI_MCA_pml", "ob1")
    .env("OMPI_MCA_mtl", "^ofi,psm2")
    .env("OMPI_MCA_btl_vader_single_copy_mechanism", "none")
    .env("OMPI_MCA_oob_tcp_if_include", "lo")
    .env("OMPI_MCA_btl_tcp_if_include", "lo")
    .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
    .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    // 4 ranks on 2 cores: one thread each keeps the machine usable.
    .env("RAYON_NUM_THREADS", "1");
    c
}

fn output(mut c: Command) -> Output {
    c.output()
        .expect("mpirun (openmpi-bin) must be on PATH to test the `mpi` feature")
}

/// A problem file in `dir`.
fn problem(dir: &Path, name: &str, body: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, body).unwrap();
    p.to_str().unwrap().to_string()
}

/// The latch swing problem on `domain` (a TOML `box = …` or `mesh = …`) in `mode`.
fn swing(domain: &str, voxel: f64, mode: &str) -> String {
    format!(
        r#"
material = "SS304"
[domain]
{domain}
voxel = {voxel}
mode = "{mode}"

[[constraint]]
name = "swing clearance"
kind = "containment_under_motion"
envelope = "{LATCH}"
motion = {{ kind = "rotation", axis = [0, 0, 1], pivot = [6, 6, 0], from_deg = 0, to_deg = -21 }}

[[constraint]]
name = "clamp"
kind = "keep_out"
region = {{ box = {{ min = [30, 0, 0], max = [36, 3, 5] }} }}

[[preserve]]
name = "pivot bore"
region = {{ box = {{ min = [4.5, 4.5, 1], max = [7.5, 7.5, 4] }} }}
"#
    )
}

/// `report.json` without its timings (`seconds`, `points_per_second`: they differ run to run).
fn report_without_timings(dir: &Path) -> serde_json::Value {
    json_without_timings(&dir.join("report.json"))
}

/// A JSON file without its timings (every key that names seconds).
fn json_without_timings(path: &Path) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.retain(|k, _| !k.contains("second"));
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let text = std::fs::read_to_string(path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    strip(&mut v);
    v
}

/// Prune `problem` in one process and on 1 to 4 ranks; every file equal to one process's.
fn same_files_on_1_to_4_ranks(dir: &Path, problem: &str) {
    let serial = dir.join("serial");
    let out = Command::new(EXE)
        .args([
            "prune",
            problem,
            "--out",
            serial.to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let grid = std::fs::read(serial.join("maximal.grid")).unwrap();
    for np in 1..=4 {
        let d: PathBuf = dir.join(format!("np{np}"));
        let out = output(mpirun(
            np,
            &["prune", problem, "--out", d.to_str().unwrap(), "--quiet"],
        ));
        assert!(
            out.status.success(),
            "{np} ranks: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            std::fs::read(d.join("maximal.grid")).unwrap() == grid,
            "{np} ranks: the maximal element differs from one process's"
        );
        for f in ["maximal.stl", "maximal.glb", "section.png"] {
            assert!(
                std::fs::read(d.join(f)).unwrap() == std::fs::read(serial.join(f)).unwrap(),
                "{np} ranks: {f} differs"
            );
        }
        assert_eq!(
            report_without_timings(&d),
            report_without_timings(&serial),
            "{np} ranks: report.json differs"
        );
    }
}

#[test]
fn a_box_domain_gives_the_same_maximal_element_and_files_on_1_to_4_ranks() {
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        d.path(),
        "box.toml",
        &swing(
            "box = { min = [0, 0, 0], max = [60, 40, 5] }",
            1.0,
            "center",
        ),
    );
    same_files_on_1_to_4_ranks(d.path(), &p);
}

#[test]
fn a_grid_of_10915_cells_split_unevenly_over_2_3_and_4_ranks_gives_the_same_files() {
    // 59 × 37 × 5 = 10915 cells: not a multiple of 2, 3 or 4.
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        d.path(),
        "uneven.toml",
        &swing(
            "box = { min = [0, 0, 0], max = [59, 37, 5] }",
            1.0,
            "center",
        ),
    );
    let spec = feasible::problem::Problem::read(Path::new(&p))
        .unwrap()
        .grid()
        .unwrap();
    assert_eq!(spec.len(), 10915);
    same_files_on_1_to_4_ranks(d.path(), &p);
}

#[test]
fn a_mesh_domain_gives_the_same_maximal_element_and_files_on_1_to_4_ranks() {
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        d.path(),
        "mesh.toml",
        &swing(&format!("mesh = \"{LATCH}\""), 1.0, "center"),
    );
    same_files_on_1_to_4_ranks(d.path(), &p);
}

#[test]
fn a_certified_inner_constraint_computed_on_rank_0_gives_the_same_files_on_1_to_4_ranks() {
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        d.path(),
        "inner.toml",
        &swing("box = { min = [0, 0, 0], max = [60, 40, 5] }", 1.0, "inner"),
    );
    same_files_on_1_to_4_ranks(d.path(), &p);
}

#[test]
fn analyze_on_3_ranks_is_computed_by_rank_0_alone_says_so_and_writes_the_files_of_one_process() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.toml"))
        .unwrap()
        .replace("voxel = 0.25", "voxel = 1.0")
        .replace("\"latch.obj\"", &format!("\"{LATCH}\""));
    let p = problem(d.path(), "latch.toml", &text);
    let serial = d.path().join("serial");
    // One thread, as each rank: the solver's parallel sums follow rayon's split, so two thread
    // counts may differ in the last bits (about 1e-12 relative here).
    let out = Command::new(EXE)
        .args(["analyze", &p, "--out", serial.to_str().unwrap(), "--quiet"])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ranks = d.path().join("np3");
    let out = output(mpirun(
        3,
        &["analyze", &p, "--out", ranks.to_str().unwrap()],
    ));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("`analyze` is not distributed yet: rank 0 computes it alone"),
        "{err}"
    );
    assert_eq!(err.matches("not distributed yet").count(), 1, "{err}");
    assert_eq!(
        json_without_timings(&ranks.join("analysis.json")),
        json_without_timings(&serial.join("analysis.json"))
    );
    assert!(
        std::fs::read(ranks.join("analysis.vti")).unwrap()
            == std::fs::read(serial.join("analysis.vti")).unwrap(),
        "analysis.vti differs"
    );
}

#[test]
fn an_error_on_rank_0_alone_ends_every_rank_with_its_message_and_status_1() {
    // The ranks prune together; then rank 0 alone fails to create the output folder (a file is
    // in the way) while the others wait for it.
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        d.path(),
        "box.toml",
        &swing(
            "box = { min = [0, 0, 0], max = [60, 40, 5] }",
            1.0,
            "center",
        ),
    );
    let blocker = d.path().join("not-a-folder");
    std::fs::write(&blocker, "x").unwrap();
    let t = Instant::now();
    let out = output(mpirun(
        3,
        &["prune", &p, "--out", blocker.to_str().unwrap(), "--quiet"],
    ));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("error (rank 0 of 3): cannot create"), "{err}");
    assert!(t.elapsed() < Duration::from_secs(60), "{:?}", t.elapsed());
}

#[test]
fn a_bad_problem_file_under_mpirun_is_an_error_with_status_1_on_every_rank() {
    let d = tempfile::tempdir().unwrap();
    let missing = d.path().join("missing.toml");
    let out = output(mpirun(
        2,
        &["prune", missing.to_str().unwrap(), "--out", "x", "--quiet"],
    ));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("missing.toml"), "{err}");
}

/// The `feasible` processes whose parent is `pid`.
fn ranks_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else {
            continue;
        };
        // pid (comm) state ppid …: the comm may hold spaces, so split after its last ')'.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let comm = &stat[open + 1..close];
        let ppid = stat[close + 1..].split_whitespace().nth(1);
        if comm == "feasible" && ppid == Some(&pid.to_string()) {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// Whether process `pid` is gone (or a zombie: it has ended).
fn ended(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => s
            .rfind(')')
            .and_then(|c| s[c + 1..].split_whitespace().next().map(|st| st == "Z"))
            .unwrap_or(true),
        Err(_) => true,
    }
}

fn kill(pid: u32) {
    let _ = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status();
}

/// Kill `child` and its ranks (the test's clean-up when something hangs).
fn kill_all(child: &mut Child, ranks: &[u32]) {
    for &r in ranks {
        kill(r);
    }
    let _ = child.kill();
    let _ = child.wait();
}

#[test]
fn killing_one_rank_mid_prune_ends_the_others_within_seconds_with_a_nonzero_status() {
    // 12 million cells of exact trajectory tests: about a minute per core, killed after 2 s.
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        d.path(),
        "big.toml",
        &swing(
            "box = { min = [0, 0, 0], max = [60, 40, 5] }",
            0.1,
            "center",
        ),
    );
    kill_rank_1_after(d.path(), "prune", &p, Duration::from_secs(2));
}

/// Run `command problem` on 3 ranks, SIGKILL rank 1 after `after`: mpirun must exit non-zero
/// within 15 s, leaving no rank behind.
fn kill_rank_1_after(dir: &Path, command: &str, problem: &str, after: Duration) {
    let out = dir.join("out");
    let mut child = mpirun(
        3,
        &[command, problem, "--out", out.to_str().unwrap(), "--quiet"],
    )
    .stdout(Stdio::null())
    .stderr(Stdio::piped())
    .spawn()
    .expect("mpirun (openmpi-bin) must be on PATH to test the `mpi` feature");
    let t = Instant::now();
    let mut ranks = Vec::new();
    while ranks.len() < 3 && t.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(100));
        ranks = ranks_of(child.id());
    }
    if ranks.len() < 3 {
        kill_all(&mut child, &ranks);
        panic!("mpirun did not start 3 ranks in 60 s: {ranks:?}");
    }
    std::thread::sleep(after);
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before a rank was killed; make the problem bigger"
    );
    let victim = ranks[1];
    kill(victim);
    let killed = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if killed.elapsed() > Duration::from_secs(30) {
            kill_all(&mut child, &ranks);
            panic!("the other ranks still ran 30 s after rank {victim} was killed");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let waited = killed.elapsed();
    assert!(!status.success(), "{status:?}");
    let others: Vec<u32> = ranks.iter().copied().filter(|&r| r != victim).collect();
    std::thread::sleep(Duration::from_millis(500));
    let alive: Vec<u32> = others.iter().copied().filter(|&r| !ended(r)).collect();
    for &r in &alive {
        kill(r);
    }
    assert!(alive.is_empty(), "ranks {alive:?} outlived mpirun");
    assert!(waited < Duration::from_secs(15), "took {waited:?} to end");
}

#[test]
fn killing_one_rank_mid_solve_ends_the_others_within_seconds_with_a_nonzero_status() {
    // A distributed analysis of 512 k elements to 1e-12 (tens of seconds on 3 ranks), killed
    // after 4 s, in its CG iterations (the model is built in about a second).
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        d.path(),
        "big.toml",
        r#"
material = "Al6061"
[domain]
box = { min = [0, 0, 0], max = [160, 80, 40] }
voxel = 1.0
[[support]]
name = "wall"
region = { box = { min = [-0.5, -1, -1], max = [0.5, 81, 41] } }
[[load]]
name = "tip"
region = { box = { min = [159.5, -1, -1], max = [161, 81, 41] } }
force = [0, -100, 0]
[solver]
layout = "sparse"
method = "multigrid"
tolerance = 1e-12
"#,
    );
    kill_rank_1_after(d.path(), "analyze", &p, Duration::from_secs(4));
}

/// The body of [`the_collectives_of_mpi_ranks_match_their_definitions_on_3_ranks`] on each rank.
fn collectives_on_this_rank() {
    use feasible::dist::Reduce;
    let comm = feasible::dist::world().expect("MPI world");
    let (r, n) = (comm.rank(), comm.size());
    assert_eq!(n, 3);
    // Gather: rank r sends r + 1 bytes of value r; rank 0 gets them in rank order.
    let mine = vec![r as u8; r + 1];
    match comm.gather_bytes(&mine) {
        Some(parts) => {
            assert_eq!(r, 0);
            assert_eq!(parts, vec![vec![0u8], vec![1, 1], vec![2, 2, 2]]);
        }
        None => assert_ne!(r, 0),
    }
    assert_eq!(
        comm.allgather_bytes(&mine),
        vec![vec![0u8], vec![1, 1], vec![2, 2, 2]]
    );
    // Broadcast: rank 0's buffer (of its length) everywhere.
    let mut b = if r == 0 { vec![7u8; 5] } else { vec![9u8; 40] };
    comm.broadcast_bytes(&mut b);
    assert_eq!(b, vec![7u8; 5]);
    // Sums fold in rank order: (1e16 + 1) + 1 = 1e16, where 1e16 + (1 + 1) would not be.
    let mut v = [if r == 0 { 1e16 } else { 1.0 }, r as f64 - 1.0];
    comm.allreduce_f64(&mut v, Reduce::Sum);
    assert_eq!(v[0].to_bits(), ((1e16f64 + 1.0) + 1.0).to_bits());
    assert_ne!(v[0], 1e16 + 2.0);
    assert_eq!(v[1], 0.0);
    let mut v = [r as f64 * 1.5, -(r as f64)];
    comm.allreduce_f64(&mut v, Reduce::Max);
    assert_eq!(v, [3.0, 0.0]);
    let mut v = [r as f64 * 1.5, -(r as f64)];
    comm.allreduce_f64(&mut v, Reduce::Min);
    assert_eq!(v, [0.0, -2.0]);
    let mut u = [r as u64 + 10, 1u64 << (10 * r)];
    comm.allreduce_u64(&mut u, Reduce::Sum);
    assert_eq!(u, [33, 1 + (1 << 10) + (1 << 20)]);
    let mut u = [r as u64 + 10, 100 - r as u64];
    comm.allreduce_u64(&mut u, Reduce::Max);
    assert_eq!(u, [12, 100]);
    let mut u = [r as u64 + 10, 100 - r as u64];
    comm.allreduce_u64(&mut u, Reduce::Min);
    assert_eq!(u, [10, 98]);
    comm.barrier();
}

#[test]
fn the_collectives_of_mpi_ranks_match_their_definitions_on_3_ranks() {
    // Under mpirun this test binary is each rank (the variable says so); otherwise it launches
    // itself on 3 ranks, running only this test.
    if std::env::var_os("FEASIBLE_TEST_RANK").is_some() {
        collectives_on_this_rank();
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let mut c = mpirun_exe(
        3,
        &exe,
        &[
            "--exact",
            "the_collectives_of_mpi_ranks_match_their_definitions_on_3_ranks",
            "--test-threads=1",
            "--nocapture",
        ],
    );
    c.env("FEASIBLE_TEST_RANK", "1");
    let out = output(c);
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // Every rank ran the test (and none was filtered out).
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.matches("1 passed").count(), 3, "{stdout}");
}

/// Numbers of two JSON values equal to `rel` relative (and `1e-9` absolute, for sums that
/// cancel such as a force imbalance), everything else equal; `iterations` may differ by one.
fn assert_json_close(a: &serde_json::Value, b: &serde_json::Value, rel: f64, at: &str) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{at}"
            );
            for (k, v) in x {
                let at = format!("{at}.{k}");
                if k == "iterations" {
                    let (p, q) = (v.as_u64().unwrap(), y[k].as_u64().unwrap());
                    assert!(p.abs_diff(q) <= 1, "{at}: {p} vs {q}");
                } else {
                    assert_json_close(v, &y[k], rel, &at);
                }
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                assert_json_close(p, q, rel, &format!("{at}[{i}]"));
            }
        }
        (Value::Number(p), Value::Number(q)) if p.is_f64() || q.is_f64() => {
            let (p, q) = (p.as_f64().unwrap(), q.as_f64().unwrap());
            assert!(
                (p - q).abs() <= rel * p.abs().max(q.abs()) + 1e-9,
                "{at}: {p} vs {q}"
            );
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

/// The arrays of a `.vti` file by name (base64 with a 64-bit length header, as written).
fn vti_arrays(path: &Path) -> Vec<(String, Vec<f64>)> {
    use base64::Engine as _;
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = Vec::new();
    for piece in text.split("<DataArray").skip(1) {
        let name = piece
            .split("Name=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        let body = piece
            .split_once('>')
            .unwrap()
            .1
            .split('<')
            .next()
            .unwrap()
            .trim();
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(body)
            .unwrap();
        let values = bytes[8..]
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        out.push((name.to_string(), values));
    }
    out
}

/// `analyze` of `problem` in one process and on 1 to 4 ranks: analysis.json agrees (compliance
/// to 1e-10, every number to 1e-9) and analysis.vti's arrays agree to 1e-9 of their largest
/// value (the design exactly); the solve is distributed (the -v log's traffic line, on rank 0
/// only) and no rank-0-alone warning is given.
fn analyze_agrees_on_1_to_4_ranks(dir: &Path, problem: &str, extra: &[&str]) {
    let serial = dir.join("serial");
    let out = Command::new(EXE)
        .args([
            "analyze",
            problem,
            "--out",
            serial.to_str().unwrap(),
            "--quiet",
        ])
        .args(extra)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json = json_without_timings(&serial.join("analysis.json"));
    let vti = vti_arrays(&serial.join("analysis.vti"));
    assert!(json["levels"].as_u64().unwrap() >= 2, "{json}");
    for np in 1..=4 {
        let ranks = dir.join(format!("np{np}"));
        let mut args = vec!["analyze", problem, "--out", ranks.to_str().unwrap(), "-v"];
        args.extend(extra);
        let out = output(mpirun(np, &args));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{np} ranks: {err}");
        assert!(!err.contains("not distributed yet"), "{err}");
        if np > 1 {
            assert_eq!(
                err.matches(&format!("distributed solve on {np} ranks"))
                    .count(),
                1,
                "{err}"
            );
        }
        let got = json_without_timings(&ranks.join("analysis.json"));
        let (c, c1) = (
            got["compliance"].as_f64().unwrap(),
            json["compliance"].as_f64().unwrap(),
        );
        assert!(((c - c1) / c1).abs() < 1e-10, "{np} ranks: {c} vs {c1}");
        assert_json_close(&got, &json, 1e-9, "analysis.json");
        let arrays = vti_arrays(&ranks.join("analysis.vti"));
        assert_eq!(arrays.len(), vti.len());
        for ((name, a), (name1, b)) in arrays.iter().zip(&vti) {
            assert_eq!(name, name1);
            if name == "design" {
                assert_eq!(a, b);
                continue;
            }
            let top = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let diff = a
                .iter()
                .zip(b)
                .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
            assert!(diff <= 1e-9 * top, "{np} ranks, {name}: {diff} of {top}");
        }
    }
}

/// A sparse-layout box of 31×19×7 = 4123 cells (divisible by none of 2, 3, 4), held at x−,
/// loaded at x+.
#[test]
fn analyze_of_a_sparse_box_of_4123_cells_is_distributed_and_agrees_with_one_process_on_1_to_4_ranks()
 {
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        d.path(),
        "box.toml",
        r#"
material = "Al6061"
[domain]
box = { min = [0, 0, 0], max = [31, 19, 7] }
voxel = 1.0
[[support]]
name = "wall"
region = { box = { min = [-0.5, -1, -1], max = [0.5, 20, 8] } }
[[load]]
name = "tip"
region = { box = { min = [30.5, -1, -1], max = [31.5, 2, 8] } }
force = [0, -100, 20]
[solver]
layout = "sparse"
method = "multigrid"
tolerance = 1e-12
max_coarse_dofs = 1000
"#,
    );
    analyze_agrees_on_1_to_4_ranks(d.path(), &p, &[]);
    // A design on it, a slot through z cut out (x 10..20, y 6..13): its model is its own cells.
    let spec = feasible::geom::GridSpec::new(glam::DVec3::ZERO, 1.0, [31, 19, 7]).unwrap();
    let cells = (0..spec.len())
        .map(|e| {
            let [i, j, _] = spec.coords(e);
            !((10..20).contains(&i) && (6..13).contains(&j))
        })
        .collect();
    let design = d.path().join("slot.grid");
    feasible::geom::Occupancy { spec, cells }
        .write_grid(None, &design)
        .unwrap();
    let with = d.path().join("design");
    std::fs::create_dir_all(&with).unwrap();
    analyze_agrees_on_1_to_4_ranks(&with, &p, &["--design", design.to_str().unwrap()]);
}

/// The latch mesh as the domain (an active set inside its box, on the sparse layout by
/// default) at 0.5 mm.
#[test]
fn analyze_of_a_mesh_domain_is_distributed_and_agrees_with_one_process_on_1_to_4_ranks() {
    let d = tempfile::tempdir().unwrap();
    let p = problem(
        d.path(),
        "latch.toml",
        &format!(
            r#"
material = "SS304"
[domain]
mesh = "{LATCH}"
voxel = 0.5
[[support]]
name = "pivot pin"
region = {{ box = {{ min = [4.5, 4.5, 1], max = [7.5, 7.5, 4] }} }}
[[load]]
name = "pin contact"
region = {{ box = {{ min = [20, 8.5, 0.5], max = [24, 9.5, 4.5] }} }}
force = [0, -100, 0]
[solver]
method = "multigrid"
tolerance = 1e-12
"#
        ),
    );
    analyze_agrees_on_1_to_4_ranks(d.path(), &p, &[]);
}

/// The body of [`halos_and_the_distributed_solver_run_over_mpi_on_3_ranks`] on each rank: the
/// ring exchange of `Threads`' test, and the distributed sparse solve against the serial one
/// computed by this rank alone.
fn halos_and_solver_on_this_rank() {
    use feasible::fea::active::{ActiveSystem, DistributedSystem};
    use feasible::fea::{Face, Load, LoadKind, Material, Model, Region, SolverOptions, Support};
    let comm = feasible::dist::world().expect("MPI world");
    let (r, n) = (comm.rank(), comm.size());
    // A ring both ways with messages of lengths that name their ends, overlapped work run once.
    let make = |from: usize, to: usize| -> Vec<f64> {
        (0..from + 2 * to + 1)
            .map(|k| from as f64 + k as f64 / 8.0)
            .collect()
    };
    let (next, prev) = ((r + 1) % n, (r + n - 1) % n);
    let (a, b) = (make(r, next), make(r, prev));
    let mut from_prev = vec![f64::NAN; make(prev, r).len()];
    let mut from_next = vec![f64::NAN; make(next, r).len()];
    let mut ran = 0;
    comm.exchange_f64(
        &[(next, &a[..]), (prev, &b[..])],
        &mut [(prev, &mut from_prev[..]), (next, &mut from_next[..])],
        &mut || ran += 1,
    );
    assert_eq!(
        (ran, from_prev, from_next),
        (1, make(prev, r), make(next, r))
    );
    // The distributed solve.
    let dims = [23usize, 11, 5];
    let grid = feasible::geom::GridSpec::new(glam::DVec3::ZERO, 1.0, dims).unwrap();
    let ne = dims[0] * dims[1] * dims[2];
    let active: Vec<bool> = (0..ne)
        .map(|e| (e % 23) < 12 || (e / 23) % 11 < 4)
        .collect();
    let support = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("x-").unwrap()),
        fix: [true; 3],
    };
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Face(Face::parse("x+").unwrap()),
        kind: LoadKind::Force(glam::DVec3::new(0.0, -1.0, 0.5)),
    };
    let mut opts = SolverOptions {
        tolerance: 1e-12,
        ..SolverOptions::default()
    };
    opts.multigrid.max_coarse_dofs = 300;
    let model = Model::on_cells(
        grid,
        Material::default(),
        &[support],
        &[load],
        opts,
        Some(&active),
    )
    .unwrap();
    let scale = vec![1.0; ne];
    let mut f = model.force(0, &scale);
    for &i in &model.fixed {
        f[i] = 0.0;
    }
    let mut serial = ActiveSystem::new(&model, &opts.multigrid).unwrap();
    serial.set_design(&scale).unwrap();
    let s = serial.solve(&f, None, &opts).unwrap();
    let c1: f64 = f.iter().zip(&s.displacement).map(|(p, q)| p * q).sum();
    // The fine level alone decomposed, and every level but the coarsest.
    for min_piece in [usize::MAX, 1] {
        let mut sys = DistributedSystem::with_min_piece(&*comm, &model, &opts.multigrid, min_piece)
            .unwrap()
            .unwrap();
        assert_eq!(
            sys.decomposed_levels() > 1,
            min_piece == 1,
            "{}",
            sys.decomposed_levels()
        );
        sys.set_design(&sys.gather_elems(&scale)).unwrap();
        let (x, it, _) = sys.solve(&sys.gather_dofs(&f), None, &opts).unwrap();
        let u = sys.to_box(&x);
        let c: f64 = f.iter().zip(&u).map(|(p, q)| p * q).sum();
        assert!(((c - c1) / c1).abs() < 1e-10, "{c} vs {c1}");
        assert!(it.abs_diff(s.iterations) <= 1, "{it} vs {}", s.iterations);
        assert!(sys.traffic().messages > 0);
    }
    comm.barrier();
}

#[test]
fn halos_and_the_distributed_solver_run_over_mpi_on_3_ranks() {
    if std::env::var_os("FEASIBLE_TEST_RANK").is_some() {
        halos_and_solver_on_this_rank();
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let mut c = mpirun_exe(
        3,
        &exe,
        &[
            "--exact",
            "halos_and_the_distributed_solver_run_over_mpi_on_3_ranks",
            "--test-threads=1",
            "--nocapture",
        ],
    );
    c.env("FEASIBLE_TEST_RANK", "1");
    let out = output(c);
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.matches("1 passed").count(), 3, "{stdout}");
}

/// The body of [`the_trace_without_terms_over_mpi_on_3_ranks_has_the_tau_designs_and_nodal_fields_of_one_process`]
/// on each rank: the trace of a sparse L bracket on the MPI ranks (the sensitivity, smoothing
/// and level set split over them, `explore::local`) against the one-process trace this rank
/// computes alone.
fn trace_on_this_rank() {
    use feasible::explore::{self, Settings, Start};
    use feasible::fea::{
        Face, Load, LoadKind, Material, Method, Model, Region, SolverOptions, Support,
    };
    let comm = feasible::dist::world().expect("MPI world");
    // 19 × 11 × 4 cells, an L of 572 active cells (divides by 3 unevenly).
    let dims = [19usize, 11, 4];
    let grid = feasible::geom::GridSpec::new(glam::DVec3::ZERO, 1.0, dims).unwrap();
    let ne = dims[0] * dims[1] * dims[2];
    let active: Vec<bool> = (0..ne).map(|e| (e % 19) < 8 || (e / 19) % 11 < 5).collect();
    assert_eq!(active.iter().filter(|&&a| a).count(), 572);
    let support = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("y-").unwrap()),
        fix: [true; 3],
    };
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Box {
            min: glam::DVec3::new(-1.0, 9.5, -1.0),
            max: glam::DVec3::new(2.0, 12.0, 5.0),
        },
        kind: LoadKind::Force(glam::DVec3::new(1.0, -0.5, 0.3)),
    };
    let mut opts = SolverOptions {
        tolerance: 1e-10,
        method: Method::Multigrid,
        ..SolverOptions::default()
    };
    opts.multigrid.max_coarse_dofs = 300;
    let model = Model::on_cells(
        grid,
        Material::default(),
        &[support],
        &[load],
        opts,
        Some(&active),
    )
    .unwrap();
    let settings = Settings {
        min_volume_fraction: 0.7,
        step: 0.05,
        max_step: 0.1,
        designs_at: vec![0.85],
        ..Settings::default()
    };
    let start = Start::domain(&model);
    let got =
        explore::trace_on(&*comm, &model, &start, &settings, &mut [], &[], &mut |_| {}).unwrap();
    let one = explore::trace(&model, &start, &settings, &mut [], &[], &mut |_| {}).unwrap();
    assert!(one.points.len() >= 4, "{} points", one.points.len());
    assert_eq!(got.points.len(), one.points.len());
    for (p, q) in got.points.iter().zip(&one.points) {
        assert_eq!(p.volume_fraction, q.volume_fraction);
        assert_eq!(p.inner_iterations, q.inner_iterations);
        assert!(((p.compliance - q.compliance) / q.compliance).abs() < 1e-10);
        assert!(
            ((p.tau - q.tau) / q.tau).abs() < 1e-9,
            "{} vs {}",
            p.tau,
            q.tau
        );
    }
    assert_eq!(got.designs.len(), one.designs.len());
    for (d, e) in got.designs.iter().zip(&one.designs) {
        // No ties on this problem: the same fractions everywhere.
        assert_eq!(d.density, e.density, "vf {}", e.volume_fraction);
        let scale = e.nodal_field.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in d.nodal_field.iter().zip(&e.nodal_field) {
            assert!((a - b).abs() <= 1e-9 * scale, "{a} vs {b}");
        }
    }
    // Every rank holds rank 0's front, bit for bit: gather the designs' bits on rank 0.
    let bits: Vec<u8> = got
        .designs
        .iter()
        .flat_map(|d| d.density.iter().chain(&d.nodal_field).chain([&d.tau]))
        .flat_map(|v| v.to_bits().to_le_bytes())
        .collect();
    if let Some(parts) = comm.gather_bytes(&bits) {
        assert!(parts.iter().all(|p| p == &parts[0]));
    }
    comm.barrier();
}

#[test]
fn the_trace_without_terms_over_mpi_on_3_ranks_has_the_tau_designs_and_nodal_fields_of_one_process()
{
    if std::env::var_os("FEASIBLE_TEST_RANK").is_some() {
        trace_on_this_rank();
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let name = "the_trace_without_terms_over_mpi_on_3_ranks_has_the_tau_designs_and_nodal_fields_of_one_process";
    let mut c = mpirun_exe(
        3,
        &exe,
        &["--exact", name, "--test-threads=1", "--nocapture"],
    );
    c.env("FEASIBLE_TEST_RANK", "1");
    let out = output(c);
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.matches("1 passed").count(), 3, "{stdout}");
}

/// A small explore problem on the latch mesh as the domain at 1 mm (an active set of
/// about 1,600 cells, on the sparse layout), with a stress p-norm term (an adjoint solve per
/// iteration) and a keep-out (the pointwise constraint pruned first, on every rank).
fn latch_explore() -> String {
    format!(
        r#"
material = "SS304"
[domain]
mesh = "{LATCH}"
voxel = 1.0
[[constraint]]
name = "clamp"
kind = "keep_out"
region = {{ box = {{ min = [30, 0, 0], max = [36, 3, 5] }} }}
[[support]]
name = "pivot pin"
region = {{ box = {{ min = [4.5, 4.5, 0], max = [7.5, 7.5, 5] }} }}
[[load]]
name = "pin contact"
region = {{ box = {{ min = [20, 8, 0], max = [24, 10, 5] }} }}
force = [0, -100, 0]
[[load]]
name = "safety stop"
region = {{ box = {{ min = [0, 27, 0], max = [3, 31, 5] }} }}
force = [40, 0, 0]
[solver]
method = "multigrid"
tolerance = 1e-10
max_coarse_dofs = 600
[explore]
min_volume_fraction = 0.75
step = 0.05
max_step = 0.1
designs_at = [0.85]
max_displacement = 1.0
[[explore.term]]
kind = "stress"
p = 6
"#
    )
}

/// The FE solves a trace spent (`solves` of its delivered and undelivered points).
fn solves_of(front: &serde_json::Value) -> u64 {
    let points = front["points"].as_array().unwrap().iter();
    let undelivered = front["undelivered"].as_array().unwrap().iter();
    points
        .chain(undelivered.map(|u| &u["point"]))
        .map(|p| p["solves"].as_u64().unwrap())
        .sum()
}

/// The files under `dir`, relative, sorted.
fn files_under(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().display().to_string());
            }
        }
    }
    out.sort();
    out
}

/// The front points of one process and of `np` ranks: the same count, volume fractions and
/// inner iterations, compliance to 1e-10 relative, every other number to 1e-9.
fn assert_same_points(np: usize, got: &serde_json::Value, one: &serde_json::Value) {
    let (p, q) = (got.as_array().unwrap(), one.as_array().unwrap());
    assert!(q.len() >= 3, "{} points", q.len());
    assert_eq!(p.len(), q.len(), "{np} ranks: front points");
    for (i, (a, b)) in p.iter().zip(q).enumerate() {
        let (c, c1) = (
            a["compliance"].as_f64().unwrap(),
            b["compliance"].as_f64().unwrap(),
        );
        assert!(
            ((c - c1) / c1).abs() < 1e-10,
            "{np} ranks, point {i}: {c} vs {c1}"
        );
        assert_eq!(
            a["volume_fraction"], b["volume_fraction"],
            "{np} ranks, point {i}"
        );
        assert_eq!(
            a["inner_iterations"], b["inner_iterations"],
            "{np} ranks, point {i}"
        );
        let mut a = a.clone();
        let mut b = b.clone();
        // CG iterations summed over a point's solves: ±1 per solve at most.
        let (k, k1) = (
            a["cg_iterations"].as_u64().unwrap(),
            b["cg_iterations"].as_u64().unwrap(),
        );
        assert!(
            k.abs_diff(k1) <= b["solves"].as_u64().unwrap(),
            "{np} ranks, point {i}: {k} vs {k1} CG iterations"
        );
        a["cg_iterations"] = 0.into();
        b["cg_iterations"] = 0.into();
        assert_json_close(&a, &b, 1e-9, &format!("{np} ranks, point {i}"));
    }
}

/// Every `.grid` and `.png` under `dir` as under `one` (the designs' cells and pictures).
fn assert_same_designs(np: usize, dir: &Path, one: &Path) {
    let files = files_under(one);
    assert_eq!(files_under(dir), files, "{np} ranks: the files written");
    let designs: Vec<&String> = files
        .iter()
        .filter(|f| f.ends_with(".grid") || f.ends_with(".png"))
        .collect();
    assert!(designs.len() >= 4, "{designs:?}");
    for f in designs {
        assert!(
            std::fs::read(dir.join(f)).unwrap() == std::fs::read(one.join(f)).unwrap(),
            "{np} ranks: {f} differs from one process's"
        );
    }
}

#[test]
fn explore_of_a_mesh_domain_is_distributed_and_has_the_front_and_designs_of_one_process_on_1_to_4_ranks()
 {
    let d = tempfile::tempdir().unwrap();
    let p = problem(d.path(), "latch.toml", &latch_explore());
    let serial = d.path().join("serial");
    let out = Command::new(EXE)
        .args(["explore", &p, "--out", serial.to_str().unwrap(), "--quiet"])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let one = json_without_timings(&serial.join("front.json"));
    assert!(one["points"][0]["terms"][0]["value"].as_f64().unwrap() > 0.0);
    for np in 1..=4 {
        let ranks = d.path().join(format!("np{np}"));
        let out = output(mpirun(
            np,
            &["explore", &p, "--out", ranks.to_str().unwrap(), "-v"],
        ));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{np} ranks: {err}");
        assert!(!err.contains("not distributed"), "{err}");
        let got = json_without_timings(&ranks.join("front.json"));
        if np > 1 {
            // Every forward solve of the trace distributed, and the stress term's adjoints.
            let solves = solves_of(&got);
            let distributed = format!("distributed solve on {np} ranks");
            assert_eq!(err.matches(&distributed).count() as u64, solves, "{err}");
            let adjoints = format!("distributed adjoint solve on {np} ranks");
            assert!(err.matches(&adjoints).count() as u64 > solves / 2, "{err}");
        }
        assert_same_points(np, &got["points"], &one["points"]);
        // The surfaces (isosurfaces of the smoothed field, which follows the solves to their
        // tolerance): the same triangle counts, volumes to 1e-7.
        assert_json_close(&got["designs"], &one["designs"], 1e-7, "designs");
        assert_eq!(got["stop_reason"], one["stop_reason"]);
        assert_same_designs(np, &ranks, &serial);
    }
}

#[test]
fn run_of_a_pruned_latch_is_distributed_and_reports_the_check_rows_of_one_process_on_2_and_3_ranks()
{
    let d = tempfile::tempdir().unwrap();
    // The latch envelope as a keep-in and the clamp as a keep-out on the box (pruned on every
    // rank, then a start set of 5,210 cells on the sparse layout), two loads, the stress term
    // (its adjoints in the trace and in every check).
    let text = latch_explore()
        .replace(
            &format!("[domain]\nmesh = \"{LATCH}\""),
            &format!(
                "[[constraint]]\nname = \"envelope\"\nkind = \"keep_in\"\nregion = {{ mesh = \"{LATCH}\" }}\n[domain]\nbox = {{ min = [0, 0, 0], max = [60, 40, 5] }}"
            ),
        )
        .replace("designs_at = [0.85]", "designs_at = [0.9, 0.8]\nmass_limit = 1e-4")
        .replace("min_volume_fraction = 0.75", "min_volume_fraction = 0.7");
    assert!(
        text.contains("keep_in") && text.contains("mass_limit"),
        "{text}"
    );
    let p = problem(d.path(), "keep.toml", &text);
    let serial = d.path().join("serial");
    let out = Command::new(EXE)
        .args(["run", &p, "--out", serial.to_str().unwrap(), "--quiet"])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    let one = report_without_timings(&serial);
    for np in [2, 3] {
        let ranks = d.path().join(format!("np{np}"));
        let got = output(mpirun(
            np,
            &["run", &p, "--out", ranks.to_str().unwrap(), "-v"],
        ));
        let err = String::from_utf8_lossy(&got.stderr);
        assert_eq!(got.status.code(), out.status.code(), "{np} ranks: {err}");
        assert!(!err.contains("not distributed"), "{err}");
        let report = report_without_timings(&ranks);
        // Every solve of the trace and one analysis per checked design, distributed.
        let checked = report["designs"].as_array().unwrap().len() as u64;
        let distributed = format!("distributed solve on {np} ranks");
        assert_eq!(
            err.matches(&distributed).count() as u64,
            solves_of(&report) + checked,
            "{err}"
        );
        assert_same_points(np, &report["points"], &one["points"]);
        // The check rows (less the path of the run's own copy of the problem).
        let rows = |r: &serde_json::Value| {
            let mut r = r["designs"].clone();
            for d in r.as_array_mut().unwrap() {
                d["check"]["problem"] = serde_json::Value::Null;
            }
            r
        };
        assert!(rows(&report).as_array().unwrap().len() >= 4, "{report}");
        assert_json_close(
            &rows(&report),
            &rows(&one),
            1e-7,
            &format!("{np} ranks: designs"),
        );
        assert_eq!(report["all_ok"], one["all_ok"]);
        assert_eq!(report["prune"], one["prune"]);
        assert_same_designs(np, &ranks, &serial);
    }
}

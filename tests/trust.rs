//! Results a user can trust and one CLI (issue #13): islands under gravity, memory guards, what a
//! 2D problem means, the same flags and exit codes everywhere, keys that belong to their kind,
//! messages that say what is wrong, mesh commands that refuse nonsense, and a fuzz of every
//! command on random problem files.

mod common;

use std::path::Path;

use common::{Rng, feasible};

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// Exit status 1 and an error mentioning every needle; never a panic.
fn expect_error(args: &[&str], needles: &[&str]) -> String {
    let (code, _, err) = feasible(args);
    assert_eq!(code, 1, "{args:?}: exit code {code}, stderr: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{err}` does not mention `{n}`");
    }
    err
}

fn expect_ok(args: &[&str]) -> String {
    let (code, out, err) = feasible(args);
    assert_eq!(code, 0, "{args:?}: exit code {code}, stderr: {err}");
    out + &err
}

/// A `.grid` file (run lengths, empty first) of `cells` on a grid at the origin.
fn grid_file(dims: [usize; 3], spacing: f64, cells: &[bool]) -> String {
    let runs = feasible::geom::grid::run_lengths(cells);
    format!(
        "{{\"format\": \"feasible-grid\", \"version\": 1, \"origin\": [0, 0, 0], \"spacing\": {spacing}, \"dims\": {dims:?}, \"occupied\": {runs:?}, \"preserved\": null}}"
    )
}

const TWO_BLOCKS: &str = r#"
[domain]
box = { min = [0, 0, 0], max = [10, 2, 2] }
voxel = 1
[material]
preset = "unit"
density = 1
[[support]]
region = { face = "x-" }
[[load]]
gravity = [0, 0, -1]
"#;

/// Two equal blocks 4 × 2 × 2 (x in [0, 4] and [6, 10]) on the 10 × 2 × 2 grid.
fn two_blocks() -> Vec<bool> {
    (0..40).map(|c| (c % 10) < 4 || (c % 10) >= 6).collect()
}

// ---- 3. Islands under gravity -------------------------------------------------------------

#[test]
fn a_free_block_under_gravity_is_an_error_level_island_that_names_half_the_load() {
    let d = tempfile::tempdir().unwrap();
    let p = write(d.path(), "blocks.toml", TWO_BLOCKS);
    let g = write(
        d.path(),
        "blocks.grid",
        &grid_file([10, 2, 2], 1.0, &two_blocks()),
    );
    let out = d.path().join("fea");
    let err = expect_error(
        &["analyze", &p, "--design", &g, "--out", &s(&out), "-q"],
        &["blocks.toml", "island of 16 elements", "error-level"],
    );
    // The blocks are equal, so the free one carries half the weight (an independent count:
    // 16 of the 32 solid elements; the design's model holds no void). The free block is left
    // out of the model (a warning), but not as an island that carries no load.
    assert!(
        err.contains("carries 50.0% of the load of case 'default'"),
        "{err}"
    );
    assert!(err.contains("16 of the model's cells"), "{err}");
    assert!(!err.contains("; it carries no load"), "{err}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("analysis.json")).unwrap()).unwrap();
    let errors = report["errors"].as_array().unwrap();
    assert_eq!(errors.len(), 1, "{report}");
    assert!(errors[0].as_str().unwrap().contains("50.0%"));
}

#[test]
fn exploration_refuses_a_start_set_whose_island_carries_its_weight_under_gravity() {
    let d = tempfile::tempdir().unwrap();
    let p = write(d.path(), "blocks.toml", TWO_BLOCKS);
    let from = d.path().join("pruned");
    std::fs::create_dir_all(&from).unwrap();
    write(
        &from,
        "maximal.grid",
        &grid_file([10, 2, 2], 1.0, &two_blocks()),
    );
    expect_error(
        &[
            "explore",
            &p,
            "--from",
            &s(&from),
            "--out",
            &s(&d.path().join("x")),
            "-q",
        ],
        &[
            "blocks.toml",
            "under gravity",
            "16 elements",
            "not connected to a support",
        ],
    );
}

#[test]
fn under_gravity_a_step_that_cuts_material_off_the_supports_is_a_disconnected_load() {
    use feasible::explore::connect::disconnected_load;
    use feasible::explore::start::Roles;
    let lat = feasible::fea::Lattice::new(2, [6, 1, 1]);
    let roles = |body_force| Roles {
        start: vec![true; 6],
        frozen: vec![true, false, false, false, false, false],
        active: vec![false, true, true, true, true, true],
        supported: vec![true, false, false, false, false, false],
        loads: Vec::new(),
        body_force,
    };
    // Element 2 removed: elements 3..5 float.
    let density = [1.0, 1.0, 0.0, 1.0, 1.0, 1.0];
    assert_eq!(disconnected_load(&lat, &roles(false), &density), None);
    let got = disconnected_load(&lat, &roles(true), &density).unwrap();
    assert!(
        got.contains("gravity") && got.contains("3 elements"),
        "{got}"
    );
    // Connected material is fine under gravity too.
    assert_eq!(disconnected_load(&lat, &roles(true), &[1.0; 6]), None);
}

// ---- 7. Hostile sizes ---------------------------------------------------------------------

/// The voxel the error proposes.
fn proposed_voxel(err: &str) -> f64 {
    err.split("use a voxel of at least ")
        .nth(1)
        .and_then(|s| {
            s.split(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
                .next()
        })
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no voxel proposed in `{err}`"))
}

#[test]
fn every_command_refuses_a_grid_beyond_max_memory_and_gives_a_voxel_that_fits() {
    let d = tempfile::tempdir().unwrap();
    // 10 × 10 × 2 at voxel 0.005: 1.6·10^9 cells (the issue's SIGABRT).
    let p = write(
        d.path(),
        "big.toml",
        "material = \"unit\"\n[domain]\nbox = { min = [0, 0, 0], max = [10, 10, 2] }\nvoxel = 0.005\n\
         [[support]]\nregion = { face = \"x-\" }\n[[load]]\nregion = { face = \"x+\" }\nforce = [0, 0, -1]\n",
    );
    let o = s(&d.path().join("o"));
    let grid = write(d.path(), "tiny.grid", &grid_file([1, 1, 1], 1.0, &[true]));
    for args in [
        vec!["prune", &p, "--out", &o],
        vec!["analyze", &p, "--out", &o],
        vec!["explore", &p, "--out", &o],
        vec!["check", &p, &grid],
        vec!["run", &p, "--out", &o],
    ] {
        let mut a = args.clone();
        a.extend(["--max-memory", "1GiB"]);
        let err = expect_error(
            &a,
            &["big.toml", "[domain] voxel", "1600000000 cells", "1.0 GiB"],
        );
        // The proposed voxel fits: its cell count at the command's cost stays under 1 GiB,
        // as the error's own estimate scaled by (0.005 / h)^3 says.
        let h = proposed_voxel(&err);
        let est = err
            .split("need about ")
            .nth(1)
            .and_then(|s| {
                let w: Vec<&str> = s.split_whitespace().take(2).collect();
                feasible::memory::parse_size(&w.concat()).ok()
            })
            .unwrap_or_else(|| panic!("no estimate in `{err}`")) as f64;
        assert!(
            h > 0.005 && est * (0.005 / h).powi(3) < (1u64 << 30) as f64,
            "{args:?}: {err}"
        );
    }
    // The voxel it proposes runs (prune, at 1 GiB).
    let err = expect_error(&["prune", &p, "--out", &o, "--max-memory", "1GiB"], &[]);
    let h = proposed_voxel(&err);
    let fits = std::fs::read_to_string(&p)
        .unwrap()
        .replace("voxel = 0.005", &format!("voxel = {}", h.max(0.05)));
    let q = write(d.path(), "fits.toml", &fits);
    expect_ok(&["prune", &q, "--out", &o, "--max-memory", "1GiB", "-q"]);
}

#[test]
fn mesh_voxelize_refuses_a_voxel_whose_grid_exceeds_max_memory() {
    let fandisk = common::shared_mesh("fandisk.obj");
    let d = tempfile::tempdir().unwrap();
    let err = expect_error(
        &[
            "mesh",
            "voxelize",
            &s(&fandisk),
            "--voxel",
            "0.002",
            "--out",
            &s(&d.path().join("v.stl")),
            "--max-memory",
            "512MiB",
        ],
        &["--voxel 0.002", "mesh voxelize would need", "512.0 MiB"],
    );
    assert!(proposed_voxel(&err) > 0.002, "{err}");
}

#[test]
fn a_grid_file_of_2_to_the_34_cells_is_refused_before_anything_is_allocated() {
    let d = tempfile::tempdir().unwrap();
    let g = write(
        d.path(),
        "huge.grid",
        "{\"format\": \"feasible-grid\", \"version\": 1, \"origin\": [0, 0, 0], \"spacing\": 1, \"dims\": [131072, 131072, 1], \"occupied\": [17179869184], \"preserved\": null}",
    );
    let p = write(
        d.path(),
        "p.toml",
        "[domain]\nbox = { min = [0, 0], max = [4, 4] }\nvoxel = 1\n",
    );
    expect_error(
        &["check", &p, &g],
        &["huge.grid", "17179869184 cells", "larger voxel"],
    );
    // Under the cap but over the memory budget: refused too, by its size.
    let g = write(
        d.path(),
        "large.grid",
        "{\"format\": \"feasible-grid\", \"version\": 1, \"origin\": [0, 0, 0], \"spacing\": 1, \"dims\": [65536, 65536, 1], \"occupied\": [4294967296], \"preserved\": null}",
    );
    expect_error(
        &["check", &p, &g, "--max-memory", "1GiB"],
        &["large.grid", "4294967296 cells", "8.0 GiB", "1.0 GiB"],
    );
}

#[test]
fn memory_sizes_parse_and_meminfo_gives_mem_available() {
    use feasible::memory::{parse_meminfo, parse_size};
    assert_eq!(parse_size("8GiB"), Ok(8 << 30));
    assert_eq!(parse_size("512MiB"), Ok(512 << 20));
    assert_eq!(parse_size("2G"), Ok(2 << 30));
    assert_eq!(parse_size("1.5GB"), Ok(1_500_000_000));
    assert_eq!(parse_size("4096"), Ok(4096));
    assert!(parse_size("lots").is_err());
    assert!(parse_size("8 parsecs").is_err());
    assert!(parse_size("0").is_err());
    let t = "MemTotal:       16000000 kB\nMemFree:  100 kB\nMemAvailable:    8000000 kB\n";
    assert_eq!(parse_meminfo(t), Some(8_192_000_000));
    assert_eq!(parse_meminfo("MemTotal: 1 kB\n"), None);
    // A bad --max-memory is an argument error: exit 1.
    expect_error(
        &["plan", "x.toml", "--max-memory", "lots"],
        &["lots", "size"],
    );
}

// ---- 8. What a 2D problem means -----------------------------------------------------------

#[test]
fn a_2d_problem_is_the_section_at_z_0_and_takes_2_coordinate_boxes_and_meshes_through_the_plane() {
    let d = tempfile::tempdir().unwrap();
    // Keep-in as a 2-coordinate box, and as a prism through z = 0: the same 4 × 2 rectangle,
    // 8 × 4 = 32 cells of 0.5 (an independent count).
    let prism = s(&d.path().join("prism.obj"));
    expect_ok(&[
        "mesh",
        "extrude",
        "--polygon",
        "1,1 5,1 5,3 1,3",
        "--from",
        "-1",
        "--to",
        "1",
        "--out",
        &prism,
    ]);
    for region in [
        "{ box = { min = [1, 1], max = [5, 3] } }",
        "{ mesh = \"prism.obj\" }",
    ] {
        let p = write(
            d.path(),
            "keep.toml",
            &format!(
                "[domain]\nbox = {{ min = [0, 0], max = [6, 4] }}\nvoxel = 0.5\n[[constraint]]\nkind = \"keep_in\"\nregion = {region}\n"
            ),
        );
        let out = d.path().join("k");
        expect_ok(&["prune", &p, "--out", &s(&out), "-q"]);
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(r["maximal_volume"].as_f64(), Some(8.0), "{region}: {r}");
    }
    // A mesh that ends at the plane (extruded from z = 0) has no section there: an error.
    let flat = s(&d.path().join("flat.obj"));
    expect_ok(&[
        "mesh",
        "extrude",
        "--polygon",
        "1,1 5,1 5,3 1,3",
        "--to",
        "1",
        "--out",
        &flat,
    ]);
    let p = write(
        d.path(),
        "flat.toml",
        "[domain]\nbox = { min = [0, 0], max = [6, 4] }\nvoxel = 0.5\n[[constraint]]\nkind = \"keep_in\"\nregion = { mesh = \"flat.obj\" }\n",
    );
    expect_error(
        &["prune", &p, "--out", &s(&d.path().join("f"))],
        &["flat.toml", "region", "plane z = 0", "--from -1 --to 1"],
    );
}

#[test]
fn a_motion_that_leaves_the_plane_of_a_2d_problem_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let env = s(&d.path().join("env.obj"));
    expect_ok(&[
        "mesh",
        "extrude",
        "--polygon",
        "-1,-1 7,-1 7,5 -1,5",
        "--from",
        "-1",
        "--to",
        "1",
        "--out",
        &env,
    ]);
    let problem = |motion: &str| {
        format!(
            "[domain]\nbox = {{ min = [0, 0], max = [6, 4] }}\nvoxel = 0.5\n[[constraint]]\nkind = \"containment_under_motion\"\nenvelope = \"env.obj\"\nmotion = {motion}\n"
        )
    };
    for (motion, needle) in [
        (
            "{ kind = \"rotation\", axis = [1, 0, 0], pivot = [0, 0, 0], to_deg = 10 }",
            "axis [1.0, 0.0, 0.0] is not along z",
        ),
        ("{ kind = \"translation\", by = [0, 0, 1] }", "z component"),
        (
            "{ kind = \"screw\", axis = [0, 0, 1], pivot = [0, 0, 0], to_deg = 10, advance = 1 }",
            "advances",
        ),
        (
            "{ kind = \"keyframes\", poses = [{}, { rotation_deg = [5, 0, 0] }] }",
            "keyframe 2",
        ),
        (
            "{ kind = \"sequence\", parts = [{ kind = \"translation\", by = [1, 0, 0] }, { kind = \"translation\", by = [0, 0, 1] }] }",
            "part 2 of the sequence",
        ),
    ] {
        let p = write(d.path(), "m.toml", &problem(motion));
        expect_error(
            &["prune", &p, "--out", &s(&d.path().join("o"))],
            &["m.toml", "plane", needle],
        );
    }
    // In the plane: fine.
    let p = write(
        d.path(),
        "m.toml",
        &problem("{ kind = \"translation\", by = [0.5, 0, 0] }"),
    );
    expect_ok(&["prune", &p, "--out", &s(&d.path().join("o")), "-q"]);
}

// ---- 9. One CLI ---------------------------------------------------------------------------

#[test]
fn every_command_takes_quiet_and_prints_nothing_when_all_is_well() {
    let d = tempfile::tempdir().unwrap();
    let p = write(
        d.path(),
        "c.toml",
        "material = \"unit\"\n[domain]\nbox = { min = [0, 0], max = [8, 2] }\nvoxel = 1\n[[support]]\nregion = { face = \"x-\" }\n[[load]]\nregion = { face = \"x+\" }\nforce = [0, -1]\n[explore]\nmin_volume_fraction = 0.8\n",
    );
    let o = |n: &str| s(&d.path().join(n));
    let box_obj = o("box.obj");
    expect_ok(&[
        "mesh",
        "extrude",
        "--polygon",
        "0,0 1,0 1,1 0,1",
        "--to",
        "1",
        "--out",
        &box_obj,
        "-q",
    ]);
    let pts = write(d.path(), "p.csv", "0.5,0.5,0.5\n2,2,2\n");
    let grid = write(d.path(), "g.grid", &grid_file([8, 2, 1], 1.0, &[true; 16]));
    for args in [
        vec!["mesh", "info", &box_obj],
        vec!["mesh", "classify", &box_obj, "--points", &pts],
        vec![
            "mesh",
            "voxelize",
            &box_obj,
            "--voxel",
            "0.25",
            "--out",
            &o("v.stl"),
        ],
        vec!["mesh", "convert", &box_obj, &o("b.stl")],
        vec!["prune", &p, "--out", &o("p")],
        vec!["analyze", &p, "--out", &o("a")],
        vec!["explore", &p, "--out", &o("e")],
        vec!["plan", &p],
        vec!["check", &p, &grid],
        vec!["run", &p, "--out", &o("r")],
    ] {
        for q in ["-q", "--quiet"] {
            let mut a = args.clone();
            a.push(q);
            let (code, _, err) = feasible(&a);
            assert_eq!(code, 0, "{a:?}: {err}");
            assert!(err.trim().is_empty(), "{a:?} printed on stderr: {err}");
        }
    }
}

#[test]
fn argument_errors_exit_1_and_help_exits_0() {
    for args in [
        vec!["prune", "--bogus"],
        vec!["prune"],
        vec![
            "mesh", "voxelize", "x.obj", "--voxel", "abc", "--out", "y.stl",
        ],
        vec!["nosuchcommand"],
        vec![],
    ] {
        let (code, _, err) = feasible(&args);
        assert_eq!(code, 1, "{args:?}: {err}");
        assert!(
            err.contains("error") || err.contains("Usage"),
            "{args:?}: {err}"
        );
    }
    assert_eq!(feasible(&["--help"]).0, 0);
    assert_eq!(feasible(&["prune", "--help"]).0, 0);
    assert_eq!(feasible(&["--version"]).0, 0);
}

#[test]
fn a_missing_file_is_said_once() {
    for args in [
        vec!["prune", "nofile.toml", "--out", "x"],
        vec!["mesh", "info", "nofile.obj"],
        vec!["plan", "nofile.toml"],
    ] {
        let err = expect_error(&args, &["nofile", "No such file or directory"]);
        assert_eq!(err.matches("No such file").count(), 1, "{err}");
    }
}

#[test]
fn prune_and_analyze_show_progress_for_every_long_phase() {
    // The phases are named on the bar (hidden without a terminal, so the labels are checked in
    // the source that sets them: prune's checks and meshing, analyze's model and solve).
    let prune = include_str!("../src/cli/prune.rs");
    assert!(prune.contains("forward check of") && prune.contains("extracting the surface"));
    let analyze = include_str!("../src/cli/analyze.rs");
    assert!(analyze.contains("building the model") && analyze.contains("solving {} cells"));
}

// ---- 10. Keys that do not belong ----------------------------------------------------------

#[test]
fn keys_that_do_not_belong_to_the_kind_are_errors() {
    let d = tempfile::tempdir().unwrap();
    let env = s(&d.path().join("env.obj"));
    expect_ok(&[
        "mesh",
        "extrude",
        "--polygon",
        "-1,-1 7,-1 7,5 -1,5",
        "--from",
        "-1",
        "--to",
        "1",
        "--out",
        &env,
    ]);
    let head = "[domain]\nbox = { min = [0, 0], max = [6, 4] }\nvoxel = 1\nmaterial = \"unit\"\n";
    let head = head.replace("material = \"unit\"\n", "");
    for (body, needles) in [
        (
            "[[constraint]]\nkind = \"containment_under_motion\"\nenvelope = \"env.obj\"\nmotion = { kind = \"translation\", by = [1, 0, 0] }\nposes = 10\n",
            vec!["`poses` applies only with `test = \"sampled\"`"],
        ),
        (
            "[[constraint]]\nkind = \"keep_in\"\nenvelope = \"env.obj\"\nregion = { box = { min = [1, 1], max = [3, 3] } }\n",
            vec!["`envelope` does not belong to kind `keep_in`"],
        ),
        (
            "[[constraint]]\nkind = \"keep_out\"\nregion = { box = { min = [1, 1], max = [3, 3] } }\nradius = 1\n",
            vec!["`radius` does not belong to kind `keep_out`"],
        ),
        (
            "[[constraint]]\nkind = \"minkowski_containment\"\nenvelope = \"env.obj\"\nradius = 0.5\nmotion = { kind = \"translation\", by = [1, 0, 0] }\n",
            vec!["`motion` does not belong to kind `minkowski_containment`"],
        ),
    ] {
        let p = write(d.path(), "k.toml", &format!("{head}{body}"));
        let mut n = vec!["k.toml"];
        n.extend(needles);
        expect_error(&["prune", &p, "--out", &s(&d.path().join("o"))], &n);
    }
    let p = write(
        d.path(),
        "g.toml",
        &format!(
            "material = \"unit\"\n{head}[[support]]\nregion = {{ face = \"x-\" }}\n[[load]]\nregion = {{ face = \"x+\" }}\ngravity = [0, -1]\n"
        ),
    );
    expect_error(
        &["analyze", &p, "--out", &s(&d.path().join("o"))],
        &["g.toml", "`region` does not belong to a gravity load"],
    );
}

// ---- 11. Messages -------------------------------------------------------------------------

#[test]
fn messages_say_what_is_wrong() {
    let d = tempfile::tempdir().unwrap();
    let o = |n: &str| s(&d.path().join(n));
    // A bow tie is self-intersecting, not "zero area"; corners and edges count from 1.
    let err = expect_error(
        &[
            "mesh",
            "extrude",
            "--polygon",
            "0,0 2,2 2,0 0,2",
            "--to",
            "1",
            "--out",
            &o("b.obj"),
        ],
        &[
            "intersects itself",
            "edges 1 (corners 1 to 2) and 3 (corners 3 to 4)",
        ],
    );
    assert!(!err.contains("zero area"), "{err}");
    expect_error(
        &[
            "mesh",
            "extrude",
            "--polygon",
            "0,0 2,0 2,2 nan,2",
            "--to",
            "1",
            "--out",
            &o("b.obj"),
        ],
        &["corner 4 is not finite"],
    );
    expect_error(
        &[
            "mesh",
            "extrude",
            "--polygon",
            "0,0 1,1 2,2",
            "--to",
            "1",
            "--out",
            &o("b.obj"),
        ],
        &["zero area", "on one line"],
    );
    // Fixture accessibility: an empty rotation list, an open head.
    let teapot = s(&common::shared_mesh("teapot.obj"));
    let fandisk = s(&common::shared_mesh("fandisk.obj"));
    let fx = |head: &str, rot: &str| {
        format!(
            "[domain]\nbox = {{ min = [-4, -4, -4], max = [4, 4, 4] }}\nvoxel = 1\n[[constraint]]\nkind = \"fixture_accessibility\"\nhead = \"{head}\"\nfixtures = [\"{fandisk}\"]\n{rot}"
        )
    };
    let p = write(
        d.path(),
        "fx.toml",
        &fx(&fandisk, "head_rotations_deg = []\n"),
    );
    expect_error(
        &["prune", &p, "--out", &o("f")],
        &["head_rotations_deg is empty", "default [0]"],
    );
    let p = write(d.path(), "fx.toml", &fx(&teapot, ""));
    let err = expect_error(
        &["prune", &p, "--out", &o("f")],
        &["the head of", "is not closed"],
    );
    assert!(!err.contains("containment region"), "{err}");
    // The CG failure names the file; its tolerance prints as 1e-8.
    let p = write(
        d.path(),
        "cg.toml",
        "material = \"unit\"\n[domain]\nbox = { min = [0, 0, 0], max = [16, 4, 4] }\nvoxel = 0.5\n[solver]\nmethod = \"multigrid\"\nmax_iterations = 1\n[[support]]\nregion = { face = \"x-\" }\n[[load]]\nregion = { face = \"x+\" }\nforce = [0, 0, -1]\n",
    );
    expect_error(
        &["analyze", &p, "--out", &o("cg")],
        &["cg.toml:", "conjugate gradients", "tolerance 1e-8"],
    );
    // Numbers: an angle of 30 degrees reads 30°, a zero compliance reads 0.
    let env = o("env.obj");
    expect_ok(&[
        "mesh",
        "extrude",
        "--polygon",
        "-9,-9 9,-9 9,9 -9,9",
        "--from",
        "-9",
        "--to",
        "9",
        "--out",
        &env,
    ]);
    let p = write(
        d.path(),
        "rot.toml",
        "[domain]\nbox = { min = [0, 0, 0], max = [2, 2, 2] }\nvoxel = 1\n[[constraint]]\nkind = \"containment_under_motion\"\nenvelope = \"env.obj\"\nmotion = { kind = \"rotation\", axis = [0, 0, 1], pivot = [0, 0, 0], to_deg = 30 }\n",
    );
    expect_ok(&["prune", &p, "--out", &o("rot"), "-q"]);
    let report = std::fs::read_to_string(d.path().join("rot").join("report.json")).unwrap();
    assert!(report.contains("to 30°"), "{report}");
    assert!(!report.contains("29.99999"), "{report}");
    let p = write(
        d.path(),
        "zero.toml",
        "material = \"unit\"\n[domain]\nbox = { min = [0, 0], max = [4, 2] }\nvoxel = 1\n[[support]]\nregion = { face = \"x-\" }\n[[load]]\nregion = { face = \"x+\" }\nforce = [0, 0]\n",
    );
    let out = expect_ok(&["analyze", &p, "--out", &o("z")]);
    assert!(
        out.contains("compliance 0,") && !out.contains("e0"),
        "{out}"
    );
}

// ---- 12. Mesh commands --------------------------------------------------------------------

#[test]
fn mesh_voxelize_with_nothing_inside_is_an_error_and_parity_on_an_open_mesh_warns() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("v.stl");
    let fandisk = s(&common::shared_mesh("fandisk.obj"));
    expect_error(
        &[
            "mesh",
            "voxelize",
            &fandisk,
            "--voxel",
            "100",
            "--out",
            &s(&out),
        ],
        &["--voxel 100", "no cell centre", "fandisk.obj"],
    );
    assert!(!out.exists(), "an empty STL was written");
    let teapot = s(&common::shared_mesh("teapot.obj"));
    let (code, _, err) = feasible(&[
        "mesh",
        "voxelize",
        &teapot,
        "--voxel",
        "0.5",
        "--method",
        "parity",
        "--out",
        &s(&out),
        "-q",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("warning") && err.contains("not closed") && err.contains("--method winding"),
        "{err}"
    );
}

#[test]
fn analyze_refuses_an_open_mesh_region_as_prune_does() {
    let d = tempfile::tempdir().unwrap();
    let teapot = s(&common::shared_mesh("teapot.obj"));
    let p = write(
        d.path(),
        "open.toml",
        &format!(
            "material = \"unit\"\n[domain]\nbox = {{ min = [-4, -4, -4], max = [4, 4, 4] }}\nvoxel = 1\n[[support]]\nregion = {{ mesh = \"{teapot}\" }}\n[[load]]\nregion = {{ face = \"x+\" }}\nforce = [0, 0, -1]\n"
        ),
    );
    expect_error(
        &["analyze", &p, "--out", &s(&d.path().join("o"))],
        &["open.toml", "teapot.obj", "not closed", "closed mesh"],
    );
}

/// A glTF with a tetrahedron as triangles and a second primitive of lines over the same points.
fn gltf_with_lines() -> String {
    use base64::Engine;
    let pos: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let tris: [u16; 12] = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3];
    let lines: [u16; 4] = [0, 1, 1, 2];
    let mut buf = Vec::new();
    pos.iter()
        .flatten()
        .for_each(|v| buf.extend_from_slice(&v.to_le_bytes()));
    tris.iter()
        .for_each(|v| buf.extend_from_slice(&v.to_le_bytes()));
    lines
        .iter()
        .for_each(|v| buf.extend_from_slice(&v.to_le_bytes()));
    let b64 = base64::engine::general_purpose::STANDARD.encode(&buf);
    format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0]}}], "nodes": [{{"mesh": 0}}],
"meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1}}, {{"attributes": {{"POSITION": 0}}, "indices": 2, "mode": 1}}]}}],
"buffers": [{{"byteLength": {}, "uri": "data:application/octet-stream;base64,{b64}"}}],
"bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 48}}, {{"buffer": 0, "byteOffset": 48, "byteLength": 24}}, {{"buffer": 0, "byteOffset": 72, "byteLength": 8}}],
"accessors": [{{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 1]}},
{{"bufferView": 1, "componentType": 5123, "count": 12, "type": "SCALAR"}}, {{"bufferView": 2, "componentType": 5123, "count": 4, "type": "SCALAR"}}]}}"#,
        buf.len()
    )
}

#[test]
fn a_gltf_lines_primitive_is_skipped_with_a_warning() {
    let d = tempfile::tempdir().unwrap();
    let g = write(d.path(), "lines.gltf", &gltf_with_lines());
    let (code, out, err) = feasible(&["mesh", "info", &g]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("warning: ")
            && err.contains("lines.gltf")
            && err.contains("Lines")
            && err.contains("skipped"),
        "{err}"
    );
    assert!(out.contains("lines.gltf"), "{out}");
    let mesh = feasible::geom::load_mesh(Path::new(&g)).unwrap();
    assert_eq!(mesh.triangles.len(), 4);
}

// ---- The fuzz -----------------------------------------------------------------------------

/// A random problem file: domains of 2 or 3 coordinates (some degenerate or NaN), voxels from
/// sane to absurd (10^15 cells), constraints of right and wrong kinds with stray keys, loads,
/// supports, materials and explore settings, each drawn from `rng`.
fn random_problem(rng: &mut Rng, env: &str) -> String {
    let pick = |rng: &mut Rng, n: usize| ((rng.next_f64() * n as f64) as usize).min(n - 1);
    let num = |rng: &mut Rng| -> String {
        match pick(rng, 10) {
            0 => "nan".into(),
            1 => "-1".into(),
            2 => "0".into(),
            3 => "1e300".into(),
            _ => format!("{:.2}", 0.5 + 3.0 * rng.next_f64()),
        }
    };
    let planar = rng.next_f64() < 0.5;
    let mut t = String::new();
    if rng.next_f64() < 0.7 {
        t += [
            "material = \"unit\"\n",
            "material = \"SS304\"\n",
            "material = \"nope\"\n",
        ][pick(rng, 3)];
    }
    let max = if planar {
        format!("[{}, {}]", 2 + pick(rng, 6), 1 + pick(rng, 4))
    } else {
        format!(
            "[{}, {}, {}]",
            2 + pick(rng, 5),
            1 + pick(rng, 3),
            pick(rng, 3)
        )
    };
    let min = if planar { "[0, 0]" } else { "[0, 0, 0]" };
    t += &format!("[domain]\nbox = {{ min = {min}, max = {max} }}\n");
    let voxel = match pick(rng, 8) {
        0 => "nan".to_string(),
        1 => "0".to_string(),
        2 => "-0.5".to_string(),
        3 => "1e-5".to_string(), // 10^10..10^15 cells: refused by the memory guard
        4 => "100".to_string(),
        _ => ["0.5", "1", "0.25"][pick(rng, 3)].to_string(),
    };
    t += &format!("voxel = {voxel}\n");
    if rng.next_f64() < 0.3 {
        t += [
            "mode = \"inner\"\n",
            "mode = \"center\"\n",
            "mode = \"sideways\"\n",
        ][pick(rng, 3)];
    }
    for _ in 0..pick(rng, 3) {
        let kind = [
            "keep_in",
            "keep_out",
            "containment_under_motion",
            "minkowski_containment",
            "fixture_accessibility",
            "teleport",
        ][pick(rng, 6)];
        t += &format!("[[constraint]]\nkind = \"{kind}\"\n");
        let b = if planar {
            format!(
                "{{ box = {{ min = [{}, {}], max = [{}, {}] }} }}",
                num(rng),
                num(rng),
                num(rng),
                num(rng)
            )
        } else {
            format!(
                "{{ box = {{ min = [{}, {}, {}], max = [{}, {}, {}] }} }}",
                num(rng),
                num(rng),
                num(rng),
                num(rng),
                num(rng),
                num(rng)
            )
        };
        match pick(rng, 6) {
            0 => t += &format!("region = {b}\n"),
            1 => {
                t += &format!(
                    "envelope = \"{env}\"\nmotion = {{ kind = \"rotation\", axis = [0, 0, 1], pivot = [1, 1, 0], to_deg = {} }}\n",
                    num(rng)
                )
            }
            2 => t += &format!("envelope = \"{env}\"\nradius = {}\n", num(rng)),
            3 => {
                t += &format!(
                    "envelope = \"{env}\"\nposes = 5\nmotion = {{ kind = \"translation\", by = [{}, 0, 0] }}\n",
                    num(rng)
                )
            }
            4 => {
                t += &format!(
                    "head = \"{env}\"\nfixtures = [\"{env}\"]\nhead_rotations_deg = [{}]\n",
                    num(rng)
                )
            }
            _ => {}
        }
    }
    if rng.next_f64() < 0.3 {
        t += &format!(
            "[[preserve]]\nregion = {{ box = {{ min = [{}, {}], max = [{}, {}] }} }}\n",
            num(rng),
            num(rng),
            num(rng),
            num(rng)
        );
    }
    if rng.next_f64() < 0.8 {
        t += &format!(
            "[[support]]\nregion = {{ face = \"{}\" }}\n",
            ["x-", "y-", "q+"][pick(rng, 3)]
        );
    }
    for _ in 0..pick(rng, 3) {
        let v = if planar {
            format!("[0, {}]", num(rng))
        } else {
            format!("[0, 0, {}]", num(rng))
        };
        t += &match pick(rng, 4) {
            0 => format!("[[load]]\nregion = {{ face = \"x+\" }}\nforce = {v}\n"),
            1 => format!("[[load]]\ngravity = {v}\n"),
            2 => format!(
                "[[load]]\nregion = {{ face = \"x+\" }}\npressure = {}\n",
                num(rng)
            ),
            _ => format!("[[load]]\nregion = {{ point = {v} }}\nforce = {v}\ngravity = {v}\n"),
        };
    }
    if rng.next_f64() < 0.5 {
        t += &format!(
            "[explore]\nmin_volume_fraction = {}\n",
            ["0.9", "0.8", "2", "nan"][pick(rng, 4)]
        );
    }
    t
}

/// Run the binary under an address-space limit (`ulimit -v`): a command that allocated far
/// beyond its `--max-memory` would fail to allocate and abort (exit 134) instead of passing.
/// The limit leaves room for the threads' stacks and allocator arenas.
fn feasible_limited(args: &[&str]) -> (i32, String, String) {
    let threads = std::thread::available_parallelism().map_or(4, |n| n.get()) as u64;
    let kib = (4u64 << 20) + threads * (256 << 10);
    let out = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {kib} && exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_feasible"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn every_command_on_random_problem_files_exits_0_or_1_without_panic_or_abort() {
    let d = tempfile::tempdir().unwrap();
    let env = s(&d.path().join("env.obj"));
    expect_ok(&[
        "mesh",
        "extrude",
        "--polygon",
        "-1,-1 9,-1 9,6 -1,6",
        "--from",
        "-1",
        "--to",
        "4",
        "--out",
        &env,
    ]);
    let grid = write(d.path(), "d.grid", &grid_file([4, 2, 1], 1.0, &[true; 8]));
    let mut rng = Rng(13);
    let t0 = std::time::Instant::now();
    let (mut ran, mut succeeded) = (0, 0);
    for i in 0..40 {
        let text = random_problem(&mut rng, &env);
        let p = write(d.path(), &format!("f{i}.toml"), &text);
        let o = s(&d.path().join(format!("o{i}")));
        let commands: Vec<Vec<&str>> = vec![
            vec!["plan", &p],
            vec!["prune", &p, "--out", &o],
            vec!["analyze", &p, "--out", &o],
            vec!["explore", &p, "--out", &o],
            vec!["check", &p, &grid],
            vec!["run", &p, "--out", &o],
        ];
        for mut args in commands {
            // A guard that let a huge grid through would abort (exit 134) under the limit.
            args.extend(["-q", "--max-memory", "512MiB"]);
            let (code, _, err) = feasible_limited(&args);
            assert!(
                code == 0 || code == 1,
                "{args:?} on\n{text}\nexit code {code}: {err}"
            );
            assert!(
                !err.contains("panicked"),
                "{args:?} on\n{text}\npanicked: {err}"
            );
            ran += 1;
            succeeded += (code == 0) as usize;
        }
    }
    // Random bytes as a .grid design, and mesh commands on absurd voxels.
    for i in 0..8 {
        let dims = [
            1 + (rng.next_f64() * 1e6) as usize,
            1 + (rng.next_f64() * 1e6) as usize,
            1,
        ];
        let g = write(
            d.path(),
            &format!("r{i}.grid"),
            &format!(
                "{{\"format\": \"feasible-grid\", \"version\": 1, \"origin\": [0, 0, 0], \"spacing\": 1, \"dims\": {dims:?}, \"occupied\": [{}], \"preserved\": null}}",
                dims[0] * dims[1]
            ),
        );
        let p = write(
            d.path(),
            "ok.toml",
            "[domain]\nbox = { min = [0, 0], max = [4, 2] }\nvoxel = 1\n",
        );
        let (code, _, err) = feasible_limited(&["check", &p, &g, "--max-memory", "512MiB"]);
        assert!(code == 0 || code == 1, "check with {dims:?}: {code}: {err}");
    }
    for voxel in ["1e-4", "0", "nan", "-1", "1e300"] {
        let (code, _, err) = feasible_limited(&[
            "mesh",
            "voxelize",
            &env,
            "--voxel",
            voxel,
            "--out",
            &s(&d.path().join("v.stl")),
            "--max-memory",
            "512MiB",
        ]);
        assert_eq!(code, 1, "voxelize --voxel {voxel}: {err}");
    }
    eprintln!(
        "fuzz: {ran} runs ({succeeded} exit 0) in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    // The files are not all rejected up front: some run through.
    assert!(succeeded >= 10, "only {succeeded} of {ran} runs succeeded");
}

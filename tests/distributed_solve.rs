//! The distributed sparse solver ([`DistributedSystem`]) on 1 to 4 ranks (threads of this
//! process, [`Threads`]; the same code runs under `mpirun` in `tests/mpi.rs`) against the
//! serial sparse solver ([`ActiveSystem`]): the same operator, the same solution.

use feasible::dist::{Communicator, Serial, Threads};
use feasible::fea::active::{ActiveSystem, DistributedSystem};
use feasible::fea::{Face, Load, LoadKind, Material, Model, Region, SolverOptions, Support};
use feasible::geom::GridSpec;
use glam::DVec3;

/// An L-shaped bracket on a grid whose cell count divides by none of 2, 3, 4 (odd sides), held
/// at y−, loaded at the tip, with a third of it at void stiffness in blocks.
fn bracket(dims: [usize; 3]) -> (Model, Vec<f64>) {
    let dim = if dims[2] == 1 { 2 } else { 3 };
    let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).unwrap();
    let ne = dims[0] * dims[1] * dims[2];
    let active: Vec<bool> = (0..ne)
        .map(|e| {
            let (i, j) = (e % dims[0], (e / dims[0]) % dims[1]);
            i < dims[0] / 2 || j < dims[1] / 2
        })
        .collect();
    let support = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("y-").unwrap()),
        fix: [true; 3],
    };
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Box {
            min: DVec3::new(0.0, dims[1] as f64 - 1.5, -1.0),
            max: DVec3::new(2.0, dims[1] as f64 + 1.0, dims[2] as f64 + 1.0),
        },
        kind: LoadKind::Force(DVec3::new(1.0, -0.5, 0.3)),
    };
    let mut material = Material::default();
    if dim == 2 {
        material.thickness = 1.0;
    }
    let mut opts = SolverOptions {
        tolerance: 1e-12,
        ..SolverOptions::default()
    };
    // Small enough that the grids have three levels or more.
    opts.multigrid.max_coarse_dofs = 300;
    let model = Model::on_cells(grid, material, &[support], &[load], opts, Some(&active)).unwrap();
    let scale: Vec<f64> = (0..ne)
        .map(|e| {
            let (i, j) = (e % dims[0], (e / dims[0]) % dims[1]);
            if (i / 3 + j / 3) % 3 == 0 && j > 2 {
                1e-3
            } else {
                1.0
            }
        })
        .collect();
    (model, scale)
}

fn force(model: &Model, scale: &[f64]) -> Vec<f64> {
    let mut f = model.force(0, scale);
    for &d in &model.fixed {
        f[d] = 0.0;
    }
    f
}

/// One rank's solve: displacement in the box numbering, iterations, residual, and the
/// partition's facts (elements, owned nodes, ghosts, neighbours).
struct RankSolve {
    u: Vec<f64>,
    iterations: usize,
    residual: f64,
    elems: usize,
    owned: usize,
    ghosts: usize,
    neighbours: Vec<usize>,
    levels: usize,
    decomposed: usize,
}

fn solve_on(comm: &dyn Communicator, model: &Model, scale: &[f64], min_piece: usize) -> RankSolve {
    let mut sys =
        DistributedSystem::with_min_piece(comm, model, &model.options.multigrid, min_piece)
            .unwrap()
            .expect("large enough to distribute");
    sys.set_design(&sys.gather_elems(scale)).unwrap();
    let f = sys.gather_dofs(&force(model, scale));
    let (x, iterations, residual) = sys.solve(&f, None, &model.options).unwrap();
    RankSolve {
        u: sys.to_box(&x),
        iterations,
        residual,
        elems: sys.level().num_elems(),
        owned: sys.owned().iter().filter(|&&o| o).count(),
        ghosts: sys.ghosts(),
        neighbours: sys.neighbours(),
        levels: sys.num_levels(),
        decomposed: sys.decomposed_levels(),
    }
}

fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let m = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / m
}

/// On 1 to 4 ranks, with the fine level alone decomposed and with every level but the coarsest,
/// a 3D bracket of 19×15×7 cells (1,442 active) and a 2D one of 45×33: the
/// compliance agrees with the serial sparse solve to 1e-10 and the displacements to 1e-9 of
/// the largest, at the same number of iterations (±1), with the elements split ⌊E/N⌋/⌈E/N⌉,
/// every node owned by exactly one rank, ghosts on every rank but 0, and the neighbour relation
/// symmetric.
#[test]
fn distributed_solves_on_1_to_4_ranks_match_the_serial_sparse_solve() {
    for dims in [[19usize, 15, 7], [45, 33, 1], [27, 21, 9]] {
        let (model, scale) = bracket(dims);
        let f = force(&model, &scale);
        let mut serial = ActiveSystem::new(&model, &model.options.multigrid).unwrap();
        serial.set_design(&scale).unwrap();
        let s = serial.solve(&f, None, &model.options).unwrap();
        let cs: f64 = f.iter().zip(&s.displacement).map(|(a, b)| a * b).sum();
        let fine = serial.hierarchy().fine();
        let (ne, nn) = (fine.num_elems(), fine.num_nodes());
        eprintln!(
            "{dims:?}: serial {cs} in {} it, {} levels",
            s.iterations,
            serial.num_levels()
        );
        assert!(serial.num_levels() >= 3);
        // The fine level alone decomposed (the default on grids this small), and every level
        // but the coarsest.
        for (n, min_piece) in (1..=4).flat_map(|n| [(n, usize::MAX), (n, 1)]) {
            let ranks = Threads::run(n, |c| solve_on(c, &model, &scale, min_piece));
            let want = if min_piece == 1 {
                serial.num_levels() - 1
            } else {
                1
            };
            assert_eq!(ranks[0].decomposed, want, "{n} ranks");
            let u = &ranks[0].u;
            let c: f64 = f.iter().zip(u).map(|(a, b)| a * b).sum();
            let diff = max_rel_diff(&s.displacement, u);
            eprintln!(
                "  {n} ranks, {want} decomposed: {c} in {} it (rel {:e}), displacement diff \
                 {diff:e}, ghosts {:?}",
                ranks[0].iterations,
                ((c - cs) / cs).abs(),
                ranks.iter().map(|r| r.ghosts).collect::<Vec<_>>()
            );
            assert!(((c - cs) / cs).abs() < 1e-10, "{n} ranks: {c} vs {cs}");
            assert!(diff < 1e-9, "{n} ranks: {diff}");
            assert!(ranks[0].iterations.abs_diff(s.iterations) <= 1);
            for r in &ranks {
                assert_eq!(r.u, *u, "every rank holds the same gathered solution");
                assert_eq!(r.iterations, ranks[0].iterations);
                assert_eq!(r.levels, serial.num_levels());
                assert!(r.residual < 1e-11, "{}", r.residual);
                assert!(r.elems == ne / n || r.elems == ne.div_ceil(n));
            }
            assert_eq!(ranks.iter().map(|r| r.elems).sum::<usize>(), ne);
            assert_eq!(ranks.iter().map(|r| r.owned).sum::<usize>(), nn);
            for (a, r) in ranks.iter().enumerate() {
                for &b in &r.neighbours {
                    assert!(ranks[b].neighbours.contains(&a), "{a} → {b} not symmetric");
                }
            }
            // Rank 0 is the lowest toucher of all its nodes: it holds no ghost; the others do.
            assert_eq!(ranks[0].ghosts, 0);
            assert!(ranks[1..].iter().all(|r| r.ghosts > 0));
        }
    }
}

/// The distributed operator's owned rows are the serial operator's rows (to rounding: the
/// owner adds the other ranks' partial sums to its own), for a random vector, on 3 ranks; and
/// it counts one message per neighbour and direction.
#[test]
fn the_distributed_operator_equals_the_serial_one_on_owned_rows() {
    let (model, scale) = bracket([17, 13, 5]);
    let mut serial = ActiveSystem::new(&model, &model.options.multigrid).unwrap();
    serial.set_design(&scale).unwrap();
    let nd = serial.hierarchy().fine().num_dofs();
    let fixed = serial.hierarchy().fixed().to_vec();
    let mut x: Vec<f64> = (0..nd)
        .map(|i| ((i * 7919 + 13) % 1000) as f64 / 500.0 - 1.0)
        .collect();
    for &i in &fixed {
        x[i] = 0.0;
    }
    let mut y = vec![0.0; nd];
    serial.hierarchy().apply_level(0, &x, &mut y);
    let x_box = serial.scatter_dofs(&x);
    let y_box = serial.scatter_dofs(&y);
    let top = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    Threads::run(3, |c| {
        let mut sys = DistributedSystem::new(c, &model, &model.options.multigrid)
            .unwrap()
            .unwrap();
        sys.set_design(&sys.gather_elems(&scale)).unwrap();
        let xl = sys.gather_dofs(&x_box);
        let mut yl = vec![f64::NAN; xl.len()];
        let before = sys.traffic();
        sys.apply(&xl, &mut yl);
        let after = sys.traffic();
        let yb = sys.to_box(&yl);
        let err = yb
            .iter()
            .zip(&y_box)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(err <= 1e-13 * top, "rank {}: {err}", c.rank());
        let k = sys.neighbours().len() as u64;
        assert!(after.messages - before.messages <= 2 * k);
        assert!(after.messages - before.messages >= k);
        assert!(after.bytes > before.bytes);
    });
}

/// One process through [`Serial`]: the distributed system is the serial one, with no halo.
#[test]
fn the_distributed_system_on_one_serial_rank_has_no_neighbours_and_solves_alike() {
    let (model, scale) = bracket([13, 11, 5]);
    let f = force(&model, &scale);
    let mut serial = ActiveSystem::new(&model, &model.options.multigrid).unwrap();
    serial.set_design(&scale).unwrap();
    let s = serial.solve(&f, None, &model.options).unwrap();
    let r = solve_on(
        &Serial,
        &model,
        &scale,
        feasible::fea::active::distributed::MIN_PIECE,
    );
    assert!(r.neighbours.is_empty() && r.ghosts == 0);
    assert!(max_rel_diff(&s.displacement, &r.u) < 1e-9);
    assert!(r.iterations.abs_diff(s.iterations) <= 1);
}

/// `[solver] deflate_pieces` has no distributed form yet: a distributed solve with it is an
/// error on every rank that says so, not a solve without it; one process still deflates.
#[test]
fn a_distributed_solve_with_deflation_is_refused_with_the_key_to_change() {
    let (mut model, scale) = bracket([17, 13, 1]);
    model.options.multigrid.deflate = true;
    model.options.method = feasible::fea::Method::Multigrid;
    let errors = Threads::run(2, |c| {
        feasible::fea::solve::solve_on(c, &model, &scale, None)
            .err()
            .map(|e| e.to_string())
    });
    for e in errors {
        let e = e.expect("a distributed solve with deflation must fail");
        assert!(e.contains("deflate_pieces"), "{e}");
    }
    assert!(feasible::fea::solve::solve_on(&Serial, &model, &scale, None).is_ok());
}

/// `[solver] cycle = "w"` and `coarse_space = "material"` have no distributed form yet: a
/// distributed solve with either is an error on every rank that names the key, forward and
/// adjoint alike; one process still runs it.
#[test]
fn a_distributed_solve_with_the_w_cycle_or_the_material_coarse_space_is_refused_with_the_key() {
    for key in ["[solver] cycle", "[solver] coarse_space"] {
        let (mut model, scale) = bracket([17, 13, 1]);
        model.options.method = feasible::fea::Method::Multigrid;
        if key.ends_with("cycle") {
            model.options.multigrid.cycle = feasible::fea::multigrid::Cycle::W;
        } else {
            model.options.multigrid.coarse_space = feasible::fea::multigrid::CoarseSpace::Material;
        }
        refused(&model, &scale, key);
    }
}

/// Every rank's forward and adjoint distributed solve of `model` fails naming `key`; one
/// process solves it.
fn refused(model: &Model, scale: &[f64], key: &str) {
    let errors = Threads::run(2, |c| {
        let forward = feasible::fea::solve::solve_on(c, model, scale, None).err();
        let rhs = vec![vec![1.0; model.num_dofs()]];
        let adjoint = feasible::fea::active::distributed::solve_rhs_on(
            c,
            model,
            scale,
            &rhs,
            None,
            &model.options,
        )
        .err();
        [forward, adjoint].map(|e| e.map(|e| e.to_string()))
    });
    for e in errors.into_iter().flatten() {
        let e = e.unwrap_or_else(|| panic!("a distributed solve with {key} must fail"));
        assert!(e.contains(key), "{e}");
    }
    assert!(feasible::fea::solve::solve_on(&Serial, model, scale, None).is_ok());
}

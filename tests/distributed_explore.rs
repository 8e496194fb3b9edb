//! The Pareto trace on 2 to 4 ranks (threads of this process, [`Threads`]; the same code runs
//! under `mpirun` in `tests/mpi.rs`) against one process: every solve of the trace, the stress
//! term's adjoint solves included, is distributed ([`explore::trace_on`]), and the front has the
//! same points (compliance to 1e-10 relative) and the same designs, on every rank.
//!
//! The sensitivity, smoothing and threshold are split over the ranks too
//! ([`feasible::explore::local`]): the designs' densities, τ and nodal fields are compared with
//! one process's, and the split itself (owned elements disjoint and covering, layers bounded).

use std::cell::Cell;

use feasible::dist::{Communicator, Threads};
use feasible::explore::local::Local;
use feasible::explore::start::Roles;
use feasible::explore::{
    self, Extrusion, Filter, ParetoFront, Settings, Start, StressSettings, StressTerm, Term,
};
use feasible::fea::{
    Face, Load, LoadKind, Material, Method, Model, Region, SolverOptions, Support,
};
use feasible::geom::GridSpec;
use glam::DVec3;

/// An L-shaped bracket of 17 × 13 × 3 cells with a notch (an active set of 473 cells, which
/// divides by none of 2, 3, 4 evenly), held at y−, loaded at the tip of the short arm; the
/// sparse layout, multigrid with three levels.
fn bracket() -> Model {
    let dims = [17, 13, 3];
    let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).unwrap();
    let ne = dims[0] * dims[1] * dims[2];
    let active: Vec<bool> = (0..ne)
        .map(|e| {
            let (i, j, k) = (
                e % dims[0],
                (e / dims[0]) % dims[1],
                e / (dims[0] * dims[1]),
            );
            (i < 8 || j < 6) && !(i == 16 && j == 0 && k == 2)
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
            min: DVec3::new(-1.0, 11.5, -1.0),
            max: DVec3::new(2.0, 14.0, 4.0),
        },
        kind: LoadKind::Force(DVec3::new(1.0, -0.5, 0.3)),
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
    assert_eq!(
        model
            .active
            .as_ref()
            .unwrap()
            .iter()
            .filter(|&&a| a)
            .count(),
        473
    );
    model
}

fn settings() -> Settings {
    Settings {
        min_volume_fraction: 0.7,
        step: 0.05,
        max_step: 0.1,
        designs_at: vec![0.85],
        ..Settings::default()
    }
}

/// A stress p-norm term (its sensitivity needs one adjoint solve per iteration).
fn stress(model: &Model) -> Vec<Box<dyn Term>> {
    let s: StressSettings = toml::from_str("p = 6").unwrap();
    vec![Box::new(StressTerm::new(&s, model).unwrap())]
}

/// A communicator that counts this rank's halo exchanges (the distributed solver's messages).
struct Counting<'a> {
    inner: &'a Threads,
    exchanges: Cell<usize>,
}

impl Communicator for Counting<'_> {
    fn rank(&self) -> usize {
        self.inner.rank()
    }
    fn size(&self) -> usize {
        self.inner.size()
    }
    fn gather_bytes(&self, bytes: &[u8]) -> Option<Vec<Vec<u8>>> {
        self.inner.gather_bytes(bytes)
    }
    fn broadcast_bytes(&self, bytes: &mut Vec<u8>) {
        self.inner.broadcast_bytes(bytes)
    }
    fn barrier(&self) {
        self.inner.barrier()
    }
    fn abort(&self, code: i32) -> ! {
        self.inner.abort(code)
    }
    fn exchange_f64(
        &self,
        sends: &[(usize, &[f64])],
        recvs: &mut [(usize, &mut [f64])],
        overlap: &mut dyn FnMut(),
    ) {
        self.exchanges.set(self.exchanges.get() + 1);
        self.inner.exchange_f64(sends, recvs, overlap)
    }
}

/// The front on `n` ranks, from every rank, with each rank's halo exchanges.
fn on_ranks(model: &Model, n: usize, with_stress: bool) -> Vec<(ParetoFront, usize)> {
    on_ranks_filtered(model, n, with_stress, &[])
}

/// [`on_ranks`] with `filters` on the sensitivity.
fn on_ranks_filtered(
    model: &Model,
    n: usize,
    with_stress: bool,
    filters: &[Box<dyn Filter>],
) -> Vec<(ParetoFront, usize)> {
    Threads::run(n, |t| {
        let comm = Counting {
            inner: t,
            exchanges: Cell::new(0),
        };
        let mut terms = if with_stress {
            stress(model)
        } else {
            Vec::new()
        };
        let start = Start::domain(model);
        let front = explore::trace_on(
            &comm,
            model,
            &start,
            &settings(),
            &mut terms,
            filters,
            &mut |_| {},
        )
        .unwrap();
        (front, comm.exchanges.get())
    })
}

fn one_process(model: &Model, with_stress: bool) -> ParetoFront {
    one_process_filtered(model, with_stress, &[])
}

fn one_process_filtered(
    model: &Model,
    with_stress: bool,
    filters: &[Box<dyn Filter>],
) -> ParetoFront {
    let mut terms = if with_stress {
        stress(model)
    } else {
        Vec::new()
    };
    explore::trace(
        model,
        &Start::domain(model),
        &settings(),
        &mut terms,
        filters,
        &mut |_| {},
    )
    .unwrap()
}

/// The front of `n` ranks against one process's: the same points (compliance and term values to
/// 1e-10 relative, volume fractions and iteration counts equal), the same designs; and every
/// rank returned the same front, after exchanging halos.
fn assert_same_front(one: &ParetoFront, ranks: &[(ParetoFront, usize)], n: usize) {
    let front = &ranks[0].0;
    assert!(one.points.len() >= 4, "{} points", one.points.len());
    assert_eq!(front.points.len(), one.points.len(), "{n} ranks: points");
    for (p, q) in front.points.iter().zip(&one.points) {
        assert_eq!(p.volume_fraction, q.volume_fraction, "{n} ranks");
        assert_eq!(p.inner_iterations, q.inner_iterations, "{n} ranks");
        let rel = ((p.compliance - q.compliance) / q.compliance).abs();
        assert!(rel < 1e-10, "{n} ranks, vf {}: {rel:e}", p.volume_fraction);
        // τ comes from the ranks' nodal fields (one process's arithmetic on a solution equal
        // to the solver's rounding): a wrong split, layer or reduction moves it far more.
        let rel = ((p.tau - q.tau) / q.tau).abs();
        assert!(
            rel < 1e-9,
            "{n} ranks, vf {}: tau {rel:e}",
            p.volume_fraction
        );
        for (a, b) in p.terms.iter().zip(&q.terms) {
            let rel = ((a.value - b.value) / b.value).abs();
            assert!(rel < 1e-10, "{n} ranks, {}: {rel:e}", a.name);
        }
    }
    assert_eq!(front.designs.len(), one.designs.len());
    for (d, e) in front.designs.iter().zip(&one.designs) {
        let differ = d
            .density
            .iter()
            .zip(&e.density)
            .filter(|(a, b)| (*a - *b).abs() > 1e-12)
            .count();
        // No ties at the threshold on this problem: no element differs.
        assert_eq!(
            differ, 0,
            "{n} ranks, vf {}: {differ} elements differ",
            d.volume_fraction
        );
        // The whole nodal field (gathered from the ranks' layers), at every node of the box.
        let scale = e.nodal_field.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = d
            .nodal_field
            .iter()
            .zip(&e.nodal_field)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            worst <= 1e-9 * scale,
            "{n} ranks, vf {}: nodal field differs by {worst:e} (of {scale:e})",
            d.volume_fraction
        );
    }
    for (r, (other, exchanges)) in ranks.iter().enumerate() {
        assert!(
            *exchanges > 100,
            "rank {r} of {n}: {exchanges} halo exchanges"
        );
        assert_eq!(other.points.len(), front.points.len(), "rank {r} of {n}");
        for (p, q) in other.points.iter().zip(&front.points) {
            assert_eq!(
                p.compliance.to_bits(),
                q.compliance.to_bits(),
                "rank {r} of {n}"
            );
        }
        for (d, e) in other.designs.iter().zip(&front.designs) {
            assert_eq!(d.density, e.density, "rank {r} of {n}");
            assert_eq!(d.tau.to_bits(), e.tau.to_bits(), "rank {r} of {n}");
            assert_eq!(d.nodal_field, e.nodal_field, "rank {r} of {n}");
        }
    }
}

#[test]
fn the_trace_of_an_uneven_sparse_bracket_on_2_to_4_ranks_has_the_points_and_designs_of_one_process()
{
    let model = bracket();
    let one = one_process(&model, false);
    for n in 2..=4 {
        assert_same_front(&one, &on_ranks(&model, n, false), n);
    }
}

#[test]
fn with_a_stress_term_its_adjoint_solves_are_distributed_too_and_the_front_is_one_process_s() {
    let model = bracket();
    let one = one_process(&model, true);
    assert!(one.points.iter().all(|p| p.terms.len() == 1));
    for n in [2, 3] {
        assert_same_front(&one, &on_ranks(&model, n, true), n);
    }
}

/// The largest differences between two fronts of the same points: volume fraction, relative
/// compliance.
fn front_gap(a: &ParetoFront, b: &ParetoFront) -> (f64, f64) {
    assert_eq!(a.points.len(), b.points.len(), "points");
    a.points
        .iter()
        .zip(&b.points)
        .fold((0.0, 0.0), |(v, c), (p, q)| {
            (
                f64::max(v, (p.volume_fraction - q.volume_fraction).abs()),
                f64::max(c, ((p.compliance - q.compliance) / q.compliance).abs()),
            )
        })
}

#[test]
fn with_an_extrusion_filter_every_rank_filters_the_whole_field_and_the_front_is_one_process_s_up_to_ties()
 {
    // The filter's column means reach across the ranks' pieces: every rank filters the whole
    // field (see `explore::combine`). The means make the nodal values of a column equal up to
    // the rounding of the node averages: samples tie with τ, and a perturbation of the
    // solution moves them across it, after which the fixed-point loop lands elsewhere within
    // the front's resolution. The yardstick is one process's own sensitivity to that: its
    // front re-solved to 1e-12 instead of 1e-10.
    let model = bracket();
    let filters: Vec<Box<dyn Filter>> = vec![Box::new(Extrusion { axis: 2 })];
    let one = one_process_filtered(&model, false, &filters);
    assert!(one.points.len() >= 4, "{} points", one.points.len());
    let mut tight = bracket();
    tight.options.tolerance = 1e-12;
    let (dv1, dc1) = front_gap(&one_process_filtered(&tight, false, &filters), &one);
    // A sub-cell is 1/64 of an element of the 473-element start set.
    let sub = 1.0 / (64.0 * 473.0);
    assert!(
        dv1 > 0.0,
        "the yardstick moved nothing: the test would not see ties"
    );
    // Without the filter the same perturbation moves nothing (no ties there).
    let plain = one_process(&model, false);
    let tight_plain = one_process_filtered(&tight, false, &[]);
    assert_eq!(front_gap(&tight_plain, &plain).0, 0.0);
    for n in [2, 4] {
        let ranks = on_ranks_filtered(&model, n, false, &filters);
        let front = &ranks[0].0;
        let (dv, dc) = front_gap(front, &one);
        let mut cells = 0;
        assert_eq!(front.designs.len(), one.designs.len());
        for (d, e) in front.designs.iter().zip(&one.designs) {
            cells += d
                .density
                .iter()
                .zip(&e.density)
                .filter(|(a, b)| (*a - *b).abs() > 1e-12)
                .count();
        }
        eprintln!(
            "extrusion, {n} ranks: volume fractions within {:.1} sub-cells, compliance {dc:.1e} \
             (one process re-solved: {:.1} sub-cells, {dc1:.1e}); {cells} elements differ over \
             {} designs",
            dv / sub,
            dv1 / sub,
            one.designs.len()
        );
        assert!(
            dv <= 4.0 * dv1 + 2.0 * sub,
            "{n} ranks: vf {dv:e} against {dv1:e}"
        );
        assert!(
            dc <= 4.0 * dc1 + 1e-10,
            "{n} ranks: compliance {dc:e} against {dc1:e}"
        );
        for (r, (other, _)) in ranks.iter().enumerate() {
            for (d, e) in other.designs.iter().zip(&front.designs) {
                assert_eq!(d.density, e.density, "rank {r} of {n}");
                assert_eq!(d.nodal_field, e.nodal_field, "rank {r} of {n}");
            }
        }
    }
}

#[test]
fn the_ranks_own_disjoint_pieces_that_cover_the_active_set_with_three_bounded_layers() {
    let model = bracket();
    let start = Start::domain(&model);
    let roles = Roles::new(&model, &start).unwrap();
    let active = model.active.clone().unwrap();
    let changeable = roles.active.iter().filter(|&&a| a).count();
    for n in 2..=4 {
        let shares = Threads::run(n, |t| {
            let l = Local::new(t, &model, &roles);
            (
                l.owned().to_vec(),
                l.level_cells().len(),
                l.layers().clone(),
            )
        });
        let mut seen = vec![0usize; active.len()];
        for (owned, _, _) in &shares {
            owned.iter().for_each(|&e| seen[e] += 1);
        }
        for (e, &c) in seen.iter().enumerate() {
            assert_eq!(c, usize::from(active[e]), "{n} ranks, element {e}");
        }
        let level: usize = shares.iter().map(|s| s.1).sum();
        assert_eq!(level, changeable, "{n} ranks: level-set cells");
        let lat = model.lattice;
        for (r, (owned, _, layers)) in shares.iter().enumerate() {
            // ⌊473/n⌋ or ⌈473/n⌉ owned.
            assert!(owned.len() == 473 / n || owned.len() == 473_usize.div_ceil(n));
            // Layer k: the elements within k cells of an owned one along every axis (brute force).
            for (k, layer) in layers.iter().enumerate() {
                let expect: Vec<usize> = (0..lat.num_elems())
                    .filter(|&e| {
                        let c = lat.elem_coords(e);
                        owned.iter().any(|&o| {
                            let d = lat.elem_coords(o);
                            (0..3).all(|a| c[a].abs_diff(d[a]) <= k + 1)
                        })
                    })
                    .collect();
                assert_eq!(layer, &expect, "rank {r} of {n}, layer {}", k + 1);
            }
        }
    }
}

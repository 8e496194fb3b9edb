//! The cycle shape: how a multigrid level solves its coarse-level problem (V or W-cycle),
//! shared by the dense [`crate::fea::multigrid::Hierarchy`] and the sparse
//! [`crate::fea::active::ActiveHierarchy`].
//!
//! A cycle on level `l` smooths, restricts the residual, asks level `l + 1` for an
//! approximate solution of `A_{l+1} x = b` ([`solve_coarse`]), prolongates it and smooths again.
//! What [`solve_coarse`] does on level `m = l + 1` is the cycle shape:
//! - [`Cycle::V`]: one cycle on level `m` (the classic V-cycle, the default).
//! - [`Cycle::W`]: two stationary cycles on level `m`, the second on the residual of the first
//!   (`x = B b`, then `x += B (b − A x)`; the W-cycle, `γ = 2`, of Hackbusch, "Multi-grid methods
//!   and applications", 1985, §2.4), so level `l` is visited `2^(l−1)` times per fine cycle.
//!
//! Invariants: the coarsest level is always solved directly, whatever the shape; a level's
//! answer is zero at its masked dofs (the smoothers', the transfers' and the direct solve's
//! masks keep it so); the preconditioner stays a fixed linear operator, so the outer CG stays
//! the plain one. The W step's operator `2B − BAB` is symmetric when `B` is, and positive
//! definite when `B` is and `λ(BA) ⊂ (0, 2)` (its eigenvalues are `1 − (1 − μ)²`, `μ ∈ λ(BA)`);
//! the symmetric V-cycle with an exact coarsest solve has `λ(BA) ⊂ (0, 1]` whenever its
//! Chebyshev smoothers' error polynomials are bounded by 1 on the level's spectrum (their
//! interval's upper end covers `λ_max`, [`crate::fea::multigrid::chebyshev::SAFETY`]). The
//! tests below check symmetry, positivity, the same `B x` on both layouts and CG against the
//! direct solver.
//!
//! Measured (issue #23, note s7; release, 2 loaded cores, run back to back): on the rocker
//! arm's 1 mm front to vf 0.4 (64 solves, the same front), W takes 2,492 CG iterations against
//! V's 3,175 (largest 164 / 214, median 25 / 35) in 46.0 s of CPU against 44.9 s: a W
//! iteration costs about 1.3 V iterations, so W is a wash in CPU and V stays the default. Neither
//! shape can reach the 3× box goal there: with the first coarse level solved exactly
//! (`max_coarse_dofs = 30000`, a two-grid method) the stored vf 0.70 design still needs 780
//! iterations (788 with the V-cycle), so the slow modes are missing from the first coarse
//! *space*, not solved badly by the levels below it. With `deflate_pieces = true` the same design
//! takes 220 (V), 187 (W) and 124 (two-grid) iterations: once the loose pieces are deflated the
//! lower levels matter, and W recovers a third of the gap to the exact two-grid method.
//!
//! Tried and not kept: the K-cycle (two flexible-CG steps per coarse level, Notay and
//! Vassilevski, "Recursive Krylov-based multigrid cycles", 2008) with a flexible
//! (Polak–Ribière) outer CG. On a solid box it saved one iteration in 14; on the stored vf 0.70
//! design (dense layout) it took 3,232 iterations against the V-cycle's 787: the truncated
//! flexible CG loses the superlinear convergence that plain CG gets from the design's isolated
//! small eigenvalues.

/// The cycle shape (`[solver] cycle`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Cycle {
    /// One visit of each coarse level per cycle (the default).
    V,
    /// Two stationary visits per coarse level (`2^(l−1)` visits of level `l`).
    W,
}

impl Cycle {
    /// The `[solver] cycle` value naming this shape.
    pub fn key(self) -> &'static str {
        match self {
            Cycle::V => "v",
            Cycle::W => "w",
        }
    }
}

/// Work vectors of one coarse level's W step (allocated on first use).
#[derive(Default)]
pub(crate) struct Residual {
    /// `A x` after the first cycle.
    ax: Vec<f64>,
    /// The residual `b − A x` after the first cycle.
    r: Vec<f64>,
    /// The second cycle's answer.
    e: Vec<f64>,
}

/// What [`solve_coarse`] needs of a hierarchy.
pub(crate) trait Levels {
    /// Number of levels, fine included.
    fn num_levels(&self) -> usize;
    /// `y = A_m x` on coarse level `m ≥ 1` (zero or identity rows at masked dofs: `x` is zero
    /// there, so `y` is too).
    fn apply(&self, m: usize, x: &[f64], y: &mut [f64]);
    /// One cycle (or, on the coarsest level, the direct solve) for `A_m x = b` from `x = 0`;
    /// `t` is scratch of level `m`'s length.
    fn cycle(&mut self, m: usize, b: &[f64], x: &mut [f64], t: &mut [f64]);
    /// Level `m`'s work vectors.
    fn residual(&mut self, m: usize) -> &mut Residual;
}

/// An approximate solution of `A_m x = b` on coarse level `m ≥ 1` by the cycle shape `shape`
/// (the module docs); `t` is scratch of level `m`'s length.
pub(crate) fn solve_coarse<H: Levels>(
    h: &mut H,
    shape: Cycle,
    m: usize,
    b: &[f64],
    x: &mut [f64],
    t: &mut [f64],
) {
    h.cycle(m, b, x, t);
    if shape == Cycle::V || m + 1 >= h.num_levels() {
        return;
    }
    let n = b.len();
    let mut w = std::mem::take(h.residual(m));
    for v in [&mut w.ax, &mut w.r, &mut w.e] {
        v.resize(n, 0.0);
    }
    h.apply(m, x, &mut w.ax);
    for (r, (bi, ai)) in w.r.iter_mut().zip(b.iter().zip(&w.ax)) {
        *r = bi - ai;
    }
    h.cycle(m, &w.r, &mut w.e, t);
    for (xi, ei) in x.iter_mut().zip(&w.e) {
        *xi += ei;
    }
    *h.residual(m) = w;
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::fea::active::{ActiveHierarchy, ActiveLevel, BrickSet};
    use crate::fea::deflation::tests::cantilever;
    use crate::fea::lattice::Lattice;
    use crate::fea::multigrid::{Hierarchy, MultigridOptions, SymbolicCache};
    use crate::fea::operator::FineOperator;
    use crate::fea::{Layout, Method, Model, SolverOptions, solve_with};

    /// A thin-member design: bars one cell thick along x (at `j, k ≡ 1 mod 3`), two void cells
    /// apart, held by solid blocks at both ends; everything else void (1e-6). The bars are
    /// thinner than every coarse cell, as the rocker arm's skins and struts are.
    pub(crate) fn thin_bars(lat: &Lattice) -> Vec<f64> {
        let [nx, ny, nz] = lat.elems;
        let mut s = vec![1e-6; lat.num_elems()];
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if (j % 3 == 1 && k % 3 == 1) || i < 2 || i + 2 >= nx {
                        s[lat.elem(i, j, k)] = 1.0;
                    }
                }
            }
        }
        s
    }

    /// The sparse fine level of a model on every cell of its box, with its data in compact
    /// order.
    pub(crate) struct WholeBox {
        /// The level: every box cell active.
        pub(crate) level: ActiveLevel,
        /// Per compact dof, its box dof.
        pub(crate) box_dof: Vec<usize>,
        /// Per compact dof, whether the model fixes it.
        pub(crate) fixed: Vec<bool>,
        /// Per compact element, the design `scale`'s value (given in box order).
        pub(crate) compact: Vec<f64>,
    }

    /// [`WholeBox`] for `model` and the box-order design `scale`.
    pub(crate) fn whole_box(model: &Model, scale: &[f64]) -> WholeBox {
        let lat = model.lattice;
        let set = BrickSet::from_mask(lat.dim, lat.elems, &vec![true; lat.num_elems()]);
        let level = ActiveLevel::new(lat, set).unwrap();
        let d = lat.dim;
        let box_dof: Vec<usize> = (0..level.num_dofs())
            .map(|i| d * level.node_box(i / d) + i % d)
            .collect();
        let mask = model.fixed_mask();
        let fixed = box_dof.iter().map(|&b| mask[b]).collect();
        let compact = (0..level.num_elems())
            .map(|e| scale[level.elem_box(e)])
            .collect();
        WholeBox {
            level,
            box_dof,
            fixed,
            compact,
        }
    }

    /// The model's solver options with `cycle` and a coarsest level of at most 200 dofs.
    fn with_cycle(model: &Model, cycle: Cycle) -> SolverOptions {
        let mut o = model.options;
        o.multigrid.cycle = cycle;
        o.multigrid.max_coarse_dofs = 200;
        o
    }

    /// A pseudo-random vector, zero at the fixed dofs.
    fn vector(model: &Model, seed: usize) -> Vec<f64> {
        (0..model.num_dofs())
            .map(|i| {
                if model.fixed_mask()[i] {
                    0.0
                } else {
                    (((i * 7919 + seed * 104_729) % 1000) as f64 / 500.0) - 1.0
                }
            })
            .collect()
    }

    /// `B x` for each of `xs` by the dense and by the sparse hierarchy of `opts` (the sparse one
    /// on every cell, mapped back to box numbering), on design `scale`.
    fn preconditioned(
        model: &Model,
        scale: &[f64],
        opts: &MultigridOptions,
        xs: &[Vec<f64>],
    ) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let lat = model.lattice;
        let n = model.num_dofs();
        let op = FineOperator {
            lat,
            ke: &model.element.stiffness,
            scale,
            fixed: &model.fixed,
        };
        let mut dense =
            Hierarchy::new(&op, &model.fixed_mask(), opts, &SymbolicCache::default()).unwrap();
        assert!(dense.num_levels() >= 3, "{}", dense.num_levels());
        let WholeBox {
            level,
            box_dof,
            fixed,
            compact,
        } = whole_box(model, scale);
        let mut sparse =
            ActiveHierarchy::new(level, &model.element.stiffness, fixed, opts).unwrap();
        sparse.set_design(&compact).unwrap();
        let mut out = (Vec::new(), Vec::new());
        for x in xs {
            let mut z = vec![0.0; n];
            dense.precondition(&op, x, &mut z);
            out.0.push(z);
            let xc: Vec<f64> = box_dof.iter().map(|&b| x[b]).collect();
            let (mut zc, mut t) = (vec![0.0; xc.len()], vec![0.0; xc.len()]);
            sparse.precondition(&xc, &mut zc, &mut t);
            let mut z = vec![0.0; n];
            for (k, &b) in box_dof.iter().enumerate() {
                z[b] = zc[k];
            }
            out.1.push(z);
        }
        out
    }

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(a, b)| a * b).sum()
    }

    /// `[solver] cycle` reads "v" and "w" and refuses anything else (the key's documented values).
    #[test]
    fn the_solver_cycle_key_reads_v_and_w_and_refuses_other_values() {
        let read = |v: &str| {
            toml::from_str::<crate::problem::spec::SolverSpec>(&format!("cycle = \"{v}\""))
        };
        assert_eq!(read("v").unwrap().cycle, Some(Cycle::V));
        assert_eq!(read("w").unwrap().cycle, Some(Cycle::W));
        assert!(read("k").is_err());
        assert_eq!(Cycle::W.key(), "w");
    }

    /// The W-cycle is a symmetric positive definite operator on both layouts (`yᵀ B x = xᵀ B y`
    /// to 1e-10, `xᵀ B x > 0`), the two layouts give the same `B x` (to single-precision
    /// coarse storage), and it is not the V-cycle: for `x = A y`, `B_W x` and `B_V x` (both
    /// near `y`) differ by over 1% of `y`.
    #[test]
    fn the_w_cycle_is_symmetric_positive_definite_and_the_same_on_both_layouts() {
        let model = cantilever([16, 8, 8], Layout::Dense);
        let scale = thin_bars(&model.lattice);
        let y = vector(&model, 3);
        let mut ay = vec![0.0; y.len()];
        FineOperator {
            lat: model.lattice,
            ke: &model.element.stiffness,
            scale: &scale,
            fixed: &model.fixed,
        }
        .apply(&y, &mut ay);
        let xs = [vector(&model, 1), vector(&model, 2), ay];
        let w = with_cycle(&model, Cycle::W).multigrid;
        let v = with_cycle(&model, Cycle::V).multigrid;
        let (wd, ws) = preconditioned(&model, &scale, &w, &xs);
        let (vd, _) = preconditioned(&model, &scale, &v, &xs);
        for (what, b) in [("dense", &wd), ("sparse", &ws)] {
            let (a, c) = (dot(&xs[1], &b[0]), dot(&xs[0], &b[1]));
            assert!(
                (a - c).abs() <= 1e-10 * a.abs().max(c.abs()),
                "{what}: {a} vs {c}"
            );
            for (x, bx) in xs.iter().zip(b.iter()) {
                assert!(dot(x, bx) > 0.0, "{what}");
            }
        }
        let diff = |a: &[f64], b: &[f64]| {
            let d = a.iter().zip(b).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
            (d / dot(b, b)).sqrt()
        };
        for k in 0..3 {
            assert!(diff(&ws[k], &wd[k]) < 1e-5, "{}", diff(&ws[k], &wd[k]));
        }
        let (near_w, near_v) = (diff(&wd[2], &y), diff(&vd[2], &y));
        let apart = diff(&wd[2], &vd[2]) * dot(&vd[2], &vd[2]).sqrt() / dot(&y, &y).sqrt();
        eprintln!("|B_W A y − y| {near_w:.3e}, |B_V A y − y| {near_v:.3e}, apart {apart:.3e}");
        assert!(apart > 1e-2, "{apart}");
    }

    /// CG preconditioned by the W-cycle reaches the direct solver's displacements to 1e-9 on
    /// the thin-bar design, on both layouts, in fewer iterations than the V-cycle.
    #[test]
    fn cg_with_the_w_cycle_reaches_the_direct_solution_in_fewer_iterations_than_the_v_cycle() {
        for layout in [Layout::Dense, Layout::Sparse] {
            let base = cantilever([24, 8, 8], layout);
            let scale = thin_bars(&base.lattice);
            let mut direct = base.options;
            direct.method = Method::Direct;
            let reference = solve_with(&base, &scale, None, &direct).unwrap();
            let u = reference.cases[0].displacement.to_box();
            let mut iterations = Vec::new();
            for cycle in [Cycle::V, Cycle::W] {
                let mut o = with_cycle(&base, cycle);
                o.tolerance = 1e-13;
                let s = solve_with(&base, &scale, None, &o).unwrap();
                let got = s.cases[0].displacement.to_box();
                let err = got
                    .iter()
                    .zip(u)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let big = u.iter().map(|v| v.abs()).fold(0.0, f64::max);
                assert!(err <= 1e-9 * big, "{layout:?} {cycle:?}: {err} of {big}");
                iterations.push(s.iterations());
            }
            eprintln!(
                "{layout:?}: V {} W {} CG iterations",
                iterations[0], iterations[1]
            );
            assert!(iterations[1] < iterations[0], "{layout:?}: {iterations:?}");
        }
    }
}

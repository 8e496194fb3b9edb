//! The cycle shape: how a multigrid level solves its coarse-level problem (V, W or K-cycle),
//! shared by the dense [`crate::fea::multigrid::Hierarchy`] and the sparse
//! [`crate::fea::active::ActiveHierarchy`].
//!
//! A cycle on level `l` smooths, restricts the residual, asks level `l + 1` for an
//! approximate solution of `A_{l+1} x = b` ([`solve_coarse`]), prolongates it and smooths again.
//! What [`solve_coarse`] does on level `m = l + 1` is the cycle shape:
//! - [`Cycle::V`]: one cycle on level `m` (the classic V-cycle).
//! - [`Cycle::W`]: two stationary cycles on level `m`, the second on the residual of the first
//!   (`x = B b`, `x += B (b − A x)`; Hackbusch, "Multi-grid methods and applications", 1985,
//!   §2.4). The operator `2B − BAB` is symmetric, and positive definite because the V-cycle's
//!   error propagator `I − BA` has its spectrum in `[0, 1)` in the `A` inner product; the outer CG
//!   stays the plain one.
//! - [`Cycle::K`]: two steps of flexible CG on level `m`, preconditioned by one cycle there
//!   (the K-cycle of Notay and Vassilevski, "Recursive Krylov-based multigrid cycles", Numer.
//!   Linear Algebra Appl. 15, 2008, Algorithm 2.1; the second step is skipped when the first
//!   reduced the residual below [`K_THRESHOLD`] of its start). The step lengths depend on the
//!   residual, so the preconditioner is *not* linear: the outer CG must be flexible
//!   (Polak–Ribière `β`, Notay, "Flexible conjugate gradients", SIAM J. Sci. Comput. 22, 2000);
//!   [`Cycle::flexible`] says so and [`crate::fea::solve`]'s CG switches on it. The coarse
//!   Krylov steps adapt to the coarse operator's small eigenvalues (the bending of members
//!   thinner than the coarse cells, which the coarse levels represent badly), which a fixed
//!   polynomial such as the W-cycle's does not.
//!
//! Invariants: the coarsest level is always solved directly, whatever the shape; a level's
//! answer is zero at its masked dofs (the cycle's, the smoothers' and the transfers' masks); a
//! zero right-hand side gives a zero answer. V and W are fixed symmetric positive definite
//! operators; K is a nonlinear one, bounded for any SPD `A` since each step minimises the
//! `A`-norm of the error over a Krylov space that contains the V-cycle's answer.

use crate::fea::operator::dot;

/// The cycle shape (`[solver] cycle`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Cycle {
    /// One visit of each coarse level per cycle (the default).
    V,
    /// Two stationary visits per coarse level (`2^l` visits of level `l`).
    W,
    /// Two flexible-CG steps per coarse level, each preconditioned by one cycle there
    /// (nonlinear: the outer CG is flexible).
    K,
}

impl Cycle {
    /// Whether the preconditioner is nonlinear, so that the outer CG must be flexible.
    pub fn flexible(self) -> bool {
        self == Cycle::K
    }

    /// The `[solver] cycle` value naming this shape.
    pub fn key(self) -> &'static str {
        match self {
            Cycle::V => "v",
            Cycle::W => "w",
            Cycle::K => "k",
        }
    }
}

/// The K-cycle takes its second step only when the first left more than this share of the
/// residual's norm (Notay and Vassilevski's `t = 0.25`).
pub const K_THRESHOLD: f64 = 0.25;

/// Work vectors of one coarse level's W or K step (allocated on first use).
#[derive(Default)]
pub(crate) struct Krylov {
    /// First direction `c₁` (K), or the first cycle's answer (W).
    c1: Vec<f64>,
    /// `A c₁` (K), or the residual after the first cycle (W).
    v1: Vec<f64>,
    /// Second direction `c₂`, or the second cycle's answer.
    c2: Vec<f64>,
    /// `A c₂`.
    v2: Vec<f64>,
    /// The residual after the first step.
    r: Vec<f64>,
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
    /// Level `m`'s work vectors, lent out.
    fn krylov(&mut self, m: usize) -> &mut Krylov;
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
    if shape == Cycle::V || m + 1 >= h.num_levels() {
        h.cycle(m, b, x, t);
        return;
    }
    let n = b.len();
    let mut k = std::mem::take(h.krylov(m));
    for v in [&mut k.c1, &mut k.v1, &mut k.c2, &mut k.v2, &mut k.r] {
        v.resize(n, 0.0);
    }
    match shape {
        Cycle::V => unreachable!("handled above"),
        Cycle::W => {
            h.cycle(m, b, x, t);
            h.apply(m, x, &mut k.v1);
            for (r, (bi, ai)) in k.r.iter_mut().zip(b.iter().zip(&k.v1)) {
                *r = bi - ai;
            }
            h.cycle(m, &k.r, &mut k.c2, t);
            for (xi, ei) in x.iter_mut().zip(&k.c2) {
                *xi += ei;
            }
        }
        Cycle::K => k_step(h, m, b, x, t, &mut k),
    }
    *h.krylov(m) = k;
}

/// Notay and Vassilevski's two flexible-CG steps (module docs), into `x`.
fn k_step<H: Levels>(
    h: &mut H,
    m: usize,
    b: &[f64],
    x: &mut [f64],
    t: &mut [f64],
    k: &mut Krylov,
) {
    h.cycle(m, b, &mut k.c1, t);
    h.apply(m, &k.c1, &mut k.v1);
    let rho1 = dot(&k.c1, &k.v1);
    let alpha1 = dot(&k.c1, b);
    if !(rho1 > 0.0 && rho1.is_finite()) {
        // A zero right-hand side (or a cycle that gave nothing): the answer is zero.
        x.fill(0.0);
        return;
    }
    let s1 = alpha1 / rho1;
    for (r, (bi, vi)) in k.r.iter_mut().zip(b.iter().zip(&k.v1)) {
        *r = bi - s1 * vi;
    }
    let (rn, bn) = (dot(&k.r, &k.r), dot(b, b));
    if rn <= K_THRESHOLD * K_THRESHOLD * bn {
        for (xi, ci) in x.iter_mut().zip(&k.c1) {
            *xi = s1 * ci;
        }
        return;
    }
    h.cycle(m, &k.r, &mut k.c2, t);
    h.apply(m, &k.c2, &mut k.v2);
    let gamma = dot(&k.c2, &k.v1);
    let beta = dot(&k.c2, &k.v2);
    let alpha2 = dot(&k.c2, &k.r);
    let rho2 = beta - gamma * gamma / rho1;
    if !(rho2 > 0.0 && rho2.is_finite()) {
        // c₂ adds no new direction: the first step is the answer.
        for (xi, ci) in x.iter_mut().zip(&k.c1) {
            *xi = s1 * ci;
        }
        return;
    }
    let a1 = s1 - gamma * alpha2 / (rho1 * rho2);
    let a2 = alpha2 / rho2;
    for (xi, (c1, c2)) in x.iter_mut().zip(k.c1.iter().zip(&k.c2)) {
        *xi = a1 * c1 + a2 * c2;
    }
}

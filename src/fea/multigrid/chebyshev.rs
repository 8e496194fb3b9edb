//! Chebyshev–Jacobi smoothing: a polynomial in `D⁻¹A` that damps the upper part of its spectrum, with the bound found by Lanczos.
//!
//! Damped Jacobi `x += ω D⁻¹ (b − A x)` diverges on every mode with `ω λ > 2`, λ an eigenvalue
//! of `D⁻¹A`. On a solid box λ_max ≈ 3.43 (3D H8, ν = 0.342: ω λ = 2.06, a few boundary modes
//! just past the bound), on a real part it is larger wherever a node hangs on by few elements
//! (thin members, cells joined by an edge, the boundary of a mesh domain: 3.8 on the rocker arm,
//! 6.0 on the cow); there Jacobi *amplifies* error, and more sweeps make the V-cycle worse (the
//! rocker arm: 93 CG iterations with one sweep, 227 with two, 340 with four). A Chebyshev smoother of degree k (Adams, Brezina, Hu,
//! Tuminaro 2003, "Parallel multigrid smoothing: polynomial versus Gauss–Seidel") takes the
//! eigenvalue interval `[λ_max / RATIO, 1.1 λ_max]` from an estimate of the level's own
//! `λ_max(D⁻¹A)`, so it damps every mode of that interval for any geometry.
//!
//! Invariants: the smoother is a fixed polynomial `x = p(D⁻¹A) D⁻¹ b` (from `x = 0`, and the
//! same error propagator from any `x`), self-adjoint in the `A` inner product; pre- and
//! post-smoothing by it keep the V-cycle symmetric, as CG needs. Masked dofs have `D⁻¹ = 0` and
//! stay zero. The estimate is deterministic: a fixed pseudo-random start, fixed step count.
//!
//! The estimate: `STEPS` steps of Jacobi-preconditioned CG on `A x = v` give the Lanczos
//! tridiagonal of `D⁻¹A` (Saad, "Iterative methods for sparse linear systems", §6.7.3); its
//! largest eigenvalue (by Sturm bisection) is a lower bound of λ_max that is sharp for the
//! isolated top eigenvalues, which are what Jacobi gets wrong.

use crate::fea::operator::dot;

/// The interval's lower end is `λ_max / RATIO`: modes below it are left to the coarse level.
pub const RATIO: f64 = 20.0;
/// The interval's upper end is `SAFETY · λ̂_max` (the Lanczos estimate is a lower bound).
pub const SAFETY: f64 = 1.1;
/// Lanczos steps of the eigenvalue estimate.
pub const STEPS: usize = 12;

/// The eigenvalue interval of one level's smoother.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Lower end of the damped interval.
    pub lower: f64,
    /// Upper end: above every eigenvalue of `D⁻¹A`, with [`SAFETY`].
    pub upper: f64,
}

impl Bounds {
    /// The interval for an estimate `lambda_max` of λ_max(D⁻¹A).
    pub fn from_estimate(lambda_max: f64) -> Self {
        let upper = SAFETY * lambda_max;
        Self {
            lower: upper / RATIO,
            upper,
        }
    }
}

/// The largest eigenvalue of `D⁻¹A` estimated by [`STEPS`] Lanczos steps (CG preconditioned by
/// `inv_diag`), from a fixed pseudo-random start that is zero at `mask`ed dofs; `apply` is
/// `y = A x`. Returns 1 for an empty or fully masked level.
pub fn estimate_lambda_max(
    apply: impl FnMut(&[f64], &mut [f64]),
    inv_diag: &[f32],
    mask: &[bool],
) -> f64 {
    estimate_lambda_max_with(apply, inv_diag, mask, |i| i as u64, |v| v)
}

/// [`estimate_lambda_max`] for a piece of a distributed vector: the start at dof `i` is the
/// pseudo-random value of `seed(i)` (a global index), and `sum` completes every local dot
/// product over the ranks (identity for one process).
pub fn estimate_lambda_max_with(
    mut apply: impl FnMut(&[f64], &mut [f64]),
    inv_diag: &[f32],
    mask: &[bool],
    seed: impl Fn(usize) -> u64,
    sum: impl Fn(f64) -> f64,
) -> f64 {
    let n = inv_diag.len();
    let dot = |a: &[f64], b: &[f64]| sum(dot(a, b));
    let mut r: Vec<f64> = (0..n)
        .map(|i| if mask[i] { 0.0 } else { unit_hash(seed(i)) })
        .collect();
    let mut z: Vec<f64> = r
        .iter()
        .zip(inv_diag)
        .map(|(v, &d)| v * f64::from(d))
        .collect();
    let mut p = z.clone();
    let mut q = vec![0.0; n];
    let mut rz = dot(&r, &z);
    if rz.is_nan() || rz <= 0.0 {
        return 1.0;
    }
    // Lanczos tridiagonal: diagonal `a`, off-diagonal `b`.
    let (mut a, mut b) = (Vec::with_capacity(STEPS), Vec::with_capacity(STEPS));
    let (mut alpha_prev, mut beta_prev) = (0.0, 0.0);
    for step in 0..STEPS {
        apply(&p, &mut q);
        let pq = dot(&p, &q);
        if !(pq > 0.0 && pq.is_finite()) {
            break;
        }
        let alpha = rz / pq;
        a.push(if step == 0 {
            1.0 / alpha
        } else {
            1.0 / alpha + beta_prev / alpha_prev
        });
        for i in 0..n {
            r[i] -= alpha * q[i];
            z[i] = r[i] * f64::from(inv_diag[i]);
        }
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        if step + 1 == STEPS || !(beta > 0.0 && beta.is_finite()) {
            break;
        }
        b.push(beta.sqrt() / alpha);
        for (pi, zi) in p.iter_mut().zip(&z) {
            *pi = zi + beta * *pi;
        }
        (alpha_prev, beta_prev, rz) = (alpha, beta, rz_new);
    }
    b.truncate(a.len().saturating_sub(1));
    if a.is_empty() {
        return 1.0;
    }
    largest_eigenvalue(&a, &b)
}

/// The largest eigenvalue of the symmetric tridiagonal matrix with diagonal `a` and
/// off-diagonal `b` (`b.len() == a.len() − 1`), by bisection on the Sturm count inside the
/// Gershgorin interval, to a relative 1e-10.
pub fn largest_eigenvalue(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len();
    let off = |i: usize| -> f64 {
        let l = if i > 0 { b[i - 1].abs() } else { 0.0 };
        let r = if i + 1 < n { b[i].abs() } else { 0.0 };
        l + r
    };
    let lo0 = (0..n).map(|i| a[i] - off(i)).fold(f64::INFINITY, f64::min);
    let hi0 = (0..n)
        .map(|i| a[i] + off(i))
        .fold(f64::NEG_INFINITY, f64::max);
    // Number of eigenvalues below x (Sturm sequence of the LDLᵀ pivots).
    let below = |x: f64| -> usize {
        let mut count = 0;
        let mut d = 1.0;
        for i in 0..n {
            let bb = if i > 0 { b[i - 1] * b[i - 1] } else { 0.0 };
            d = a[i] - x - bb / d;
            if d == 0.0 {
                d = -f64::EPSILON * (x.abs() + 1.0);
            }
            if d < 0.0 {
                count += 1;
            }
        }
        count
    };
    let (mut lo, mut hi) = (lo0, hi0);
    while hi - lo > 1e-10 * hi.abs().max(lo.abs()).max(f64::MIN_POSITIVE) {
        let mid = 0.5 * (lo + hi);
        if below(mid) < n { lo = mid } else { hi = mid }
    }
    hi
}

/// A deterministic value in [−1, 1) from an index (splitmix64).
fn unit_hash(i: u64) -> f64 {
    let mut z = i.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// The three-term recurrence of the Chebyshev smoother over `bounds`: per step `k ≥ 1`, the
/// weights `(c_old, c_res)` of `d_k = c_old d_{k−1} + c_res D⁻¹ r_k`; step 0 is
/// `d_0 = D⁻¹ r_0 / θ`.
#[derive(Clone, Copy, Debug)]
pub struct Recurrence {
    theta: f64,
    delta: f64,
    sigma: f64,
    rho: f64,
}

impl Recurrence {
    /// The recurrence for `bounds`, before its first step.
    pub fn new(bounds: Bounds) -> Self {
        let theta = 0.5 * (bounds.upper + bounds.lower);
        let delta = 0.5 * (bounds.upper - bounds.lower);
        let sigma = theta / delta;
        Self {
            theta,
            delta,
            sigma,
            rho: 1.0 / sigma,
        }
    }

    /// The factor of `D⁻¹ r_0` in the first direction.
    pub fn first(&self) -> f64 {
        1.0 / self.theta
    }

    /// The weights `(c_old, c_res)` of the next direction.
    pub fn step(&mut self) -> (f64, f64) {
        let rho_new = 1.0 / (2.0 * self.sigma - self.rho);
        let w = (rho_new * self.rho, 2.0 * rho_new / self.delta);
        self.rho = rho_new;
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tridiagonal of the 1D Laplacian has the eigenvalues 2 − 2 cos(kπ/(n+1)).
    #[test]
    fn the_bisection_finds_the_top_eigenvalue_of_the_1d_laplacian() {
        for n in [1usize, 2, 5, 40] {
            let a = vec![2.0; n];
            let b = vec![-1.0; n.saturating_sub(1)];
            let exact = 2.0 - 2.0 * (n as f64 * std::f64::consts::PI / (n as f64 + 1.0)).cos();
            let got = largest_eigenvalue(&a, &b);
            assert!(
                (got - exact).abs() < 1e-9 * exact,
                "n {n}: {got} vs {exact}"
            );
        }
    }

    /// A diagonal matrix with one isolated large entry: Lanczos finds it within 1%, and never
    /// above it (it is a Ritz value; the bisection stops within 1e-10 above).
    #[test]
    fn lanczos_finds_an_isolated_top_eigenvalue_from_below() {
        let n = 500;
        let diag: Vec<f64> = (0..n)
            .map(|i| {
                if i == 377 {
                    9.0
                } else {
                    1.0 + (i % 7) as f64 * 0.1
                }
            })
            .collect();
        let inv = vec![1.0f32; n];
        let mask = vec![false; n];
        let est = estimate_lambda_max(
            |x, y| {
                for i in 0..n {
                    y[i] = diag[i] * x[i];
                }
            },
            &inv,
            &mask,
        );
        assert!(est <= 9.0 * (1.0 + 1e-9) && est > 0.99 * 9.0, "{est}");
    }

    /// The polynomial smoother contracts every eigenmode of the interval: on a diagonal
    /// operator, k steps from zero leave an error factor |1 − λ p(λ)| below the Chebyshev bound
    /// at every λ in [lower, upper], while damped Jacobi with ω = 0.6 grows at λ = 4.
    #[test]
    fn chebyshev_damps_the_whole_interval_where_jacobi_diverges() {
        let bounds = Bounds::from_estimate(4.0);
        for k in 1..=4usize {
            let mut worst: f64 = 0.0;
            for s in 0..=200 {
                let lam = bounds.lower + (bounds.upper - bounds.lower) * s as f64 / 200.0;
                // Scalar smoother for b = λ·1 (x* = 1), from x = 0.
                let mut rec = Recurrence::new(bounds);
                let mut x = 0.0;
                let mut d = rec.first() * lam;
                x += d;
                for _ in 1..k {
                    let r = lam - lam * x;
                    let (co, cr) = rec.step();
                    d = co * d + cr * r;
                    x += d;
                }
                worst = worst.max((1.0 - x).abs());
            }
            // The Chebyshev bound 1 / T_k(σ) at σ = θ/δ.
            let theta = 0.5 * (bounds.upper + bounds.lower);
            let delta = 0.5 * (bounds.upper - bounds.lower);
            let sigma: f64 = theta / delta;
            let tk = (k as f64 * sigma.acosh()).cosh();
            assert!(worst <= 1.0 / tk + 1e-12, "k {k}: {worst} vs {}", 1.0 / tk);
            assert!(worst < 1.0);
        }
        let jacobi = (1.0f64 - 0.6 * 4.0).abs();
        assert!(jacobi > 1.0);
    }
}

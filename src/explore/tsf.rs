//! Topological sensitivity of the compliance J = fᵀu: the increase of J per unit measure of a small traction-free hole, from the stress at its centre.
//!
//! For a design Ω and a point x inside it, 𝒯(x) = lim_{ε→0} (J(Ω − B_ε(x)) − J(Ω)) / |B_ε|
//! (paper eq. 75); |B_ε| is the hole's volume (area × thickness in 2D). Under fixed loads J is
//! twice the strain energy, and 𝒯 ≥ 0: holes never stiffen. With σ the stress at x and
//! σ:σ = σ_ij σ_ij:
//!
//! * **2D plane stress, circular hole** (Suresh 2010, "A 199-line Matlab code for
//!   Pareto-optimal tracing", from Novotny et al.): 𝒯 = 4/(1+ν) σ:ε − (1−3ν)/(1−ν²) tr σ tr ε,
//!   which with ε = ((1+ν)σ − ν tr σ 1)/E, tr ε = (1−ν) tr σ/E reduces to
//!   **𝒯 = (4 σ:σ − (tr σ)²)/E** (in-plane components only).
//! * **2D plane strain.** The in-plane constitutive law ε = ((1+ν)σ − ν(1+ν) tr σ 1)/E is the
//!   plane-stress law of E' = E/(1−ν²), ν' = ν/(1−ν) ((1+ν')/E' = (1+ν)/E, ν'/E' = ν(1+ν)/E), and
//!   σ_zz ε_zz = 0, so the in-plane boundary-value problem, its energy and J are those of plane
//!   stress with (E', ν'): **𝒯 = (1−ν²)(4 σ:σ − (tr σ)²)/E** with the in-plane σ.
//! * **3D, spherical cavity** (Novotny, Feijóo, Taroco, Padra 2007, "Topological sensitivity
//!   analysis for three-dimensional linear elasticity problem", paper ref. [78]):
//!   **𝒯 = 3(1−ν)/(2E(7−5ν)) · (10(1+ν) σ:σ − (1+5ν)(tr σ)²)**. Sources state it for the
//!   total potential (= −½ J) or the strain energy (½ J): this is the value for J, checked
//!   against the dilute limits of porous elasticity (Eshelby; e.g. Nemat-Nasser & Hori):
//!   K_eff = K(1 − f (3K+4μ)/(4μ)) and μ_eff = μ(1 − 15(1−ν)/(7−5ν) f) give, for J per volume
//!   p²/K (hydrostatic p) and τ²/μ (shear τ), dJ/df = 9(1−ν)p²/(2E) and
//!   30(1−ν²)τ²/(E(7−5ν)), which the formula reproduces. The 2D formula is *not* a 3D one: for
//!   uniaxial stress it gives 3σ²/E against the sphere's ≈ 2.0σ²/E at ν = 0.3.
//!
//! **Per element.** The stress of an element with stiffness scale s is s D ε (the element-centre
//! stress the FE post-processing reports); the element's sensitivity is 𝒯(D ε) · s, i.e. the
//! formula in Suresh's σ:ε form with that scaled stress and the element's own strain. It is the
//! hole sensitivity inside solid elements (s = 1), proportional to the element's strain
//! energy density in cut ones, and nearly zero in void. Load cases add, with weights.

use rayon::prelude::*;

use crate::fea::{Material, Model, Plane};

/// σ:σ and tr σ of a Voigt stress (2D: xx, yy, xy; 3D: xx, yy, zz, yz, xz, xy; shear as tensor components).
#[inline]
fn invariants(sigma: &[f64]) -> (f64, f64) {
    if sigma.len() == 3 {
        let [x, y, xy] = [sigma[0], sigma[1], sigma[2]];
        (x * x + y * y + 2.0 * xy * xy, x + y)
    } else {
        let n = sigma[0] * sigma[0] + sigma[1] * sigma[1] + sigma[2] * sigma[2];
        let s = sigma[3] * sigma[3] + sigma[4] * sigma[4] + sigma[5] * sigma[5];
        (n + 2.0 * s, sigma[0] + sigma[1] + sigma[2])
    }
}

/// Plane stress, circular hole: 𝒯 = (4 σ:σ − (tr σ)²)/E for the in-plane stress `[xx, yy, xy]`.
#[inline]
pub fn plane_stress(sigma: &[f64], youngs_modulus: f64) -> f64 {
    let (ss, tr) = invariants(&sigma[..3]);
    (4.0 * ss - tr * tr) / youngs_modulus
}

/// Plane strain, circular hole: 𝒯 = (1−ν²)(4 σ:σ − (tr σ)²)/E for the in-plane stress `[xx, yy, xy]`.
#[inline]
pub fn plane_strain(sigma: &[f64], youngs_modulus: f64, poisson_ratio: f64) -> f64 {
    (1.0 - poisson_ratio * poisson_ratio) * plane_stress(sigma, youngs_modulus)
}

/// Suresh's form for plane stress, 4/(1+ν) σ:ε − (1−3ν)/(1−ν²) tr σ tr ε, with `eps` as tensor
/// components `[xx, yy, xy]` (half the engineering shear strain).
pub fn plane_stress_suresh(sigma: &[f64], eps: &[f64], poisson_ratio: f64) -> f64 {
    let nu = poisson_ratio;
    let se = sigma[0] * eps[0] + sigma[1] * eps[1] + 2.0 * sigma[2] * eps[2];
    let trs = sigma[0] + sigma[1];
    let tre = eps[0] + eps[1];
    4.0 / (1.0 + nu) * se - (1.0 - 3.0 * nu) / (1.0 - nu * nu) * trs * tre
}

/// 3D, spherical cavity: 𝒯 = 3(1−ν)/(2E(7−5ν)) · (10(1+ν) σ:σ − (1+5ν)(tr σ)²) for the Voigt
/// stress `[xx, yy, zz, yz, xz, xy]`.
#[inline]
pub fn spherical(sigma: &[f64], youngs_modulus: f64, poisson_ratio: f64) -> f64 {
    let (e, nu) = (youngs_modulus, poisson_ratio);
    let (ss, tr) = invariants(&sigma[..6]);
    3.0 * (1.0 - nu) / (2.0 * e * (7.0 - 5.0 * nu))
        * (10.0 * (1.0 + nu) * ss - (1.0 + 5.0 * nu) * tr * tr)
}

/// The hole sensitivity of the compliance at a point of solid `material` with Voigt stress
/// `sigma` (3 components in 2D, 6 in 3D): the formula for the dimension and the plane idealisation.
#[inline]
pub fn point(material: &Material, sigma: &[f64]) -> f64 {
    let (e, nu) = (material.youngs_modulus, material.poisson_ratio);
    match (sigma.len(), material.plane) {
        (3, Plane::Stress) => plane_stress(sigma, e),
        (3, Plane::Strain) => plane_strain(sigma, e, nu),
        _ => spherical(sigma, e, nu),
    }
}

/// Per-element compliance sensitivity summed over load cases:
/// `out[e] = Σ_c weights[c] · 𝒯(σ_c,e / s_e) · s_e`, where `stresses[c]` holds the scaled
/// element-centre stresses of case `c` (`[e * nv + k]`, as [`crate::fea::element_stresses`]
/// returns them) and `scale` the element stiffness scales (positive).
pub fn element_tsf(
    model: &Model,
    scale: &[f64],
    stresses: &[Vec<f64>],
    weights: &[f64],
    out: &mut [f64],
) {
    let nv = model.element.nv;
    let mat = model.material;
    out.par_iter_mut().enumerate().for_each(|(e, t)| {
        let s = scale[e];
        let mut sum = 0.0;
        for (st, &w) in stresses.iter().zip(weights) {
            // 𝒯 is quadratic in σ: 𝒯(σ/s)·s = 𝒯(σ)/s.
            sum += w * point(&mat, &st[e * nv..(e + 1) * nv]);
        }
        *t = sum / s;
    });
}

/// The compliance sensitivity of element `e` alone, from the displacements of the load cases
/// (`cases[c]`, box dofs) and their `weights`: [`element_tsf`]'s value at `e`, the same
/// arithmetic (the stress of [`crate::fea::element_stress`], the same sum), so the same bits.
/// The tracer's distributed sensitivity computes its rank's elements with it.
pub fn element_tsf_at(
    model: &Model,
    scale: &[f64],
    cases: &[&[f64]],
    weights: &[f64],
    e: usize,
) -> f64 {
    let nv = model.element.nv;
    let mat = model.material;
    let mut sigma = [0.0; 6];
    let mut sum = 0.0;
    for (u, &w) in cases.iter().zip(weights) {
        crate::fea::element_stress(model, scale, *u, e, &mut sigma[..nv]);
        sum += w * point(&mat, &sigma[..nv]);
    }
    sum / scale[e]
}

#[cfg(test)]
mod tests {
    use super::*;

    const E: f64 = 2.5;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * b.abs().max(1.0)
    }

    #[test]
    fn plane_stress_hydrostatic_is_four_p_squared_over_e() {
        let p = 1.7;
        assert!(close(plane_stress(&[p, p, 0.0], E), 4.0 * p * p / E));
        // Dilute circular holes in plane stress (Hashin): 1/κ_eff = (1 + f (κ+μ)/μ)/κ with the
        // area bulk modulus κ = E/(2(1−ν)); J per area under biaxial p is p²/κ.
        for nu in [0.0, 0.2, 0.3, 0.45] {
            let kappa = E / (2.0 * (1.0 - nu));
            let mu = E / (2.0 * (1.0 + nu));
            let dj = p * p / kappa * (kappa + mu) / mu;
            assert!(close(plane_stress(&[p, p, 0.0], E), dj), "nu {nu}");
        }
    }

    #[test]
    fn plane_stress_equals_sureshs_stress_strain_form() {
        for nu in [0.0, 0.25, 0.3, 0.49] {
            let s = [1.3, -0.4, 0.7];
            // Plane-stress strain as tensor components.
            let eps = [
                (s[0] - nu * s[1]) / E,
                (s[1] - nu * s[0]) / E,
                (1.0 + nu) * s[2] / E,
            ];
            let a = plane_stress(&s, E);
            let b = plane_stress_suresh(&s, &eps, nu);
            assert!(close(a, b), "nu {nu}: {a} vs {b}");
        }
    }

    #[test]
    fn plane_strain_is_plane_stress_of_the_effective_modulus() {
        let (nu, s) = (0.3, [1.0, 0.5, -0.2]);
        let ep = E / (1.0 - nu * nu);
        assert!(close(plane_strain(&s, E, nu), plane_stress(&s, ep)));
        // Uniaxial stress: the Kirsch hole's 3σ²/E' per unit area.
        assert!(close(plane_strain(&[2.0, 0.0, 0.0], E, nu), 3.0 * 4.0 / ep));
    }

    #[test]
    fn spherical_hydrostatic_and_shear_match_the_dilute_limits() {
        let (p, tau) = (1.3, 0.8);
        for nu in [0.0, 0.2, 0.3, 0.45] {
            let k = E / (3.0 * (1.0 - 2.0 * nu));
            let mu = E / (2.0 * (1.0 + nu));
            // J per volume p²/K; dK/df = −K (3K+4μ)/(4μ).
            let dj_p = p * p / k * (3.0 * k + 4.0 * mu) / (4.0 * mu);
            let t_p = spherical(&[p, p, p, 0.0, 0.0, 0.0], E, nu);
            assert!(close(t_p, dj_p), "nu {nu}: {t_p} vs {dj_p}");
            assert!(close(t_p, 9.0 * (1.0 - nu) * p * p / (2.0 * E)));
            // J per volume τ²/μ; dμ/df = −μ 15(1−ν)/(7−5ν).
            let dj_s = tau * tau / mu * 15.0 * (1.0 - nu) / (7.0 - 5.0 * nu);
            for shear in [
                [0.0, 0.0, 0.0, tau, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0, 0.0, tau],
            ] {
                let t_s = spherical(&shear, E, nu);
                assert!(close(t_s, dj_s), "nu {nu}: {t_s} vs {dj_s}");
                assert!(close(
                    t_s,
                    30.0 * (1.0 - nu * nu) * tau * tau / (E * (7.0 - 5.0 * nu))
                ));
            }
            // Pure shear as principal stresses (τ, −τ, 0) is the same state rotated.
            assert!(close(
                spherical(&[tau, -tau, 0.0, 0.0, 0.0, 0.0], E, nu),
                dj_s
            ));
        }
    }

    #[test]
    fn the_2d_formula_is_not_the_3d_one() {
        let nu = 0.3;
        let uni3 = spherical(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], E, nu);
        let uni2 = plane_stress(&[1.0, 0.0, 0.0], E);
        assert!(close(uni2, 3.0 / E));
        assert!((uni3 * E - 2.0045).abs() < 1e-3, "{}", uni3 * E);
        assert!(uni2 / uni3 > 1.4);
    }

    #[test]
    fn sensitivities_are_nonnegative() {
        let states: [[f64; 6]; 4] = [
            [1.0, 2.0, -3.0, 0.1, 0.2, 0.3],
            [-1.0, -1.0, -1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
            [5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ];
        for s in states {
            assert!(spherical(&s, E, 0.3) >= 0.0);
            assert!(plane_stress(&s[..3], E) >= 0.0);
        }
    }
}

//! A von Mises stress bound through the p-norm, with its topological sensitivity by an adjoint
//! solve (paper section 5.8; Suresh & Takalloozadeh 2013, "Stress-constrained topology
//! optimization: a topological level-set approach", SMO 48:295–309).
//!
//! **The measure.** With σ_c,e the von Mises stress at the centre of element e under load case c
//! (the element's stress `s_e D B u_e`, scaled by its stiffness scale s_e), and v_e = V_e / V the
//! element's share of the grid's volume,
//!
//! ```text
//! σ_PN = ( Σ_c Σ_e v_e σ_c,e^p )^(1/p)
//! ```
//!
//! an L^p mean of the stress over the domain (void contributes its ersatz stress, ≈ 0), summed
//! over load cases. It has stress units, is independent of the resolution, and approaches the
//! largest stress from below as p grows; a bound on σ_PN is a smoothed, not a strict, bound on
//! the peak stress (compare the report's max von Mises). `p ≥ 2`, default 8. Powers are taken
//! of σ / σ_PN (≤ (1/v_e)^(1/p)), so large p does not overflow.
//!
//! **Adjoint.** Per case, `K λ_c = ∂σ_PN/∂u_c = Σ_e v_e σ_PN^(1−p) σ_c,e^(p−2) s_e Bᵀ D M σ_c,e`,
//! where σ_vm² = σᵀ M σ (M the von Mises quadratic form, built from
//! [`crate::fea::Material::von_mises`] by polarisation, so plane strain's σ_zz is included),
//! solved by [`crate::fea::adjoint::solve_rhs`] with the same solver and element scales as the
//! forward solve (warm-started from the previous λ); on several ranks it is distributed where the
//! forward solve is ([`crate::fea::active::distributed::solve_rhs_on`]).
//!
//! **Topological derivative** (change of σ_PN per unit volume of a hole punched at x; the
//! crate's sign: positive = removing hurts):
//!
//! ```text
//! 𝒯(x) = Σ_c P(σ(u_c), σ(λ_c))(x)  −  σ_PN · Σ_c (σ_c(x)/σ_PN)^p / (p · V · s(x))
//! ```
//!
//! The second (direct) term is the element's own contribution to the sum, removed with its
//! material (volume s V_e). The first (adjoint) term is the hole's effect on the rest of the
//! structure, `−λᵀ ΔK u`, which for a small hole is the compliance hole formula polarised
//! between the primal and the adjoint state (for λ = u it is the compliance TSF):
//!
//! * 2D, circular hole, plane stress: `P(σ, τ) = (4 σ:τ − tr σ tr τ) / E`, which is Suresh's
//!   `4/(1+ν) σ(u):ε(λ) − (1−3ν)/(1−ν²) tr σ(u) tr ε(λ)` written with stresses; plane strain
//!   uses the same formula with E/(1−ν²) in place of E (2D elasticity with E′, ν′);
//! * 3D, spherical cavity (Novotny et al. 2007 / the 3D compliance formula of this crate's
//!   DESIGN.md): `P(σ, τ) = 3(1−ν) / (2E(7−5ν)) · (10(1+ν) σ:τ − (1+5ν) tr σ tr τ)`. The 2D formula
//!   is not reused in 3D: the polarisation tensor of a sphere differs from that of a disc.
//!
//! σ and τ here are the *material* stresses `D ε` at the element centre (unscaled by s_e): the
//! hole is punched in the solid material. The formula neglects the nonlinearity of σ^p in the
//! stress concentration around the hole (Amstutz & Novotny 2010 add a term for it); the finite
//! difference tests measure how much this costs. Elements below the void level (1e-3) get 0.
//!
//! `DesignState::stress` is not used: the stresses are recomputed from the solution, so that the
//! adjoint right-hand side is exactly the derivative of what is measured.

use rayon::prelude::*;
use serde::Deserialize;

use crate::dist::{Communicator, Serial};
use crate::error::{Error, Result};
use crate::explore::term::{DesignState, Term, TermEval, TermRole};
use crate::explore::terms::WeightSettings;
use crate::fea::Model;
use crate::fea::active::distributed::solve_rhs_on;
use crate::fea::element::Plane;
use crate::fea::model::VOID_LEVEL;

/// `[[explore.term]] kind = "stress"`: a bound on the von Mises p-norm.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StressSettings {
    /// Name in reports and CSV columns; default "stress".
    #[serde(default)]
    pub name: Option<String>,
    /// The bound on σ_PN, in stress units (the material's E units); none by default.
    #[serde(default)]
    pub limit: Option<f64>,
    /// The exponent p ≥ 2 (dimensionless); default 8.
    #[serde(default = "default_p")]
    pub p: f64,
    /// The weight schedule; default start 0.2, end 0.5, end_fraction 0.3, gain 4.
    #[serde(default)]
    pub weight: Option<WeightSettings>,
}

fn default_p() -> f64 {
    8.0
}

impl Default for StressSettings {
    fn default() -> Self {
        Self {
            name: None,
            limit: None,
            p: default_p(),
            weight: None,
        }
    }
}

/// The p-norm, its gradient and the topological sensitivity of one design.
#[derive(Clone, Debug)]
pub struct StressSensitivity {
    /// σ_PN.
    pub p_norm: f64,
    /// Largest element-centre von Mises stress over all cases.
    pub max_von_mises: f64,
    /// Per case, `∂σ_PN/∂u` (dof vector, before fixing dofs).
    pub gradient: Vec<Vec<f64>>,
    /// Per case, the adjoint λ.
    pub adjoint: Vec<Vec<f64>>,
    /// Per element, the topological derivative 𝒯 (direct + adjoint terms).
    pub field: Vec<f64>,
    /// Per element, the direct term alone.
    pub direct: Vec<f64>,
}

/// The stress p-norm term (role [`TermRole::Augment`]).
pub struct StressTerm {
    name: String,
    limit: Option<f64>,
    p: f64,
    weight: WeightSettings,
    last_value: Option<f64>,
    last_adjoint: Option<Vec<Vec<f64>>>,
}

impl StressTerm {
    /// Build the term; errors name the offending settings key.
    pub fn new(settings: &StressSettings, model: &Model) -> Result<Self> {
        let _ = model;
        if !(settings.p.is_finite() && settings.p >= 2.0 && settings.p <= 200.0) {
            return Err(Error::Invalid(format!(
                "stress.p = {} is invalid: it must be in [2, 200]",
                settings.p
            )));
        }
        if let Some(l) = settings.limit
            && !(l.is_finite() && l > 0.0)
        {
            return Err(Error::Invalid(format!(
                "stress.limit = {l} is invalid: it must be a positive stress"
            )));
        }
        let weight = settings.weight.unwrap_or(WeightSettings {
            start: 0.2,
            end: 0.5,
            end_fraction: 0.3,
            gain: 4.0,
        });
        weight.validate("stress.weight")?;
        Ok(Self {
            name: settings.name.clone().unwrap_or_else(|| "stress".into()),
            limit: settings.limit,
            p: settings.p,
            weight,
            last_value: None,
            last_adjoint: None,
        })
    }

    /// The full computation for a design: p-norm, adjoints and topological derivative.
    pub fn sensitivity(&self, state: &DesignState) -> Result<StressSensitivity> {
        let warm = self.last_adjoint.as_deref();
        stress_sensitivity_on(
            state.comm,
            state.model,
            state.density,
            &state
                .solution
                .cases
                .iter()
                .map(|c| c.displacement.to_box())
                .collect::<Vec<_>>(),
            self.p,
            warm,
        )
    }
}

/// The von Mises quadratic form M (σ_vm² = σᵀ M σ), `nv × nv` row-major, by polarisation of
/// the material's von Mises function.
fn von_mises_form(model: &Model) -> Vec<f64> {
    let d = model.dim();
    let nv = model.element.nv;
    let vm2 = |s: &[f64]| model.material.von_mises(d, s).powi(2);
    let unit = |i: usize| {
        let mut v = vec![0.0; nv];
        v[i] = 1.0;
        v
    };
    let mut m = vec![0.0; nv * nv];
    for i in 0..nv {
        m[i * nv + i] = vm2(&unit(i));
    }
    for i in 0..nv {
        for j in 0..i {
            let mut v = unit(i);
            v[j] = 1.0;
            let off = 0.5 * (vm2(&v) - m[i * nv + i] - m[j * nv + j]);
            m[i * nv + j] = off;
            m[j * nv + i] = off;
        }
    }
    m
}

/// The polarised hole formula `P(σ, τ)` for two material (unscaled) Voigt stresses.
pub fn hole_interaction(model: &Model, s: &[f64], t: &[f64]) -> f64 {
    let e = model.material.youngs_modulus;
    let nu = model.material.poisson_ratio;
    if model.dim() == 2 {
        let e_eff = match model.material.plane {
            Plane::Stress => e,
            Plane::Strain => e / (1.0 - nu * nu),
        };
        let ddot = s[0] * t[0] + s[1] * t[1] + 2.0 * s[2] * t[2];
        let tr = (s[0] + s[1]) * (t[0] + t[1]);
        (4.0 * ddot - tr) / e_eff
    } else {
        let ddot = s[0] * t[0]
            + s[1] * t[1]
            + s[2] * t[2]
            + 2.0 * (s[3] * t[3] + s[4] * t[4] + s[5] * t[5]);
        let tr = (s[0] + s[1] + s[2]) * (t[0] + t[1] + t[2]);
        3.0 * (1.0 - nu) / (2.0 * e * (7.0 - 5.0 * nu))
            * (10.0 * (1.0 + nu) * ddot - (1.0 + 5.0 * nu) * tr)
    }
}

/// Local displacements of element `e` from a dof vector.
fn gather(model: &Model, u: &[f64], e: usize, out: &mut [f64; 24]) -> [usize; 8] {
    let lat = model.lattice;
    let d = lat.dim;
    let [i, j, k] = lat.elem_coords(e);
    let en = lat.elem_nodes(i, j, k);
    for l in 0..lat.nodes_per_elem() {
        for a in 0..d {
            out[d * l + a] = u[d * en[l] + a];
        }
    }
    en
}

/// The p-norm of the design with element densities `density` and displacements `u` (one per
/// load case), its adjoints and topological derivative; `warm` are start vectors for the
/// adjoint CG. The stiffness scale is `max(density, void scale)`, as in the forward solve.
pub fn stress_sensitivity(
    model: &Model,
    density: &[f64],
    u: &[&[f64]],
    p: f64,
    warm: Option<&[Vec<f64>]>,
) -> Result<StressSensitivity> {
    stress_sensitivity_on(&Serial, model, density, u, p, warm)
}

/// [`stress_sensitivity`] on the ranks of `comm` (every rank calls it with the same design):
/// the adjoint solves are distributed where the forward solve is
/// ([`crate::fea::active::distributed::solve_rhs_on`]); the rest is computed on every rank.
pub fn stress_sensitivity_on(
    comm: &dyn Communicator,
    model: &Model,
    density: &[f64],
    u: &[&[f64]],
    p: f64,
    warm: Option<&[Vec<f64>]>,
) -> Result<StressSensitivity> {
    let lat = model.lattice;
    let ne = lat.num_elems();
    let nd = model.num_dofs();
    if density.len() != ne {
        return Err(Error::Invalid(format!(
            "stress: density has {} values but the grid has {ne} elements",
            density.len()
        )));
    }
    if let Some(c) = u.iter().position(|x| x.len() != nd) {
        return Err(Error::Invalid(format!(
            "stress: displacement of case {c} has the wrong length"
        )));
    }
    let el = &model.element;
    let (d, nv, ndof) = (lat.dim, el.nv, el.ndof);
    let nn = lat.nodes_per_elem();
    let void = model.material.void_scale;
    let scale: Vec<f64> = density.iter().map(|&x| x.max(void)).collect();
    let m = von_mises_form(model);
    let quad = |s: &[f64]| -> f64 {
        let mut q = 0.0;
        for i in 0..nv {
            for j in 0..nv {
                q += s[i] * m[i * nv + j] * s[j];
            }
        }
        q.max(0.0)
    };
    // Material stresses D B u_e and von Mises of the scaled stresses, per case and element.
    let material_stress = |x: &[f64]| -> Vec<f64> {
        (0..ne)
            .into_par_iter()
            .flat_map_iter(|e| {
                let mut ue = [0.0; 24];
                gather(model, x, e, &mut ue);
                el.stress(&el.strain(&ue[..ndof]))
            })
            .collect()
    };
    let sig: Vec<Vec<f64>> = u.iter().map(|x| material_stress(x)).collect();
    let vm: Vec<Vec<f64>> = sig
        .iter()
        .map(|s| {
            (0..ne)
                .into_par_iter()
                .map(|e| scale[e] * quad(&s[e * nv..(e + 1) * nv]).sqrt())
                .collect()
        })
        .collect();
    let max_vm = vm.iter().flatten().copied().fold(0.0, f64::max);
    let v = 1.0 / ne as f64;
    if !(max_vm.is_finite()) {
        return Err(Error::Numerical(
            "stress: non-finite von Mises stress".into(),
        ));
    }
    if max_vm == 0.0 {
        return Ok(StressSensitivity {
            p_norm: 0.0,
            max_von_mises: 0.0,
            gradient: vec![vec![0.0; nd]; u.len()],
            adjoint: vec![vec![0.0; nd]; u.len()],
            field: vec![0.0; ne],
            direct: vec![0.0; ne],
        });
    }
    let sum: f64 = vm
        .iter()
        .map(|c| c.par_iter().map(|&s| v * (s / max_vm).powf(p)).sum::<f64>())
        .sum();
    let pn = max_vm * sum.powf(1.0 / p);
    // Gradient per case: Σ_e v (σ_e/σ_PN)^(p−2) / σ_PN · s_e Bᵀ D M σ_e, with σ_e = s_e σ̂_e.
    let b = &el.b_center;
    let dmat = &el.constitutive;
    let mut gradient = Vec::with_capacity(u.len());
    for (c, s) in sig.iter().enumerate() {
        let local: Vec<[f64; 24]> = (0..ne)
            .into_par_iter()
            .map(|e| {
                let mut out = [0.0; 24];
                let r = vm[c][e] / pn;
                if r == 0.0 {
                    return out;
                }
                let coef = v * r.powf(p - 2.0) / pn * scale[e] * scale[e];
                let se = &s[e * nv..(e + 1) * nv];
                // w = D M σ̂ (σ = s σ̂: M σ = s M σ̂; the extra s is in coef).
                let mut ms = [0.0; 6];
                for i in 0..nv {
                    ms[i] = (0..nv).map(|j| m[i * nv + j] * se[j]).sum();
                }
                let mut w = [0.0; 6];
                for i in 0..nv {
                    w[i] = (0..nv).map(|j| dmat[i * nv + j] * ms[j]).sum();
                }
                for (col, o) in out.iter_mut().enumerate().take(ndof) {
                    *o = coef * (0..nv).map(|r| b[r * ndof + col] * w[r]).sum::<f64>();
                }
                out
            })
            .collect();
        let mut g = vec![0.0; nd];
        for (e, le) in local.iter().enumerate() {
            let [i, j, k] = lat.elem_coords(e);
            let en = lat.elem_nodes(i, j, k);
            for l in 0..nn {
                for a in 0..d {
                    g[d * en[l] + a] += le[d * l + a];
                }
            }
        }
        gradient.push(g);
    }
    let adjoint = solve_rhs_on(comm, model, &scale, &gradient, warm, &model.options)?;
    let sig_l: Vec<Vec<f64>> = adjoint.iter().map(|x| material_stress(x)).collect();
    let vol = model.element.volume * ne as f64;
    let (field, direct): (Vec<f64>, Vec<f64>) = (0..ne)
        .into_par_iter()
        .map(|e| {
            if density[e] < VOID_LEVEL {
                return (0.0, 0.0);
            }
            let mut adj = 0.0;
            let mut dir = 0.0;
            for c in 0..u.len() {
                let se = &sig[c][e * nv..(e + 1) * nv];
                let le = &sig_l[c][e * nv..(e + 1) * nv];
                adj += hole_interaction(model, se, le);
                dir -= pn * (vm[c][e] / pn).powf(p) / (p * vol * density[e].min(1.0));
            }
            (adj + dir, dir)
        })
        .unzip();
    if field.iter().any(|x| !x.is_finite()) {
        return Err(Error::Numerical(
            "stress: the topological sensitivity is not finite".into(),
        ));
    }
    Ok(StressSensitivity {
        p_norm: pn,
        max_von_mises: max_vm,
        gradient,
        adjoint,
        field,
        direct,
    })
}

impl Term for StressTerm {
    fn name(&self) -> &str {
        &self.name
    }

    fn role(&self) -> TermRole {
        TermRole::Augment
    }

    fn evaluate(&mut self, state: &DesignState) -> Result<TermEval> {
        let s = self.sensitivity(state)?;
        self.last_value = Some(s.p_norm);
        self.last_adjoint = Some(s.adjoint);
        Ok(TermEval {
            value: s.p_norm,
            field: s.field,
            limit: self.limit,
        })
    }

    fn weight(&self, volume_fraction: f64) -> f64 {
        self.weight.at(volume_fraction, self.last_value, self.limit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fea::{Face, Load, LoadKind, Material, Region, SolverOptions, Support, solve};
    use crate::geom::GridSpec;
    use glam::DVec3;

    fn model(dims: [usize; 3], plane: Plane) -> Model {
        let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).unwrap();
        let support = Support {
            name: "wall".into(),
            region: Region::Face(Face::parse("x-").unwrap()),
            fix: [true; 3],
        };
        let load = Load {
            name: "tip".into(),
            case: "default".into(),
            region: Region::Face(Face::parse("x+").unwrap()),
            kind: LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
        };
        let material = Material {
            plane,
            ..Material::default()
        };
        Model::new(
            grid,
            material,
            &[support],
            &[load],
            SolverOptions::default(),
        )
        .unwrap()
    }

    #[test]
    fn von_mises_form_reproduces_the_material_function() {
        for (dims, plane) in [
            ([4, 2, 1], Plane::Stress),
            ([4, 2, 1], Plane::Strain),
            ([2, 2, 2], Plane::Stress),
        ] {
            let m = model(dims, plane);
            let f = von_mises_form(&m);
            let nv = m.element.nv;
            let s: Vec<f64> = (0..nv).map(|i| 0.3 * i as f64 - 0.7).collect();
            let q: f64 = (0..nv)
                .map(|i| (0..nv).map(|j| s[i] * f[i * nv + j] * s[j]).sum::<f64>())
                .sum();
            let vm = m.material.von_mises(m.dim(), &s);
            assert!((q.sqrt() - vm).abs() < 1e-12 * vm, "{q} {vm}");
        }
    }

    #[test]
    fn for_the_primal_state_the_hole_term_is_the_compliance_formula() {
        // Hydrostatic p: 2D 4p²/E, 3D 9(1−ν)p²/(2E); pure shear τ in 3D: 30(1−ν²)τ²/(E(7−5ν)).
        let m2 = model([4, 2, 1], Plane::Stress);
        let hyd = [2.0, 2.0, 0.0];
        assert!((hole_interaction(&m2, &hyd, &hyd) - 16.0).abs() < 1e-12);
        let m3 = model([2, 2, 2], Plane::Stress);
        let nu: f64 = 0.3;
        let hyd = [2.0, 2.0, 2.0, 0.0, 0.0, 0.0];
        assert!((hole_interaction(&m3, &hyd, &hyd) - 9.0 * (1.0 - nu) * 4.0 / 2.0).abs() < 1e-12);
        let shear = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let want = 30.0 * (1.0 - nu * nu) / (7.0 - 5.0 * nu);
        assert!((hole_interaction(&m3, &shear, &shear) - want).abs() < 1e-12);
    }

    #[test]
    fn the_gradient_matches_a_finite_difference_of_the_p_norm() {
        let m = model([12, 4, 1], Plane::Stress);
        let density = vec![1.0; m.lattice.num_elems()];
        let sol = solve(&m, &density, None).unwrap();
        let u = sol.cases[0].displacement.to_box().to_vec();
        let s = stress_sensitivity(&m, &density, &[&u], 6.0, None).unwrap();
        let pn = |x: &[f64]| {
            stress_sensitivity(&m, &density, &[x], 6.0, None)
                .unwrap()
                .p_norm
        };
        let umax = u.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let h = 1e-6 * umax;
        for dof in [30, 41, 57, 80] {
            if m.fixed_mask()[dof] {
                continue;
            }
            let (mut a, mut b) = (u.clone(), u.clone());
            a[dof] += h;
            b[dof] -= h;
            let fd = (pn(&a) - pn(&b)) / (2.0 * h);
            let g = s.gradient[0][dof];
            assert!(
                (fd - g).abs() <= 1e-5 * g.abs().max(1e-3 * s.p_norm / umax),
                "{dof}: {fd} vs {g}"
            );
        }
    }

    #[test]
    fn two_identical_load_cases_scale_the_norm_and_the_field_by_two_to_the_one_over_p() {
        let m = model([16, 6, 1], Plane::Stress);
        let density = vec![1.0; m.lattice.num_elems()];
        let sol = solve(&m, &density, None).unwrap();
        let u = sol.cases[0].displacement.to_box();
        let p = 8.0;
        let one = stress_sensitivity(&m, &density, &[u], p, None).unwrap();
        let two = stress_sensitivity(&m, &density, &[u, u], p, None).unwrap();
        let k = 2f64.powf(1.0 / p);
        assert!((two.p_norm - k * one.p_norm).abs() < 1e-12 * one.p_norm);
        let fmax = one.field.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for (a, b) in one.field.iter().zip(&two.field) {
            assert!((b - k * a).abs() < 1e-9 * fmax, "{a} {b}");
        }
    }
}

//! Element matrices of linear elasticity on a cubic voxel: Q4 (plane stress or strain) and H8, by Gauss quadrature.
//!
//! Local node and dof order follow [`crate::fea::lattice`]: node `l` is the corner with offset bits
//! `(l & 1, (l >> 1) & 1, (l >> 2) & 1)`, dof `dim * l + axis`. Strains are in Voigt order
//! `[xx, yy, xy]` (2D) and `[xx, yy, zz, yz, xz, xy]` (3D) with engineering shear strains.

use crate::error::{Error, Result};

/// The 2D idealisation of a planar problem.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Plane {
    /// Thin plate, σ_zz = 0.
    Stress,
    /// Long prism, ε_zz = 0.
    Strain,
}

/// Isotropic linear elastic material, with the parameters a voxel model needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Young's modulus E (stress units).
    pub youngs_modulus: f64,
    /// Poisson ratio ν.
    pub poisson_ratio: f64,
    /// Mass density (mass per volume), used by gravity loads.
    pub density: f64,
    /// Stiffness scale of void elements relative to solid (ersatz material), e.g. 1e-6.
    pub void_scale: f64,
    /// 2D only: plane stress or plane strain.
    pub plane: Plane,
    /// 2D only: out-of-plane thickness (length units).
    pub thickness: f64,
}

impl Default for Material {
    fn default() -> Self {
        Self {
            youngs_modulus: 1.0,
            poisson_ratio: 0.3,
            density: 0.0,
            void_scale: 1e-6,
            plane: Plane::Stress,
            thickness: 1.0,
        }
    }
}

impl Material {
    /// Check every parameter: finite, E > 0, −1 < ν < 0.5, density ≥ 0, 0 < void scale ≤ 1, thickness > 0.
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, v: f64, what: &str| {
            Err(Error::Invalid(format!(
                "material {key} = {v} is invalid: it must be {what}"
            )))
        };
        let m = self;
        if !(m.youngs_modulus.is_finite() && m.youngs_modulus > 0.0) {
            return bad(
                "youngs_modulus",
                m.youngs_modulus,
                "a positive finite number",
            );
        }
        if !(m.poisson_ratio.is_finite() && m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5) {
            return bad("poisson_ratio", m.poisson_ratio, "in (-1, 0.5)");
        }
        if !(m.density.is_finite() && m.density >= 0.0) {
            return bad("density", m.density, "a finite number >= 0");
        }
        if !(m.void_scale.is_finite() && m.void_scale > 0.0 && m.void_scale <= 1.0) {
            return bad("void_stiffness", m.void_scale, "in (0, 1]");
        }
        if !(m.thickness.is_finite() && m.thickness > 0.0) {
            return bad("thickness", m.thickness, "a positive finite number");
        }
        Ok(())
    }

    /// The constitutive (stress-from-strain) matrix in Voigt order, row-major, `nv × nv`.
    pub fn constitutive(&self, dim: usize) -> Vec<f64> {
        let (e, nu) = (self.youngs_modulus, self.poisson_ratio);
        let lambda = e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu));
        let mu = e / (2.0 * (1.0 + nu));
        if dim == 3 {
            let mut d = vec![0.0; 36];
            for r in 0..3 {
                for c in 0..3 {
                    d[r * 6 + c] = lambda + if r == c { 2.0 * mu } else { 0.0 };
                }
                d[(r + 3) * 6 + r + 3] = mu;
            }
            d
        } else {
            match self.plane {
                Plane::Stress => {
                    let f = e / (1.0 - nu * nu);
                    vec![
                        f,
                        f * nu,
                        0.0,
                        f * nu,
                        f,
                        0.0,
                        0.0,
                        0.0,
                        f * (1.0 - nu) / 2.0,
                    ]
                }
                Plane::Strain => vec![
                    lambda + 2.0 * mu,
                    lambda,
                    0.0,
                    lambda,
                    lambda + 2.0 * mu,
                    0.0,
                    0.0,
                    0.0,
                    mu,
                ],
            }
        }
    }

    /// Von Mises stress of a Voigt stress vector (2D: accounts for σ_zz of plane strain).
    pub fn von_mises(&self, dim: usize, s: &[f64]) -> f64 {
        let (sx, sy, sz, tyz, txz, txy) = if dim == 3 {
            (s[0], s[1], s[2], s[3], s[4], s[5])
        } else {
            let sz = match self.plane {
                Plane::Stress => 0.0,
                Plane::Strain => self.poisson_ratio * (s[0] + s[1]),
            };
            (s[0], s[1], sz, 0.0, 0.0, s[2])
        };
        let v = 0.5 * ((sx - sy).powi(2) + (sy - sz).powi(2) + (sz - sx).powi(2))
            + 3.0 * (tyz * tyz + txz * txz + txy * txy);
        v.max(0.0).sqrt()
    }
}

/// The matrices of one solid element of size `h`, shared by every element of the grid.
#[derive(Clone, Debug)]
pub struct Element {
    /// Spatial dimension (2 or 3).
    pub dim: usize,
    /// Dofs per element: 8 (Q4) or 24 (H8).
    pub ndof: usize,
    /// Number of Voigt strain components: 3 or 6.
    pub nv: usize,
    /// Stiffness matrix, row-major `ndof × ndof`, for E of the material (scaled per element).
    pub stiffness: Vec<f64>,
    /// Strain-displacement matrix at the element centre, row-major `nv × ndof`.
    pub b_center: Vec<f64>,
    /// Constitutive matrix, row-major `nv × nv`.
    pub constitutive: Vec<f64>,
    /// Element volume (area × thickness in 2D).
    pub volume: f64,
}

impl Element {
    /// Element matrices for `material` on a voxel of edge `h` in `dim` dimensions (2×2(×2) Gauss rule, exact).
    pub fn new(material: &Material, dim: usize, h: f64) -> Self {
        let nn = 1usize << dim;
        let ndof = dim * nn;
        let nv = if dim == 3 { 6 } else { 3 };
        let d = material.constitutive(dim);
        let t = if dim == 2 { material.thickness } else { 1.0 };
        let g = [0.5 - 0.5 / 3f64.sqrt(), 0.5 + 0.5 / 3f64.sqrt()];
        let mut k = vec![0.0; ndof * ndof];
        let npts = 1usize << dim;
        let w = h.powi(dim as i32) * t / npts as f64;
        for p in 0..npts {
            let xi = [g[p & 1], g[(p >> 1) & 1], g[(p >> 2) & 1]];
            let b = strain_displacement(dim, h, xi);
            // K += w Bᵀ D B
            let mut db = vec![0.0; nv * ndof];
            for r in 0..nv {
                for c in 0..ndof {
                    db[r * ndof + c] = (0..nv).map(|s| d[r * nv + s] * b[s * ndof + c]).sum();
                }
            }
            for r in 0..ndof {
                for c in 0..ndof {
                    let v: f64 = (0..nv).map(|s| b[s * ndof + r] * db[s * ndof + c]).sum();
                    k[r * ndof + c] += w * v;
                }
            }
        }
        // Symmetrise exactly.
        for r in 0..ndof {
            for c in 0..r {
                let v = 0.5 * (k[r * ndof + c] + k[c * ndof + r]);
                k[r * ndof + c] = v;
                k[c * ndof + r] = v;
            }
        }
        Self {
            dim,
            ndof,
            nv,
            stiffness: k,
            b_center: strain_displacement(dim, h, [0.5; 3]),
            constitutive: d,
            volume: h.powi(dim as i32) * t,
        }
    }

    /// Strain (Voigt) at the centre of an element with local displacements `ue`.
    pub fn strain(&self, ue: &[f64]) -> Vec<f64> {
        (0..self.nv)
            .map(|r| {
                (0..self.ndof)
                    .map(|c| self.b_center[r * self.ndof + c] * ue[c])
                    .sum()
            })
            .collect()
    }

    /// Stress (Voigt) for strain `eps`, for a solid element (multiply by the element scale).
    pub fn stress(&self, eps: &[f64]) -> Vec<f64> {
        (0..self.nv)
            .map(|r| {
                (0..self.nv)
                    .map(|c| self.constitutive[r * self.nv + c] * eps[c])
                    .sum()
            })
            .collect()
    }

    /// `ueᵀ K ue` for a solid element (twice its strain energy).
    pub fn energy2(&self, ue: &[f64]) -> f64 {
        let n = self.ndof;
        let mut s = 0.0;
        for r in 0..n {
            let row = &self.stiffness[r * n..(r + 1) * n];
            s += ue[r] * row.iter().zip(ue).map(|(a, b)| a * b).sum::<f64>();
        }
        s
    }
}

/// Strain-displacement matrix `nv × ndof` at local coordinate `xi ∈ [0,1]^dim` of a voxel of edge `h`.
fn strain_displacement(dim: usize, h: f64, xi: [f64; 3]) -> Vec<f64> {
    let nn = 1usize << dim;
    let ndof = dim * nn;
    let nv = if dim == 3 { 6 } else { 3 };
    let mut b = vec![0.0; nv * ndof];
    for l in 0..nn {
        // dN_l/dx_a = (1/h) ∂/∂ξ_a Π_b (bit ? ξ_b : 1 − ξ_b)
        let mut grad = [0.0; 3];
        for (a, ga) in grad.iter_mut().enumerate().take(dim) {
            let mut v = 1.0 / h;
            for (bx, &x) in xi.iter().enumerate().take(dim) {
                let bit = (l >> bx) & 1;
                v *= if bx == a {
                    if bit == 1 { 1.0 } else { -1.0 }
                } else if bit == 1 {
                    x
                } else {
                    1.0 - x
                };
            }
            *ga = v;
        }
        let c = |axis: usize| dim * l + axis;
        if dim == 2 {
            b[c(0)] = grad[0];
            b[ndof + c(1)] = grad[1];
            b[2 * ndof + c(0)] = grad[1];
            b[2 * ndof + c(1)] = grad[0];
        } else {
            b[c(0)] = grad[0];
            b[ndof + c(1)] = grad[1];
            b[2 * ndof + c(2)] = grad[2];
            b[3 * ndof + c(1)] = grad[2];
            b[3 * ndof + c(2)] = grad[1];
            b[4 * ndof + c(0)] = grad[2];
            b[4 * ndof + c(2)] = grad[0];
            b[5 * ndof + c(0)] = grad[1];
            b[5 * ndof + c(1)] = grad[0];
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stiffness_is_symmetric_with_rigid_body_null_space() {
        for dim in [2, 3] {
            let e = Element::new(&Material::default(), dim, 0.5);
            let n = e.ndof;
            // Translations are in the null space.
            for axis in 0..dim {
                let u: Vec<f64> = (0..n).map(|d| (d % dim == axis) as u8 as f64).collect();
                for r in 0..n {
                    let v: f64 = (0..n).map(|c| e.stiffness[r * n + c] * u[c]).sum();
                    assert!(v.abs() < 1e-12, "dim {dim} axis {axis} row {r}: {v}");
                }
            }
            assert!(e.stiffness[0] > 0.0);
        }
    }

    #[test]
    fn q4_plane_stress_matches_top88() {
        // top88's KE for E = 1, nu = 0.3: KE(1,1) = 0.4945, KE(1,2) = 0.1786 (its node order differs,
        // but diagonal and the same-node coupling are order-independent).
        let e = Element::new(&Material::default(), 2, 1.0);
        assert!((e.stiffness[0] - 0.494505494505).abs() < 1e-9);
        assert!((e.stiffness[1] - 0.178571428571).abs() < 1e-9);
    }
}

//! Post-processing and checks: element strain energy density and von Mises stress, reaction forces, islands and loads on void.

use glam::DVec3;
use rayon::prelude::*;

use crate::fea::active::level::ActiveLevel;
use crate::fea::lattice::corner_bit;
use crate::fea::model::{Model, VOID_LEVEL};
use crate::fea::operator::FineOperator;

/// Per-element results of one load case.
#[derive(Clone, Debug)]
pub struct ElementFields {
    /// Strain energy per volume, `½ s ueᵀ K ue / V`.
    pub strain_energy_density: Vec<f64>,
    /// Von Mises stress at the element centre (scaled by the element scale).
    pub von_mises: Vec<f64>,
}

/// The values of dof vector `u` at element `e`'s corners, `dim` per corner in the local
/// corner order (the first `dim · 2^dim` entries).
fn element_values(model: &Model, u: &[f64], e: usize) -> [f64; 24] {
    let lat = model.lattice;
    let (d, nn) = (lat.dim, lat.nodes_per_elem());
    let [i, j, k] = lat.elem_coords(e);
    let en = lat.elem_nodes(i, j, k);
    let mut ue = [0.0; 24];
    for l in 0..nn {
        for a in 0..d {
            ue[d * l + a] = u[d * en[l] + a];
        }
    }
    ue
}

/// Element strain energy density and von Mises stress for displacement `u` under `scale`.
pub fn element_fields(model: &Model, scale: &[f64], u: &[f64]) -> ElementFields {
    let lat = model.lattice;
    let d = lat.dim;
    let nn = lat.nodes_per_elem();
    let el = &model.element;
    let (sed, vm): (Vec<f64>, Vec<f64>) = (0..lat.num_elems())
        .into_par_iter()
        .map(|e| {
            let ue = element_values(model, u, e);
            let ue = &ue[..d * nn];
            let s = scale[e];
            let sed = 0.5 * s * el.energy2(ue) / el.volume;
            let sigma: Vec<f64> = el.stress(&el.strain(ue)).iter().map(|v| v * s).collect();
            (sed, model.material.von_mises(d, &sigma))
        })
        .unzip();
    ElementFields {
        strain_energy_density: sed,
        von_mises: vm,
    }
}

/// Reaction forces: `K u − f` at the fixed dofs (zero elsewhere), where `f` is the full load of
/// case `c` including the parts that act directly on supported dofs.
pub fn reactions(model: &Model, scale: &[f64], c: usize, u: &[f64]) -> Vec<f64> {
    let scale = model.system_scale(scale);
    let op = FineOperator {
        lat: model.lattice,
        ke: &model.element.stiffness,
        scale: &scale,
        fixed: &model.fixed,
    };
    let mut ku = vec![0.0; u.len()];
    op.apply_free(u, &mut ku);
    let f = model.force(c, &scale);
    let mut r = vec![0.0; u.len()];
    for &d in &model.fixed {
        r[d] = ku[d] - f[d];
    }
    r
}

/// Sum of a dof vector per axis over the given dofs (all dofs when `dofs` is `None`).
pub fn total(model: &Model, v: &[f64], dofs: Option<&[usize]>) -> DVec3 {
    let d = model.dim();
    let mut t = DVec3::ZERO;
    match dofs {
        Some(ds) => ds.iter().for_each(|&g| t[g % d] += v[g]),
        None => v.iter().enumerate().for_each(|(g, x)| t[g % d] += x),
    }
    t
}

/// The warnings of [`islands`](crate::fea::islands::islands) followed by its error-level
/// warnings, as one list.
pub fn island_warnings(model: &Model, scale: &[f64]) -> Vec<String> {
    let (mut w, e) = crate::fea::islands::islands(model, scale);
    w.extend(e);
    w
}

/// Warnings for loads whose nodes touch only void elements.
pub fn void_load_warnings(model: &Model, scale: &[f64]) -> Vec<String> {
    let lat = model.lattice;
    let nn = lat.nodes_per_elem();
    let elems = lat.elems;
    // Whether node n touches a solid element: look at the (up to) 2^dim elements around it.
    let touches_solid = |n: usize| -> bool {
        let c = lat.node_coords(n);
        (0..nn).any(|l| {
            let mut ec = [0usize; 3];
            for a in 0..lat.dim {
                let Some(v) = (c[a] + corner_bit(l, a)).checked_sub(1) else {
                    return false;
                };
                if v >= elems[a] {
                    return false;
                }
                ec[a] = v;
            }
            let e = lat.elem(ec[0], ec[1], ec[2]);
            scale[e] >= VOID_LEVEL && model.active.as_ref().is_none_or(|a| a[e])
        })
    };
    let mut out = Vec::new();
    for case in &model.cases {
        for l in &case.loads {
            let bad = l.nodes.iter().filter(|&&n| !touches_solid(n)).count();
            if bad > 0 {
                out.push(format!(
                    "load '{}' (case '{}'): {bad} of its {} nodes touch only void elements; that \
                     part of the load is carried by the ersatz material",
                    l.name,
                    case.name,
                    l.nodes.len()
                ));
            }
        }
    }
    out
}

/// Largest nodal displacement magnitude over the nodes of solid elements (scale above the void
/// level): the displacement of the part, not of the ersatz material around it. 0 when no element
/// is solid.
pub fn max_solid_displacement(model: &Model, scale: &[f64], u: &[f64]) -> f64 {
    let lat = model.lattice;
    let d = lat.dim;
    let mut solid_node = vec![false; lat.num_nodes()];
    for (e, &s) in scale.iter().enumerate().take(lat.num_elems()) {
        if s > VOID_LEVEL {
            let [i, j, k] = lat.elem_coords(e);
            for &n in &lat.elem_nodes(i, j, k)[..lat.nodes_per_elem()] {
                solid_node[n] = true;
            }
        }
    }
    largest_norm(&solid_node, d, u)
}

/// [`max_solid_displacement`] on the fine level of a sparse system: `scale` per active element
/// and `u` per dof, both in the level's order.
pub fn max_solid_displacement_on_level(level: &ActiveLevel, scale: &[f64], u: &[f64]) -> f64 {
    let d = level.lat.dim;
    let nn = level.lat.nodes_per_elem();
    let mut solid_node = vec![false; level.num_nodes()];
    for (e, _) in scale.iter().enumerate().filter(|(_, s)| **s > VOID_LEVEL) {
        for &n in &level.conn[e][..nn] {
            solid_node[n as usize] = true;
        }
    }
    largest_norm(&solid_node, d, u)
}

/// The largest `d`-vector norm of `u` over the flagged nodes (0 when none is).
fn largest_norm(flagged: &[bool], d: usize, u: &[f64]) -> f64 {
    flagged
        .par_iter()
        .enumerate()
        .filter(|&(_, &s)| s)
        .map(|(n, _)| {
            u[d * n..d * n + d]
                .iter()
                .map(|x| x * x)
                .sum::<f64>()
                .sqrt()
        })
        .reduce(|| 0.0, f64::max)
}

/// Element-centre stresses of displacement `u` under `scale`, for every element at once:
/// `[element * nv + c]` in Voigt order (2D: xx, yy, xy; 3D: xx, yy, zz, yz, xz, xy; shear as
/// tensor components τ, not engineering strains), multiplied by the element's scale.
pub fn element_stresses(model: &Model, scale: &[f64], u: &[f64]) -> Vec<f64> {
    let lat = model.lattice;
    let nv = model.element.nv;
    let mut out = vec![0.0; lat.num_elems() * nv];
    out.par_chunks_mut(nv)
        .enumerate()
        .for_each(|(e, s)| element_stress(model, scale, u, e, s));
    out
}

/// The element-centre stress of element `e` alone into `out` (its `nv` Voigt components), as
/// [`element_stresses`] computes it (the same arithmetic, so the same bits): for the tracer's
/// distributed sensitivity, which needs the elements of one rank only.
pub fn element_stress(model: &Model, scale: &[f64], u: &[f64], e: usize, out: &mut [f64]) {
    let el = &model.element;
    let (nv, ndof) = (el.nv, el.ndof);
    let ue = element_values(model, u, e);
    let mut eps = [0.0; 6];
    for (r, er) in eps.iter_mut().enumerate().take(nv) {
        let row = &el.b_center[r * ndof..(r + 1) * ndof];
        *er = row.iter().zip(&ue[..ndof]).map(|(b, x)| b * x).sum();
    }
    for (r, sr) in out[..nv].iter_mut().enumerate() {
        let row = &el.constitutive[r * nv..(r + 1) * nv];
        *sr = scale[e] * row.iter().zip(&eps[..nv]).map(|(c, x)| c * x).sum::<f64>();
    }
}

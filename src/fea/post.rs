//! Post-processing and checks: element strain energy density and von Mises stress, reaction forces, islands and loads on void.

use glam::DVec3;
use rayon::prelude::*;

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

/// Element strain energy density and von Mises stress for displacement `u` under `scale`.
pub fn element_fields(model: &Model, scale: &[f64], u: &[f64]) -> ElementFields {
    let lat = model.lattice;
    let d = lat.dim;
    let nn = lat.nodes_per_elem();
    let el = &model.element;
    let (sed, vm): (Vec<f64>, Vec<f64>) = (0..lat.num_elems())
        .into_par_iter()
        .map(|e| {
            let [i, j, k] = lat.elem_coords(e);
            let en = lat.elem_nodes(i, j, k);
            let mut ue = [0.0; 24];
            for l in 0..nn {
                for a in 0..d {
                    ue[d * l + a] = u[d * en[l] + a];
                }
            }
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
    let op = FineOperator {
        lat: model.lattice,
        ke: &model.element.stiffness,
        scale,
        fixed: &model.fixed,
    };
    let mut ku = vec![0.0; u.len()];
    op.apply_free(u, &mut ku);
    let f = model.force(c, scale);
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

/// Warnings for material islands (elements at scale ≥ 1e-3 connected through shared nodes) that
/// touch no support: they float on the ersatz material.
pub fn island_warnings(model: &Model, scale: &[f64]) -> Vec<String> {
    let lat = model.lattice;
    let d = lat.dim;
    let ne = lat.num_elems();
    let solid: Vec<bool> = scale.iter().map(|&s| s >= VOID_LEVEL).collect();
    let mut parent: Vec<usize> = (0..ne).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let [nx, ny, nz] = lat.elems;
    for e in 0..ne {
        if !solid[e] {
            continue;
        }
        let [i, j, k] = lat.elem_coords(e);
        let zr: &[isize] = if d == 3 { &[-1, 0] } else { &[0] };
        for &dz in zr {
            for dy in -1isize..=1 {
                for dx in -1isize..=1 {
                    // Only "earlier" neighbours: each pair once.
                    if (dz, dy, dx) >= (0, 0, 0) {
                        continue;
                    }
                    let (a, b, c) = (i as isize + dx, j as isize + dy, k as isize + dz);
                    if a < 0
                        || b < 0
                        || c < 0
                        || a >= nx as isize
                        || b >= ny as isize
                        || c >= nz as isize
                    {
                        continue;
                    }
                    let o = lat.elem(a as usize, b as usize, c as usize);
                    if solid[o] {
                        let (ra, rb) = (find(&mut parent, e), find(&mut parent, o));
                        if ra != rb {
                            parent[ra] = rb;
                        }
                    }
                }
            }
        }
    }
    let nn = lat.nodes_per_elem();
    let mut supported = vec![false; ne];
    let mut loaded = vec![false; ne];
    let mut count = vec![0usize; ne];
    let mut lo = vec![[usize::MAX; 3]; ne];
    let mut hi = vec![[0usize; 3]; ne];
    for (e, &is_solid) in solid.iter().enumerate() {
        if !is_solid {
            continue;
        }
        let r = find(&mut parent, e);
        let c = lat.elem_coords(e);
        count[r] += 1;
        for a in 0..3 {
            lo[r][a] = lo[r][a].min(c[a]);
            hi[r][a] = hi[r][a].max(c[a]);
        }
        let en = lat.elem_nodes(c[0], c[1], c[2]);
        for &n in &en[..nn] {
            for a in 0..d {
                let g = d * n + a;
                supported[r] |= model.fixed_mask[g];
                loaded[r] |= model.cases.iter().any(|cs| cs.force[g] != 0.0);
            }
        }
    }
    let mut out = Vec::new();
    let islands: Vec<usize> = (0..ne)
        .filter(|&e| solid[e] && find(&mut parent, e) == e && !supported[e])
        .collect();
    for &r in islands.iter().take(5) {
        let h = model.grid.spacing;
        let p0 =
            model.grid.origin + DVec3::new(lo[r][0] as f64, lo[r][1] as f64, lo[r][2] as f64) * h;
        let p1 = model.grid.origin
            + DVec3::new(
                hi[r][0] as f64 + 1.0,
                hi[r][1] as f64 + 1.0,
                hi[r][2] as f64 + 1.0,
            ) * h;
        out.push(format!(
            "material island of {} elements in box {p0} .. {p1} is not connected to any support{}",
            count[r],
            if loaded[r] {
                " and carries load: only the ersatz void material holds it (large displacement)"
            } else {
                "; it carries no load"
            }
        ));
    }
    if islands.len() > 5 {
        out.push(format!(
            "... and {} more unsupported islands",
            islands.len() - 5
        ));
    }
    out
}

/// Warnings for loads whose nodes touch only void elements.
pub fn void_load_warnings(model: &Model, scale: &[f64]) -> Vec<String> {
    let lat = model.lattice;
    let nn = lat.nodes_per_elem();
    let mut touches_solid = vec![false; lat.num_nodes()];
    for (e, &s) in scale.iter().enumerate() {
        if s >= VOID_LEVEL {
            let [i, j, k] = lat.elem_coords(e);
            for &n in &lat.elem_nodes(i, j, k)[..nn] {
                touches_solid[n] = true;
            }
        }
    }
    let mut out = Vec::new();
    for case in &model.cases {
        for l in &case.loads {
            let bad = l.nodes.iter().filter(|&&n| !touches_solid[n]).count();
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

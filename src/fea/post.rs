//! Post-processing and checks: element strain energy density and von Mises stress, reaction forces, islands and loads on void.

use glam::DVec3;
use rayon::prelude::*;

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

/// Material islands (elements at scale ≥ 1e-3 connected through shared nodes) that touch no
/// support float on the ersatz material. Returns `(warnings, errors)`: an island that carries no
/// load is a warning; one that carries load — a force on its nodes or its own weight under
/// gravity — is an error-level warning naming its share of each case's load (the sum of the
/// nodal force magnitudes on its nodes over that sum on all nodes), since the displacements
/// and compliance then describe the ersatz material rather than the part.
pub fn islands(model: &Model, scale: &[f64]) -> (Vec<String>, Vec<String>) {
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
    // "Earlier" neighbours (each pair once), as coordinate offsets and linear index offsets.
    let zr: &[isize] = if d == 3 { &[-1, 0] } else { &[0] };
    let mut earlier = Vec::new();
    for &dz in zr {
        for dy in -1isize..=1 {
            for dx in -1isize..=1 {
                if (dz, dy, dx) < (0, 0, 0) {
                    let lin = dx + nx as isize * (dy + ny as isize * dz);
                    earlier.push(([dx, dy, dz], lin));
                }
            }
        }
    }
    let mut e = 0;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if solid[e] {
                    // e's root so far; components link under their smallest element.
                    let mut re = e;
                    for &(o, lin) in &earlier {
                        let inside = |c: usize, oc: isize, n: usize| {
                            let v = c as isize + oc;
                            v >= 0 && (v as usize) < n
                        };
                        if !(inside(i, o[0], nx) && inside(j, o[1], ny) && inside(k, o[2], nz)) {
                            continue;
                        }
                        let other = (e as isize + lin) as usize;
                        if solid[other] {
                            let ro = find(&mut parent, other);
                            if ro != re {
                                let (lo, hi) = (ro.min(re), ro.max(re));
                                parent[hi] = lo;
                                re = lo;
                            }
                        }
                    }
                }
                e += 1;
            }
        }
    }
    // Per node: does it carry a fixed dof, a load?
    let mut node_fixed = vec![false; lat.num_nodes()];
    for &g in &model.fixed {
        node_fixed[g / d] = true;
    }
    let nn = lat.nodes_per_elem();
    // Which components touch a support (indexed by root).
    let mut supported = vec![false; ne];
    let for_each_solid = |f: &mut dyn FnMut(usize, [usize; 3])| {
        let mut e = 0;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if solid[e] {
                        f(e, [i, j, k]);
                    }
                    e += 1;
                }
            }
        }
    };
    for_each_solid(&mut |e, [i, j, k]| {
        let r = find(&mut parent, e);
        parent[e] = r;
        if !supported[r] {
            supported[r] = lat.elem_nodes(i, j, k)[..nn].iter().any(|&n| node_fixed[n]);
        }
    });
    let islands: Vec<usize> = (0..ne)
        .filter(|&e| solid[e] && parent[e] == e && !supported[e])
        .collect();
    if islands.is_empty() {
        return (Vec::new(), Vec::new());
    }
    // Size, bounding box and load of the unsupported islands only (usually none).
    #[derive(Clone, Copy)]
    struct Island {
        count: usize,
        lo: [usize; 3],
        hi: [usize; 3],
    }
    let mut stats: rustc_hash::FxHashMap<usize, Island> = islands
        .iter()
        .map(|&r| {
            let empty = Island {
                count: 0,
                lo: [usize::MAX; 3],
                hi: [0; 3],
            };
            (r, empty)
        })
        .collect();
    // The island (root) of each node of an unsupported island's elements.
    let mut node_island = vec![usize::MAX; lat.num_nodes()];
    for_each_solid(&mut |e, c| {
        if let Some(st) = stats.get_mut(&parent[e]) {
            st.count += 1;
            for (a, &ca) in c.iter().enumerate() {
                st.lo[a] = st.lo[a].min(ca);
                st.hi[a] = st.hi[a].max(ca);
            }
            let en = lat.elem_nodes(c[0], c[1], c[2]);
            en[..nn].iter().for_each(|&n| node_island[n] = parent[e]);
        }
    });
    // Per case, each island's share of the load (gravity included, by the design's weights).
    let mut shares: rustc_hash::FxHashMap<usize, Vec<f64>> = islands
        .iter()
        .map(|&r| (r, vec![0.0; model.cases.len()]))
        .collect();
    for c in 0..model.cases.len() {
        let f = model.force(c, scale);
        let mut total = 0.0;
        for (n, fn_) in f.chunks(d).enumerate() {
            let m = fn_.iter().map(|x| x * x).sum::<f64>().sqrt();
            total += m;
            if node_island[n] != usize::MAX
                && let Some(s) = shares.get_mut(&node_island[n])
            {
                s[c] += m;
            }
        }
        if total > 0.0 {
            shares.values_mut().for_each(|s| s[c] /= total);
        }
    }
    let mut warnings = Vec::new();
    let mut errors = Vec::new();
    for &r in &islands {
        let Island { count, lo, hi } = stats[&r];
        let h = model.grid.spacing;
        let p0 = model.grid.origin + DVec3::new(lo[0] as f64, lo[1] as f64, lo[2] as f64) * h;
        let p1 = model.grid.origin
            + DVec3::new(hi[0] as f64 + 1.0, hi[1] as f64 + 1.0, hi[2] as f64 + 1.0) * h;
        let what = format!(
            "material island of {count} elements in box {p0} .. {p1} is not connected to any support"
        );
        // A share below 1e-6 is the ersatz weight of void elements around it, not a load.
        let carried: Vec<String> = shares[&r]
            .iter()
            .zip(&model.cases)
            .filter(|(s, _)| **s > 1e-6)
            .map(|(s, case)| {
                let pct = 100.0 * s;
                let pct = if pct >= 0.1 {
                    format!("{pct:.1}%")
                } else {
                    format!("{pct:.2e}%")
                };
                format!("{pct} of the load of case '{}'", case.name)
            })
            .collect();
        if carried.is_empty() {
            if warnings.len() < 5 {
                warnings.push(format!("{what}; it carries no load"));
            } else if warnings.len() == 5 {
                warnings.push("... and more unsupported islands that carry no load".into());
            }
        } else {
            errors.push(format!(
                "{what} and carries {} (forces on its nodes and its own weight): only the ersatz void material holds it, so the displacements and compliance do not describe the part; connect it to a support or remove it",
                carried.join(", ")
            ));
        }
    }
    (warnings, errors)
}

/// The warnings of [`islands`] followed by its error-level warnings, as one list.
pub fn island_warnings(model: &Model, scale: &[f64]) -> Vec<String> {
    let (mut w, e) = islands(model, scale);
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
            scale[lat.elem(ec[0], ec[1], ec[2])] >= VOID_LEVEL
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
    solid_node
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
    let lat = model.lattice;
    let el = &model.element;
    let (d, nn, nv, ndof) = (lat.dim, lat.nodes_per_elem(), el.nv, el.ndof);
    let [i, j, k] = lat.elem_coords(e);
    let en = lat.elem_nodes(i, j, k);
    let mut ue = [0.0; 24];
    for l in 0..nn {
        for a in 0..d {
            ue[d * l + a] = u[d * en[l] + a];
        }
    }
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

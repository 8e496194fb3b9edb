//! Post-processing and checks: element strain energy density and von Mises stress, reaction forces, islands and loads on void.

use glam::DVec3;
use rayon::prelude::*;

use crate::fea::active::level::ActiveLevel;
use crate::fea::cells::CellList;
use crate::fea::field::DofValues;
use crate::fea::lattice::corner_bit;
use crate::fea::model::{Model, VOID_LEVEL};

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
fn element_values<U: DofValues + ?Sized>(model: &Model, u: &U, e: usize) -> [f64; 24] {
    let lat = model.lattice;
    let (d, nn) = (lat.dim, lat.nodes_per_elem());
    let [i, j, k] = lat.elem_coords(e);
    let en = lat.elem_nodes(i, j, k);
    let mut ue = [0.0; 24];
    for l in 0..nn {
        u.node_into(en[l], &mut ue[d * l..d * (l + 1)]);
    }
    ue
}

/// A design's element scales as post-processing reads them: one per box element (a `[f64]` in
/// the lattice's order) or one per cell of the model ([`OnCells`]).
pub trait ElementScales: Sync {
    /// The scale of box element `e`; `None` for an element outside the model (in no system,
    /// whatever a box design says there).
    fn scale_of(&self, model: &Model, e: usize) -> Option<f64>;
}

impl ElementScales for [f64] {
    fn scale_of(&self, model: &Model, e: usize) -> Option<f64> {
        model.active.as_ref().is_none_or(|a| a[e]).then(|| self[e])
    }
}

impl ElementScales for Vec<f64> {
    fn scale_of(&self, model: &Model, e: usize) -> Option<f64> {
        self.as_slice().scale_of(model, e)
    }
}

/// A design on the model's cells: `scale[i]` is the scale of cell `cells.box_index(i)`.
#[derive(Clone, Copy)]
pub struct OnCells<'a> {
    /// The model's cells ([`CellList::of`]).
    pub cells: &'a CellList,
    /// One scale per cell, in the list's order.
    pub scale: &'a [f64],
}

impl ElementScales for OnCells<'_> {
    fn scale_of(&self, _model: &Model, e: usize) -> Option<f64> {
        self.cells.position(e).map(|i| self.scale[i])
    }
}

/// The strain energy density and von Mises stress of element `e` at scale `s`.
fn element_field<U: DofValues + ?Sized>(model: &Model, s: f64, u: &U, e: usize) -> (f64, f64) {
    let d = model.lattice.dim;
    let el = &model.element;
    let ue = element_values(model, u, e);
    let ue = &ue[..el.ndof];
    let sed = 0.5 * s * el.energy2(ue) / el.volume;
    let sigma: Vec<f64> = el.stress(&el.strain(ue)).iter().map(|v| v * s).collect();
    (sed, model.material.von_mises(d, &sigma))
}

/// Element strain energy density and von Mises stress for displacement `u` (a box vector or a
/// [`crate::fea::NodalField`]) under `scale`. Elements outside the model
/// ([`Model::active`]) are in no system and carry nothing: both fields are 0 there, whatever
/// `scale` says.
pub fn element_fields<U: DofValues + ?Sized>(model: &Model, scale: &[f64], u: &U) -> ElementFields {
    let (sed, vm): (Vec<f64>, Vec<f64>) = (0..model.lattice.num_elems())
        .into_par_iter()
        .map(|e| match scale.scale_of(model, e) {
            Some(s) => element_field(model, s, u, e),
            None => (0.0, 0.0),
        })
        .unzip();
    ElementFields {
        strain_energy_density: sed,
        von_mises: vm,
    }
}

/// [`element_fields`] on the model's cells only: one value per cell of `cells`, for a design
/// `cell_scale` on them (the same arithmetic, so the same bits at each cell), nothing of the
/// box's size.
pub fn cell_fields<U: DofValues + ?Sized>(
    model: &Model,
    cells: &CellList,
    cell_scale: &[f64],
    u: &U,
) -> ElementFields {
    let (sed, vm): (Vec<f64>, Vec<f64>) = (0..cells.len())
        .into_par_iter()
        .map(|i| element_field(model, cell_scale[i], u, cells.box_index(i)))
        .unzip();
    ElementFields {
        strain_energy_density: sed,
        von_mises: vm,
    }
}

/// Reaction forces: `K u − f` at the fixed dofs (zero elsewhere), where `f` is the full load of
/// case `c` including the parts that act directly on supported dofs (gravity too): the box
/// vector of [`reaction_rows`].
pub fn reactions<S, U>(model: &Model, scale: &S, c: usize, u: &U) -> Vec<f64>
where
    S: ElementScales + ?Sized,
    U: DofValues + ?Sized,
{
    let mut out = vec![0.0; model.lattice.num_dofs()];
    for (&dof, r) in model.fixed.iter().zip(reaction_rows(model, scale, c, u)) {
        out[dof] = r;
    }
    out
}

/// The reaction `K u − f` of case `c` at each dof of [`Model::fixed`], in its order.
///
/// Each fixed dof's row of `K u` is summed from the elements around its node (those of the
/// model, at their system scale), so the cost follows the supports, not the box; `scale` may
/// be a box design or one on the model's cells ([`OnCells`]), and `u` a box vector or a
/// [`crate::fea::NodalField`].
pub fn reaction_rows<S, U>(model: &Model, scale: &S, c: usize, u: &U) -> Vec<f64>
where
    S: ElementScales + ?Sized,
    U: DofValues + ?Sized,
{
    let lat = model.lattice;
    let (d, nn) = (lat.dim, lat.nodes_per_elem());
    let ndof = d * nn;
    let ke = &model.element.stiffness;
    let case = &model.cases[c];
    let g = case.gravity;
    let weight = if g != DVec3::ZERO && model.material.density > 0.0 {
        model.material.density * model.element.volume / nn as f64
    } else {
        0.0
    };
    model
        .fixed
        .par_iter()
        .map(|&dof| {
            let (n, a) = (dof / d, dof % d);
            let nc = lat.node_coords(n);
            let mut r = -case.force[dof];
            for l in 0..nn {
                // The element having node n as its local corner l.
                let mut ec = [0usize; 3];
                let mut inside = true;
                for (ax, v) in ec.iter_mut().enumerate().take(d) {
                    match nc[ax].checked_sub(corner_bit(l, ax)) {
                        Some(x) if x < lat.elems[ax] => *v = x,
                        _ => inside = false,
                    }
                }
                if !inside {
                    continue;
                }
                let e = lat.elem(ec[0], ec[1], ec[2]);
                let Some(s) = scale.scale_of(model, e) else {
                    continue;
                };
                let ue = element_values(model, u, e);
                let row = &ke[(d * l + a) * ndof..(d * l + a + 1) * ndof];
                let ku: f64 = row.iter().zip(&ue[..ndof]).map(|(k, x)| k * x).sum();
                r += s * ku - weight * s.min(1.0) * g[a];
            }
            r
        })
        .collect()
}

/// The sum per axis of [`reaction_rows`] over `dofs` (dofs of [`Model::fixed`], e.g. one
/// support's; all of them when `None`).
pub fn reaction_total(model: &Model, rows: &[f64], dofs: Option<&[usize]>) -> DVec3 {
    let d = model.dim();
    let mut t = DVec3::ZERO;
    match dofs {
        None => model
            .fixed
            .iter()
            .zip(rows)
            .for_each(|(&g, r)| t[g % d] += r),
        Some(ds) => {
            for &g in ds {
                if let Ok(i) = model.fixed.binary_search(&g) {
                    t[g % d] += rows[i];
                }
            }
        }
    }
    t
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
    loads_on_void(model, touches_solid)
}

/// [`void_load_warnings`] on the fine level of a sparse system, `scale` per active element in
/// the level's order: the loaded nodes' elements are found through the level's incidence, so
/// nothing of the box's size is read. A loaded node that is not the level's (a pressure load
/// keeps its whole face) touches no solid element, as in the box version.
pub fn void_load_warnings_on_level(
    model: &Model,
    level: &ActiveLevel,
    scale: &[f64],
) -> Vec<String> {
    let lat = level.lat;
    let touches_solid = |n: usize| -> bool {
        level.nodes.rank(lat.node_coords(n)).is_some_and(|r| {
            level.incidence[r][..lat.nodes_per_elem()]
                .iter()
                .any(|&e| e != crate::fea::active::level::NONE && scale[e as usize] >= VOID_LEVEL)
        })
    };
    loads_on_void(model, touches_solid)
}

/// One warning per load with nodes for which `touches_solid` is false.
fn loads_on_void(model: &Model, touches_solid: impl Fn(usize) -> bool) -> Vec<String> {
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
pub fn max_solid_displacement<U: DofValues + ?Sized>(model: &Model, scale: &[f64], u: &U) -> f64 {
    let lat = model.lattice;
    let d = lat.dim;
    let mut solid_node = vec![false; lat.num_nodes()];
    for (e, &s) in scale.iter().enumerate().take(lat.num_elems()) {
        if s > VOID_LEVEL && model.active.as_ref().is_none_or(|a| a[e]) {
            let [i, j, k] = lat.elem_coords(e);
            for &n in &lat.elem_nodes(i, j, k)[..lat.nodes_per_elem()] {
                solid_node[n] = true;
            }
        }
    }
    largest_norm(&solid_node, d, u)
}

/// [`max_solid_displacement`] for a design on the model's cells (`cell_scale`, one per cell
/// of `cells`): the nodes of the solid cells are flagged in a bitset of the box's nodes, one
/// bit each.
pub fn max_solid_displacement_cells<U: DofValues + ?Sized>(
    model: &Model,
    cells: &CellList,
    cell_scale: &[f64],
    u: &U,
) -> f64 {
    let lat = model.lattice;
    let nn = lat.nodes_per_elem();
    let mut bits = vec![0u64; lat.num_nodes().div_ceil(64)];
    for (i, _) in cell_scale
        .iter()
        .enumerate()
        .filter(|(_, s)| **s > VOID_LEVEL)
    {
        let [a, b, c] = lat.elem_coords(cells.box_index(i));
        for &n in &lat.elem_nodes(a, b, c)[..nn] {
            bits[n / 64] |= 1 << (n % 64);
        }
    }
    let d = lat.dim;
    bits.par_iter()
        .enumerate()
        .filter(|(_, w)| **w != 0)
        .map(|(w, &word)| {
            let mut b = word;
            let mut m = 0.0f64;
            while b != 0 {
                let n = 64 * w + b.trailing_zeros() as usize;
                b &= b - 1;
                let s: f64 = (0..d)
                    .map(|a| {
                        let x = u.dof(d * n + a);
                        x * x
                    })
                    .sum();
                m = m.max(s.sqrt());
            }
            m
        })
        .reduce(|| 0.0, f64::max)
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
fn largest_norm<U: DofValues + ?Sized>(flagged: &[bool], d: usize, u: &U) -> f64 {
    flagged
        .par_iter()
        .enumerate()
        .filter(|&(_, &s)| s)
        .map(|(n, _)| {
            (0..d)
                .map(|a| {
                    let x = u.dof(d * n + a);
                    x * x
                })
                .sum::<f64>()
                .sqrt()
        })
        .reduce(|| 0.0, f64::max)
}

/// Element-centre stresses of displacement `u` under `scale`, for every element at once:
/// `[element * nv + c]` in Voigt order (2D: xx, yy, xy; 3D: xx, yy, zz, yz, xz, xy; shear as
/// tensor components τ, not engineering strains), multiplied by the element's scale.
pub fn element_stresses<U: DofValues + ?Sized>(model: &Model, scale: &[f64], u: &U) -> Vec<f64> {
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
pub fn element_stress<U: DofValues + ?Sized>(
    model: &Model,
    scale: &[f64],
    u: &U,
    e: usize,
    out: &mut [f64],
) {
    let el = &model.element;
    let (nv, ndof) = (el.nv, el.ndof);
    if model.active.as_ref().is_some_and(|a| !a[e]) {
        // Outside the model: in no system, no stress.
        out[..nv].fill(0.0);
        return;
    }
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

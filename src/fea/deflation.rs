//! Piecewise rigid-body deflation: the rigid motions of every stiff piece that no support holds, added to the multigrid V-cycle as a coarse space, so that CG does not pay for the near-mechanisms of thresholded designs.
//!
//! **Why.** A thresholded voxel design has pieces held to the rest only through edges,
//! corners or the ersatz void ([`crate::fea::mechanisms`]). Each such piece moves rigidly at
//! an energy of the order of the void's stiffness or of its joint: a near-null mode of `K`. The
//! geometric coarse levels cannot represent it once the piece is smaller than their cells, and
//! CG then spends iterations on every such mode (issue 23: the rocker arm's front climbed to
//! 215 CG iterations at 1 mm and past 800 at 0.5 mm, against 12 for its solid box).
//!
//! **Coarse space.** The *pieces* are the face-connected components (6-connectivity in 3D, 4
//! in 2D) of the elements of scale at least [`STIFF`] (½) that hold no fixed dof. Cut cells
//! of a smoothed design (scales between void and ½) count as soft: a piece held only through
//! them moves nearly rigidly. `Z` has,
//! per piece, its rigid motions on its nodes: the `dim` translations and the rotations about
//! its centroid (one in 2D, three in 3D), the latter scaled by the piece's radius. Pieces meet
//! only at shared nodes (their joints), so `E = Zᵀ K Z` is sparse; it is factored by sparse
//! Cholesky ([`DirectSolver`]). `K Z` is computed element by element on the elements touching
//! the pieces, so building costs what the pieces cost, not the system.
//!
//! **Preconditioner.** The balancing (BNN) form of the deflated V-cycle `B`:
//! `P = Q + (I − Q K) B (I − K Q)` with `Q = Z E⁻¹ Zᵀ` (Mandel, "Balancing domain
//! decomposition", 1993; Tang, Nabben, Vuik and Erlangga, "Comparison of two-level
//! preconditioners derived from deflation, domain decomposition and multigrid methods", J. Sci.
//! Comput. 2009, where it is A-DEF2's symmetric variant). `P` is symmetric positive definite
//! for any symmetric positive definite `B` and positive semidefinite `Q`, so CG stays valid and
//! still solves the true system to its tolerance: deflation changes the iteration count only.
//! Each application adds two solves with `E` and sparse products with `Z` and `K Z`.
//!
//! **Invariants.** `Z` and `K Z` are zero at fixed dofs (the system's rows there are
//! identities and a held piece is not in `Z`). The result depends on the design only, not on
//! thread counts: every sum runs in a fixed order.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::fea::active::ActiveLevel;
use crate::fea::active::level::NONE;
use crate::fea::direct::DirectSolver;
use crate::fea::lattice::Lattice;
use crate::fea::solve::Preconditioned;

/// The elements and nodes of a system in its own numbering: what [`Deflation::pieces`] needs
/// to find the pieces and their nodes.
pub trait Cells: Sync {
    /// Spatial dimension, 2 or 3.
    fn dim(&self) -> usize;
    /// Number of elements.
    fn num_elems(&self) -> usize;
    /// Number of dofs.
    fn num_dofs(&self) -> usize;
    /// Lattice coordinates of element `e`.
    fn elem_cell(&self, e: usize) -> [usize; 3];
    /// The element at lattice coordinates `c`, if it is one of the system's.
    fn elem_at(&self, c: [usize; 3]) -> Option<usize>;
    /// The corner nodes of element `e` in local (binary) order (the first `2^dim` entries).
    fn elem_nodes(&self, e: usize) -> [usize; 8];
    /// Lattice coordinates of node `n`.
    fn node_cell(&self, n: usize) -> [usize; 3];
    /// The elements that have node `n` as a corner (`None` for absent ones).
    fn node_elems(&self, n: usize) -> [Option<usize>; 8];
}

impl Cells for Lattice {
    fn dim(&self) -> usize {
        self.dim
    }
    fn num_elems(&self) -> usize {
        Lattice::num_elems(self)
    }
    fn num_dofs(&self) -> usize {
        Lattice::num_dofs(self)
    }
    fn elem_cell(&self, e: usize) -> [usize; 3] {
        self.elem_coords(e)
    }
    fn elem_at(&self, c: [usize; 3]) -> Option<usize> {
        (0..3)
            .all(|a| c[a] < self.elems[a])
            .then(|| self.elem(c[0], c[1], c[2]))
    }
    fn elem_nodes(&self, e: usize) -> [usize; 8] {
        let [i, j, k] = self.elem_coords(e);
        Lattice::elem_nodes(self, i, j, k)
    }
    fn node_cell(&self, n: usize) -> [usize; 3] {
        self.node_coords(n)
    }
    fn node_elems(&self, n: usize) -> [Option<usize>; 8] {
        let c = self.node_coords(n);
        let mut out = [None; 8];
        for (l, o) in out.iter_mut().enumerate().take(self.nodes_per_elem()) {
            let b = [l & 1, (l >> 1) & 1, (l >> 2) & 1];
            if (0..3).all(|a| c[a] >= b[a]) {
                *o = self.elem_at([c[0] - b[0], c[1] - b[1], c[2] - b[2]]);
            }
        }
        out
    }
}

impl Cells for ActiveLevel {
    fn dim(&self) -> usize {
        self.lat.dim
    }
    fn num_elems(&self) -> usize {
        ActiveLevel::num_elems(self)
    }
    fn num_dofs(&self) -> usize {
        ActiveLevel::num_dofs(self)
    }
    fn elem_cell(&self, e: usize) -> [usize; 3] {
        self.elem_cells[e].map(|v| v as usize)
    }
    fn elem_at(&self, c: [usize; 3]) -> Option<usize> {
        if (0..3).any(|a| c[a] >= self.lat.elems[a]) {
            return None;
        }
        self.elems.rank(c)
    }
    fn elem_nodes(&self, e: usize) -> [usize; 8] {
        self.conn[e].map(|v| v as usize)
    }
    fn node_cell(&self, n: usize) -> [usize; 3] {
        self.node_cells[n].map(|v| v as usize)
    }
    fn node_elems(&self, n: usize) -> [Option<usize>; 8] {
        self.incidence[n].map(|v| (v != NONE).then_some(v as usize))
    }
}

/// A sparse vector: sorted dofs and their values.
#[derive(Clone, Debug, Default)]
struct Column {
    dofs: Vec<u32>,
    vals: Vec<f64>,
}

impl Column {
    fn dot(&self, x: &[f64]) -> f64 {
        self.dofs
            .iter()
            .zip(&self.vals)
            .map(|(&d, &v)| v * x[d as usize])
            .sum()
    }
    fn axpy(&self, a: f64, y: &mut [f64]) {
        for (&d, &v) in self.dofs.iter().zip(&self.vals) {
            y[d as usize] += a * v;
        }
    }
}

/// The deflation space of one design and its factored Galerkin matrix; see the module doc.
pub struct Deflation {
    z: Vec<Column>,
    kz: Vec<Column>,
    e: DirectSolver,
    pieces: usize,
    /// Work vectors: one per dof, two per column.
    t: Vec<f64>,
    w: Vec<f64>,
    v: Vec<f64>,
}

impl Deflation {
    /// The deflation space of the design `scale` (one stiffness scale per element of `cells`,
    /// 0 for an element outside the system) with shared element matrix `ke` and fixed dofs
    /// `fixed` (one flag per dof of `cells`); `None` when no piece is free of the supports.
    pub fn pieces(
        cells: &impl Cells,
        scale: &[f64],
        fixed: &[bool],
        ke: &[f64],
    ) -> Result<Option<Self>> {
        let d = cells.dim();
        let nn = 1usize << d;
        let ne = cells.num_elems();
        if scale.len() != ne || fixed.len() != cells.num_dofs() || ke.len() != (nn * d).pow(2) {
            return Err(Error::Numerical(
                "deflation: scales, fixed flags or element matrix of the wrong size (internal)"
                    .into(),
            ));
        }
        let comps = components(cells, scale);
        let ncomp = comps.len();
        let pieces: Vec<Vec<usize>> = comps
            .into_par_iter()
            .filter_map(|elems| {
                let mut nodes: Vec<usize> = elems
                    .iter()
                    .flat_map(|&e| cells.elem_nodes(e).into_iter().take(nn))
                    .collect();
                nodes.sort_unstable();
                nodes.dedup();
                let held = nodes.iter().any(|&n| (0..d).any(|a| fixed[d * n + a]));
                (!held).then_some(nodes)
            })
            .collect();
        log::debug!(
            "deflation: {ncomp} face components of cells of scale ≥ {STIFF}, {} free of the \
             supports",
            pieces.len()
        );
        if pieces.is_empty() {
            return Ok(None);
        }
        let modes = if d == 2 { 3 } else { 6 };
        let cols: Vec<(Vec<Column>, Vec<Column>)> = pieces
            .par_iter()
            .map(|nodes| piece_columns(cells, scale, fixed, ke, nodes))
            .collect();
        let (mut z, mut kz) = (Vec::new(), Vec::new());
        for (a, b) in cols {
            z.extend(a);
            kz.extend(b);
        }
        let m = z.len();
        debug_assert_eq!(m, modes * pieces.len());
        let lower = galerkin(&z, &kz);
        let e = factor(m, lower)?;
        Ok(Some(Self {
            z,
            kz,
            e,
            pieces: pieces.len(),
            t: vec![0.0; cells.num_dofs()],
            w: vec![0.0; m],
            v: vec![0.0; m],
        }))
    }

    /// Number of pieces (each gives `dim` translations and `2·dim − 3` rotations).
    pub fn num_pieces(&self) -> usize {
        self.pieces
    }

    /// Number of columns of `Z`.
    pub fn num_columns(&self) -> usize {
        self.z.len()
    }

    /// `z = P r` for the V-cycle (or any SPD preconditioner) `inner`: see the module doc.
    pub(crate) fn precondition<S: Preconditioned + ?Sized>(
        &mut self,
        inner: &mut S,
        r: &[f64],
        z: &mut [f64],
        scratch: &mut [f64],
    ) {
        for (w, c) in self.w.iter_mut().zip(&self.z) {
            *w = c.dot(r);
        }
        self.e.solve_in_place(&mut self.w);
        self.t.copy_from_slice(r);
        for (&w, c) in self.w.iter().zip(&self.kz) {
            c.axpy(-w, &mut self.t);
        }
        inner.precondition(&self.t, z, scratch);
        for (v, c) in self.v.iter_mut().zip(&self.kz) {
            *v = c.dot(z);
        }
        self.e.solve_in_place(&mut self.v);
        for ((&w, &v), c) in self.w.iter().zip(&self.v).zip(&self.z) {
            c.axpy(w - v, z);
        }
    }
}

/// A system preconditioned by its V-cycle with [`Deflation`]'s balancing correction.
pub(crate) struct Deflated<'a, S: ?Sized> {
    /// The system and its V-cycle.
    pub inner: &'a mut S,
    /// The deflation space.
    pub deflation: &'a mut Deflation,
}

impl<S: Preconditioned + ?Sized> Preconditioned for Deflated<'_, S> {
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.inner.apply(x, y);
    }
    fn fixed(&self) -> &[usize] {
        self.inner.fixed()
    }
    fn precondition(&mut self, r: &[f64], z: &mut [f64], scratch: &mut [f64]) {
        self.deflation.precondition(&mut *self.inner, r, z, scratch);
    }
    fn sum(&self, local: f64) -> f64 {
        self.inner.sum(local)
    }
}

/// The element scale from which an element belongs to a piece (the near-mechanism counts'
/// threshold, [`crate::fea::mechanisms`]).
pub const STIFF: f64 = 0.5;

/// The face-connected components of the elements of scale at least [`STIFF`], each as
/// its sorted element list, in order of their smallest element.
fn components(cells: &impl Cells, scale: &[f64]) -> Vec<Vec<usize>> {
    let ne = cells.num_elems();
    let d = cells.dim();
    let stiff = |e: usize| scale[e] >= STIFF;
    let mut parent: Vec<u32> = (0..ne as u32).collect();
    for e in (0..ne).filter(|&e| stiff(e)) {
        let c = cells.elem_cell(e);
        for a in 0..d {
            let mut up = c;
            up[a] += 1;
            if let Some(f) = cells.elem_at(up).filter(|&f| stiff(f)) {
                union(&mut parent, e, f);
            }
        }
    }
    let mut label = vec![u32::MAX; ne];
    let mut out: Vec<Vec<usize>> = Vec::new();
    for e in (0..ne).filter(|&e| stiff(e)) {
        let r = find(&mut parent, e);
        if label[r] == u32::MAX {
            label[r] = out.len() as u32;
            out.push(Vec::new());
        }
        out[label[r] as usize].push(e);
    }
    out
}

fn find(parent: &mut [u32], mut x: usize) -> usize {
    while parent[x] as usize != x {
        let p = parent[x] as usize;
        parent[x] = parent[p];
        x = p;
    }
    x
}

fn union(parent: &mut [u32], a: usize, b: usize) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        parent[hi] = lo as u32;
    }
}

/// The rigid-motion columns of the piece with sorted `nodes`, and their products with `K`.
fn piece_columns(
    cells: &impl Cells,
    scale: &[f64],
    fixed: &[bool],
    ke: &[f64],
    nodes: &[usize],
) -> (Vec<Column>, Vec<Column>) {
    let d = cells.dim();
    let nn = 1usize << d;
    let nl = nn * d;
    let pos = |n: usize| -> [f64; 3] {
        let c = cells.node_cell(n);
        [c[0] as f64, c[1] as f64, c[2] as f64]
    };
    let mut centre = [0.0; 3];
    for &n in nodes {
        let p = pos(n);
        (0..3).for_each(|a| centre[a] += p[a]);
    }
    centre = centre.map(|v| v / nodes.len() as f64);
    let radius = nodes
        .iter()
        .map(|&n| {
            let p = pos(n);
            (0..3)
                .map(|a| (p[a] - centre[a]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.5f64, f64::max);
    // Mode m at node n, axis a: translations first, then rotations about the centre.
    let rotations: &[usize] = if d == 2 { &[2] } else { &[0, 1, 2] };
    let modes = d + rotations.len();
    let mode = |m: usize, n: usize, a: usize| -> f64 {
        if m < d {
            return f64::from(u8::from(m == a));
        }
        let w = rotations[m - d];
        let p = pos(n);
        let r = [0, 1, 2].map(|b| (p[b] - centre[b]) / radius);
        // (e_w × r)_a
        match (w, a) {
            (0, 1) => -r[2],
            (0, 2) => r[1],
            (1, 0) => r[2],
            (1, 2) => -r[0],
            (2, 0) => -r[1],
            (2, 1) => r[0],
            _ => 0.0,
        }
    };
    let z: Vec<Column> = (0..modes)
        .map(|m| {
            let mut c = Column::default();
            for &n in nodes {
                for a in 0..d {
                    let v = mode(m, n, a);
                    if v != 0.0 {
                        c.dofs.push((d * n + a) as u32);
                        c.vals.push(v);
                    }
                }
            }
            c
        })
        .collect();
    // The elements touching the piece, and their nodes (the footprint of K Z).
    let mut elems: Vec<usize> = nodes
        .iter()
        .flat_map(|&n| cells.node_elems(n).into_iter().flatten())
        .filter(|&e| scale[e] > 0.0)
        .collect();
    elems.sort_unstable();
    elems.dedup();
    let mut foot: Vec<usize> = elems
        .iter()
        .flat_map(|&e| cells.elem_nodes(e).into_iter().take(nn))
        .collect();
    foot.sort_unstable();
    foot.dedup();
    let mut acc = vec![0.0; foot.len() * d * modes];
    let mut zl = vec![0.0; nl];
    for &e in &elems {
        let en = cells.elem_nodes(e);
        let s = scale[e];
        // Every element here touches the piece, and all its nodes are in the footprint.
        let inside: [bool; 8] =
            std::array::from_fn(|l| l < nn && nodes.binary_search(&en[l]).is_ok());
        let slot: [usize; 8] = std::array::from_fn(|l| {
            if l < nn {
                foot.partition_point(|&x| x < en[l])
            } else {
                0
            }
        });
        for m in 0..modes {
            for l in 0..nn {
                for a in 0..d {
                    zl[d * l + a] = if inside[l] { mode(m, en[l], a) } else { 0.0 };
                }
            }
            for (l, &f) in slot.iter().enumerate().take(nn) {
                for a in 0..d {
                    let row = &ke[(d * l + a) * nl..(d * l + a + 1) * nl];
                    let y: f64 = row.iter().zip(&zl).map(|(k, x)| k * x).sum();
                    acc[(f * d + a) * modes + m] += s * y;
                }
            }
        }
    }
    let kz: Vec<Column> = (0..modes)
        .map(|m| {
            let mut c = Column::default();
            for (f, &n) in foot.iter().enumerate() {
                for a in 0..d {
                    let v = acc[(f * d + a) * modes + m];
                    if v != 0.0 && !fixed[d * n + a] {
                        c.dofs.push((d * n + a) as u32);
                        c.vals.push(v);
                    }
                }
            }
            c
        })
        .collect();
    (z, kz)
}

/// The lower triangle of `E = Zᵀ (K Z)` as unique `(row, col, value)` entries, sorted.
fn galerkin(z: &[Column], kz: &[Column]) -> Vec<(usize, usize, f64)> {
    // Which columns of Z are nonzero at each dof, sorted by dof.
    let mut at: Vec<(u32, u32, f64)> = z
        .iter()
        .enumerate()
        .flat_map(|(i, c)| {
            c.dofs
                .iter()
                .zip(&c.vals)
                .map(move |(&d, &v)| (d, i as u32, v))
        })
        .collect();
    at.sort_unstable_by_key(|&(d, i, _)| (d, i));
    let mut entries: Vec<(usize, usize, f64)> = kz
        .par_iter()
        .enumerate()
        .flat_map_iter(|(j, c)| {
            let mut row: Vec<(usize, usize, f64)> = Vec::new();
            for (&d, &v) in c.dofs.iter().zip(&c.vals) {
                let lo = at.partition_point(|x| x.0 < d);
                for &(_, i, zi) in at[lo..].iter().take_while(|x| x.0 == d) {
                    if i as usize >= j {
                        row.push((i as usize, j, zi * v));
                    }
                }
            }
            row.sort_unstable_by_key(|&(i, _, _)| i);
            merge(row)
        })
        .collect();
    entries.sort_unstable_by_key(|&(i, j, _)| (j, i));
    entries
}

/// Sum the values of equal `(row, col)` keys of entries sorted by key.
fn merge(sorted: Vec<(usize, usize, f64)>) -> Vec<(usize, usize, f64)> {
    let mut out: Vec<(usize, usize, f64)> = Vec::with_capacity(sorted.len());
    for (i, j, v) in sorted {
        match out.last_mut() {
            Some(l) if l.0 == i && l.1 == j => l.2 += v,
            _ => out.push((i, j, v)),
        }
    }
    out
}

/// Sparse Cholesky of `E`, retried with its diagonal raised by `ε·diag` if rounding leaves it
/// only semidefinite (the balancing preconditioner stays SPD for any SPSD `Q`).
fn factor(m: usize, lower: Vec<(usize, usize, f64)>) -> Result<DirectSolver> {
    use faer::sparse::Triplet;
    let mut last = None;
    for eps in [0.0, 1e-12, 1e-10, 1e-8, 1e-6] {
        let t: Vec<Triplet<usize, usize, f64>> = lower
            .iter()
            .map(|&(i, j, v)| Triplet::new(i, j, if i == j { v * (1.0 + eps) } else { v }))
            .collect();
        match DirectSolver::from_lower_triplets(m, &t, None) {
            Ok((s, _)) => {
                if eps > 0.0 {
                    log::debug!("deflation: E factored with its diagonal raised by {eps:e}");
                }
                return Ok(s);
            }
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| Error::Numerical("deflation: E not factored (internal)".into())))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::fea::operator::FineOperator;
    use crate::fea::{
        Face, Layout, Load, LoadKind, Material, Method, Model, Region, SolverOptions, Support,
        solve_with,
    };
    use crate::geom::GridSpec;
    use glam::DVec3;

    /// A cantilever clamped at x- and pulled down at x+, with the given layout (2D on a grid of
    /// one layer).
    pub(crate) fn cantilever(dims: [usize; 3], layout: Layout) -> Model {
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
        let options = SolverOptions {
            method: Method::Multigrid,
            layout,
            check_islands: false,
            ..Default::default()
        };
        Model::new(grid, Material::default(), &[support], &[load], options).unwrap()
    }

    /// A thresholded design with near-mechanisms: a solid beam along x through the middle,
    /// loose 2×2×2 blocks in the void, a block joined to the beam by one edge and a chain of
    /// cells joined corner to corner, everything else void (1e-6).
    fn design_with_pieces(lat: &Lattice) -> Vec<f64> {
        let [nx, ny, nz] = lat.elems;
        let mut s = vec![1e-6; lat.num_elems()];
        let mut set = |i: usize, j: usize, k: usize| {
            if i < nx && j < ny && k < nz {
                s[lat.elem(i, j, k)] = 1.0;
            }
        };
        for i in 0..nx {
            for j in ny / 2 - 1..ny / 2 + 1 {
                for k in nz / 2 - 1..nz / 2 + 1 {
                    set(i, j, k);
                }
            }
        }
        // Loose blocks.
        for (bi, bj, bk) in [(3, 0, 0), (9, 0, 5), (14, 6, 1), (6, 6, 6)] {
            for (di, dj, dk) in (0..8).map(|l| (l & 1, (l >> 1) & 1, l >> 2)) {
                set(bi + di, bj + dj, bk + dk);
            }
        }
        // A block joined to the beam by an edge: the beam spans j, k in [ny/2-1, ny/2+1).
        let (j0, k0) = (ny / 2 + 1, nz / 2 + 1);
        for (di, dj, dk) in (0..8).map(|l| (l & 1, (l >> 1) & 1, l >> 2)) {
            set(11 + di, j0 + dj, k0 + dk);
        }
        // A corner chain hanging below the beam.
        for c in 0..3 {
            set(5 + c, ny / 2 - 2 - c, nz / 2 - 2 - c);
        }
        s
    }

    #[test]
    fn the_element_products_equal_the_operator_applied_to_the_rigid_motions() {
        let model = cantilever([18, 8, 8], Layout::Dense);
        let scale = design_with_pieces(&model.lattice);
        let fixed = model.fixed_mask().into_owned();
        let d = Deflation::pieces(&model.lattice, &scale, &fixed, &model.element.stiffness)
            .unwrap()
            .unwrap();
        // 4 loose blocks, the edge-joined block and 3 corner-joined cells; the beam is held.
        assert_eq!(d.num_pieces(), 8);
        assert_eq!(d.num_columns(), 48);
        let op = FineOperator {
            lat: model.lattice,
            ke: &model.element.stiffness,
            scale: &scale,
            fixed: &model.held_dofs(),
        };
        let n = model.num_dofs();
        for (z, kz) in d.z.iter().zip(&d.kz) {
            let mut x = vec![0.0; n];
            z.axpy(1.0, &mut x);
            let mut y = vec![0.0; n];
            op.apply(&x, &mut y);
            let mut got = vec![0.0; n];
            kz.axpy(1.0, &mut got);
            // Rounding: a rigid motion's element products cancel to ~1e-16 of K's entries.
            let kmax = model
                .element
                .stiffness
                .iter()
                .map(|v| v.abs())
                .fold(0.0, f64::max);
            let big = y.iter().map(|v| v.abs()).fold(0.0, f64::max);
            let err = y
                .iter()
                .zip(&got)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err <= 1e-9 * big + 1e-13 * kmax, "{err} of {big}");
            assert!(
                big > 1e-9 * kmax,
                "a loose piece's rigid motion costs void energy"
            );
        }
    }

    #[test]
    fn the_balancing_preconditioner_is_symmetric_and_removes_the_deflated_error() {
        let model = cantilever([18, 8, 8], Layout::Dense);
        let scale = design_with_pieces(&model.lattice);
        let fixed = model.fixed_mask().into_owned();
        let mut d = Deflation::pieces(&model.lattice, &scale, &fixed, &model.element.stiffness)
            .unwrap()
            .unwrap();
        let n = model.num_dofs();
        // Any SPD inner preconditioner: a diagonal one, enough to test the algebra.
        struct Diag(Vec<f64>, Vec<usize>);
        impl Preconditioned for Diag {
            fn apply(&self, _: &[f64], _: &mut [f64]) {}
            fn fixed(&self) -> &[usize] {
                &self.1
            }
            fn precondition(&mut self, r: &[f64], z: &mut [f64], _: &mut [f64]) {
                for ((z, r), w) in z.iter_mut().zip(r).zip(&self.0) {
                    *z = r * w;
                }
            }
        }
        let mut inner = Diag(
            (0..n)
                .map(|i| if fixed[i] { 0.0 } else { 1.0 + (i % 7) as f64 })
                .collect(),
            model.held_dofs().into_owned(),
        );
        let vec = |seed: usize| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    if fixed[i] {
                        0.0
                    } else {
                        (((i * 7919 + seed * 104_729) % 1000) as f64 / 500.0) - 1.0
                    }
                })
                .collect()
        };
        let (x, y) = (vec(1), vec(2));
        let mut scratch = vec![0.0; n];
        let (mut px, mut py) = (vec![0.0; n], vec![0.0; n]);
        d.precondition(&mut inner, &x, &mut px, &mut scratch);
        d.precondition(&mut inner, &y, &mut py, &mut scratch);
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(a, b)| a * b).sum::<f64>();
        let (a, b) = (dot(&y, &px), dot(&x, &py));
        assert!((a - b).abs() <= 1e-10 * a.abs().max(b.abs()), "{a} vs {b}");
        assert!(dot(&x, &px) > 0.0);
        // P K z = z for z in span Z: the coarse space is solved exactly.
        let op = FineOperator {
            lat: model.lattice,
            ke: &model.element.stiffness,
            scale: &scale,
            fixed: &model.held_dofs(),
        };
        let mut z = vec![0.0; n];
        d.z[3].axpy(1.0, &mut z);
        d.z[20].axpy(-0.5, &mut z);
        let mut kz = vec![0.0; n];
        op.apply(&z, &mut kz);
        let mut pkz = vec![0.0; n];
        d.precondition(&mut inner, &kz, &mut pkz, &mut scratch);
        let big = z.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let err = z
            .iter()
            .zip(&pkz)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err <= 1e-6 * big, "{err} of {big}");
    }

    /// Solve `scale` on `model` to 1e-10 with and without deflation: the same compliance to
    /// 1e-8, in at most half the iterations with it.
    fn assert_deflation_halves_the_iterations(model: &Model, scale: &[f64], what: &str) {
        let run = |deflate: bool| {
            let mut o = model.options;
            o.tolerance = 1e-10;
            o.multigrid.deflate = deflate;
            solve_with(model, scale, None, &o).unwrap()
        };
        let (plain, deflated) = (run(false), run(true));
        let (cp, cd) = (plain.compliance(), deflated.compliance());
        assert!((cp - cd).abs() <= 1e-8 * cp, "{what}: {cp} vs {cd}");
        let (ip, id) = (plain.iterations(), deflated.iterations());
        eprintln!("{what}: {ip} CG iterations, {id} deflated");
        assert!(
            2 * id <= ip,
            "{what}: {id} iterations deflated against {ip} without"
        );
    }

    /// The same solution with and without deflation, in at most half the iterations with it,
    /// on both layouts.
    #[test]
    fn deflation_cuts_the_iterations_on_loose_pieces_and_keeps_the_solution() {
        for layout in [Layout::Dense, Layout::Sparse] {
            let model = cantilever([24, 10, 10], layout);
            let scale = design_with_pieces(&model.lattice);
            assert_deflation_halves_the_iterations(&model, &scale, &format!("{layout:?}"));
        }
    }

    /// In 2D (three modes per piece): loose squares beside a beam, one of them joined to
    /// another by a corner; the same solution in at most half the iterations, and E's columns
    /// are 3 per piece.
    #[test]
    fn deflation_works_in_2d_with_three_modes_per_piece() {
        let mut model = cantilever([40, 16, 1], Layout::Dense);
        model.options.multigrid.max_coarse_dofs = 200;
        let lat = model.lattice;
        let mut scale = vec![1e-6; lat.num_elems()];
        for i in 0..40 {
            for j in 7..9 {
                scale[lat.elem(i, j, 0)] = 1.0;
            }
        }
        for (bi, bj) in [(4, 1), (12, 12), (20, 2), (30, 11), (35, 3)] {
            for (di, dj) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                scale[lat.elem(bi + di, bj + dj, 0)] = 1.0;
            }
        }
        // Joined to the first square by a corner.
        for (di, dj) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            scale[lat.elem(6 + di, 3 + dj, 0)] = 1.0;
        }
        let d = Deflation::pieces(&lat, &scale, &model.fixed_mask(), &model.element.stiffness)
            .unwrap()
            .unwrap();
        assert_eq!((d.num_pieces(), d.num_columns()), (6, 18));
        assert_deflation_halves_the_iterations(&model, &scale, "2D");
    }
}

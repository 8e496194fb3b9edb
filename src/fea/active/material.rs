//! A material-aware coarse space for the sparse multigrid (`[solver] coarse_space =
//! "material"`): each coarse element is duplicated once per connected piece of material among
//! its children, and coarse nodes are shared only where the pieces touch.
//!
//! Why: the geometric coarse space interpolates every fine node in a coarse cell from that
//! cell's eight corners, so two thin members that pass through one coarse cell, separated by
//! void, are forced to move together on every coarse level. Their relative motions are then
//! missing from the coarse space, and neither the smoother (local) nor the cycle shape can
//! supply them: on the rocker arm's stored design an exact first coarse level (a two-grid
//! method) still took 780 CG iterations (issue #23, note s7). Dick, Georgii and Westermann, *A
//! real-time multigrid finite hexahedra method for elasticity simulation using CUDA*
//! (Simulation Modelling Practice and Theory 19, 2011), §4, give every connected component of
//! a coarse cell's children its own coarse element and its own nodes; this module builds that
//! space for the sparse layout.
//!
//! ## Algorithm (level `k` → `k + 1`; level 0 is the fine [`ActiveLevel`])
//! 1. *Material.* A fine element is material when its scale exceeds [`MATERIAL_LEVEL`]
//!    ([`crate::fea::model::VOID_LEVEL`], 1e-3 of the solid); the rest is void. A coarse
//!    element is material when its component is. The space is therefore design-dependent and
//!    is rebuilt for every design ([`MaterialHierarchy::new`]).
//! 2. *Duplicates.* The elements of level `k` are grouped by parent cell (`c / 2` per axis).
//!    In each group, two elements are connected when both are material or both void and they
//!    share a node (a node *id*: on coarse levels, two duplicates at one lattice point may hold
//!    different nodes there). Each connected component is one element of level `k + 1` (a
//!    *duplicate* of the parent cell), with its own eight corner nodes.
//! 3. *The nodes a fine node takes.* A node `n` of level `k` at lattice point `c` interpolates
//!    trilinearly, as the geometric transfer does, from the coarse lattice points `m` of the
//!    smallest coarse cell face, edge or vertex containing it (`c / 2` along even axes, both of
//!    `(c ± 1) / 2` along odd ones, weight `2^-(odd axes)`). Which *copy* of each `m`: `D(n)` is
//!    the set of duplicates holding a material element with node `n`, or, when no material
//!    element has it, those holding a void one. Every duplicate of `D(n)` contains every such
//!    `m` as a corner (it is a duplicate of a cell containing `c`).
//! 4. *Sharing.* For every node `n` and every `m` of its stencil, the corners `m` of all the
//!    duplicates in `D(n)` are merged (union–find). So two duplicates share a coarse node
//!    exactly where a fine node touched by both interpolates from it: pieces that touch share
//!    the coarse nodes along the contact, pieces apart share none, and material shares no
//!    node with void. `P`'s row of `n` takes its stencil's copies from any duplicate of
//!    `D(n)` (all give the same nodes after the merge). Corners that no row names are *dead*
//!    coarse dofs (a zero row of `Pᵀ A P`, masked to the identity as everywhere else).
//! 5. *Operators.* Level 1 is `Pᵀ A P` exactly, element by element: a fine element whose
//!    nodes all interpolate from its own duplicate (every material element, most void ones)
//!    adds `(W_p ⊗ I)ᵀ s K̃ (W_p ⊗ I)` to the duplicate's matrix, with the eight products
//!    `W_pᵀ K W_p` computed once (as [`crate::fea::active::galerkin`]); a void element with a
//!    node that interpolates from a material duplicate adds its product with its own rows of
//!    `P` (up to 27 lattice points' copies). Fixed fine dofs are masked out of `P` as on the
//!    geometric path. Deeper levels coarsen the level above by the same rule and take
//!    `Pᵀ A P` by a sparse triple product. Coarse operators are stored as block CSR (`d × d`
//!    blocks per node pair, f64): the duplicates and the void couplings make them
//!    unstructured.
//! 6. *Cycle.* The same cycle as [`crate::fea::active::ActiveHierarchy`]: Chebyshev–Jacobi
//!    (or damped Jacobi) on every level but the coarsest, its interval from a Lanczos
//!    estimate; the coarsest solved by a sparse Cholesky; V or W shape
//!    ([`crate::fea::multigrid::cycle`]).
//!
//! ## Invariants
//! - `P` is single-valued and, restricted to a fine element's nodes, maps onto coarse dofs
//!   only; every coarse operator is exactly `Pᵀ A P` of the level above (no dropped term), so
//!   it is symmetric positive semidefinite, and definite off its dead dofs wherever the fine
//!   operator is. The preconditioner is the symmetric cycle of such levels, hence SPD (the
//!   argument of [`crate::fea::multigrid::cycle`]).
//! - With one material component per coarse cell and no void the space *is* the geometric
//!   one (a solid box gives the same operators and iteration counts).
//! - Deterministic: levels are numbered by parent cell, then component, then corner.
//!
//! The dense layout keeps the geometric space (its stencil storage cannot hold duplicated
//! nodes), and the distributed solver refuses the key (its levels are decomposed once, and
//! these are rebuilt per design).
//!
//! Within one 2 × 2 × 2 coarse cell all children share its centre node, so on the first level a
//! cell has at most one material and one void duplicate: what the rule separates there are
//! members that lie in *neighbouring* coarse cells and share a coarse lattice point but no
//! fine node (two plates one void cell apart), and material from void. On deeper levels the
//! elements are duplicates, connected only through shared node ids, so members apart on the
//! level below stay apart within one coarse cell too.
//!
//! ## Measured (issue #23, note s8; release, 2 cores shared with other jobs)
//! - Thin bars (24 × 8 × 8, the cycle tests' design, default tolerance): with one coarse
//!   level (a two-grid method) 18 CG iterations against the geometric space's 224; with four
//!   levels 115 against 264 (asserted in the tests).
//! - The rocker arm's stored 1 mm design (`data/rocker/rocker-1mm-vf0.70.grid`, 153,990 dofs):
//!   two-grid 73 against 780; the default four levels 258 against 788 (6.0 s against 10.0 s in
//!   the V-cycles); three levels 193; `cycle = "w"` 186; `deflate_pieces = true` 140 (220
//!   geometric). The first level has 31,773 dofs against 25,950 (7,152 duplicates). So the first coarse space was the missing piece, but the deeper levels lose most
//!   of the two-grid gain: each coarsening of the duplicated levels is weaker than the first.
//! - The rocker's 1 mm front to vf 0.4 (64 solves; the same 17 volume fractions, compliances
//!   within 2.1e-12 of the geometric front): 2,928 CG iterations against 3,175 (largest 148
//!   against 214, median 41 against 35); with `deflate_pieces = true` 2,841 (largest 140). It
//!   wins on the hard middle of the front (designs near vf 0.6: 130 against 214) and loses a
//!   little on the easy end. CPU 83 s against 61 s (run back to back, loaded machine): an
//!   iteration costs about 1.6× (the assembled block-CSR levels are larger than the geometric
//!   element form, and level 1 has 20% more dofs), and the per-design set-up about 0.35 s
//!   against 0.09 s (17 s over the front's 48 designs).
//!
//! The default stays `"geometric"`: on the front the material space saves 8% of the iterations
//! and costs 35% more CPU, and it is not run under mpirun. What is left: the deeper levels
//! (four levels give 258 where the two-grid method gives 73 on the stored design) and the cost
//! per iteration. Tried and not kept: level 1 applied in element form (the duplicates' matrices
//! gathered node by node), slower than the block CSR here.

use faer::sparse::Triplet;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::fea::active::galerkin::Interpolation;
use crate::fea::active::hierarchy::{ActiveHierarchy, box_dof};
use crate::fea::active::kernel::{self, Matrices};
use crate::fea::active::level::{ActiveLevel, NONE, corner};
use crate::fea::direct::DirectSolver;
use crate::fea::model::VOID_LEVEL;
use crate::fea::multigrid::chebyshev::{self, Bounds};
use crate::fea::multigrid::cycle::{Levels, Residual, solve_coarse};
use crate::fea::multigrid::{
    MultigridOptions, Precision, SmoothLevel, Smoother, Work, inverse_diagonal, solve_coarsest,
};
use crate::fea::solve::Preconditioned;

/// The element scale above which an element counts as material for the coarse space.
pub const MATERIAL_LEVEL: f64 = VOID_LEVEL;

/// The coarse space of the sparse multigrid (`[solver] coarse_space`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CoarseSpace {
    /// Trilinear interpolation from the parent cell's corners (the default).
    Geometric,
    /// Duplicated coarse elements per material component (this module).
    Material,
}

impl CoarseSpace {
    /// The `[solver] coarse_space` value naming this space.
    pub fn key(self) -> &'static str {
        match self {
            CoarseSpace::Geometric => "geometric",
            CoarseSpace::Material => "material",
        }
    }
}

/// A level's elements and nodes as the coarsening sees them.
struct Mesh<'a> {
    dim: usize,
    elem_cells: &'a [[u32; 3]],
    conn: &'a [[u32; 8]],
    material: &'a [bool],
    node_cells: &'a [[u32; 3]],
}

/// A coarse level: duplicated elements, each on one cell of the level's lattice.
struct Coarse {
    elem_cells: Vec<[u32; 3]>,
    conn: Vec<[u32; 8]>,
    material: Vec<bool>,
    node_cells: Vec<[u32; 3]>,
}

impl Coarse {
    fn mesh(&self, dim: usize) -> Mesh<'_> {
        Mesh {
            dim,
            elem_cells: &self.elem_cells,
            conn: &self.conn,
            material: &self.material,
            node_cells: &self.node_cells,
        }
    }
}

/// A prolongation by nodes (`P = W ⊗ I`): per fine node its coarse nodes and weights, and the
/// transpose.
struct Prolongation {
    start: Vec<u32>,
    col: Vec<u32>,
    w: Vec<f64>,
    t_start: Vec<u32>,
    t_row: Vec<u32>,
    t_w: Vec<f64>,
}

impl Prolongation {
    fn from_rows(rows: &[Vec<(u32, f64)>], nc: usize) -> Self {
        let mut start = Vec::with_capacity(rows.len() + 1);
        start.push(0u32);
        let (mut col, mut w) = (Vec::new(), Vec::new());
        for r in rows {
            for &(c, x) in r {
                col.push(c);
                w.push(x);
            }
            start.push(col.len() as u32);
        }
        let mut t_start = vec![0u32; nc + 1];
        for &c in &col {
            t_start[c as usize + 1] += 1;
        }
        for i in 0..nc {
            t_start[i + 1] += t_start[i];
        }
        let mut next = t_start[..nc].to_vec();
        let mut t_row = vec![0u32; col.len()];
        let mut t_w = vec![0.0; col.len()];
        for f in 0..rows.len() {
            for k in start[f] as usize..start[f + 1] as usize {
                let c = col[k] as usize;
                t_row[next[c] as usize] = f as u32;
                t_w[next[c] as usize] = w[k];
                next[c] += 1;
            }
        }
        Self {
            start,
            col,
            w,
            t_start,
            t_row,
            t_w,
        }
    }

    fn row(&self, f: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = self.start[f] as usize..self.start[f + 1] as usize;
        self.col[r.clone()]
            .iter()
            .zip(&self.w[r])
            .map(|(&c, &w)| (c as usize, w))
    }

    /// `x_f += P x_c`, leaving `fine_mask`ed dofs unchanged.
    fn prolong_add(&self, d: usize, xc: &[f64], xf: &mut [f64], fine_mask: &[bool]) {
        xf.par_chunks_mut(d)
            .with_min_len(256)
            .enumerate()
            .for_each(|(n, xn)| {
                for (a, x) in xn.iter_mut().enumerate() {
                    if !fine_mask[d * n + a] {
                        *x += self.row(n).map(|(c, w)| w * xc[d * c + a]).sum::<f64>();
                    }
                }
            });
    }

    /// `b_c = Pᵀ r_f`, ignoring `fine_mask`ed dofs and zero at `coarse_mask`ed ones.
    fn restrict(&self, d: usize, rf: &[f64], bc: &mut [f64], fine_mask: &[bool], cm: &[bool]) {
        bc.par_chunks_mut(d)
            .with_min_len(256)
            .enumerate()
            .for_each(|(c, bn)| {
                let r = self.t_start[c] as usize..self.t_start[c + 1] as usize;
                for (a, b) in bn.iter_mut().enumerate() {
                    *b = 0.0;
                    if cm[d * c + a] {
                        continue;
                    }
                    for (&f, &w) in self.t_row[r.clone()].iter().zip(&self.t_w[r.clone()]) {
                        let i = d * f as usize + a;
                        if !fine_mask[i] {
                            *b += w * rf[i];
                        }
                    }
                }
            });
    }
}

/// A small union–find.
struct Union(Vec<u32>);

impl Union {
    fn new(n: usize) -> Self {
        Self((0..n as u32).collect())
    }
    fn find(&mut self, mut i: usize) -> usize {
        while self.0[i] as usize != i {
            let p = self.0[i] as usize;
            self.0[i] = self.0[p];
            i = p;
        }
        i
    }
    fn union(&mut self, a: usize, b: usize) {
        let (a, b) = (self.find(a), self.find(b));
        if a != b {
            let (lo, hi) = (a.min(b), a.max(b));
            self.0[hi] = lo as u32;
        }
    }
}

/// The coarse lattice points a node at `c` interpolates from, with their weights.
fn stencil(dim: usize, c: [u32; 3]) -> Vec<([u32; 3], f64)> {
    let mut out = vec![([0u32; 3], 1.0)];
    for a in 0..3 {
        let v = c[a];
        if a < dim && v % 2 == 1 {
            out = out
                .into_iter()
                .flat_map(|(m, w)| {
                    let (mut lo, mut hi) = (m, m);
                    lo[a] = (v - 1) / 2;
                    hi[a] = v.div_ceil(2);
                    [(lo, 0.5 * w), (hi, 0.5 * w)]
                })
                .collect();
        } else {
            for (m, _) in out.iter_mut() {
                m[a] = v / 2;
            }
        }
    }
    out
}

/// The local corner of coarse cell `cell` at lattice point `m`.
fn local(dim: usize, cell: [u32; 3], m: [u32; 3]) -> Result<usize> {
    let mut l = 0;
    for a in 0..dim {
        match m[a].checked_sub(cell[a]) {
            Some(b @ 0..=1) => l |= (b as usize) << a,
            _ => {
                return Err(Error::Numerical(
                    "material coarse space: a stencil point outside its cell (internal)".into(),
                ));
            }
        }
    }
    Ok(l)
}

/// One coarsening step (the module docs, steps 2–4): the coarse level, `P` from the fine nodes,
/// per fine element its duplicate, and per fine node `D(n)` (sorted).
/// What [`coarsen`] returns: the coarse level, `P`, per fine element its duplicate, and per
/// fine node `D(n)`.
type Coarsened = (Coarse, Prolongation, Vec<u32>, Vec<Vec<u32>>);

fn coarsen(mesh: &Mesh) -> Result<Coarsened> {
    let d = mesh.dim;
    let nn = 1usize << d;
    let ne = mesh.conn.len();
    let nf = mesh.node_cells.len();
    let key = |e: usize| {
        let c = mesh.elem_cells[e];
        (u64::from(c[2] / 2) << 42) | (u64::from(c[1] / 2) << 21) | u64::from(c[0] / 2)
    };
    let mut order: Vec<usize> = (0..ne).collect();
    order.sort_unstable_by_key(|&e| (key(e), e));
    let mut dup_of = vec![0u32; ne];
    let (mut elem_cells, mut material) = (Vec::new(), Vec::new());
    for group in order.chunk_by(|&a, &b| key(a) == key(b)) {
        let k = group.len();
        let mut parent: Vec<usize> = (0..k).collect();
        fn root(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                i = p[i];
            }
            i
        }
        for i in 0..k {
            for j in i + 1..k {
                let (a, b) = (group[i], group[j]);
                if mesh.material[a] != mesh.material[b] {
                    continue;
                }
                let shared = mesh.conn[a][..nn]
                    .iter()
                    .any(|&n| n != NONE && mesh.conn[b][..nn].contains(&n));
                if shared {
                    let (ra, rb) = (root(&mut parent, i), root(&mut parent, j));
                    if ra != rb {
                        parent[ra.max(rb)] = ra.min(rb);
                    }
                }
            }
        }
        let c = mesh.elem_cells[group[0]];
        let cell = [c[0] / 2, c[1] / 2, c[2] / 2];
        let mut ids = vec![u32::MAX; k];
        for i in 0..k {
            let r = root(&mut parent, i);
            if ids[r] == u32::MAX {
                ids[r] = elem_cells.len() as u32;
                elem_cells.push(cell);
                material.push(mesh.material[group[i]]);
            }
            dup_of[group[i]] = ids[r];
        }
    }
    let nd = elem_cells.len();
    // D(n): the duplicates of the best class (material over void) touching n.
    let mut best = vec![0u8; nf];
    for e in 0..ne {
        let class = if mesh.material[e] { 2 } else { 1 };
        for &n in mesh.conn[e][..nn].iter().filter(|&&n| n != NONE) {
            best[n as usize] = best[n as usize].max(class);
        }
    }
    let mut dups: Vec<Vec<u32>> = vec![Vec::new(); nf];
    for (e, &dup) in dup_of.iter().enumerate() {
        let class = if mesh.material[e] { 2 } else { 1 };
        for &n in mesh.conn[e][..nn].iter().filter(|&&n| n != NONE) {
            if best[n as usize] == class {
                dups[n as usize].push(dup);
            }
        }
    }
    for l in dups.iter_mut() {
        l.sort_unstable();
        l.dedup();
    }
    // Merge the copies (duplicate, corner) that one fine node interpolates from.
    let mut uf = Union::new(nd * nn);
    let stencils: Vec<Vec<([u32; 3], f64)>> =
        mesh.node_cells.iter().map(|&c| stencil(d, c)).collect();
    for n in 0..nf {
        let Some((&d0, rest)) = dups[n].split_first() else {
            return Err(Error::Numerical(
                "material coarse space: a node of no element (internal)".into(),
            ));
        };
        for &(m, _) in &stencils[n] {
            let l0 = local(d, elem_cells[d0 as usize], m)?;
            for &dd in rest {
                let l = local(d, elem_cells[dd as usize], m)?;
                uf.union(d0 as usize * nn + l0, dd as usize * nn + l);
            }
        }
    }
    // Only the copies that some row of P names become nodes (the others would be dead).
    let mut named = vec![false; nd * nn];
    for n in 0..nf {
        let d0 = dups[n][0] as usize;
        for &(m, _) in &stencils[n] {
            let l = local(d, elem_cells[d0], m)?;
            let r = uf.find(d0 * nn + l);
            named[r] = true;
        }
    }
    let mut id = vec![u32::MAX; nd * nn];
    let mut node_cells = Vec::new();
    let mut conn = vec![[NONE; 8]; nd];
    for (dd, cn) in conn.iter_mut().enumerate() {
        for (l, slot) in cn.iter_mut().enumerate().take(nn) {
            let r = uf.find(dd * nn + l);
            if !named[r] {
                continue;
            }
            if id[r] == u32::MAX {
                id[r] = node_cells.len() as u32;
                let b = corner(l);
                let c = elem_cells[dd];
                node_cells.push([c[0] + b[0] as u32, c[1] + b[1] as u32, c[2] + b[2] as u32]);
            }
            *slot = id[r];
        }
    }
    let rows: Vec<Vec<(u32, f64)>> = (0..nf)
        .map(|n| {
            let d0 = dups[n][0] as usize;
            stencils[n]
                .iter()
                .map(|&(m, w)| Ok((conn[d0][local(d, elem_cells[d0], m)?], w)))
                .collect::<Result<Vec<_>>>()
        })
        .collect::<Result<_>>()?;
    let p = Prolongation::from_rows(&rows, node_cells.len());
    Ok((
        Coarse {
            elem_cells,
            conn,
            material,
            node_cells,
        },
        p,
        dup_of,
        dups,
    ))
}

/// A symmetric operator in block CSR: `d × d` blocks (row-major) per node pair, computed in
/// f64 (`val`) and, on the levels that are not the coarsest, stored in single precision
/// (`single`, with `val` dropped) unless [`Precision::Double`] is asked for.
struct BlockCsr {
    d: usize,
    start: Vec<usize>,
    col: Vec<u32>,
    val: Vec<f64>,
    single: Vec<f32>,
}

impl BlockCsr {
    /// The pattern of the node lists `lists` (each list couples all its nodes), zero values.
    fn pattern(d: usize, n: usize, lists: &[&[u32]]) -> Self {
        let mut rows: Vec<Vec<u32>> = vec![Vec::new(); n];
        for l in lists {
            for &i in l.iter().filter(|&&i| i != NONE) {
                rows[i as usize].extend(l.iter().filter(|&&j| j != NONE));
            }
        }
        let mut start = Vec::with_capacity(n + 1);
        start.push(0);
        let mut col = Vec::new();
        for r in rows.iter_mut() {
            r.sort_unstable();
            r.dedup();
            col.extend_from_slice(r);
            start.push(col.len());
        }
        let val = vec![0.0; col.len() * d * d];
        Self {
            d,
            start,
            col,
            val,
            single: Vec::new(),
        }
    }

    fn num_nodes(&self) -> usize {
        self.start.len() - 1
    }

    /// The block (i, j)'s offset in `val`.
    fn slot(&self, i: usize, j: u32) -> Option<usize> {
        let r = &self.col[self.start[i]..self.start[i + 1]];
        r.binary_search(&j)
            .ok()
            .map(|k| (self.start[i] + k) * self.d * self.d)
    }

    /// Add the dense matrix `m` (row-major over `nodes.len() · d` dofs) on `nodes`, skipping
    /// the rows and columns of [`NONE`] nodes (whose entries are zero).
    fn add_dense(&mut self, nodes: &[u32], m: &[f64]) -> Result<()> {
        let d = self.d;
        let nd = nodes.len() * d;
        for (li, &i) in nodes.iter().enumerate().filter(|(_, i)| **i != NONE) {
            for (lj, &j) in nodes.iter().enumerate().filter(|(_, j)| **j != NONE) {
                let s = self.slot(i as usize, j).ok_or_else(|| {
                    Error::Numerical("material coarse space: a missing block (internal)".into())
                })?;
                for a in 0..d {
                    for b in 0..d {
                        self.val[s + a * d + b] += m[(li * d + a) * nd + lj * d + b];
                    }
                }
            }
        }
        Ok(())
    }

    /// Make the operator exactly symmetric: each block above the diagonal becomes the
    /// transpose of its mirror below (the triple product sums them in different orders).
    fn symmetrize(&mut self) {
        let d = self.d;
        for i in 0..self.num_nodes() {
            for k in self.start[i]..self.start[i + 1] {
                let j = self.col[k] as usize;
                if j >= i {
                    continue;
                }
                if let Some(s) = self.slot(j, i as u32) {
                    for a in 0..d {
                        for b in 0..d {
                            self.val[s + a * d + b] = self.val[k * d * d + b * d + a];
                        }
                    }
                }
            }
        }
    }

    /// Store the values in single precision (dropping the f64 ones).
    fn store_single(&mut self) {
        self.single = self.val.iter().map(|&v| v as f32).collect();
        self.val = Vec::new();
    }

    /// `y = A x`.
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        if self.single.is_empty() {
            self.apply_with(&self.val, x, y);
        } else {
            self.apply_with(&self.single, x, y);
        }
    }

    fn apply_with<T: Copy + Into<f64> + Sync>(&self, val: &[T], x: &[f64], y: &mut [f64]) {
        y.par_chunks_mut(self.d)
            .with_min_len(256)
            .enumerate()
            .for_each(|(i, yi)| {
                yi.fill(0.0);
                self.row_add(val, i, x, yi);
            });
    }

    /// `y_i += (A x)_i` for node row `i`.
    fn row_add<T: Copy + Into<f64>>(&self, val: &[T], i: usize, x: &[f64], yi: &mut [f64]) {
        let d = self.d;
        for k in self.start[i]..self.start[i + 1] {
            let j = self.col[k] as usize;
            let blk = &val[k * d * d..(k + 1) * d * d];
            let xj = &x[d * j..d * j + d];
            for a in 0..d {
                let mut s = 0.0;
                for b in 0..d {
                    s += blk[a * d + b].into() * xj[b];
                }
                yi[a] += s;
            }
        }
    }

    fn value(&self, k: usize) -> f64 {
        if self.single.is_empty() {
            self.val[k]
        } else {
            f64::from(self.single[k])
        }
    }

    fn diagonal(&self) -> Vec<f64> {
        let d = self.d;
        let mut out = vec![0.0; self.num_nodes() * d];
        for i in 0..self.num_nodes() {
            if let Some(s) = self.slot(i, i as u32) {
                for a in 0..d {
                    out[d * i + a] = self.value(s + a * d + a);
                }
            }
        }
        out
    }

    /// `Pᵀ A P` for the node prolongation `p` onto `nc` coarse nodes.
    fn galerkin(&self, p: &Prolongation, nc: usize) -> Self {
        let d = self.d;
        let dd = d * d;
        let rows: Vec<(Vec<u32>, Vec<f64>)> = (0..nc)
            .into_par_iter()
            .map_init(
                || (vec![usize::MAX; nc], Vec::<u32>::new(), Vec::<f64>::new()),
                |(pos, cols, acc), ci| {
                    cols.clear();
                    acc.clear();
                    for t in p.t_start[ci] as usize..p.t_start[ci + 1] as usize {
                        let (i, wi) = (p.t_row[t] as usize, p.t_w[t]);
                        for k in self.start[i]..self.start[i + 1] {
                            let j = self.col[k] as usize;
                            let blk = &self.val[k * dd..(k + 1) * dd];
                            for (cj, wj) in p.row(j) {
                                if pos[cj] == usize::MAX {
                                    pos[cj] = cols.len();
                                    cols.push(cj as u32);
                                    acc.extend(std::iter::repeat_n(0.0, dd));
                                }
                                let o = pos[cj] * dd;
                                let w = wi * wj;
                                for (a, b) in acc[o..o + dd].iter_mut().zip(blk) {
                                    *a += w * b;
                                }
                            }
                        }
                    }
                    let mut idx: Vec<usize> = (0..cols.len()).collect();
                    idx.sort_unstable_by_key(|&k| cols[k]);
                    let sc: Vec<u32> = idx.iter().map(|&k| cols[k]).collect();
                    let mut sv = Vec::with_capacity(acc.len());
                    for &k in &idx {
                        sv.extend_from_slice(&acc[k * dd..(k + 1) * dd]);
                    }
                    for &c in cols.iter() {
                        pos[c as usize] = usize::MAX;
                    }
                    (sc, sv)
                },
            )
            .collect();
        let mut start = Vec::with_capacity(nc + 1);
        start.push(0);
        let (mut col, mut val) = (Vec::new(), Vec::new());
        for (c, v) in rows {
            col.extend(c);
            val.extend(v);
            start.push(col.len());
        }
        Self {
            d,
            start,
            col,
            val,
            single: Vec::new(),
        }
    }
}

/// Level 1's operator `Pᵀ A P` from the fine elements (module docs, step 5).
#[allow(clippy::too_many_arguments)]
fn first_level(
    fine: &ActiveLevel,
    ke: &[f64],
    scale: &[f64],
    fixed: &[bool],
    coarse: &Coarse,
    p: &Prolongation,
    dup_of: &[u32],
    dups: &[Vec<u32>],
) -> Result<BlockCsr> {
    let d = fine.lat.dim;
    let nn = 1usize << d;
    let nd = d * nn;
    let interp = Interpolation::new(d);
    let mut t = vec![0.0; nd * nd];
    let products: Vec<Vec<f64>> = (0..nn)
        .map(|q| {
            let mut m = vec![0.0; nd * nd];
            interp.add_product(q, ke, &mut t, &mut m);
            m
        })
        .collect();
    let nc = coarse.node_cells.len();
    let ndup = coarse.conn.len();
    let pattern = |e: usize| -> u32 {
        (0..nd)
            .filter(|&l| fixed[d * fine.conn[e][l / d] as usize + l % d])
            .fold(0u32, |acc, l| acc | (1 << l))
    };
    let masked_ke = |e: usize, pat: u32, out: &mut [f64]| {
        let s = scale[e];
        for i in 0..nd {
            for j in 0..nd {
                let f = (pat >> i | pat >> j) & 1 == 1;
                out[i * nd + j] = if f { 0.0 } else { s * ke[i * nd + j] };
            }
        }
    };
    // The duplicates' element matrices from their consistent children; the other (void)
    // elements listed.
    let mut dup_mats = vec![0.0; ndup * nd * nd];
    let mut others = Vec::new();
    let mut k = vec![0.0; nd * nd];
    for e in 0..fine.num_elems() {
        let dd = dup_of[e];
        let own = fine.conn[e][..nn]
            .iter()
            .all(|&n| dups[n as usize].binary_search(&dd).is_ok());
        if !own {
            others.push(e);
            continue;
        }
        let c = fine.elem_cells[e];
        let cell = coarse.elem_cells[dd as usize];
        let q = (0..d).fold(0, |acc, a| acc | (((c[a] - 2 * cell[a]) as usize) << a));
        let acc = &mut dup_mats[dd as usize * nd * nd..(dd as usize + 1) * nd * nd];
        let pat = pattern(e);
        if pat == 0 {
            for (a, m) in acc.iter_mut().zip(&products[q]) {
                *a += scale[e] * m;
            }
        } else {
            masked_ke(e, pat, &mut k);
            interp.add_product(q, &k, &mut t, acc);
        }
    }
    // The other elements' coarse node lists and products.
    let extra: Vec<(Vec<u32>, Vec<f64>)> = others
        .par_iter()
        .map_init(
            || vec![0.0; nd * nd],
            |k, &e| {
                let mut nodes: Vec<u32> = fine.conn[e][..nn]
                    .iter()
                    .flat_map(|&n| p.row(n as usize).map(|(c, _)| c as u32))
                    .collect();
                nodes.sort_unstable();
                nodes.dedup();
                // Per local node, its (local coarse node, weight) entries of P.
                let rows: Vec<Vec<(usize, f64)>> = fine.conn[e][..nn]
                    .iter()
                    .map(|&n| {
                        p.row(n as usize)
                            .map(|(c, w)| (nodes.binary_search(&(c as u32)).unwrap_or(0), w))
                            .collect()
                    })
                    .collect();
                masked_ke(e, pattern(e), k);
                let qd = nodes.len() * d;
                // tk = K (R ⊗ I): nd × qd.
                let mut tk = vec![0.0; nd * qd];
                for i in 0..nd {
                    for (l, row) in rows.iter().enumerate() {
                        for b in 0..d {
                            let kv = k[i * nd + l * d + b];
                            for &(j, w) in row {
                                tk[i * qd + j * d + b] += kv * w;
                            }
                        }
                    }
                }
                // out = (R ⊗ I)ᵀ tk: qd × qd.
                let mut out = vec![0.0; qd * qd];
                for (l, row) in rows.iter().enumerate() {
                    for a in 0..d {
                        let src = &tk[(l * d + a) * qd..(l * d + a + 1) * qd];
                        for &(j, w) in row {
                            let dst = &mut out[(j * d + a) * qd..(j * d + a + 1) * qd];
                            for (o, s) in dst.iter_mut().zip(src) {
                                *o += w * s;
                            }
                        }
                    }
                }
                (nodes, out)
            },
        )
        .collect();
    // Exactly symmetric element matrices (the products are symmetric up to rounding).
    for m in dup_mats.chunks_mut(nd * nd) {
        for i in 0..nd {
            for j in i + 1..nd {
                m[i * nd + j] = m[j * nd + i];
            }
        }
    }
    let mut lists: Vec<&[u32]> = coarse.conn.iter().map(|c| &c[..nn]).collect();
    lists.extend(extra.iter().map(|(n, _)| n.as_slice()));
    let mut a = BlockCsr::pattern(d, nc, &lists);
    for (dd, c) in coarse.conn.iter().enumerate() {
        a.add_dense(&c[..nn], &dup_mats[dd * nd * nd..(dd + 1) * nd * nd])?;
    }
    for (nodes, m) in &extra {
        a.add_dense(nodes, m)?;
    }
    Ok(a)
}

/// The multigrid cycle on the material-aware coarse space of one design, above the fine level
/// of an [`ActiveHierarchy`] (which applies level 0).
pub struct MaterialHierarchy {
    opts: MultigridOptions,
    dim: usize,
    /// `transfers[l]`: from level `l + 1` to level `l`.
    transfers: Vec<Prolongation>,
    /// `ops[l - 1]`: level `l`'s operator.
    ops: Vec<BlockCsr>,
    /// Per level, fixed (fine) or dead (coarse) dofs.
    masks: Vec<Vec<bool>>,
    masked: Vec<Vec<usize>>,
    inv_diag: Vec<Vec<f32>>,
    bounds: Vec<Bounds>,
    coarse: Option<DirectSolver>,
    work: Vec<Work>,
    residual: Vec<Residual>,
    /// Elements (duplicates) per coarse level.
    elems: Vec<usize>,
}

impl MaterialHierarchy {
    /// The hierarchy for the design whose fine element scales `fine`'s level 0 holds
    /// ([`ActiveHierarchy::set_fine_scale`]): coarse levels until one has at most
    /// `max_coarse_dofs` dofs or stops shrinking.
    pub fn new(fine: &ActiveHierarchy, opts: &MultigridOptions) -> Result<Self> {
        let t0 = std::time::Instant::now();
        let lv = fine.fine();
        let scale = fine.scale();
        let d = lv.lat.dim;
        let mut fixed_mask = vec![false; lv.num_dofs()];
        for &i in fine.fixed() {
            fixed_mask[i] = true;
        }
        let material: Vec<bool> = scale.iter().map(|&s| s > MATERIAL_LEVEL).collect();
        let mut transfers = Vec::new();
        let mut ops: Vec<BlockCsr> = Vec::new();
        let mut coarse_levels: Vec<Coarse> = Vec::new();
        let mut dofs = lv.num_dofs();
        let mut lat = lv.lat;
        let mut times = (0.0, 0.0, 0.0);
        while dofs > opts.max_coarse_dofs && lat.coarsened() != lat {
            let mesh = match coarse_levels.last() {
                None => Mesh {
                    dim: d,
                    elem_cells: &lv.elem_cells,
                    conn: &lv.conn,
                    material: &material,
                    node_cells: &lv.node_cells,
                },
                Some(c) => c.mesh(d),
            };
            let tc = std::time::Instant::now();
            let (c, p, dup_of, dups) = coarsen(&mesh)?;
            times.0 += tc.elapsed().as_secs_f64();
            let tc = std::time::Instant::now();
            let nc = c.node_cells.len();
            if nc >= mesh.node_cells.len() {
                break;
            }
            let a = match ops.last() {
                None => first_level(lv, fine.ke(), scale, &fixed_mask, &c, &p, &dup_of, &dups)?,
                Some(prev) => prev.galerkin(&p, nc),
            };
            times.1 += tc.elapsed().as_secs_f64();
            lat = lat.coarsened();
            dofs = d * nc;
            transfers.push(p);
            ops.push(a);
            coarse_levels.push(c);
        }
        if ops.is_empty() {
            return Err(Error::Invalid(
                "[solver] coarse_space = \"material\": the grid is too small for a coarse level; \
                 set coarse_space = \"geometric\" or method = \"direct\""
                    .into(),
            ));
        }
        let nl = ops.len() + 1;
        for a in ops.iter_mut() {
            a.symmetrize();
        }
        if opts.coarse_precision == Precision::Single {
            for a in ops.iter_mut().take(nl - 2) {
                a.store_single();
            }
        }
        let mut h = Self {
            opts: *opts,
            dim: d,
            transfers,
            masks: vec![fixed_mask],
            masked: vec![fine.fixed().to_vec()],
            inv_diag: vec![Vec::new(); nl],
            bounds: vec![Bounds::from_estimate(1.0); nl],
            coarse: None,
            work: Vec::new(),
            residual: (0..nl).map(|_| Residual::default()).collect(),
            elems: coarse_levels.iter().map(|c| c.conn.len()).collect(),
            ops,
        };
        h.work.push(Work::default());
        for a in &h.ops {
            let n = a.num_nodes() * d;
            h.work.push(Work::new(n, false));
        }
        let factor = match opts.smoother {
            Smoother::Jacobi => opts.omega,
            Smoother::Chebyshev => 1.0,
        };
        for l in 0..nl {
            let diag = if l == 0 {
                kernel::diagonal(
                    lv,
                    Matrices::Shared {
                        ke: fine.ke(),
                        scale,
                    },
                )
            } else {
                h.ops[l - 1].diagonal()
            };
            if l > 0 {
                h.masks.push(diag.iter().map(|&g| g == 0.0).collect());
                h.masked
                    .push((0..diag.len()).filter(|&i| h.masks[l][i]).collect());
            }
            let mut inv = Vec::new();
            inverse_diagonal(factor, &diag, &h.masks[l], &mut inv);
            h.inv_diag[l] = inv;
            if opts.smoother == Smoother::Chebyshev && l + 1 < nl {
                let est = if l == 0 {
                    chebyshev::estimate_lambda_max_with(
                        |x, y| fine.apply_level(0, x, y),
                        &h.inv_diag[0],
                        &h.masks[0],
                        |i| box_dof(lv, i),
                        |v| v,
                    )
                } else {
                    let this = &h;
                    chebyshev::estimate_lambda_max_with(
                        |x, y| this.apply_level(l, x, y),
                        &this.inv_diag[l],
                        &this.masks[l],
                        |i| i as u64,
                        |v| v,
                    )
                };
                h.bounds[l] = Bounds::from_estimate(est);
            }
        }
        let tc = std::time::Instant::now();
        h.factor_coarsest()?;
        times.2 = tc.elapsed().as_secs_f64();
        log::debug!(
            "material multigrid set-up: {nl} levels, {:?} dofs, {:?} coarse elements, {:.4} s \
             (coarsening {:.4} s, Galerkin {:.4} s, coarsest factor {:.4} s)",
            h.level_dofs(lv),
            h.elems,
            t0.elapsed().as_secs_f64(),
            times.0,
            times.1,
            times.2
        );
        Ok(h)
    }

    /// Dofs per level, finest first.
    pub fn level_dofs(&self, fine: &ActiveLevel) -> Vec<usize> {
        std::iter::once(fine.num_dofs())
            .chain(self.ops.iter().map(|a| a.num_nodes() * self.dim))
            .collect()
    }

    /// Number of levels, fine included.
    pub fn num_levels(&self) -> usize {
        self.ops.len() + 1
    }

    /// Coarse elements (duplicates) per coarse level.
    pub fn coarse_elems(&self) -> &[usize] {
        &self.elems
    }

    /// `y = A_l x` on coarse level `l ≥ 1`, identity rows at its dead dofs.
    fn apply_level(&self, l: usize, x: &[f64], y: &mut [f64]) {
        self.ops[l - 1].apply(x, y);
        for &i in &self.masked[l] {
            y[i] = x[i];
        }
    }

    /// Assemble and factor the coarsest level (dead dofs as identity), raising the diagonal
    /// as [`ActiveHierarchy`] does when the Galerkin operator is only semidefinite.
    fn factor_coarsest(&mut self) -> Result<()> {
        let l = self.ops.len();
        let a = &self.ops[l - 1];
        let d = self.dim;
        let mask = &self.masks[l];
        let n = a.num_nodes() * d;
        let mut t: Vec<(usize, usize, f64)> = Vec::new();
        for i in 0..a.num_nodes() {
            for k in a.start[i]..a.start[i + 1] {
                let j = a.col[k] as usize;
                for r in 0..d {
                    for c in 0..d {
                        let (gr, gc) = (d * i + r, d * j + c);
                        if gr < gc {
                            continue;
                        }
                        let v = if mask[gr] || mask[gc] {
                            if gr == gc { 1.0 } else { 0.0 }
                        } else {
                            a.val[k * d * d + r * d + c]
                        };
                        t.push((gr, gc, v));
                    }
                }
            }
        }
        let mut last = None;
        for eps in [0.0, 1e-12, 1e-10, 1e-8, 1e-6] {
            let trip: Vec<Triplet<usize, usize, f64>> = t
                .iter()
                .map(|&(r, c, v)| Triplet::new(r, c, if r == c { v * (1.0 + eps) } else { v }))
                .collect();
            match DirectSolver::from_lower_triplets(n, &trip, None) {
                Ok((s, _)) => {
                    self.coarse = Some(s);
                    return Ok(());
                }
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or_else(|| Error::Numerical("coarsest factorisation (internal)".into())))
    }

    /// `z = M⁻¹ r`: one cycle, level 0 applied by `fine`; `scratch` holds one value per fine
    /// dof.
    pub fn precondition(
        &mut self,
        fine: &ActiveHierarchy,
        r: &[f64],
        z: &mut [f64],
        scratch: &mut [f64],
    ) {
        let d = self.dim;
        let mut dir = std::mem::take(&mut self.work[0].d);
        let level = self.smoother(0);
        level.smooth(
            |x, y| fine.apply_level(0, x, y),
            r,
            z,
            scratch,
            &mut dir,
            true,
        );
        fine.apply_level(0, z, scratch);
        for (ti, bi) in scratch.iter_mut().zip(r) {
            *ti = bi - *ti;
        }
        let mut wc = std::mem::take(&mut self.work[1]);
        self.transfers[0].restrict(d, scratch, &mut wc.b, &self.masks[0], &self.masks[1]);
        let shape = self.opts.cycle;
        solve_coarse(self, shape, 1, &wc.b, &mut wc.x, &mut wc.t);
        self.transfers[0].prolong_add(d, &wc.x, z, &self.masks[0]);
        self.work[1] = wc;
        let level = self.smoother(0);
        level.smooth(
            |x, y| fine.apply_level(0, x, y),
            r,
            z,
            scratch,
            &mut dir,
            false,
        );
        self.work[0].d = dir;
    }

    fn smoother(&self, l: usize) -> SmoothLevel<'_> {
        SmoothLevel {
            smoother: self.opts.smoother,
            sweeps: self.opts.sweeps,
            bounds: self.bounds[l],
            inv_diag: &self.inv_diag[l],
        }
    }

    /// One cycle on coarse level `l ≥ 1` for `A_l x = b` from zero.
    fn vcycle(&mut self, l: usize, b: &[f64], x: &mut [f64], t: &mut [f64]) {
        let last = self.ops.len();
        if l == last {
            solve_coarsest(self.coarse.as_mut(), &self.masks[l], b, x);
            return;
        }
        let d = self.dim;
        let mut dir = std::mem::take(&mut self.work[l].d);
        {
            let this = &*self;
            this.smoother(l)
                .smooth(|x, y| this.apply_level(l, x, y), b, x, t, &mut dir, true);
        }
        self.apply_level(l, x, t);
        for (ti, bi) in t.iter_mut().zip(b) {
            *ti = bi - *ti;
        }
        let mut wc = std::mem::take(&mut self.work[l + 1]);
        self.transfers[l].restrict(d, t, &mut wc.b, &self.masks[l], &self.masks[l + 1]);
        let shape = self.opts.cycle;
        solve_coarse(self, shape, l + 1, &wc.b, &mut wc.x, &mut wc.t);
        self.transfers[l].prolong_add(d, &wc.x, x, &self.masks[l]);
        self.work[l + 1] = wc;
        {
            let this = &*self;
            this.smoother(l)
                .smooth(|x, y| this.apply_level(l, x, y), b, x, t, &mut dir, false);
        }
        self.work[l].d = dir;
    }
}

impl Levels for MaterialHierarchy {
    fn num_levels(&self) -> usize {
        self.ops.len() + 1
    }
    fn apply(&self, m: usize, x: &[f64], y: &mut [f64]) {
        self.apply_level(m, x, y);
    }
    fn cycle(&mut self, m: usize, b: &[f64], x: &mut [f64], t: &mut [f64]) {
        self.vcycle(m, b, x, t);
    }
    fn residual(&mut self, m: usize) -> &mut Residual {
        &mut self.residual[m]
    }
}

/// The fine system of an [`ActiveHierarchy`] preconditioned by a [`MaterialHierarchy`].
pub struct MaterialSystem<'a> {
    /// The fine level (applies `A`, knows the fixed dofs).
    pub fine: &'a ActiveHierarchy,
    /// The coarse space's cycle.
    pub cycle: &'a mut MaterialHierarchy,
}

impl Preconditioned for MaterialSystem<'_> {
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.fine.apply_level(0, x, y);
    }
    fn fixed(&self) -> &[usize] {
        self.fine.fixed()
    }
    fn precondition(&mut self, r: &[f64], z: &mut [f64], scratch: &mut [f64]) {
        self.cycle.precondition(self.fine, r, z, scratch);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fea::deflation::tests::cantilever;
    use crate::fea::multigrid::cycle::tests::{WholeBox, thin_bars, whole_box};
    use crate::fea::{Layout, Method, Model, SolverOptions, solve_with};

    /// The fine hierarchy (every cell active) and the material cycle of `model` on design
    /// `scale` (box order), with the map from compact to box dofs.
    fn material(
        model: &Model,
        scale: &[f64],
        opts: &MultigridOptions,
    ) -> (ActiveHierarchy, MaterialHierarchy, Vec<usize>) {
        let WholeBox {
            level,
            box_dof,
            fixed,
            compact,
        } = whole_box(model, scale);
        let mut h = ActiveHierarchy::new(level, &model.element.stiffness, fixed, opts).unwrap();
        h.set_fine_scale(&compact);
        let m = MaterialHierarchy::new(&h, opts).unwrap();
        (h, m, box_dof)
    }

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(a, b)| a * b).sum()
    }

    /// CG iterations and the largest displacement error relative to the direct solver's largest
    /// displacement, for the solver options `o`.
    fn cg(model: &Model, scale: &[f64], o: &SolverOptions) -> (usize, f64) {
        let mut direct = model.options;
        direct.method = Method::Direct;
        let u = solve_with(model, scale, None, &direct).unwrap().cases[0]
            .displacement
            .to_box()
            .to_vec();
        let s = solve_with(model, scale, None, o).unwrap();
        let err = s.cases[0]
            .displacement
            .to_box()
            .iter()
            .zip(&u)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let big = u.iter().map(|v| v.abs()).fold(0.0, f64::max);
        (s.iterations(), err / big)
    }

    /// The options of `model` with coarse space `space`, a coarsest level of at most `max`
    /// dofs and tolerance `tol`.
    fn options(model: &Model, space: CoarseSpace, max: usize, tol: f64) -> SolverOptions {
        let mut o = model.options;
        o.multigrid.coarse_space = space;
        o.multigrid.max_coarse_dofs = max;
        o.tolerance = tol;
        o
    }

    /// `[solver] coarse_space` reads "geometric" and "material" and refuses anything else.
    #[test]
    fn the_coarse_space_key_reads_geometric_and_material_and_refuses_other_values() {
        let read = |v: &str| {
            toml::from_str::<crate::problem::spec::SolverSpec>(&format!("coarse_space = \"{v}\""))
        };
        assert_eq!(
            read("geometric").unwrap().coarse_space,
            Some(CoarseSpace::Geometric)
        );
        assert_eq!(
            read("material").unwrap().coarse_space,
            Some(CoarseSpace::Material)
        );
        assert!(read("smoothed").is_err());
        assert_eq!(CoarseSpace::Material.key(), "material");
    }

    /// On the thin bars the thin members get coarse nodes of their own: level 1 has more
    /// nodes than the geometric level 1 (its lattice points), and every one of `P`'s rows has
    /// weights summing to 1 (constants are reproduced on every piece).
    #[test]
    fn the_thin_bars_get_duplicated_coarse_nodes_and_p_reproduces_constants() {
        let model = cantilever([24, 8, 8], Layout::Sparse);
        let scale = thin_bars(&model.lattice);
        let o = options(&model, CoarseSpace::Material, 200, model.options.tolerance).multigrid;
        let (h, m, _) = material(&model, &scale, &o);
        let geometric = 13 * 5 * 5 * 3;
        let dofs = m.level_dofs(h.fine());
        assert!(dofs[1] > geometric, "{dofs:?}");
        for n in 0..h.fine().num_nodes() {
            let s: f64 = m.transfers[0].row(n).map(|(_, w)| w).sum();
            assert!((s - 1.0).abs() < 1e-15, "node {n}: {s}");
        }
    }

    /// The material cycle is a symmetric positive definite operator (`yᵀ B x = xᵀ B y` to
    /// 1e-10, `xᵀ B x > 0`) on the thin bars, with the V- and the W-cycle.
    #[test]
    fn the_material_cycle_is_symmetric_positive_definite() {
        let model = cantilever([16, 8, 8], Layout::Sparse);
        let scale = thin_bars(&model.lattice);
        let vector = |seed: usize| -> Vec<f64> {
            (0..model.num_dofs())
                .map(|i| {
                    if model.fixed_mask()[i] {
                        0.0
                    } else {
                        (((i * 7919 + seed * 104_729) % 1000) as f64 / 500.0) - 1.0
                    }
                })
                .collect()
        };
        for cycle in [
            crate::fea::multigrid::Cycle::V,
            crate::fea::multigrid::Cycle::W,
        ] {
            let mut o =
                options(&model, CoarseSpace::Material, 200, model.options.tolerance).multigrid;
            o.cycle = cycle;
            let (h, mut m, box_dof) = material(&model, &scale, &o);
            assert!(m.num_levels() >= 3, "{}", m.num_levels());
            let mut b = |x: &[f64]| {
                let xc: Vec<f64> = box_dof.iter().map(|&k| x[k]).collect();
                let (mut z, mut t) = (vec![0.0; xc.len()], vec![0.0; xc.len()]);
                m.precondition(&h, &xc, &mut z, &mut t);
                let mut out = vec![0.0; x.len()];
                for (k, &bd) in box_dof.iter().enumerate() {
                    out[bd] = z[k];
                }
                out
            };
            let (x, y) = (vector(1), vector(2));
            let (bx, by) = (b(&x), b(&y));
            let (a, c) = (dot(&y, &bx), dot(&x, &by));
            assert!(
                (a - c).abs() <= 1e-10 * a.abs().max(c.abs()),
                "{cycle:?}: {a} vs {c}"
            );
            assert!(dot(&x, &bx) > 0.0 && dot(&y, &by) > 0.0, "{cycle:?}");
        }
    }

    /// CG with the material coarse space reaches the direct solver's displacements to 1e-9 on
    /// the thin bars, in far fewer iterations than with the geometric space: with one coarse
    /// level (a two-grid method) 18 against 224, with three or more levels 115 against 264
    /// (default tolerance; the counts are deterministic). A coarse space that shared every
    /// lattice point's nodes between the duplicates (the geometric space again) fails this.
    #[test]
    fn cg_with_the_material_coarse_space_reaches_the_direct_solution_in_far_fewer_iterations() {
        let model = cantilever([24, 8, 8], Layout::Sparse);
        let scale = thin_bars(&model.lattice);
        let mut counts = Vec::new();
        for max in [3000, 200] {
            for space in [CoarseSpace::Geometric, CoarseSpace::Material] {
                let (_, err) = cg(&model, &scale, &options(&model, space, max, 1e-13));
                assert!(err <= 1e-9, "{space:?} {max}: {err}");
                let (it, _) = cg(
                    &model,
                    &scale,
                    &options(&model, space, max, model.options.tolerance),
                );
                counts.push(it);
            }
        }
        eprintln!("two-grid geometric/material, multilevel geometric/material: {counts:?}");
        assert_eq!(counts, [224, 18, 264, 115]);
    }

    /// On a solid box (one material piece per coarse cell, no void) the material space is the
    /// geometric one: the same level sizes and the same CG iterations.
    #[test]
    fn on_a_solid_box_the_material_space_is_the_geometric_one() {
        let model = cantilever([24, 8, 8], Layout::Sparse);
        let scale = vec![1.0; model.lattice.num_elems()];
        let o = options(&model, CoarseSpace::Material, 200, model.options.tolerance);
        let (h, m, _) = material(&model, &scale, &o.multigrid);
        let lats = crate::fea::multigrid::level_lattices(model.lattice, 200);
        let geometric: Vec<usize> = lats.iter().map(|l| l.num_dofs()).collect();
        assert_eq!(m.level_dofs(h.fine()), geometric);
        let (a, _) = cg(&model, &scale, &o);
        let (b, _) = cg(
            &model,
            &scale,
            &options(&model, CoarseSpace::Geometric, 200, model.options.tolerance),
        );
        assert_eq!(a, b);
    }
}

//! The sparse system distributed over the ranks of a [`Communicator`]: each rank owns a
//! contiguous piece of the fine level's Z-order (and its parents on the large coarse levels),
//! and the small coarse levels are agglomerated on rank 0.
//!
//! Decomposition (every rank computes it from the replicated brick index, without talking):
//! - the active elements, in their brick Z-order ([`BrickSet`] rank), are split into N
//!   contiguous ranges of ⌊E/N⌋ or ⌈E/N⌉ elements ([`crate::dist::equal_split`]); a rank owns
//!   its range. Every element costs the same in the matrix-free operator (one row block per
//!   corner), so equal counts are equal work; the Z-order keeps each piece compact, so its
//!   surface (the halo) is small;
//! - a rank's local nodes are the corners of its elements. A node belongs to the lowest rank
//!   among the owners of its (up to 2^dim) elements; the others hold it as a ghost: one layer
//!   of ghost nodes;
//! - vectors are held per local dof with the owned values, and zero at ghosts, so a local dot
//!   product over all of them is this rank's share of the global one ([`Communicator`]'s
//!   `allreduce_f64` adds the shares in rank order).
//!
//! The operator `y = K x` on the owned rows: (1) ghost values are received from their owners
//! (non-blocking) while the nodes that need none are computed (no element of theirs has a
//! ghost); (2) the nodes shared with other ranks are computed (partial sums over this rank's
//! elements); (3) the partial sums of the ghosts go to their owners while the remaining nodes
//! are computed; (4) each owner adds the partials it received in rank order (its own first:
//! it is the lowest toucher). Identity rows at supports, zeros at ghosts.
//!
//! Multigrid: the fine level and the coarse levels that still hold at least
//! [`MIN_PIECE`] elements per rank (and are not the coarsest) are *pieces*: decomposed the
//! same way, each rank keeping the parents of its elements of the level below (a Z-order range
//! stays compact), with the same ownership rule (a coarse element is held by every rank that
//! holds one of its children) and the same halo operator. A coarse piece's element matrices
//! are this rank's partial Galerkin sums (over its own children): the Galerkin product is linear
//! in the children, so the operator's additive halo sums them to the serial coarse operator, and
//! no coarse element needs to be moved. Each piece is smoothed as
//! [`crate::fea::active::ActiveHierarchy`] smooths the level (the same Chebyshev–Jacobi, its
//! λ_max estimate started from the same box-indexed vector, with distributed dot products);
//! restriction is local plus a partial-sum exchange, prolongation a ghost exchange plus local.
//! The first level below the pieces and everything under it live on rank 0 (agglomeration):
//! each rank restricts its residual onto the parents of its last piece's elements, rank 0 adds
//! the pieces (in rank order), runs the serial V-cycle of
//! [`ActiveHierarchy::with_root_matrices`] from there, and sends each rank the correction at
//! its coarse nodes. That level's Galerkin matrices are computed where the children are (in
//! f64) and added on rank 0. So the coarse operators are the serial ones up to the rounding of
//! the split sums, and PCG ([`crate::fea::solve::pcg_system`] with distributed dot products)
//! takes the iterations of one process and agrees with it to the solver tolerance.
//!
//! Sources: the additive (assembled-by-owner) halo of element-partitioned finite elements, as
//! in PETSc's `DMDA`/`MatAssembly` with `ADD_VALUES`; agglomeration of coarse levels as in
//! PETSc's `PCTELESCOPE` and Aage et al., *Giga-voxel computational morphogenesis for
//! structural design* (Nature 2017).

use std::cell::Cell;
use std::collections::{BTreeMap, HashMap};
use std::ops::Range;

use crate::dist::{Communicator, Reduce, equal_split, part_of};
use crate::error::{Error, Result};
use crate::fea::active::bricks::BrickSet;
use crate::fea::active::galerkin::{FirstLevel, Interpolation, matrices_from_level};
use crate::fea::active::hierarchy::{ActiveHierarchy, box_dof};
use crate::fea::active::kernel::{self, Matrices};
use crate::fea::active::level::{ActiveLevel, NONE, corner};
use crate::fea::active::transfer::Transfer;
use crate::fea::lattice::Lattice;
use crate::fea::model::{Model, SolverOptions};
use crate::fea::multigrid::chebyshev::{self, Bounds};
use crate::fea::multigrid::{MultigridOptions, SmoothLevel, Smoother, inverse_diagonal};
use crate::fea::operator::dot;
use crate::fea::solve::{Preconditioned, pcg_system};

/// Messages and bytes this rank has sent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Traffic {
    /// Point-to-point messages sent (halos and the coarse agglomeration).
    pub messages: u64,
    /// Their payload in bytes.
    pub bytes: u64,
    /// Reductions (each an all-reduce over the ranks).
    pub reductions: u64,
}

/// One neighbour rank and the local nodes exchanged with it, in the global Z-order (the same
/// order on both sides).
struct Peer {
    rank: usize,
    /// Nodes this rank owns that the peer touches: their values go to the peer, its partial
    /// sums come back.
    mine: Vec<u32>,
    /// Nodes the peer owns that this rank touches (ghosts): their values come from the peer,
    /// this rank's partial sums go to it.
    theirs: Vec<u32>,
}

/// Rank 0's agglomerated coarse levels.
struct Root {
    h: ActiveHierarchy,
    /// Per rank, the global index of each of its local coarse nodes.
    nodes: Vec<Vec<u32>>,
    /// Per rank, the global index of each of its local coarse elements.
    elems: Vec<Vec<u32>>,
    /// Per global coarse element, the number of ranks holding children of it.
    holders: Vec<u8>,
}

/// The fewest elements per rank a coarse level must hold to be decomposed rather than
/// agglomerated on rank 0.
pub const MIN_PIECE: usize = 4096;

/// One decomposed level on this rank: its elements and nodes, ownership, halo lists and
/// smoother.
struct Piece {
    level: ActiveLevel,
    /// Per local node: whether this rank owns it.
    owned: Vec<bool>,
    /// Per local dof: fixed by a support (fine level) or dead (coarse: no stiffness).
    fixed: Vec<bool>,
    /// Per local dof: fixed, dead or a ghost (held at zero in every vector).
    mask: Vec<bool>,
    masked: Vec<usize>,
    peers: Vec<Peer>,
    /// Nodes whose rows need no ghost value, nodes shared with other ranks, and the others.
    deep: Vec<u32>,
    shared: Vec<u32>,
    rest: Vec<u32>,
    inv_diag: Vec<f32>,
    bounds: Bounds,
    /// This rank's partial element matrices (coarse pieces; empty on the fine level).
    mats: Vec<f32>,
    dir: Vec<f64>,
}

impl Piece {
    /// The piece of `level` (this rank's elements and their nodes): a node belongs to the lowest
    /// rank that holds one of its elements; `holders(cell, out)` appends the ranks holding the
    /// level's element at `cell` (none where it is not active anywhere).
    fn new(
        level: ActiveLevel,
        me: usize,
        holders: &dyn Fn([usize; 3], &mut Vec<usize>),
        fixed: Vec<bool>,
    ) -> Self {
        let d = level.lat.dim;
        let nn = level.lat.nodes_per_elem();
        let nodes = level.num_nodes();
        let mut owned = vec![false; nodes];
        let mut shared = vec![false; nodes];
        let mut peers: BTreeMap<usize, Peer> = BTreeMap::new();
        let new_peer = |rank| Peer {
            rank,
            mine: Vec::new(),
            theirs: Vec::new(),
        };
        let mut touch = Vec::new();
        for (k, &c) in level.node_cells.iter().enumerate() {
            let c = c.map(|v| v as usize);
            touch.clear();
            for l in 0..nn {
                let o = corner(l);
                if (0..3).any(|a| c[a] < o[a]) {
                    continue;
                }
                holders([c[0] - o[0], c[1] - o[1], c[2] - o[2]], &mut touch);
            }
            touch.sort_unstable();
            touch.dedup();
            let owner = touch.first().copied().unwrap_or(me);
            owned[k] = owner == me;
            shared[k] = touch.len() > 1;
            if owner == me {
                for &q in touch.iter().filter(|&&q| q != me) {
                    peers
                        .entry(q)
                        .or_insert_with(|| new_peer(q))
                        .mine
                        .push(k as u32);
                }
            } else {
                peers
                    .entry(owner)
                    .or_insert_with(|| new_peer(owner))
                    .theirs
                    .push(k as u32);
            }
        }
        let (mut deep, mut shared_list, mut rest) = (Vec::new(), Vec::new(), Vec::new());
        for (k, &is_shared) in shared.iter().enumerate() {
            if is_shared {
                shared_list.push(k as u32);
                continue;
            }
            let needs_ghost = level.incidence[k][..nn].iter().any(|&e| {
                e != NONE
                    && level.conn[e as usize][..nn]
                        .iter()
                        .any(|&m| !owned[m as usize])
            });
            if needs_ghost {
                rest.push(k as u32);
            } else {
                deep.push(k as u32);
            }
        }
        let mut piece = Self {
            level,
            owned,
            fixed,
            mask: Vec::new(),
            masked: Vec::new(),
            peers: peers.into_values().collect(),
            deep,
            shared: shared_list,
            rest,
            inv_diag: Vec::new(),
            bounds: Bounds::from_estimate(1.0),
            mats: Vec::new(),
            dir: Vec::new(),
        };
        debug_assert_eq!(piece.fixed.len(), d * nodes);
        piece.set_mask();
        piece
    }

    /// The mask from the fixed (or dead) dofs and the ghosts.
    fn set_mask(&mut self) {
        let d = self.level.lat.dim;
        self.mask = (0..self.fixed.len())
            .map(|i| self.fixed[i] || !self.owned[i / d])
            .collect();
        self.masked = (0..self.mask.len()).filter(|&i| self.mask[i]).collect();
    }

    fn owned_count(&self) -> u64 {
        self.owned.iter().filter(|&&o| o).count() as u64
    }
}

/// The ranks holding the element at `cell` of level `depth` (0: the fine level): the owners of
/// its fine descendants.
fn holders_at(
    global: &BrickSet,
    ranges: &[Range<usize>],
    nn: usize,
    depth: usize,
    cell: [usize; 3],
    out: &mut Vec<usize>,
) {
    if depth == 0 {
        if let Some(g) = global.rank(cell) {
            let r = part_of(ranges, g);
            if !out.contains(&r) {
                out.push(r);
            }
        }
        return;
    }
    for p in 0..nn {
        let o = corner(p);
        let child = [2 * cell[0] + o[0], 2 * cell[1] + o[1], 2 * cell[2] + o[2]];
        holders_at(global, ranges, nn, depth - 1, child, out);
    }
}

/// The sparse system of one rank of a distributed solve (see the module documentation).
pub struct DistributedSystem<'c> {
    comm: &'c dyn Communicator,
    opts: MultigridOptions,
    /// The element range of every rank.
    ranges: Vec<Range<usize>>,
    /// The decomposed levels, finest first.
    pieces: Vec<Piece>,
    /// The parents of the last piece's elements: the level gathered on rank 0.
    agg: ActiveLevel,
    /// `children[l]`: per element of local level `l + 1` (a piece or `agg`), its children in
    /// piece `l`.
    children: Vec<Vec<[u32; 8]>>,
    /// `transfers[l]`: between piece `l` and local level `l + 1`.
    transfers: Vec<Transfer>,
    ke: Vec<f64>,
    scale: Vec<f64>,
    patterns: Vec<u32>,
    interp: Interpolation,
    first: FirstLevel,
    root: Option<Root>,
    traffic: Cell<Traffic>,
    built_for: Vec<f64>,
    global_nodes: u64,
}

/// The values of `nodes` (`d` per node) of `v`, consecutive.
fn pack(v: &[f64], d: usize, nodes: &[u32]) -> Vec<f64> {
    let mut out = Vec::with_capacity(d * nodes.len());
    for &n in nodes {
        out.extend_from_slice(&v[d * n as usize..d * n as usize + d]);
    }
    out
}

/// Write (or, with `add`, add) packed values back at `nodes`.
fn unpack(v: &mut [f64], d: usize, nodes: &[u32], packed: &[f64], add: bool) {
    for (k, &n) in nodes.iter().enumerate() {
        let dst = &mut v[d * n as usize..d * n as usize + d];
        let src = &packed[d * k..d * k + d];
        for (a, b) in dst.iter_mut().zip(src) {
            if add {
                *a += b;
            } else {
                *a = *b;
            }
        }
    }
}

fn cells_to_bytes(cells: &[[u32; 3]]) -> Vec<u8> {
    cells
        .iter()
        .flat_map(|c| c.iter().flat_map(|v| v.to_le_bytes()))
        .collect()
}

fn bytes_to_cells(bytes: &[u8]) -> Vec<[usize; 3]> {
    bytes
        .chunks_exact(12)
        .map(|c| {
            let w = |i: usize| u32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]) as usize;
            [w(0), w(4), w(8)]
        })
        .collect()
}

impl<'c> DistributedSystem<'c> {
    /// This rank's part of the sparse system of `model` (replicated on every rank): its active
    /// elements ([`Model::active`], all cells when `None`), split as the module states. `None`
    /// (on every rank) when the system is too small to coarsen (the serial hierarchy would be
    /// its fine level alone, solved directly): it is then solved whole.
    pub fn new(
        comm: &'c dyn Communicator,
        model: &Model,
        opts: &MultigridOptions,
    ) -> Result<Option<Self>> {
        Self::with_min_piece(comm, model, opts, MIN_PIECE)
    }

    /// [`DistributedSystem::new`], decomposing coarse levels while they hold at least
    /// `min_piece` elements per rank (1: every level that is not the coarsest).
    pub fn with_min_piece(
        comm: &'c dyn Communicator,
        model: &Model,
        opts: &MultigridOptions,
        min_piece: usize,
    ) -> Result<Option<Self>> {
        let lat = model.lattice;
        let global = match &model.active {
            Some(a) => BrickSet::from_mask(lat.dim, lat.elems, a),
            None => BrickSet::from_mask(lat.dim, lat.elems, &vec![true; lat.num_elems()]),
        };
        Self::from_parts(
            comm,
            lat,
            &global,
            &model.element.stiffness,
            |i| model.is_support_dof(i),
            opts,
            min_piece,
        )
    }

    /// This rank's part of the system of the active elements `global` (the same set on every
    /// rank) on `lat`, with shared element matrix `ke` and box dof `i` fixed where
    /// `fixed(i)`; coarse levels are decomposed while they hold at least `min_piece` elements
    /// per rank ([`MIN_PIECE`] from [`DistributedSystem::new`]). `None` as in
    /// [`DistributedSystem::new`]. Every rank must call it (it communicates).
    pub fn from_parts(
        comm: &'c dyn Communicator,
        lat: Lattice,
        global: &BrickSet,
        ke: &[f64],
        fixed: impl Fn(usize) -> bool,
        opts: &MultigridOptions,
        min_piece: usize,
    ) -> Result<Option<Self>> {
        if opts.cycle != crate::fea::multigrid::Cycle::V {
            // The W and K shapes would visit the agglomerated coarse levels several times per
            // cycle; not built for the distributed levels yet (issue #23, item 0).
            return Err(Error::Invalid(format!(
                "[solver] cycle = \"{}\" is not available under mpirun yet (the distributed \
                 solver has the V-cycle only); set cycle = \"v\", or run one process",
                opts.cycle.key()
            )));
        }
        if opts.coarse_space != crate::fea::multigrid::CoarseSpace::Geometric {
            // The duplicated coarse levels are design-dependent and unstructured; the
            // distributed levels are decomposed once along the Z-order (issue #23, item 0).
            return Err(Error::Invalid(format!(
                "[solver] coarse_space = \"{}\" is not available under mpirun yet (the \
                 distributed solver has the geometric coarse space only); set coarse_space = \
                 \"geometric\", or run one process",
                opts.coarse_space.key()
            )));
        }
        let (me, n) = (comm.rank(), comm.size());
        let d = lat.dim;
        let nn = lat.nodes_per_elem();
        let ranges = equal_split(global.len(), n);
        let mine = BrickSet::from_cells(d, global.cells_in(ranges[me].clone()));
        let level = ActiveLevel::new(lat, mine)?;
        let fixed_local: Vec<bool> = (0..level.num_dofs())
            .map(|i| fixed(d * level.node_box(i / d) + i % d))
            .collect();
        let patterns: Vec<u32> = level
            .conn
            .iter()
            .map(|c| {
                (0..d * nn)
                    .filter(|&l| fixed_local[d * c[l / d] as usize + l % d])
                    .fold(0u32, |p, l| p | (1 << l))
            })
            .collect();
        let fine = Piece::new(
            level,
            me,
            &|c, out| holders_at(global, &ranges, nn, 0, c, out),
            fixed_local,
        );
        let global_count = |p: &Piece| {
            let mut c = [p.owned_count()];
            comm.allreduce_u64(&mut c, Reduce::Sum);
            c[0]
        };
        let global_nodes = global_count(&fine);
        // The first coarse level exists by the serial hierarchy's rule, decided globally.
        if d as u64 * global_nodes <= opts.max_coarse_dofs as u64 || lat.coarsened() == lat {
            return Ok(None);
        }
        // Coarse levels: decomposed while large enough, then agglomerated (level `k`).
        let mut pieces = vec![fine];
        let mut children = Vec::new();
        let mut transfers = Vec::new();
        let mut global_sets = vec![global.parents()];
        let mut nodes_above = global_nodes;
        let agg = loop {
            let l = pieces.len();
            let last = &pieces[l - 1];
            let coarse = last.level.coarsened()?;
            children.push(last.level.children_of(&coarse));
            transfers.push(Transfer::new(&last.level, &coarse)?);
            let set = &global_sets[l - 1];
            let clat = coarse.lat;
            let nd = coarse.num_dofs();
            let piece = Piece::new(
                coarse,
                me,
                &|c, out| holders_at(global, &ranges, nn, l, c, out),
                vec![false; nd],
            );
            let nodes = global_count(&piece);
            let decompose = set.len() >= min_piece.saturating_mul(n)
                && d as u64 * nodes > opts.max_coarse_dofs as u64
                && clat.coarsened() != clat
                && nodes < nodes_above;
            if nodes >= nodes_above && l == 1 {
                return Ok(None);
            }
            if !decompose {
                break piece.level;
            }
            nodes_above = nodes;
            let next = set.parents();
            global_sets.push(next);
            pieces.push(piece);
        };
        let k = pieces.len();
        let level_k = if me == 0 {
            Some(ActiveLevel::new(agg.lat, global_sets[k - 1].clone())?)
        } else {
            None
        };
        // Rank 0 numbers every rank's coarse nodes and elements globally.
        let node_parts = comm.gather_bytes(&cells_to_bytes(&agg.node_cells));
        let elem_parts = comm.gather_bytes(&cells_to_bytes(&agg.elem_cells));
        let root = match (level_k, node_parts, elem_parts) {
            (Some(lk), Some(np), Some(ep)) => {
                let index = |set: &BrickSet, parts: Vec<Vec<u8>>| -> Result<Vec<Vec<u32>>> {
                    parts
                        .iter()
                        .map(|p| {
                            bytes_to_cells(p)
                                .into_iter()
                                .map(|c| set.rank(c).map(|r| r as u32))
                                .collect::<Option<Vec<u32>>>()
                                .ok_or_else(|| {
                                    Error::Numerical(
                                        "distributed multigrid: a rank's coarse cell is not on \
                                         the coarse level (internal)"
                                            .into(),
                                    )
                                })
                        })
                        .collect()
                };
                let nodes = index(&lk.nodes, np)?;
                let elems = index(&lk.elems, ep)?;
                let mut holders = vec![0u8; lk.num_elems()];
                for part in &elems {
                    for &g in part {
                        holders[g as usize] = holders[g as usize].saturating_add(1);
                    }
                }
                Some(Root {
                    h: ActiveHierarchy::with_root_matrices(lk, opts)?,
                    nodes,
                    elems,
                    holders,
                })
            }
            _ => None,
        };
        let interp = Interpolation::new(d);
        let first = FirstLevel::new(&interp, ke);
        Ok(Some(Self {
            comm,
            opts: *opts,
            ranges,
            pieces,
            agg,
            children,
            transfers,
            ke: ke.to_vec(),
            scale: Vec::new(),
            patterns,
            interp,
            first,
            root,
            traffic: Cell::new(Traffic::default()),
            built_for: Vec::new(),
            global_nodes,
        }))
    }

    /// The multigrid options it was built with.
    pub fn options(&self) -> &MultigridOptions {
        &self.opts
    }

    /// Log (debug level, rank 0) the traffic and CPU time per CG iteration and rank of the
    /// solve that took `iterations` since `before` and process CPU time `cpu` (seconds), and
    /// the partition's imbalance. Every rank calls it (a gather).
    pub fn log_traffic(&self, before: Traffic, cpu: f64, iterations: usize) {
        let now = self.traffic();
        let per = |a: u64, b: u64| (a - b) as f64 / iterations.max(1) as f64;
        let mine = [
            per(now.messages, before.messages),
            per(now.bytes, before.bytes),
            per(now.reductions, before.reductions),
            (crate::dist::cpu_seconds() - cpu) / iterations.max(1) as f64,
            self.pieces[0].level.num_elems() as f64,
            self.ghosts() as f64,
        ];
        let bytes: Vec<u8> = mine.iter().flat_map(|v| v.to_le_bytes()).collect();
        let Some(parts) = self.comm.gather_bytes(&bytes) else {
            return;
        };
        let rows: Vec<Vec<f64>> = parts
            .iter()
            .map(|p| {
                p.chunks_exact(8)
                    .map(|c| {
                        let mut a = [0u8; 8];
                        a.copy_from_slice(c);
                        f64::from_le_bytes(a)
                    })
                    .collect()
            })
            .collect();
        let col = |k: usize| -> Vec<f64> { rows.iter().map(|r| r[k]).collect() };
        let span = |v: &[f64]| {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(0.0, f64::max);
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            (lo, hi, mean)
        };
        let (ml, mh, _) = span(&col(0));
        let (bl, bh, bm) = span(&col(1));
        let (_, rh, _) = span(&col(2));
        let (cl, ch, cm) = span(&col(3));
        let (el, eh, em) = span(&col(4));
        let (_, gh, _) = span(&col(5));
        log::debug!(
            "distributed solve on {} ranks, {iterations} CG iterations; per iteration and rank:              {ml:.1}–{mh:.1} messages, {bl:.0}–{bh:.0} bytes (mean {bm:.0}), {rh:.0} reductions,              CPU {:.3}–{:.3} ms (mean {:.3}); elements per rank {el:.0}–{eh:.0} (imbalance              max/mean {:.4}), at most {gh:.0} ghost nodes; {} of {} levels decomposed",
            rows.len(),
            1e3 * cl,
            1e3 * ch,
            1e3 * cm,
            eh / em.max(1.0),
            self.pieces.len(),
            self.pieces.len() + self.root.as_ref().map_or(0, |r| r.h.num_levels()),
        );
    }

    /// This rank's elements and their nodes.
    pub fn level(&self) -> &ActiveLevel {
        &self.pieces[0].level
    }

    /// The global element range (Z-order ranks) of every rank.
    pub fn ranges(&self) -> &[Range<usize>] {
        &self.ranges
    }

    /// Per local node of the fine level, whether this rank owns it.
    pub fn owned(&self) -> &[bool] {
        &self.pieces[0].owned
    }

    /// The neighbour ranks this rank exchanges fine-level halos with.
    pub fn neighbours(&self) -> Vec<usize> {
        self.pieces[0].peers.iter().map(|p| p.rank).collect()
    }

    /// Ghost nodes held on the fine level (nodes of this rank's elements owned by another rank).
    pub fn ghosts(&self) -> usize {
        self.pieces[0].peers.iter().map(|p| p.theirs.len()).sum()
    }

    /// Number of fine-level nodes over all ranks.
    pub fn global_nodes(&self) -> u64 {
        self.global_nodes
    }

    /// Number of decomposed levels (the fine one and the coarse ones above [`MIN_PIECE`]).
    pub fn decomposed_levels(&self) -> usize {
        self.pieces.len()
    }

    /// Number of levels of the whole hierarchy (the decomposed ones plus rank 0's), the same
    /// on every rank.
    pub fn num_levels(&self) -> usize {
        let mut l = [self.root.as_ref().map_or(0, |r| r.h.num_levels() as u64)];
        self.comm.allreduce_u64(&mut l, Reduce::Max);
        self.pieces.len() + l[0] as usize
    }

    /// Messages, bytes and reductions sent by this rank so far.
    pub fn traffic(&self) -> Traffic {
        self.traffic.get()
    }

    /// Bytes held by this rank's levels, transfers and (rank 0) the agglomerated hierarchy.
    pub fn bytes(&self) -> usize {
        let pieces: usize = self
            .pieces
            .iter()
            .map(|p| {
                let ex: usize = p
                    .peers
                    .iter()
                    .map(|q| 4 * (q.mine.len() + q.theirs.len()))
                    .sum();
                p.level.bytes() + ex + 4 * p.mats.len()
            })
            .sum();
        pieces
            + self.agg.bytes()
            + self.transfers.iter().map(Transfer::bytes).sum::<usize>()
            + self.root.as_ref().map_or(0, |r| r.h.bytes())
    }

    fn count(&self, sends: &[(usize, &[f64])]) {
        let mut t = self.traffic.get();
        t.messages += sends.len() as u64;
        t.bytes += 8 * sends.iter().map(|s| s.1.len() as u64).sum::<u64>();
        self.traffic.set(t);
    }

    /// The sum over the ranks of this rank's `local` share.
    pub fn allsum(&self, local: f64) -> f64 {
        let mut t = self.traffic.get();
        t.reductions += 1;
        self.traffic.set(t);
        let mut v = [local];
        self.comm.allreduce_f64(&mut v, Reduce::Sum);
        v[0]
    }

    /// On piece `l`: send the partial sums of ghosts in `y` to their owners while `overlap`
    /// runs, then add the partials received for owned nodes (in rank order, after this rank's
    /// own).
    fn reverse(&self, l: usize, y: &mut [f64], overlap: &mut dyn FnMut()) {
        let p = &self.pieces[l];
        let d = p.level.lat.dim;
        let bufs: Vec<(usize, Vec<f64>)> = p
            .peers
            .iter()
            .filter(|q| !q.theirs.is_empty())
            .map(|q| (q.rank, pack(y, d, &q.theirs)))
            .collect();
        let mut recv: Vec<(usize, Vec<f64>)> = p
            .peers
            .iter()
            .filter(|q| !q.mine.is_empty())
            .map(|q| (q.rank, vec![0.0; d * q.mine.len()]))
            .collect();
        {
            let sends: Vec<(usize, &[f64])> = bufs.iter().map(|(r, b)| (*r, &b[..])).collect();
            let mut recvs: Vec<(usize, &mut [f64])> =
                recv.iter_mut().map(|(r, b)| (*r, &mut b[..])).collect();
            self.count(&sends);
            self.comm.exchange_f64(&sends, &mut recvs, overlap);
        }
        for (rank, buf) in &recv {
            if let Some(q) = p.peers.iter().find(|q| q.rank == *rank) {
                unpack(y, d, &q.mine, buf, true);
            }
        }
    }

    /// On piece `l`: the owners' values of the ghosts of `x` into `x` (sent while `overlap`
    /// runs, which must not read the ghosts).
    fn forward(&self, l: usize, x: &mut [f64], overlap: &mut dyn FnMut(&[f64])) {
        let p = &self.pieces[l];
        let d = p.level.lat.dim;
        let bufs: Vec<(usize, Vec<f64>)> = p
            .peers
            .iter()
            .filter(|q| !q.mine.is_empty())
            .map(|q| (q.rank, pack(x, d, &q.mine)))
            .collect();
        let mut recv: Vec<(usize, Vec<f64>)> = p
            .peers
            .iter()
            .filter(|q| !q.theirs.is_empty())
            .map(|q| (q.rank, vec![0.0; d * q.theirs.len()]))
            .collect();
        {
            let sends: Vec<(usize, &[f64])> = bufs.iter().map(|(r, b)| (*r, &b[..])).collect();
            let mut recvs: Vec<(usize, &mut [f64])> =
                recv.iter_mut().map(|(r, b)| (*r, &mut b[..])).collect();
            self.count(&sends);
            let xr = &*x;
            self.comm
                .exchange_f64(&sends, &mut recvs, &mut || overlap(xr));
        }
        for (rank, buf) in &recv {
            if let Some(q) = p.peers.iter().find(|q| q.rank == *rank) {
                unpack(x, d, &q.theirs, buf, false);
            }
        }
    }

    fn matrices(&self, l: usize) -> Matrices<'_> {
        if l == 0 {
            Matrices::Shared {
                ke: &self.ke,
                scale: &self.scale,
            }
        } else {
            Matrices::PerElement(&self.pieces[l].mats)
        }
    }

    /// `y = K x` on the owned rows of the fine level (identity at supports, zero at ghosts);
    /// `x` holds owned values and zeros at ghosts. Every rank calls it together.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.apply_piece(0, x, y);
    }

    /// [`DistributedSystem::apply`] on piece `l`.
    fn apply_piece(&self, l: usize, x: &[f64], y: &mut [f64]) {
        let p = &self.pieces[l];
        let d = p.level.lat.dim;
        let m = self.matrices(l);
        let mut xl = x.to_vec();
        // (1) Ghost values from their owners, while the nodes that need none are computed.
        let mut out_deep = vec![0.0; d * p.deep.len()];
        self.forward(l, &mut xl, &mut |xr| {
            kernel::apply_list(&p.level, m, xr, &p.deep, &mut out_deep)
        });
        unpack(y, d, &p.deep, &out_deep, false);
        // (2) The shared nodes' partial sums.
        let mut out = vec![0.0; d * p.shared.len()];
        kernel::apply_list(&p.level, m, &xl, &p.shared, &mut out);
        unpack(y, d, &p.shared, &out, false);
        // (3) Partials to the owners while the remaining nodes are computed; (4) added.
        let mut out_rest = vec![0.0; d * p.rest.len()];
        self.reverse(l, y, &mut || {
            kernel::apply_list(&p.level, m, &xl, &p.rest, &mut out_rest)
        });
        unpack(y, d, &p.rest, &out_rest, false);
        for &i in &p.masked {
            y[i] = if p.owned[i / d] { x[i] } else { 0.0 };
        }
    }

    /// Per local element, the value of the box element array `v`.
    pub fn gather_elems(&self, v: &[f64]) -> Vec<f64> {
        let level = self.level();
        (0..level.num_elems())
            .map(|e| v[level.elem_box(e)])
            .collect()
    }

    /// Per local dof, the value of the box dof vector `v` at owned dofs, zero at ghosts.
    pub fn gather_dofs(&self, v: &[f64]) -> Vec<f64> {
        let (level, owned) = (self.level(), self.owned());
        let d = level.lat.dim;
        (0..level.num_dofs())
            .map(|i| {
                if owned[i / d] {
                    v[d * level.node_box(i / d) + i % d]
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// The box dof vector of the ranks' local vectors `local` (owned values), on every rank
    /// (zero outside the active set): an all-gather of (box node, values) pairs.
    pub fn to_box(&self, local: &[f64]) -> Vec<f64> {
        let (level, owned) = (self.level(), self.owned());
        let d = level.lat.dim;
        let mut bytes = Vec::new();
        for k in (0..level.num_nodes()).filter(|&k| owned[k]) {
            bytes.extend((level.node_box(k) as u64).to_le_bytes());
            for a in 0..d {
                bytes.extend(local[d * k + a].to_le_bytes());
            }
        }
        let mut out = vec![0.0; level.lat.num_dofs()];
        let word = |c: &[u8]| {
            let mut a = [0u8; 8];
            a.copy_from_slice(c);
            a
        };
        for part in self.comm.allgather_bytes(&bytes) {
            for rec in part.chunks_exact(8 * (d + 1)) {
                let node = u64::from_le_bytes(word(&rec[..8])) as usize;
                for a in 0..d {
                    out[d * node + a] = f64::from_le_bytes(word(&rec[8 * (a + 1)..8 * (a + 2)]));
                }
            }
        }
        out
    }

    /// Build the numbers for this rank's element scales `scale` (its elements' order; kept if
    /// unchanged on every rank: every rank must call it): every piece's partial Galerkin matrices, diagonal, dead dofs and smoother
    /// interval, the agglomerated level's matrices (added on rank 0) and rank 0's hierarchy.
    pub fn set_design(&mut self, scale: &[f64]) -> Result<()> {
        // Kept only if no rank's scales changed: a design may change on some ranks' elements
        // alone, and the build communicates.
        let same = scale == self.built_for.as_slice() && !scale.is_empty();
        let mut changed = [u64::from(!same)];
        self.comm.allreduce_u64(&mut changed, Reduce::Max);
        if changed[0] == 0 {
            return Ok(());
        }
        self.built_for.clear();
        self.scale = scale.to_vec();
        let factor = match self.opts.smoother {
            Smoother::Jacobi => self.opts.omega,
            Smoother::Chebyshev => 1.0,
        };
        for l in 0..self.pieces.len() {
            if l == 1 {
                self.pieces[1].mats = self.first.matrices(
                    &self.interp,
                    &self.ke,
                    &self.children[0],
                    &self.scale,
                    &self.patterns,
                );
            } else if l > 1 {
                let m = matrices_from_level(
                    &self.interp,
                    &self.children[l - 1],
                    &self.pieces[l - 1].mats,
                );
                self.pieces[l].mats = m;
            }
            let mut diag = kernel::diagonal(&self.pieces[l].level, self.matrices(l));
            self.reverse(l, &mut diag, &mut || ());
            let p = &mut self.pieces[l];
            let d = p.level.lat.dim;
            if l > 0 {
                // Dead coarse dofs: no stiffness (decided by the owner, from the whole sum).
                p.fixed = (0..diag.len())
                    .map(|i| p.owned[i / d] && diag[i] == 0.0)
                    .collect();
                p.set_mask();
            }
            let mut inv = Vec::new();
            inverse_diagonal(factor, &diag, &p.mask, &mut inv);
            p.inv_diag = inv;
            if self.opts.smoother == Smoother::Chebyshev {
                let this = &*self;
                let p = &this.pieces[l];
                let est = chebyshev::estimate_lambda_max_with(
                    |x, y| this.apply_piece(l, x, y),
                    &p.inv_diag,
                    &p.mask,
                    |i| box_dof(&p.level, i),
                    |v| this.allsum(v),
                );
                self.pieces[l].bounds = Bounds::from_estimate(est);
            }
        }
        let k = self.pieces.len();
        let partial = if k == 1 {
            self.first.matrices::<f64>(
                &self.interp,
                &self.ke,
                &self.children[0],
                &self.scale,
                &self.patterns,
            )
        } else {
            matrices_from_level::<f32, f64>(
                &self.interp,
                &self.children[k - 1],
                &self.pieces[k - 1].mats,
            )
        };
        self.agglomerate(partial)?;
        self.built_for = scale.to_vec();
        Ok(())
    }

    /// Add the ranks' partial matrices of the agglomerated level on rank 0 (one rank's message
    /// at a time) and build rank 0's hierarchy from them.
    fn agglomerate(&mut self, partial: Vec<f64>) -> Result<()> {
        let me = self.comm.rank();
        let nd = self.agg.lat.dim * self.agg.lat.nodes_per_elem();
        let nd2 = nd * nd;
        let Some(root) = &mut self.root else {
            let sends = [(0usize, &partial[..])];
            self.count(&sends);
            self.comm.exchange_f64(&sends, &mut [], &mut || ());
            return Ok(());
        };
        let n_coarse = root.holders.len();
        let mut mats = vec![0.0f32; n_coarse * nd2];
        let mut split: HashMap<u32, Vec<f64>> = HashMap::new();
        let mut add = |r: usize, data: &[f64]| {
            for (k, &g) in root.elems[r].iter().enumerate() {
                let src = &data[k * nd2..(k + 1) * nd2];
                if root.holders[g as usize] == 1 {
                    for (o, v) in mats[g as usize * nd2..(g as usize + 1) * nd2]
                        .iter_mut()
                        .zip(src)
                    {
                        *o = *v as f32;
                    }
                } else {
                    let acc = split.entry(g).or_insert_with(|| vec![0.0; nd2]);
                    for (a, v) in acc.iter_mut().zip(src) {
                        *a += v;
                    }
                }
            }
        };
        add(me, &partial);
        drop(partial);
        for r in 1..self.comm.size() {
            let mut buf = vec![0.0; root.elems[r].len() * nd2];
            self.comm
                .exchange_f64(&[], &mut [(r, &mut buf[..])], &mut || ());
            add(r, &buf);
        }
        for (g, acc) in split {
            for (o, v) in mats[g as usize * nd2..(g as usize + 1) * nd2]
                .iter_mut()
                .zip(&acc)
            {
                *o = *v as f32;
            }
        }
        root.h.set_root_matrices(mats)
    }

    /// The coarse correction of the restricted residual `bc` (this rank's coarse nodes,
    /// partial sums): added on rank 0, one V-cycle of its hierarchy, its values at this rank's
    /// coarse nodes sent back.
    fn coarse_correction(&mut self, bc: &[f64]) -> Vec<f64> {
        let d = self.agg.lat.dim;
        let mut xc = vec![0.0; bc.len()];
        let Some(root) = &mut self.root else {
            let sends = [(0usize, bc)];
            self.count(&sends);
            self.comm.exchange_f64(&sends, &mut [], &mut || ());
            self.comm
                .exchange_f64(&[], &mut [(0, &mut xc[..])], &mut || ());
            return xc;
        };
        let n = self.comm.size();
        let mut bufs: Vec<Vec<f64>> = (0..n)
            .map(|r| {
                if r == 0 {
                    Vec::new()
                } else {
                    vec![0.0; d * root.nodes[r].len()]
                }
            })
            .collect();
        {
            let mut recvs: Vec<(usize, &mut [f64])> = bufs
                .iter_mut()
                .enumerate()
                .skip(1)
                .map(|(r, b)| (r, &mut b[..]))
                .collect();
            self.comm.exchange_f64(&[], &mut recvs, &mut || ());
        }
        let ng = root.h.fine().num_dofs();
        let mut b = vec![0.0; ng];
        for (r, buf) in bufs.iter().enumerate() {
            let part = if r == 0 { bc } else { &buf[..] };
            unpack(&mut b, d, &root.nodes[r], part, true);
        }
        let mut z = vec![0.0; ng];
        let mut scratch = vec![0.0; ng];
        root.h.precondition(&b, &mut z, &mut scratch);
        let out: Vec<Vec<f64>> = (1..n).map(|r| pack(&z, d, &root.nodes[r])).collect();
        let sends: Vec<(usize, &[f64])> = out
            .iter()
            .enumerate()
            .map(|(k, v)| (k + 1, &v[..]))
            .collect();
        let mut t = self.traffic.get();
        t.messages += sends.len() as u64;
        t.bytes += 8 * sends.iter().map(|s| s.1.len() as u64).sum::<u64>();
        self.traffic.set(t);
        self.comm.exchange_f64(&sends, &mut [], &mut || ());
        pack(&z, d, &root.nodes[0])
    }

    fn smoother(&self, l: usize) -> SmoothLevel<'_> {
        let p = &self.pieces[l];
        SmoothLevel {
            smoother: self.opts.smoother,
            sweeps: self.opts.sweeps,
            bounds: p.bounds,
            inv_diag: &p.inv_diag,
        }
    }

    /// One V-cycle from piece `l` for `b` (owned values): `x` (owned values, zero at ghosts).
    fn vcycle(&mut self, l: usize, b: &[f64], x: &mut [f64], t: &mut [f64]) {
        let d = self.agg.lat.dim;
        let mut dir = std::mem::take(&mut self.pieces[l].dir);
        self.smoother(l)
            .smooth(|x, y| self.apply_piece(l, x, y), b, x, t, &mut dir, true);
        self.apply_piece(l, x, t);
        for (ti, bi) in t.iter_mut().zip(b) {
            *ti = bi - *ti;
        }
        // Local restriction onto the next level's local nodes (partial sums).
        let next = if l + 1 < self.pieces.len() {
            &self.pieces[l + 1].level
        } else {
            &self.agg
        };
        let nc = next.num_dofs();
        let mut bc = vec![0.0; nc];
        self.transfers[l].restrict(d, t, &mut bc, &self.pieces[l].mask, &vec![false; nc]);
        let xc = if l + 1 < self.pieces.len() {
            // The owners add the partials; then a V-cycle there; then the ghosts' values.
            self.reverse(l + 1, &mut bc, &mut || ());
            for &i in &self.pieces[l + 1].masked {
                bc[i] = 0.0;
            }
            let mut xc = vec![0.0; nc];
            let mut tc = vec![0.0; nc];
            self.vcycle(l + 1, &bc, &mut xc, &mut tc);
            self.forward(l + 1, &mut xc, &mut |_| ());
            xc
        } else {
            self.coarse_correction(&bc)
        };
        // The mask holds the ghosts too: they stay zero.
        self.transfers[l].prolong_add(d, &xc, x, &self.pieces[l].mask);
        self.smoother(l)
            .smooth(|x, y| self.apply_piece(l, x, y), b, x, t, &mut dir, false);
        self.pieces[l].dir = dir;
    }

    /// PCG for this rank's part `f` of the right-hand side (owned values, zero at supports
    /// and ghosts), from `x0` when given: this rank's part of the solution, the iterations
    /// and the global `‖f − K u‖ / ‖f‖`.
    pub fn solve(
        &mut self,
        f: &[f64],
        x0: Option<&[f64]>,
        opts: &SolverOptions,
    ) -> Result<(Vec<f64>, usize, f64)> {
        let r = pcg_system(self, f.to_vec(), x0, opts)?;
        let mut ku = vec![0.0; f.len()];
        self.apply(&r.x, &mut ku);
        let rr: f64 = ku.iter().zip(f).map(|(a, b)| (a - b) * (a - b)).sum();
        let mut v = [rr, dot(f, f)];
        self.comm.allreduce_f64(&mut v, Reduce::Sum);
        let rel = if v[1] > 0.0 {
            (v[0] / v[1]).sqrt()
        } else {
            0.0
        };
        Ok((r.x, r.iterations, rel))
    }
}

impl Preconditioned for DistributedSystem<'_> {
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        DistributedSystem::apply(self, x, y);
    }
    fn fixed(&self) -> &[usize] {
        &self.pieces[0].masked
    }
    fn precondition(&mut self, r: &[f64], z: &mut [f64], scratch: &mut [f64]) {
        self.vcycle(0, r, z, scratch);
    }
    fn sum(&self, local: f64) -> f64 {
        self.allsum(local)
    }
}

/// [`crate::fea::adjoint::solve_rhs_with`] on the ranks of `comm` (every rank calls it with the
/// same model, scales and right-hand sides): where [`crate::fea::solve::distributes`] holds,
/// one [`DistributedSystem`] for the design solves every `K(element_scale) x = b` (`x = 0` at
/// the fixed dofs; `warm` start vectors, one per right-hand side), and every rank returns the
/// same box dof vectors (all-gathered); otherwise, and for a system too small to coarsen, every
/// rank solves them whole, as one process does.
pub fn solve_rhs_on(
    comm: &dyn Communicator,
    model: &Model,
    element_scale: &[f64],
    rhs: &[Vec<f64>],
    warm: Option<&[Vec<f64>]>,
    opts: &SolverOptions,
) -> Result<Vec<Vec<f64>>> {
    let serial = || crate::fea::adjoint::solve_rhs_with(model, element_scale, rhs, warm, opts);
    let (ne, n) = (model.lattice.num_elems(), model.num_dofs());
    // The serial entry point reports wrong lengths (on every rank alike).
    if !crate::fea::solve::distributes(comm, model, opts)
        || element_scale.len() != ne
        || rhs.iter().any(|b| b.len() != n)
    {
        return serial();
    }
    let Some(mut sys) = DistributedSystem::new(comm, model, &opts.multigrid)? else {
        return serial();
    };
    let scale = model.system_scale(element_scale);
    sys.set_design(&sys.gather_elems(&scale))?;
    let mut out = Vec::with_capacity(rhs.len());
    let mut iterations = 0;
    for (i, b) in rhs.iter().enumerate() {
        let mut b = b.clone();
        for &d in &model.fixed {
            b[d] = 0.0;
        }
        let x0 = warm
            .and_then(|w| w.get(i))
            .filter(|w| w.len() == n)
            .map(|w| sys.gather_dofs(w));
        let (x, k, _) = sys.solve(&sys.gather_dofs(&b), x0.as_deref(), opts)?;
        iterations += k;
        let x = sys.to_box(&x);
        if x.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numerical(
                "the distributed adjoint solve produced non-finite values".into(),
            ));
        }
        out.push(x);
    }
    log::debug!(
        "distributed adjoint solve on {} ranks: {} right-hand side(s), {iterations} CG iterations",
        comm.size(),
        rhs.len()
    );
    Ok(out)
}

//! This rank's share of the tracer's element fields: the elements it owns (the distributed solver's split) and the layers of neighbours its sensitivity and smoothing read.
//!
//! Ownership is the distributed solver's ([`crate::fea::active::distributed`]): the model's
//! active elements ([`Model::active`], every cell when `None`) in their brick Z-order, split
//! into N contiguous ranges of ⌊E/N⌋ or ⌈E/N⌉ ([`equal_split`]); rank 0 also owns any start-set
//! element outside them (none in the layouts the commands build). Every rank computes the split
//! itself, from the replicated model, without talking.
//!
//! One inner iteration of the trace reads, per element, its neighbours (the elements that share
//! a node with it): the smoothing is elements → nodes → elements, and the level set takes the
//! nodes of the smoothed field. With `M` the owned elements and `N(S)` the elements sharing a
//! node with `S` (`S` included), a rank computes
//! - the sensitivity on `N³(M)` (element by element, from the displacements, which every rank
//!   holds: the solver all-gathers them),
//! - the smoothed field and the averaged field on `N²(M)` (the nodes of `N²(M)` read `N³(M)`),
//! - the nodal field at the corners of `M`, and the level set of `M`'s cells
//!   ([`crate::explore::threshold::LevelSet::find_on`]).
//!
//! Each value is computed by the per-entry arithmetic of the whole-box maps
//! ([`smooth::to_nodes_at`], [`smooth::to_elements_at`], [`crate::explore::tsf::element_tsf_at`]),
//! so it is the bits of one process wherever a rank computes it: the halo is computed, not
//! exchanged (the layers overlap between ranks; no messages, and no rounding of split sums).
//! The averaged field is a recurrence over the iterations; it stays exact on `N²(M)` because it
//! is updated there every iteration from values exact there. A design's whole nodal field
//! ([`Local::whole_nodal`]) all-gathers every rank's averaged field on `N²(M)`: their union
//! covers `N²(A)` for the active set `A`, outside which one process's averaged field is exactly
//! zero (no displacement outside `N(A)`'s nodes, so no sensitivity there, and two averagings
//! reach two layers); so the gathered nodal field is one process's too.
//!
//! With one rank the share is the whole box, and the tracer uses the whole-box maps.

use rayon::prelude::*;

use crate::dist::{Communicator, Reduce, equal_split};
use crate::explore::smooth;
use crate::explore::start::Roles;
use crate::fea::active::bricks::BrickSet;
use crate::fea::{Lattice, Model};

/// This rank's elements and the layers around them (see the module doc).
pub struct Local {
    /// One rank: the whole box (the lists below are empty).
    whole: bool,
    /// The owned elements `M`, ascending.
    owned: Vec<usize>,
    /// The owned elements the tracer may change (its level-set cells), ascending.
    level: Vec<usize>,
    /// The owned start-set elements, ascending.
    start: Vec<usize>,
    /// `N(M)`, `N²(M)`, `N³(M)`, ascending.
    layers: [Vec<usize>; 3],
    /// The corners of `M` and of `N²(M)`, ascending.
    corners: [Vec<usize>; 2],
}

impl Local {
    /// This rank's share of `model`'s elements on `comm` (the whole box on one rank).
    pub fn new(comm: &dyn Communicator, model: &Model, roles: &Roles) -> Self {
        let lat = model.lattice;
        let ne = lat.num_elems();
        if comm.size() == 1 {
            return Self {
                whole: true,
                owned: Vec::new(),
                level: Vec::new(),
                start: Vec::new(),
                layers: [Vec::new(), Vec::new(), Vec::new()],
                corners: [Vec::new(), Vec::new()],
            };
        }
        let all;
        let mask: &[bool] = match &model.active {
            Some(a) => a,
            None => {
                all = vec![true; ne];
                &all
            }
        };
        let global = BrickSet::from_mask(lat.dim, lat.elems, mask);
        let ranges = equal_split(global.len(), comm.size());
        let mut mine = vec![false; ne];
        for [i, j, k] in global.cells_in(ranges[comm.rank()].clone()) {
            mine[lat.elem(i, j, k)] = true;
        }
        if comm.is_root() {
            (0..ne)
                .filter(|&e| roles.start[e] && !mask[e])
                .for_each(|e| mine[e] = true);
        }
        let list = |m: &[bool]| (0..ne).filter(|&e| m[e]).collect::<Vec<usize>>();
        let owned = list(&mine);
        let level = owned.iter().copied().filter(|&e| roles.active[e]).collect();
        let start = owned.iter().copied().filter(|&e| roles.start[e]).collect();
        let n1 = dilate(&lat, &mine);
        let n2 = dilate(&lat, &n1);
        let n3 = dilate(&lat, &n2);
        let corners = [corners_of(&lat, &mine), corners_of(&lat, &n2)];
        Self {
            whole: false,
            owned,
            level,
            start,
            layers: [list(&n1), list(&n2), list(&n3)],
            corners,
        }
    }

    /// Whether this is the whole box (one rank).
    pub fn is_whole(&self) -> bool {
        self.whole
    }

    /// The owned elements (empty for the whole box).
    pub fn owned(&self) -> &[usize] {
        &self.owned
    }

    /// The owned elements the tracer may change: this rank's level-set cells.
    pub fn level_cells(&self) -> &[usize] {
        &self.level
    }

    /// The elements whose sensitivity this rank computes: `N³(M)`.
    pub fn sensitivity_elems(&self) -> &[usize] {
        &self.layers[2]
    }

    /// `N(M)`, `N²(M)` and `N³(M)`, ascending (empty for the whole box).
    pub fn layers(&self) -> &[Vec<usize>; 3] {
        &self.layers
    }

    /// How many elements this rank computes the sensitivity, the field and the nodes of:
    /// `(|M|, |N²(M)|, |N³(M)|)` (the replicated share is the layers beyond `M`).
    pub fn sizes(&self) -> (usize, usize, usize) {
        (self.owned.len(), self.layers[1].len(), self.layers[2].len())
    }

    /// Largest |v| over the start set (1 when all are zero): over the owned start elements,
    /// the maximum over the ranks (exact in any order).
    pub fn max_abs_start(&self, comm: &dyn Communicator, v: &[f64], roles: &Roles) -> f64 {
        let m = if self.whole {
            v.iter()
                .zip(&roles.start)
                .filter(|(_, s)| **s)
                .map(|(x, _)| x.abs())
                .fold(0.0, f64::max)
        } else {
            let mut m = [self.start.iter().map(|&e| v[e].abs()).fold(0.0, f64::max)];
            comm.allreduce_f64(&mut m, Reduce::Max);
            m[0]
        };
        if m > 0.0 { m } else { 1.0 }
    }

    /// Smooth `sens` (elements → nodes → elements) into `smoothed`, where it is needed: the
    /// whole box, or `N²(M)` (reading `sens` on `N³(M)`). `nodal` is scratch, one per node.
    pub fn smooth(&self, lat: &Lattice, sens: &[f64], smoothed: &mut [f64], nodal: &mut [f64]) {
        if self.whole {
            smoothed.copy_from_slice(sens);
            smooth::smooth(lat, smoothed, nodal);
        } else {
            smooth::to_nodes_at(lat, sens, &self.corners[1], nodal);
            smooth::to_elements_at(lat, nodal, &self.layers[1], smoothed);
        }
    }

    /// `field += alpha · (smoothed − field)` where the field is kept (the whole box, or `N²(M)`).
    pub fn relax(&self, field: &mut [f64], smoothed: &[f64], alpha: f64) {
        if self.whole {
            field
                .par_iter_mut()
                .zip(smoothed)
                .for_each(|(f, g)| *f += alpha * (g - *f));
        } else {
            for &e in &self.layers[1] {
                field[e] += alpha * (smoothed[e] - field[e]);
            }
        }
    }

    /// The nodal field of `field` where the level set reads it: every node, or the corners of `M`.
    pub fn to_nodes(&self, lat: &Lattice, field: &[f64], nodal: &mut [f64]) {
        if self.whole {
            smooth::to_nodes(lat, field, nodal);
        } else {
            smooth::to_nodes_at(lat, field, &self.corners[0], nodal);
        }
    }

    /// Copy `field` into `to` where it is kept (the whole box, or `N²(M)`).
    pub fn copy_field(&self, field: &[f64], to: &mut [f64]) {
        if self.whole {
            to.copy_from_slice(field);
        } else {
            self.layers[1].iter().for_each(|&e| to[e] = field[e]);
        }
    }

    /// The smallest nodal value over the start set's nodes (the level that keeps all of it):
    /// over the owned start elements' corners, the minimum over the ranks.
    pub fn start_nodes_min(
        &self,
        comm: &dyn Communicator,
        lat: &Lattice,
        nodal: &[f64],
        roles: &Roles,
    ) -> f64 {
        let nn = lat.nodes_per_elem();
        let of = |e: usize| {
            let [i, j, k] = lat.elem_coords(e);
            let en = lat.elem_nodes(i, j, k);
            en[..nn]
                .iter()
                .map(|&n| nodal[n])
                .fold(f64::INFINITY, f64::min)
        };
        if self.whole {
            return (0..lat.num_elems())
                .filter(|&e| roles.start[e])
                .map(of)
                .fold(f64::INFINITY, f64::min);
        }
        let mut m = [self
            .start
            .iter()
            .map(|&e| of(e))
            .fold(f64::INFINITY, f64::min)];
        comm.allreduce_f64(&mut m, Reduce::Min);
        m[0]
    }

    /// The whole nodal field of the averaged `field` (every node, the bits of one process; see
    /// the module doc): `nodal` itself for the whole box, else every rank's field on `N²(M)`
    /// all-gathered, then averaged to the nodes. Every rank must call it.
    pub fn whole_nodal(
        &self,
        comm: &dyn Communicator,
        lat: &Lattice,
        field: &[f64],
        nodal: &[f64],
    ) -> Vec<f64> {
        if self.whole {
            return nodal.to_vec();
        }
        let mine: Vec<u8> = self.layers[1]
            .iter()
            .flat_map(|&e| {
                (e as u64)
                    .to_le_bytes()
                    .into_iter()
                    .chain(field[e].to_le_bytes())
            })
            .collect();
        let mut whole = vec![0.0; lat.num_elems()];
        for part in comm.allgather_bytes(&mine) {
            for pair in part.chunks_exact(16) {
                let word = |at: usize| {
                    let mut a = [0u8; 8];
                    a.copy_from_slice(&pair[at..at + 8]);
                    a
                };
                whole[u64::from_le_bytes(word(0)) as usize] = f64::from_le_bytes(word(8));
            }
        }
        let mut out = vec![0.0; lat.num_nodes()];
        smooth::to_nodes(lat, &whole, &mut out);
        out
    }
}

/// `N(S)`: the elements sharing a node with an element of `s` (those of `s` included).
fn dilate(lat: &Lattice, s: &[bool]) -> Vec<bool> {
    let [nx, ny, nz] = lat.elems;
    let mut out = s.to_vec();
    let span = |c: usize, n: usize| c.saturating_sub(1)..(c + 2).min(n);
    for e in (0..s.len()).filter(|&e| s[e]) {
        let [i, j, k] = lat.elem_coords(e);
        for c in span(k, nz) {
            for b in span(j, ny) {
                for a in span(i, nx) {
                    out[lat.elem(a, b, c)] = true;
                }
            }
        }
    }
    out
}

/// The corner nodes of the elements of `s`, ascending.
fn corners_of(lat: &Lattice, s: &[bool]) -> Vec<usize> {
    let nn = lat.nodes_per_elem();
    let mut mark = vec![false; lat.num_nodes()];
    for e in (0..s.len()).filter(|&e| s[e]) {
        let [i, j, k] = lat.elem_coords(e);
        lat.elem_nodes(i, j, k)[..nn]
            .iter()
            .for_each(|&n| mark[n] = true);
    }
    (0..mark.len()).filter(|&n| mark[n]).collect()
}

//! One level of a sparse active grid: its elements and nodes as [`BrickSet`]s, element→node
//! connectivity and node→element incidence, in the sets' Z-order numbering.
//!
//! Elements are the level's active cells; nodes are exactly the corners of active elements (a
//! node that touches no active element is no degree of freedom). The coarser level's elements
//! are the parents (`c / 2` per axis) of this level's, so it is active wherever a child is.
//! `incidence[n][l]` is the element that has node `n` as its local corner `l` (the lattice's
//! binary corner order), or [`NONE`].

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::fea::active::bricks::BrickSet;
use crate::fea::lattice::Lattice;

/// No element / no node.
pub const NONE: u32 = u32::MAX;

/// One level of the sparse grid.
pub struct ActiveLevel {
    /// The box lattice the level's cells live on.
    pub lat: Lattice,
    /// The active elements.
    pub elems: BrickSet,
    /// The nodes of the active elements.
    pub nodes: BrickSet,
    /// Coordinates of each element, in rank order.
    pub elem_cells: Vec<[u32; 3]>,
    /// Coordinates of each node, in rank order.
    pub node_cells: Vec<[u32; 3]>,
    /// Per element, its corner nodes in local (binary) order (the first `2^dim` entries).
    pub conn: Vec<[u32; 8]>,
    /// Per node, the element having it as local corner `l`, or [`NONE`].
    pub incidence: Vec<[u32; 8]>,
    /// The elements' brick ranges by colour ([`BrickSet::colour_ranges`]): the order of the
    /// conflict-free element scatter.
    pub colours: Vec<Vec<(u32, u32)>>,
}

fn to_u32(c: [usize; 3]) -> [u32; 3] {
    [c[0] as u32, c[1] as u32, c[2] as u32]
}

fn to_usize(c: [u32; 3]) -> [usize; 3] {
    [c[0] as usize, c[1] as usize, c[2] as usize]
}

/// Offset bits of local corner `l`.
#[inline]
pub fn corner(l: usize) -> [usize; 3] {
    [l & 1, (l >> 1) & 1, (l >> 2) & 1]
}

impl ActiveLevel {
    /// The level of the active elements `elems` on lattice `lat`.
    pub fn new(lat: Lattice, elems: BrickSet) -> Result<Self> {
        let d = lat.dim;
        let nn = lat.nodes_per_elem();
        if lat.num_nodes() > NONE as usize - 1 {
            return Err(Error::Invalid(format!(
                "the grid has {} nodes, more than the sparse solver's 32-bit index allows; use a \
                 coarser voxel",
                lat.num_nodes()
            )));
        }
        let elem_cells: Vec<[u32; 3]> = elems.cells().into_iter().map(to_u32).collect();
        // Node bricks: per chunk of elements (Z-ordered, so a chunk touches few bricks), the
        // corners' (key, mask) pairs merged locally, then globally.
        let mut pairs: Vec<(u64, u64)> = elem_cells
            .par_chunks(4096)
            .flat_map_iter(|chunk| {
                let local = BrickSet::from_cells(
                    d,
                    chunk.iter().flat_map(|&c| {
                        let c = to_usize(c);
                        (0..nn).map(move |l| {
                            let o = corner(l);
                            [c[0] + o[0], c[1] + o[1], c[2] + o[2]]
                        })
                    }),
                );
                local.pairs()
            })
            .collect();
        let nodes = BrickSet::from_pairs(d, &mut pairs);
        let node_cells: Vec<[u32; 3]> = nodes.cells().into_iter().map(to_u32).collect();
        let conn: Vec<[u32; 8]> = elem_cells
            .par_iter()
            .map(|&c| {
                let c = to_usize(c);
                let mut out = [NONE; 8];
                for (l, o) in out.iter_mut().enumerate().take(nn) {
                    let b = corner(l);
                    *o = nodes
                        .rank([c[0] + b[0], c[1] + b[1], c[2] + b[2]])
                        .map_or(NONE, |r| r as u32);
                }
                out
            })
            .collect();
        let incidence: Vec<[u32; 8]> = node_cells
            .par_iter()
            .map(|&c| {
                let c = to_usize(c);
                let mut out = [NONE; 8];
                for (l, o) in out.iter_mut().enumerate().take(nn) {
                    let b = corner(l);
                    if (0..d).all(|a| c[a] >= b[a]) {
                        *o = elems
                            .rank([c[0] - b[0], c[1] - b[1], c[2] - b[2]])
                            .map_or(NONE, |r| r as u32);
                    }
                }
                out
            })
            .collect();
        if conn.iter().any(|c| c[..nn].contains(&NONE)) {
            return Err(Error::Numerical(
                "sparse grid: an element corner is missing from the node set (internal)".into(),
            ));
        }
        let colours = elems.colour_ranges();
        Ok(Self {
            lat,
            elems,
            nodes,
            colours,
            elem_cells,
            node_cells,
            conn,
            incidence,
        })
    }

    /// The next coarser level: the parents of this level's elements on the coarsened lattice.
    pub fn coarsened(&self) -> Result<Self> {
        let d = self.lat.dim;
        let parents = BrickSet::from_cells(
            d,
            self.elem_cells
                .iter()
                .map(|&c| [c[0] as usize / 2, c[1] as usize / 2, c[2] as usize / 2]),
        );
        Self::new(self.lat.coarsened(), parents)
    }

    /// Number of elements.
    pub fn num_elems(&self) -> usize {
        self.conn.len()
    }

    /// Number of nodes.
    pub fn num_nodes(&self) -> usize {
        self.incidence.len()
    }

    /// Number of dofs.
    pub fn num_dofs(&self) -> usize {
        self.lat.dim * self.num_nodes()
    }

    /// The box index (the lattice's element numbering) of element `e`.
    #[inline]
    pub fn elem_box(&self, e: usize) -> usize {
        let c = self.elem_cells[e];
        self.lat.elem(c[0] as usize, c[1] as usize, c[2] as usize)
    }

    /// The box index (the lattice's node numbering) of node `n`.
    #[inline]
    pub fn node_box(&self, n: usize) -> usize {
        let c = self.node_cells[n];
        self.lat.node(c[0] as usize, c[1] as usize, c[2] as usize)
    }

    /// Per coarse element of `coarse` (the level above this one), its children here at offset
    /// `p` (bits as in [`corner`]), or [`NONE`].
    pub fn children_of(&self, coarse: &ActiveLevel) -> Vec<[u32; 8]> {
        let nc = self.lat.nodes_per_elem();
        coarse
            .elem_cells
            .par_iter()
            .map(|&c| {
                let c = to_usize(c);
                let mut out = [NONE; 8];
                for (p, o) in out.iter_mut().enumerate().take(nc) {
                    let b = corner(p);
                    *o = self
                        .elems
                        .rank([2 * c[0] + b[0], 2 * c[1] + b[1], 2 * c[2] + b[2]])
                        .map_or(NONE, |r| r as u32);
                }
                out
            })
            .collect()
    }

    /// Bytes held by the level's index, connectivity and incidence.
    pub fn bytes(&self) -> usize {
        self.elems.index_bytes()
            + self.nodes.index_bytes()
            + (self.elem_cells.len() + self.node_cells.len()) * 12
            + (self.conn.len() + self.incidence.len()) * 32
            + self.colours.iter().map(|c| c.len() * 8).sum::<usize>()
    }
}

//! The model's cells as a list: a design, its element fields and its `.vtu` on the part alone.
//!
//! A [`CellList`] numbers the cells of a [`Model`] ([`Model::cells`]: every cell of the box when
//! the model has no active set, else the active ones) in ascending box order, the order of a
//! [`crate::fea::Design::Cells`] design. It maps both ways: cell `i` → box element
//! ([`CellList::box_index`], a table lookup) and box element → cell ([`CellList::position`], a
//! binary search). A model without an active set needs no table (the identity), so a dense box
//! pays nothing; a part in a 10^8-cell box pays 8 bytes per cell of the part.
//!
//! [`CellList::nodes`] gives the nodes of the cells (every corner of a listed cell, ascending
//! box order) as a bitset over the box's nodes, one bit per node, with a count per 64-bit word,
//! so that a node's rank among them is a lookup and a popcount ([`CellNodes::rank`]).

use crate::fea::lattice::Lattice;
use crate::fea::model::Model;

/// The cells of a model in ascending box order (see the module docs).
#[derive(Clone, Debug)]
pub struct CellList {
    lat: Lattice,
    /// The box elements of the cells; `None`: every element of the box, in order.
    list: Option<Vec<usize>>,
}

impl CellList {
    /// The cells of `model` ([`Model::cells`]).
    pub fn of(model: &Model) -> Self {
        Self {
            lat: model.lattice,
            list: model.active.as_ref().map(|_| model.cells().collect()),
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.list.as_ref().map_or(self.lat.num_elems(), |l| l.len())
    }

    /// Whether there are no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the list is every cell of the box in order (no table).
    pub fn is_whole_box(&self) -> bool {
        self.list.is_none()
    }

    /// The box lattice.
    pub fn lattice(&self) -> &Lattice {
        &self.lat
    }

    /// The box element of cell `i`.
    #[inline]
    pub fn box_index(&self, i: usize) -> usize {
        self.list.as_ref().map_or(i, |l| l[i])
    }

    /// The cell of box element `e`, if it is one.
    #[inline]
    pub fn position(&self, e: usize) -> Option<usize> {
        match &self.list {
            None => (e < self.lat.num_elems()).then_some(e),
            Some(l) => l.binary_search(&e).ok(),
        }
    }

    /// The cells' box elements, ascending.
    pub fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.len()).map(|i| self.box_index(i))
    }

    /// Per-cell `values` on the box: `outside` at the elements that are no cell.
    ///
    /// # Panics
    /// If `values` does not hold one value per cell.
    pub fn to_box(&self, values: &[f64], outside: f64) -> Vec<f64> {
        assert_eq!(values.len(), self.len(), "one value per cell");
        match &self.list {
            None => values.to_vec(),
            Some(l) => {
                let mut out = vec![outside; self.lat.num_elems()];
                for (&e, &v) in l.iter().zip(values) {
                    out[e] = v;
                }
                out
            }
        }
    }

    /// The nodes of the cells (every corner of a cell), in ascending box order.
    pub fn nodes(&self) -> CellNodes {
        let lat = &self.lat;
        let nn = lat.nodes_per_elem();
        let mut bits = vec![0u64; lat.num_nodes().div_ceil(64)];
        for e in self.iter() {
            let [i, j, k] = lat.elem_coords(e);
            for &n in &lat.elem_nodes(i, j, k)[..nn] {
                bits[n / 64] |= 1 << (n % 64);
            }
        }
        let mut before = Vec::with_capacity(bits.len() + 1);
        let mut count = 0usize;
        for w in &bits {
            before.push(count);
            count += w.count_ones() as usize;
        }
        before.push(count);
        CellNodes { bits, before }
    }
}

/// The nodes of a [`CellList`]'s cells: one bit per box node, with the count of set bits
/// before each word, so that a node's rank among them is a lookup and a popcount.
#[derive(Clone, Debug)]
pub struct CellNodes {
    bits: Vec<u64>,
    /// `before[w]`: the set bits in words `0..w`; one more entry at the end (the total).
    before: Vec<usize>,
}

impl CellNodes {
    /// How many nodes.
    pub fn len(&self) -> usize {
        self.before.last().copied().unwrap_or(0)
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether box node `n` is one of them.
    #[inline]
    pub fn contains(&self, n: usize) -> bool {
        self.bits
            .get(n / 64)
            .is_some_and(|w| w >> (n % 64) & 1 == 1)
    }

    /// The position of box node `n` among them (ascending box order), if it is one.
    #[inline]
    pub fn rank(&self, n: usize) -> Option<usize> {
        self.contains(n).then(|| {
            let below = self.bits[n / 64] & ((1u64 << (n % 64)) - 1);
            self.before[n / 64] + below.count_ones() as usize
        })
    }

    /// The box nodes, ascending.
    pub fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        self.bits.iter().enumerate().flat_map(|(w, &word)| {
            let mut b = word;
            std::iter::from_fn(move || {
                (b != 0).then(|| {
                    let n = 64 * w + b.trailing_zeros() as usize;
                    b &= b - 1;
                    n
                })
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fea::{Face, Material, Region, SolverOptions, Support};
    use crate::geom::GridSpec;
    use glam::DVec3;

    fn model(active: Option<Vec<bool>>) -> Model {
        let grid = GridSpec::new(DVec3::ZERO, 1.0, [4, 3, 2]).unwrap();
        let opts = SolverOptions::default();
        let wall = Support {
            name: "wall".into(),
            region: Region::Face(Face::parse("x-").unwrap()),
            fix: [true; 3],
        };
        Model::on_cells(
            grid,
            Material::default(),
            &[wall],
            &[],
            opts,
            active.as_deref(),
        )
        .unwrap()
    }

    #[test]
    fn a_box_model_lists_every_cell_without_a_table_and_maps_both_ways() {
        let m = model(None);
        let c = CellList::of(&m);
        assert!(c.is_whole_box());
        assert_eq!(c.len(), 24);
        assert!((0..24).all(|e| c.position(e) == Some(e) && c.box_index(e) == e));
        assert_eq!(c.position(24), None);
        let nodes = c.nodes();
        assert_eq!(
            nodes.iter().collect::<Vec<_>>(),
            (0..m.lattice.num_nodes()).collect::<Vec<_>>()
        );
        assert!((0..nodes.len()).all(|n| nodes.rank(n) == Some(n)));
    }

    #[test]
    fn a_part_lists_its_cells_in_box_order_and_their_corners_only() {
        // A bar along x at j = k = 0 and one cell beside its end (i = 3, j = 1, k = 0).
        let list = [0, 1, 2, 3, 7];
        let mut a = vec![false; 24];
        list.iter().for_each(|&e| a[e] = true);
        let m = model(Some(a));
        let c = CellList::of(&m);
        assert_eq!(c.iter().collect::<Vec<_>>(), list);
        assert_eq!(
            (c.position(7), c.position(5), c.position(23)),
            (Some(4), None, None)
        );
        let lat = m.lattice;
        let mut want: Vec<usize> = list
            .iter()
            .flat_map(|&e| {
                let [i, j, k] = lat.elem_coords(e);
                lat.elem_nodes(i, j, k)
            })
            .collect();
        want.sort_unstable();
        want.dedup();
        let nodes = c.nodes();
        assert_eq!(nodes.iter().collect::<Vec<_>>(), want);
        // Ranks by an independent count: the position in the sorted list.
        for n in 0..lat.num_nodes() {
            assert_eq!(nodes.rank(n), want.iter().position(|&w| w == n), "node {n}");
        }
        let b = c.to_box(&[2.0, 3.0, 4.0, 5.0, 6.0], -1.0);
        assert_eq!((b[0], b[7], b[5]), (2.0, 6.0, -1.0));
    }
}

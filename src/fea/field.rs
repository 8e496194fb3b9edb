//! A nodal field (displacements, forces): `dim` values per node, on every node of the box or on the active nodes only.
//!
//! The dense layout's solves give box vectors: one value per dof of the lattice, nodes outside
//! the model held at zero. The sparse layout ([`crate::fea::active`]) solves on the nodes of the
//! active elements only, and a [`NodalField`] keeps its result there ([`ActiveNodes`]): a part
//! in a box of 10^8 cells then holds no vector of the box's size (a shell's nodes cross nearly
//! every row of its box, so even writing a box vector only at them touches most of its pages).
//!
//! Both kinds read the same way: [`NodalField::node`] and [`NodalField::get`] take the box's
//! node and dof numbers (zero outside the active set), [`NodalField::nodes`] walks the stored
//! nodes, and [`NodalField::to_box`] gives the box vector: a box field's own values, or, for an
//! active one, a box vector built on the first call and kept (the post-processing and
//! exploration passes that index by box dof ask for it; a solve alone never builds it).
//! Invariant: an active field's values are in its [`ActiveNodes`]' rank order, `dim` per
//! node, and its kept box vector, once built, is their scatter.

use std::sync::{Arc, OnceLock};

use crate::fea::active::{ActiveLevel, BrickSet};
use crate::fea::lattice::Lattice;

/// Read access to a nodal vector by the box's dof numbers: a box slice, or a [`NodalField`]
/// (zero outside its active set). Post-processing reads either without building a box vector.
pub trait DofValues: Sync {
    /// The value at box dof `i`.
    fn dof(&self, i: usize) -> f64;

    /// The `out.len()` values of box node `n` (`dim` per node) into `out`.
    #[inline]
    fn node_into(&self, n: usize, out: &mut [f64]) {
        let d = out.len();
        for (a, o) in out.iter_mut().enumerate() {
            *o = self.dof(d * n + a);
        }
    }
}

impl DofValues for [f64] {
    #[inline]
    fn dof(&self, i: usize) -> f64 {
        self[i]
    }
}

impl DofValues for Vec<f64> {
    #[inline]
    fn dof(&self, i: usize) -> f64 {
        self[i]
    }
}

impl DofValues for NodalField {
    #[inline]
    fn dof(&self, i: usize) -> f64 {
        self.get(i)
    }

    /// One lookup per node (not per dof).
    #[inline]
    fn node_into(&self, n: usize, out: &mut [f64]) {
        match self.node(n) {
            Some(v) => out.copy_from_slice(v),
            None => out.fill(0.0),
        }
    }
}

/// The nodes an active field lives on: the active level's node set (the lookup from a box node)
/// and each node's box index (the walk back).
#[derive(Debug)]
pub struct ActiveNodes {
    lat: Lattice,
    nodes: BrickSet,
    box_node: Vec<u32>,
}

impl ActiveNodes {
    /// The nodes of `level` (the fine level of a sparse system).
    pub fn of_level(level: &ActiveLevel) -> Self {
        Self {
            lat: level.lat,
            nodes: level.nodes.clone(),
            // `ActiveLevel::new` refuses lattices of 2^32 nodes or more, so these fit.
            box_node: (0..level.num_nodes())
                .map(|n| level.node_box(n) as u32)
                .collect(),
        }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.box_node.len()
    }

    /// Whether there are no nodes.
    pub fn is_empty(&self) -> bool {
        self.box_node.is_empty()
    }

    /// The box lattice.
    pub fn lattice(&self) -> &Lattice {
        &self.lat
    }

    /// The compact index of box node `n`, if it is one of these nodes.
    #[inline]
    pub fn rank(&self, n: usize) -> Option<usize> {
        self.nodes.rank(self.lat.node_coords(n))
    }

    /// The box index of compact node `i`.
    #[inline]
    pub fn box_node(&self, i: usize) -> usize {
        self.box_node[i] as usize
    }
}

/// `dim` values per node, on the box's nodes or on [`ActiveNodes`].
#[derive(Clone, Debug)]
pub struct NodalField {
    dim: usize,
    values: Vec<f64>,
    on: Option<Arc<ActiveNodes>>,
    /// An active field's box vector, built on the first [`NodalField::to_box`].
    boxed: OnceLock<Vec<f64>>,
}

impl NodalField {
    /// A box field: `values` holds `dim` values for every node of the lattice.
    pub fn on_box(dim: usize, values: Vec<f64>) -> Self {
        Self {
            dim,
            values,
            on: None,
            boxed: OnceLock::new(),
        }
    }

    /// An active field: `values` holds `dim` values per node of `on`, in its rank order.
    ///
    /// # Panics
    /// If `values.len() != dim * on.len()` (an internal inconsistency, not user input).
    pub fn on_nodes(dim: usize, values: Vec<f64>, on: Arc<ActiveNodes>) -> Self {
        assert_eq!(
            values.len(),
            dim * on.len(),
            "active field of the wrong length"
        );
        Self {
            dim,
            values,
            on: Some(on),
            boxed: OnceLock::new(),
        }
    }

    /// Values per node.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The stored values: the box vector, or the active nodes' values in rank order.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The nodes of an active field (`None`: a box field).
    pub fn active_nodes(&self) -> Option<&Arc<ActiveNodes>> {
        self.on.as_ref()
    }

    /// Number of dofs of the box vector this field stands for.
    pub fn num_box_dofs(&self) -> usize {
        match &self.on {
            None => self.values.len(),
            Some(a) => self.dim * a.lat.num_nodes(),
        }
    }

    /// The values at box node `n` (`None`: a node outside the active set, whose values are 0).
    #[inline]
    pub fn node(&self, n: usize) -> Option<&[f64]> {
        let d = self.dim;
        let i = match &self.on {
            None => n,
            Some(a) => a.rank(n)?,
        };
        self.values.get(d * i..d * i + d)
    }

    /// The value at box dof `dof` (0 outside the active set).
    #[inline]
    pub fn get(&self, dof: usize) -> f64 {
        let d = self.dim;
        self.node(dof / d).map_or(0.0, |v| v[dof % d])
    }

    /// Every stored node: its box index and its values (every node of the box for a box field,
    /// the active nodes in rank order otherwise).
    pub fn nodes(&self) -> impl Iterator<Item = (usize, &[f64])> + '_ {
        self.values
            .chunks_exact(self.dim)
            .enumerate()
            .map(|(i, v)| match &self.on {
                None => (i, v),
                Some(a) => (a.box_node(i), v),
            })
    }

    /// The box vector (zero outside the active set): a box field's values, or an active
    /// field's scatter, built on the first call and kept.
    pub fn to_box(&self) -> &[f64] {
        let Some(a) = &self.on else {
            return &self.values;
        };
        self.boxed.get_or_init(|| {
            let d = self.dim;
            let mut out = vec![0.0; d * a.lat.num_nodes()];
            for (i, v) in self.values.chunks_exact(d).enumerate() {
                let n = a.box_node(i);
                out[d * n..d * n + d].copy_from_slice(v);
            }
            out
        })
    }

    /// Whether an active field's box vector has been built ([`NodalField::to_box`]).
    pub fn box_built(&self) -> bool {
        self.on.is_none() || self.boxed.get().is_some()
    }

    /// The box vector, owned.
    pub fn into_box(mut self) -> Vec<f64> {
        match self.on {
            None => self.values,
            Some(_) => {
                self.to_box();
                self.boxed.take().unwrap_or_default()
            }
        }
    }

    /// The values of this field on `on`'s nodes in its rank order (zero where this field has
    /// none): a copy when both live on the same nodes, a gather otherwise.
    pub fn gather_to(&self, on: &ActiveNodes) -> Vec<f64> {
        let d = self.dim;
        match &self.on {
            Some(a) if std::ptr::eq(a.as_ref(), on) || a.box_node == on.box_node => {
                self.values.clone()
            }
            _ => (0..on.len())
                .flat_map(|i| {
                    let n = on.box_node(i);
                    (0..d).map(move |k| self.get(d * n + k))
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn notched() -> (Lattice, ActiveLevel) {
        let lat = Lattice::new(3, [6, 4, 3]);
        let mask: Vec<bool> = (0..lat.num_elems())
            .map(|e| {
                let [i, j, _] = lat.elem_coords(e);
                !(i >= 3 && j >= 2)
            })
            .collect();
        let cells = BrickSet::from_mask(3, [6, 4, 3], &mask);
        (lat, ActiveLevel::new(lat, cells).unwrap())
    }

    #[test]
    fn an_active_field_reads_like_its_box_vector_at_every_node_and_dof() {
        let (lat, level) = notched();
        let nodes = Arc::new(ActiveNodes::of_level(&level));
        let values: Vec<f64> = (0..3 * nodes.len()).map(|i| 1.0 + i as f64).collect();
        let f = NodalField::on_nodes(3, values, nodes.clone());
        // The box vector built independently: each compact node's values at its coordinates.
        let mut reference = vec![0.0; lat.num_dofs()];
        for (i, c) in level.node_cells.iter().enumerate() {
            let n = lat.node(c[0] as usize, c[1] as usize, c[2] as usize);
            for k in 0..3 {
                reference[3 * n + k] = 1.0 + (3 * i + k) as f64;
            }
        }
        assert!(
            !f.box_built(),
            "nothing of the box's size before it is asked for"
        );
        assert_eq!(f.to_box(), reference.as_slice());
        assert!(f.box_built());
        assert_eq!(f.num_box_dofs(), reference.len());
        for (dof, &r) in reference.iter().enumerate() {
            assert_eq!(f.get(dof), r, "dof {dof}");
        }
        let outside = (0..lat.num_nodes())
            .filter(|&n| f.node(n).is_none())
            .count();
        assert_eq!(outside, lat.num_nodes() - nodes.len());
        assert!(outside > 0, "the notch leaves nodes outside");
        let mut walked = vec![0.0; lat.num_dofs()];
        for (n, v) in f.nodes() {
            walked[3 * n..3 * n + 3].copy_from_slice(v);
        }
        assert_eq!(walked, reference);
        // A box field of the same vector gathers back to the compact values.
        let b = NodalField::on_box(3, reference.clone());
        assert_eq!(b.gather_to(&nodes), f.values());
        assert_eq!(f.gather_to(&nodes), f.values());
        assert_eq!(b.into_box(), f.into_box());
    }
}

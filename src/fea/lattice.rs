//! The structured element/node lattice of a voxel grid: node and dof numbering for 2D (Q4) and 3D (H8).
//!
//! Elements are the grid's cells. Nodes are their corners, numbered `i + nnx * (j + nny * k)`.
//! Degrees of freedom are interleaved: dof `dim * node + axis`. An element's local node `l` is the
//! corner with offset bits `(l & 1, (l >> 1) & 1, (l >> 2) & 1)` (binary order, not the
//! counter-clockwise FE order), and its local dof `dim * l + axis`.

/// Element and node counts of a structured lattice, in 2D or 3D.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Lattice {
    /// Spatial dimension: 2 or 3.
    pub dim: usize,
    /// Elements along each axis (`[nx, ny, 1]` in 2D).
    pub elems: [usize; 3],
}

impl Lattice {
    /// A lattice with `elems` elements per axis; `dim == 2` forces one layer along z.
    pub fn new(dim: usize, elems: [usize; 3]) -> Self {
        let mut elems = elems;
        if dim == 2 {
            elems[2] = 1;
        }
        Self { dim, elems }
    }

    /// Nodes along each axis (`[nx+1, ny+1, 1]` in 2D).
    pub fn nodes_per_axis(&self) -> [usize; 3] {
        let z = if self.dim == 2 { 1 } else { self.elems[2] + 1 };
        [self.elems[0] + 1, self.elems[1] + 1, z]
    }

    /// Number of nodes.
    pub fn num_nodes(&self) -> usize {
        let n = self.nodes_per_axis();
        n[0] * n[1] * n[2]
    }

    /// Number of elements.
    pub fn num_elems(&self) -> usize {
        self.elems[0] * self.elems[1] * self.elems[2]
    }

    /// Number of degrees of freedom.
    pub fn num_dofs(&self) -> usize {
        self.dim * self.num_nodes()
    }

    /// Nodes per element: 4 (Q4) or 8 (H8).
    pub fn nodes_per_elem(&self) -> usize {
        1 << self.dim
    }

    /// Linear index of node `(i, j, k)`.
    #[inline]
    pub fn node(&self, i: usize, j: usize, k: usize) -> usize {
        let n = self.nodes_per_axis();
        i + n[0] * (j + n[1] * k)
    }

    /// Node coordinates of linear node index `n`.
    #[inline]
    pub fn node_coords(&self, n: usize) -> [usize; 3] {
        let d = self.nodes_per_axis();
        [n % d[0], (n / d[0]) % d[1], n / (d[0] * d[1])]
    }

    /// Linear index of element `(i, j, k)` (same as the grid's cell index).
    #[inline]
    pub fn elem(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.elems[0] * (j + self.elems[1] * k)
    }

    /// Element coordinates of linear element index `e`.
    #[inline]
    pub fn elem_coords(&self, e: usize) -> [usize; 3] {
        let d = self.elems;
        [e % d[0], (e / d[0]) % d[1], e / (d[0] * d[1])]
    }

    /// The face neighbours of element `e`, as (lower, upper) pairs per axis: `[x−, x+, y−,
    /// y+, z−, z+]`, `None` past the grid (so z is `None` in 2D).
    #[inline]
    pub fn face_neighbours(&self, e: usize) -> [Option<usize>; 6] {
        let [nx, ny, nz] = self.elems;
        let [i, j, k] = self.elem_coords(e);
        [
            (i > 0).then(|| e - 1),
            (i + 1 < nx).then(|| e + 1),
            (j > 0).then(|| e - nx),
            (j + 1 < ny).then(|| e + nx),
            (k > 0).then(|| e - nx * ny),
            (k + 1 < nz).then(|| e + nx * ny),
        ]
    }

    /// The corner nodes of element `(i, j, k)` in local (binary) order; only the first
    /// [`Lattice::nodes_per_elem`] entries are meaningful.
    #[inline]
    pub fn elem_nodes(&self, i: usize, j: usize, k: usize) -> [usize; 8] {
        let n = self.nodes_per_axis();
        let base = self.node(i, j, k);
        let (sx, sy, sz) = (1, n[0], n[0] * n[1]);
        [
            base,
            base + sx,
            base + sy,
            base + sx + sy,
            base + sz,
            base + sx + sz,
            base + sy + sz,
            base + sx + sy + sz,
        ]
    }

    /// The lattice one multigrid level coarser: `ceil(n / 2)` elements per axis.
    pub fn coarsened(&self) -> Lattice {
        let c = |n: usize| n.div_ceil(2);
        Lattice::new(
            self.dim,
            [c(self.elems[0]), c(self.elems[1]), c(self.elems[2])],
        )
    }

    /// The axis along which work is split into slabs for parallel scatter: z in 3D, y in 2D.
    pub fn slab_axis(&self) -> usize {
        self.dim - 1
    }
}

/// Local corner offset bit of local node `l` along `axis`.
#[inline]
pub fn corner_bit(l: usize, axis: usize) -> usize {
    (l >> axis) & 1
}

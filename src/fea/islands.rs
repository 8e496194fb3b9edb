//! Material islands: the pieces of a design's solid elements that touch no support, found on the
//! box lattice or on the sparse active grid by one rule with the same messages.
//!
//! Algorithm: union-find over the solid elements (scale ≥ [`VOID_LEVEL`]) through shared
//! nodes. Each node remembers the first solid element seen at it and every later one is joined
//! to it, so two elements are in one piece exactly when a chain of elements sharing a node
//! (a face, an edge or a corner) links them. Roots are the smallest element index of a
//! piece. A piece is supported when one of its nodes carries a fixed dof.
//!
//! Invariants: the work and memory are those of the element set given, so on the sparse grid
//! nothing of the size of the box is touched; the pieces, their sizes and bounding boxes do not
//! depend on the numbering, and the islands are listed by their smallest box element index on
//! both layouts, so the messages are the same.

use std::borrow::Cow;

use glam::DVec3;

use crate::fea::active::level::ActiveLevel;
use crate::fea::model::{Model, VOID_LEVEL};

/// A set of elements with their corner nodes, in some numbering of its own.
trait Elements {
    /// Number of elements.
    fn num_elems(&self) -> usize;
    /// Number of nodes.
    fn num_nodes(&self) -> usize;
    /// Corners of element `e` (the first `2^dim` entries).
    fn corners(&self, e: usize) -> [usize; 8];
    /// Grid cell of element `e`.
    fn cell(&self, e: usize) -> [usize; 3];
    /// Box index of element `e` (the order the islands are listed in).
    fn box_index(&self, e: usize) -> usize;
}

/// Every cell of the model's box.
struct BoxCells<'a>(&'a Model);

impl Elements for BoxCells<'_> {
    fn num_elems(&self) -> usize {
        self.0.lattice.num_elems()
    }
    fn num_nodes(&self) -> usize {
        self.0.lattice.num_nodes()
    }
    fn corners(&self, e: usize) -> [usize; 8] {
        let [i, j, k] = self.0.lattice.elem_coords(e);
        self.0.lattice.elem_nodes(i, j, k)
    }
    fn cell(&self, e: usize) -> [usize; 3] {
        self.0.lattice.elem_coords(e)
    }
    fn box_index(&self, e: usize) -> usize {
        e
    }
}

impl Elements for ActiveLevel {
    fn num_elems(&self) -> usize {
        ActiveLevel::num_elems(self)
    }
    fn num_nodes(&self) -> usize {
        ActiveLevel::num_nodes(self)
    }
    fn corners(&self, e: usize) -> [usize; 8] {
        self.conn[e].map(|n| n as usize)
    }
    fn cell(&self, e: usize) -> [usize; 3] {
        self.elem_cells[e].map(|c| c as usize)
    }
    fn box_index(&self, e: usize) -> usize {
        self.elem_box(e)
    }
}

/// Material islands (elements at scale ≥ 1e-3 connected through shared nodes) that touch no
/// support float on the ersatz material. Returns `(warnings, errors)`: an island that carries no
/// load is a warning; one that carries load — a force on its nodes or its own weight under
/// gravity — is an error-level warning naming its share of each case's load (the sum of the
/// nodal force magnitudes on its nodes over that sum on all nodes), since the displacements
/// and compliance then describe the ersatz material rather than the part.
///
/// `scale` is per box cell; cells outside the model ([`Model::active`]) are no material
/// whatever it says.
pub fn islands(model: &Model, scale: &[f64]) -> (Vec<String>, Vec<String>) {
    let d = model.dim();
    let solid: Vec<bool> = scale
        .iter()
        .enumerate()
        .map(|(e, &s)| s >= VOID_LEVEL && model.active.as_ref().is_none_or(|a| a[e]))
        .collect();
    let mut node_fixed = vec![false; model.lattice.num_nodes()];
    for &g in &model.fixed {
        node_fixed[g / d] = true;
    }
    // The force leaves out the weight of cells outside the model.
    find(model, &BoxCells(model), &solid, &node_fixed, &|c| {
        Cow::Owned(model.force(c, scale))
    })
}

/// [`islands`] on the fine level of a sparse system: `scale` per active element (the level's
/// order), `fixed` the level's fixed dofs, `forces[c]` load case `c`'s force on the level's
/// dofs, the fixed ones included (as [`Model::force`] gives it).
pub fn islands_on_level(
    model: &Model,
    level: &ActiveLevel,
    scale: &[f64],
    fixed: &[usize],
    forces: &[Vec<f64>],
) -> (Vec<String>, Vec<String>) {
    let d = model.dim();
    let solid: Vec<bool> = scale.iter().map(|&s| s >= VOID_LEVEL).collect();
    let mut node_fixed = vec![false; level.num_nodes()];
    for &g in fixed {
        node_fixed[g / d] = true;
    }
    find(model, level, &solid, &node_fixed, &|c| {
        Cow::Borrowed(&forces[c])
    })
}

fn root(p: &mut [usize], mut x: usize) -> usize {
    while p[x] != x {
        p[x] = p[p[x]];
        x = p[x];
    }
    x
}

/// The islands of the `solid` elements of `set`; `force_of(c)` is case `c`'s force vector on
/// the set's nodes (called only when there is an island).
fn find<'f>(
    model: &Model,
    set: &dyn Elements,
    solid: &[bool],
    node_fixed: &[bool],
    force_of: &dyn Fn(usize) -> Cow<'f, [f64]>,
) -> (Vec<String>, Vec<String>) {
    let d = model.dim();
    let nn = model.lattice.nodes_per_elem();
    let ne = set.num_elems();
    let mut parent: Vec<usize> = (0..ne).collect();
    let mut first = vec![usize::MAX; set.num_nodes()];
    for e in (0..ne).filter(|&e| solid[e]) {
        for &n in &set.corners(e)[..nn] {
            if first[n] == usize::MAX {
                first[n] = e;
                continue;
            }
            let (ra, rb) = (root(&mut parent, e), root(&mut parent, first[n]));
            if ra != rb {
                let (lo, hi) = (ra.min(rb), ra.max(rb));
                parent[hi] = lo;
            }
        }
    }
    let mut supported = vec![false; ne];
    for e in (0..ne).filter(|&e| solid[e]) {
        let r = root(&mut parent, e);
        parent[e] = r;
        if !supported[r] {
            supported[r] = set.corners(e)[..nn].iter().any(|&n| node_fixed[n]);
        }
    }
    let roots: Vec<usize> = (0..ne)
        .filter(|&e| solid[e] && parent[e] == e && !supported[e])
        .collect();
    if roots.is_empty() {
        return (Vec::new(), Vec::new());
    }
    // Size, bounding box, smallest box index and load of the unsupported islands only (usually
    // none).
    #[derive(Clone, Copy)]
    struct Island {
        count: usize,
        lo: [usize; 3],
        hi: [usize; 3],
        first_box: usize,
        share: usize,
    }
    let mut stats: rustc_hash::FxHashMap<usize, Island> = roots
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            let empty = Island {
                count: 0,
                lo: [usize::MAX; 3],
                hi: [0; 3],
                first_box: usize::MAX,
                share: i,
            };
            (r, empty)
        })
        .collect();
    // The island (its index in `roots`) of each node of an unsupported island's elements.
    let mut node_island = vec![usize::MAX; set.num_nodes()];
    for e in (0..ne).filter(|&e| solid[e]) {
        if let Some(st) = stats.get_mut(&parent[e]) {
            st.count += 1;
            st.first_box = st.first_box.min(set.box_index(e));
            for (a, &ca) in set.cell(e).iter().enumerate() {
                st.lo[a] = st.lo[a].min(ca);
                st.hi[a] = st.hi[a].max(ca);
            }
            set.corners(e)[..nn]
                .iter()
                .for_each(|&n| node_island[n] = st.share);
        }
    }
    // Per case, each island's share of the load (gravity included, by the design's weights).
    let ncases = model.cases.len();
    let mut shares = vec![vec![0.0; ncases]; roots.len()];
    for c in 0..ncases {
        let f = force_of(c);
        let mut total = 0.0;
        for (n, fn_) in f.chunks(d).enumerate() {
            let m = fn_.iter().map(|x| x * x).sum::<f64>().sqrt();
            total += m;
            if node_island[n] != usize::MAX {
                shares[node_island[n]][c] += m;
            }
        }
        if total > 0.0 {
            shares.iter_mut().for_each(|s| s[c] /= total);
        }
    }
    let mut order: Vec<Island> = roots.iter().map(|r| stats[r]).collect();
    order.sort_by_key(|st| st.first_box);
    let mut warnings = Vec::new();
    let mut errors = Vec::new();
    for Island {
        count,
        lo,
        hi,
        share,
        ..
    } in order
    {
        let h = model.grid.spacing;
        let p0 = model.grid.origin + DVec3::new(lo[0] as f64, lo[1] as f64, lo[2] as f64) * h;
        let p1 = model.grid.origin
            + DVec3::new(hi[0] as f64 + 1.0, hi[1] as f64 + 1.0, hi[2] as f64 + 1.0) * h;
        let what = format!(
            "material island of {count} elements in box {p0} .. {p1} is not connected to any support"
        );
        // A share below 1e-6 is the ersatz weight of void elements around it, not a load.
        let carried: Vec<String> = shares[share]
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

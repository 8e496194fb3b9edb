//! Bounding volume hierarchy over triangles: built by obvhs (PLOC) or, for large meshes, as a linear BVH (Z-order splits) in parallel; traversed in f64.
//!
//! Boxes are computed from the f64 triangles (obvhs builds from f32 boxes, which are then
//! refitted), so culling is conservative and the exact tests (ray, winding number, overlap) decide.

use std::time::Duration;

use glam::{DVec3, Vec3A};
use rayon::prelude::*;

use crate::geom::mesh::{Aabb, TriMesh};

/// Most triangles in a leaf.
pub const LEAF_SIZE: usize = 4;

/// Meshes of at least this many triangles get a linear BVH (see [`TriangleBvh::new`]).
pub const LINEAR_MIN_TRIANGLES: usize = 1 << 18;

/// One node: a box and either two children (`count == 0`, children at `first` and `first + 1`)
/// or a run of `count` triangles starting at slot `first`.
#[derive(Clone, Copy, Debug)]
pub struct Node {
    /// Bounds of everything below.
    pub bounds: Aabb,
    /// First child index (inner) or first triangle slot (leaf).
    pub first: u32,
    /// Number of triangles (leaf) or 0 (inner).
    pub count: u32,
}

impl Node {
    /// Whether the node is a leaf.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count > 0
    }
}

/// A BVH over the triangles of a mesh, with the triangles stored in leaf order.
#[derive(Clone, Debug)]
pub struct TriangleBvh {
    /// Nodes; the root is node 0 (absent for an empty mesh).
    pub nodes: Vec<Node>,
    /// Triangle corners in leaf order.
    pub tris: Vec<[DVec3; 3]>,
    /// Original triangle index of each slot.
    pub tri_ids: Vec<u32>,
}

impl TriangleBvh {
    /// Build over all triangles of `mesh`: with obvhs (PLOC) below [`LINEAR_MIN_TRIANGLES`]
    /// triangles, where queries dominate, and as a linear BVH from there on, where the build does.
    pub fn new(mesh: &TriMesh) -> Self {
        if mesh.triangles.len() < LINEAR_MIN_TRIANGLES {
            Self::new_ploc(mesh)
        } else {
            Self::new_linear(mesh)
        }
    }

    /// Build with obvhs (PLOC, `fast_build`, leaves of at most [`LEAF_SIZE`]), boxes refitted in f64:
    /// slower to build than [`TriangleBvh::new_linear`], faster to query.
    pub fn new_ploc(mesh: &TriMesh) -> Self {
        let n = mesh.triangles.len();
        if n == 0 {
            return Self {
                nodes: Vec::new(),
                tris: Vec::new(),
                tri_ids: Vec::new(),
            };
        }
        let aabbs: Vec<obvhs::aabb::Aabb> = (0..n)
            .into_par_iter()
            .map(|t| {
                let b = Aabb::of_points(&mesh.corners(t));
                obvhs::aabb::Aabb::new(to_f32(b.min), to_f32(b.max))
            })
            .collect();
        let mut params = obvhs::BvhBuildParams::fast_build();
        params.max_prims_per_leaf = LEAF_SIZE as u32;
        let bvh = obvhs::bvh2::builder::build_bvh2(&aabbs, params, &mut Duration::default());

        // Copy the topology; lay triangles out in leaf order.
        let mut nodes = Vec::with_capacity(bvh.nodes.len());
        let mut tris = Vec::with_capacity(n);
        let mut tri_ids = Vec::with_capacity(n);
        for node in &bvh.nodes {
            if node.is_leaf() {
                let first = tris.len() as u32;
                let s = node.first_index as usize;
                for &p in &bvh.primitive_indices[s..s + node.prim_count as usize] {
                    tris.push(mesh.corners(p as usize));
                    tri_ids.push(p);
                }
                nodes.push(Node {
                    bounds: Aabb::EMPTY,
                    first,
                    count: node.prim_count,
                });
            } else {
                nodes.push(Node {
                    bounds: Aabb::EMPTY,
                    first: node.first_index,
                    count: 0,
                });
            }
        }
        let mut out = Self {
            nodes,
            tris,
            tri_ids,
        };
        out.refit();
        out
    }

    /// Recompute every box from the f64 triangles (post-order).
    fn refit(&mut self) {
        // Iterative post-order: visit, then children, then compute on the way back.
        let mut stack: Vec<(u32, bool)> = vec![(0, false)];
        while let Some((i, done)) = stack.pop() {
            let node = self.nodes[i as usize];
            if node.is_leaf() {
                let s = node.first as usize;
                let b = self.tris[s..s + node.count as usize]
                    .iter()
                    .fold(Aabb::EMPTY, |b, t| b.grow(t[0]).grow(t[1]).grow(t[2]));
                self.nodes[i as usize].bounds = b;
            } else if done {
                let l = self.nodes[node.first as usize].bounds;
                let r = self.nodes[node.first as usize + 1].bounds;
                self.nodes[i as usize].bounds = l.union(r);
            } else {
                stack.push((i, true));
                stack.push((node.first, false));
                stack.push((node.first + 1, false));
            }
        }
    }

    /// Build a linear BVH, in parallel.
    ///
    /// Triangles are sorted along a Z-order curve of their centroids (coded over the box of the
    /// vertices); every node splits its run at the highest bit in which the run's codes differ
    /// (in the middle when they are all equal), down to leaves of at most [`LEAF_SIZE`]
    /// triangles. Boxes are computed bottom up in f64.
    ///
    /// The top levels are split breadth first into runs of at most 4096 triangles; each run's
    /// subtree is counted, given its place in the node array, and built there in parallel (its
    /// root in the slot its parent reserved, children in pairs after their parent).
    pub fn new_linear(mesh: &TriMesh) -> Self {
        let n = mesh.triangles.len();
        if n == 0 {
            return Self {
                nodes: Vec::new(),
                tris: Vec::new(),
                tri_ids: Vec::new(),
            };
        }
        let mut lp = crate::geom::Lap::new("bvh");
        let centroid = |t: usize| {
            let [a, b, c] = mesh.corners(t);
            (a + b + c) / 3.0
        };
        // Codes over the box of the vertices, which holds every centroid (a pass over the
        // vertices in order, instead of one over the triangles' corners).
        let vb = mesh
            .vertices
            .par_iter()
            .with_min_len(4096)
            .fold(|| Aabb::EMPTY, |b, &v| b.grow(v))
            .reduce(|| Aabb::EMPTY, Aabb::union);
        lp.lap("vbounds");
        let (keys, bits) = crate::geom::morton::packed_keys_by(n, &vb, centroid);
        let mask = crate::geom::morton::index_mask(bits);
        lp.lap("morton");

        // The top levels breadth first, until there are enough runs to share among threads;
        // children are created after their parent, in pairs.
        let mut nodes = vec![BLANK];
        let mut level: Vec<(u32, usize, usize)> = vec![(0, 0, n)];
        let mut tasks = Vec::new();
        while !level.is_empty() && tasks.len() + level.len() < 256 {
            let mut next = Vec::with_capacity(2 * level.len());
            for (i, lo, hi) in level {
                if hi - lo <= 4096 {
                    tasks.push((i, lo, hi));
                    continue;
                }
                let mid = lo + split(&keys[lo..hi]);
                let l = nodes.len() as u32;
                nodes.extend([BLANK, BLANK]);
                nodes[i as usize].first = l;
                next.extend([(l, lo, mid), (l + 1, mid, hi)]);
            }
            level = next;
        }
        tasks.extend(level);
        tasks.sort_unstable_by_key(|t| t.1);
        let top = nodes.len();
        // The triangles in leaf order (read once, in the order of the keys), then each run's
        // splits in preorder (so that the tree is found once, and counted by them).
        let tris: Vec<[DVec3; 3]> = keys
            .par_iter()
            .map(|k| mesh.corners((k & mask) as usize))
            .collect();
        lp.lap("gather tris");
        let tri_ids: Vec<u32> = keys.par_iter().map(|k| (k & mask) as u32).collect();
        lp.lap("gather");
        let splits: Vec<Vec<u32>> = tasks
            .par_iter()
            .map(|&(_, lo, hi)| {
                let mut mids = Vec::with_capacity((hi - lo) / 2);
                find_splits(&keys, lo, hi, &mut mids);
                mids
            })
            .collect();
        lp.lap("find splits");
        drop(keys);
        // Every split makes two nodes: a region of the array for each run's nodes below its root.
        let total = top + 2 * splits.iter().map(Vec::len).sum::<usize>();
        // (Written once, by the builds below, never filled first.)
        nodes.reserve_exact(total - top);
        lp.lap("splits");
        let mut rest = &mut nodes.spare_capacity_mut()[..total - top];
        let mut regions = Vec::with_capacity(tasks.len());
        let mut base = top;
        for mids in &splits {
            let (region, tail) = rest.split_at_mut(2 * mids.len());
            regions.push((base as u32, region));
            base += 2 * mids.len();
            rest = tail;
        }
        let roots: Vec<Node> = tasks
            .par_iter()
            .zip(regions)
            .zip(&splits)
            .map(|((&(_, lo, hi), (base, region)), mids)| {
                let mut at = Grow {
                    tris: &tris,
                    mids,
                    region,
                    base,
                    next_mid: 0,
                    next_node: 0,
                };
                let root = at.grow(lo, hi);
                // Every node of the region written (what makes the `set_len` below sound).
                assert_eq!(at.next_node, at.region.len(), "a subtree filled its region");
                root
            })
            .collect();
        // SAFETY: the regions tile the `total - top` slots after the first `top` nodes, and each
        // was written in full by its build (asserted above).
        unsafe { nodes.set_len(total) };
        for (&(i, _, _), root) in tasks.iter().zip(roots) {
            nodes[i as usize] = root;
        }
        // Boxes of the top levels, from the last back (children follow their parents).
        for i in (0..top).rev() {
            let node = nodes[i];
            if !node.is_leaf() {
                let f = node.first as usize;
                nodes[i].bounds = nodes[f].bounds.union(nodes[f + 1].bounds);
            }
        }
        lp.lap("grow");
        Self {
            nodes,
            tris,
            tri_ids,
        }
    }

    /// Bounds of the whole tree.
    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map_or(Aabb::EMPTY, |n| n.bounds)
    }

    /// Call `visit(slot)` for every triangle whose leaf box meets the ray `o + t d`, `0 <= t <= t_max`.
    /// `visit` returns `false` to stop early.
    #[inline]
    pub fn ray_leaves<F: FnMut(usize) -> bool>(
        &self,
        o: DVec3,
        d: DVec3,
        t_max: f64,
        mut visit: F,
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let inv = d.recip();
        let hit = |b: &Aabb| ray_meets_box(b, o, inv, t_max);
        let mut stack = [0u32; 128];
        let mut sp = 0usize;
        if !hit(&self.nodes[0].bounds) {
            return;
        }
        let mut cur = 0u32;
        loop {
            let node = &self.nodes[cur as usize];
            if node.is_leaf() {
                let s = node.first as usize;
                for slot in s..s + node.count as usize {
                    if !visit(slot) {
                        return;
                    }
                }
            } else {
                let l = node.first;
                let hl = hit(&self.nodes[l as usize].bounds);
                let hr = hit(&self.nodes[l as usize + 1].bounds);
                match (hl, hr) {
                    (true, true) => {
                        if sp < stack.len() {
                            stack[sp] = l + 1;
                            sp += 1;
                            cur = l;
                            continue;
                        }
                        // Extremely deep tree: fall back to recursion-free slow path.
                        self.ray_leaves_slow(l + 1, o, d, t_max, &mut visit);
                        cur = l;
                        continue;
                    }
                    (true, false) => {
                        cur = l;
                        continue;
                    }
                    (false, true) => {
                        cur = l + 1;
                        continue;
                    }
                    (false, false) => {}
                }
            }
            if sp == 0 {
                return;
            }
            sp -= 1;
            cur = stack[sp];
        }
    }

    fn ray_leaves_slow<F: FnMut(usize) -> bool>(
        &self,
        root: u32,
        o: DVec3,
        d: DVec3,
        t_max: f64,
        visit: &mut F,
    ) {
        let mut stack = vec![root];
        while let Some(i) = stack.pop() {
            let node = &self.nodes[i as usize];
            if !ray_meets_box(&node.bounds, o, d.recip(), t_max) {
                continue;
            }
            if node.is_leaf() {
                let s = node.first as usize;
                for slot in s..s + node.count as usize {
                    if !visit(slot) {
                        return;
                    }
                }
            } else {
                stack.push(node.first);
                stack.push(node.first + 1);
            }
        }
    }

    /// Whether `pred(slot)` holds for some triangle whose leaf box overlaps `query` (stops early).
    pub fn any_in_box<F: FnMut(usize) -> bool>(&self, query: &Aabb, mut pred: F) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            let node = &self.nodes[i as usize];
            if !node.bounds.overlaps(query) {
                continue;
            }
            if node.is_leaf() {
                let s = node.first as usize;
                if (s..s + node.count as usize).any(&mut pred) {
                    return true;
                }
            } else {
                stack.push(node.first);
                stack.push(node.first + 1);
            }
        }
        false
    }

    /// Whether some triangle meets the closed box `query` (exact separating-axis test per
    /// candidate, boundary contact included).
    pub fn meets_box(&self, query: &Aabb) -> bool {
        self.any_in_box(query, |slot| triangle_meets_box(&self.tris[slot], query))
    }

    /// Call `visit(slot)` for every triangle whose leaf box overlaps `query`.
    pub fn box_leaves<F: FnMut(usize)>(&self, query: &Aabb, mut visit: F) {
        self.any_in_box(query, |slot| {
            visit(slot);
            false
        });
    }
}

/// A node to be filled in.
const BLANK: Node = Node {
    bounds: Aabb::EMPTY,
    first: 0,
    count: 0,
};

/// Where to split a sorted run of packed Z-order keys (`morton::packed_keys_by`): at the
/// highest bit in which the keys differ (or in the middle were they all equal). Both parts are
/// non-empty for a run of two or more.
fn split(keys: &[u64]) -> usize {
    let (a, b) = (keys[0], keys[keys.len() - 1]);
    if a == b {
        keys.len() / 2
    } else {
        let bit = 63 - (a ^ b).leading_zeros();
        keys.partition_point(|k| (k >> bit) & 1 == 0)
    }
}

/// Push the split of every inner node of the subtree over the slots `lo..hi` onto `mids`, in
/// preorder (node, left subtree, right subtree).
fn find_splits(keys: &[u64], lo: usize, hi: usize, mids: &mut Vec<u32>) {
    if hi - lo > LEAF_SIZE {
        let mid = lo + split(&keys[lo..hi]);
        mids.push(mid as u32);
        find_splits(keys, lo, mid, mids);
        find_splits(keys, mid, hi, mids);
    }
}

/// The build of one run's subtree into its region of the node array.
struct Grow<'a> {
    /// Triangles in leaf order (all slots).
    tris: &'a [[DVec3; 3]],
    /// The run's splits in preorder ([`find_splits`]).
    mids: &'a [u32],
    /// The nodes below the run's root, each written once; `region[0]` is node `base` of the
    /// whole array.
    region: &'a mut [std::mem::MaybeUninit<Node>],
    base: u32,
    next_mid: usize,
    next_node: usize,
}

impl Grow<'_> {
    /// Build the subtree over the slots `lo..hi` and return its root, its descendants placed in
    /// the region in preorder, children in pairs.
    fn grow(&mut self, lo: usize, hi: usize) -> Node {
        if hi - lo <= LEAF_SIZE {
            let bounds = self.tris[lo..hi]
                .iter()
                .fold(Aabb::EMPTY, |b, t| b.grow(t[0]).grow(t[1]).grow(t[2]));
            return Node {
                bounds,
                first: lo as u32,
                count: (hi - lo) as u32,
            };
        }
        let mid = self.mids[self.next_mid] as usize;
        self.next_mid += 1;
        let l = self.next_node;
        self.next_node += 2;
        let left = self.grow(lo, mid);
        let right = self.grow(mid, hi);
        self.region[l].write(left);
        self.region[l + 1].write(right);
        Node {
            bounds: left.bounds.union(right.bounds),
            first: self.base + l as u32,
            count: 0,
        }
    }
}

/// Whether the triangle `t` meets the closed box `b` (Akenine-Möller's separating-axis test:
/// the box's 3 face normals, the triangle's normal and the 9 edge cross products). Touching
/// counts as meeting; a box of zero thickness along an axis (a square in a plane) is allowed.
pub fn triangle_meets_box(t: &[DVec3; 3], b: &Aabb) -> bool {
    let c = 0.5 * (b.min + b.max);
    let e = 0.5 * (b.max - b.min);
    let v = [t[0] - c, t[1] - c, t[2] - c];
    // The box's face normals: the triangle's bounds against the box.
    for a in 0..3 {
        let lo = v[0][a].min(v[1][a]).min(v[2][a]);
        let hi = v[0][a].max(v[1][a]).max(v[2][a]);
        if lo > e[a] || hi < -e[a] {
            return false;
        }
    }
    let f = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    let separated = |axis: DVec3| {
        if axis.length_squared() == 0.0 {
            return false;
        }
        let p = [axis.dot(v[0]), axis.dot(v[1]), axis.dot(v[2])];
        let r = e.x * axis.x.abs() + e.y * axis.y.abs() + e.z * axis.z.abs();
        let lo = p[0].min(p[1]).min(p[2]);
        let hi = p[0].max(p[1]).max(p[2]);
        lo > r || hi < -r
    };
    if separated(f[0].cross(f[1])) {
        return false;
    }
    for edge in f {
        for a in [DVec3::X, DVec3::Y, DVec3::Z] {
            if separated(a.cross(edge)) {
                return false;
            }
        }
    }
    true
}

/// Slab test of the ray `o + t d` (`inv` = 1/d), `0 <= t <= t_max`, against a box, boundary
/// included. A zero direction component gives 0 · ∞ = NaN when the origin lies on one of that
/// axis's slab planes: the ray then runs in the plane, so that axis admits every t.
#[inline]
fn ray_meets_box(b: &Aabb, o: DVec3, inv: DVec3, t_max: f64) -> bool {
    let t0 = (b.min - o) * inv;
    let t1 = (b.max - o) * inv;
    let in_plane = t0.is_nan_mask() | t1.is_nan_mask();
    let near = DVec3::select(in_plane, DVec3::NEG_INFINITY, t0.min(t1));
    let far = DVec3::select(in_plane, DVec3::INFINITY, t0.max(t1));
    let tmin = near.max_element().max(0.0);
    let tmax = far.min_element().min(t_max);
    tmin <= tmax || tmin.is_nan() || tmax.is_nan()
}

fn to_f32(v: DVec3) -> Vec3A {
    Vec3A::new(v.x as f32, v.y as f32, v.z as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The linear build as it was before it was built in place (subtrees in arrays of their own,
    /// spliced one after another): the reference for the tree of [`TriangleBvh::new_linear`].
    fn linear_by_splicing(mesh: &TriMesh) -> TriangleBvh {
        let n = mesh.triangles.len();
        if n == 0 {
            return TriangleBvh {
                nodes: Vec::new(),
                tris: Vec::new(),
                tri_ids: Vec::new(),
            };
        }
        let centroids: Vec<DVec3> = (0..n)
            .into_par_iter()
            .map(|t| {
                let [a, b, c] = mesh.corners(t);
                (a + b + c) / 3.0
            })
            .collect();
        let (codes, bits) =
            crate::geom::morton::packed_keys_by(n, &mesh.bounds(), |t| centroids[t]);
        drop(centroids);
        let mask = crate::geom::morton::index_mask(bits);
        let (tris, tri_ids): (Vec<[DVec3; 3]>, Vec<u32>) = codes
            .par_iter()
            .map(|k| (mesh.corners((k & mask) as usize), (k & mask) as u32))
            .unzip();

        // The top levels breadth first, until there are enough runs to share among threads;
        // children are created after their parent, in pairs.
        let mut nodes = vec![BLANK];
        let mut level: Vec<(u32, usize, usize)> = vec![(0, 0, n)];
        let mut tasks = Vec::new();
        while !level.is_empty() && tasks.len() + level.len() < 256 {
            let mut next = Vec::with_capacity(2 * level.len());
            for (i, lo, hi) in level {
                if hi - lo <= 4096 {
                    tasks.push((i, lo, hi));
                    continue;
                }
                let mid = lo + split_codes(&codes[lo..hi]);
                let l = nodes.len() as u32;
                nodes.extend([BLANK, BLANK]);
                nodes[i as usize].first = l;
                next.extend([(l, lo, mid), (l + 1, mid, hi)]);
            }
            level = next;
        }
        tasks.extend(level);
        let top = nodes.len();
        // Each run's subtree in its own array, root first, in parallel.
        let subtrees: Vec<Vec<Node>> = tasks
            .par_iter()
            .map(|&(_, lo, hi)| {
                let mut sub = Vec::with_capacity(2 * (hi - lo) / LEAF_SIZE + 1);
                sub.push(BLANK);
                grow_splice(&mut sub, 0, lo, hi, &codes, &tris);
                sub
            })
            .collect();
        // Splice: a subtree's root fills the node slot reserved for it, the rest is appended.
        for (&(i, _, _), sub) in tasks.iter().zip(subtrees) {
            let off = nodes.len() as u32 - 1;
            let place = |mut node: Node| {
                if !node.is_leaf() {
                    node.first += off;
                }
                node
            };
            nodes[i as usize] = place(sub[0]);
            nodes.extend(sub[1..].iter().map(|&node| place(node)));
        }
        // Boxes of the top levels, from the last back (children follow their parents).
        for i in (0..top).rev() {
            let node = nodes[i];
            if !node.is_leaf() {
                let f = node.first as usize;
                nodes[i].bounds = nodes[f].bounds.union(nodes[f + 1].bounds);
            }
        }
        TriangleBvh {
            nodes,
            tris,
            tri_ids,
        }
    }

    /// Where to split a sorted run of Z-order codes: at the highest bit in which they differ, or in
    /// the middle when they are all equal. Both parts are non-empty for a run of two or more.
    fn split_codes(codes: &[u64]) -> usize {
        let (a, b) = (codes[0], codes[codes.len() - 1]);
        if a == b {
            codes.len() / 2
        } else {
            let bit = 63 - (a ^ b).leading_zeros();
            codes.partition_point(|&c| (c >> bit) & 1 == 0)
        }
    }

    /// Build the subtree of `nodes[i]` over the slots `lo..hi` (appending its descendants, children
    /// in pairs) and return its box.
    fn grow_splice(
        nodes: &mut Vec<Node>,
        i: usize,
        lo: usize,
        hi: usize,
        codes: &[u64],
        tris: &[[DVec3; 3]],
    ) -> Aabb {
        let b = if hi - lo <= LEAF_SIZE {
            nodes[i].first = lo as u32;
            nodes[i].count = (hi - lo) as u32;
            tris[lo..hi]
                .iter()
                .fold(Aabb::EMPTY, |b, t| b.grow(t[0]).grow(t[1]).grow(t[2]))
        } else {
            let mid = lo + split_codes(&codes[lo..hi]);
            let l = nodes.len();
            nodes.extend([BLANK, BLANK]);
            nodes[i].first = l as u32;
            let left = grow_splice(nodes, l, lo, mid, codes, tris);
            let right = grow_splice(nodes, l + 1, mid, hi, codes, tris);
            left.union(right)
        };
        nodes[i].bounds = b;
        b
    }

    /// Whether the subtrees at `a` in `x` and at `b` in `y` are the same tree: the same boxes,
    /// the same leaves in the same order, left and right children alike.
    fn same_tree(x: &TriangleBvh, a: u32, y: &TriangleBvh, b: u32) -> bool {
        let (p, q) = (x.nodes[a as usize], y.nodes[b as usize]);
        if p.bounds != q.bounds || p.count != q.count {
            return false;
        }
        if p.is_leaf() {
            return p.first == q.first;
        }
        same_tree(x, p.first, y, q.first) && same_tree(x, p.first + 1, y, q.first + 1)
    }

    #[test]
    fn the_linear_build_in_place_gives_the_spliced_tree() {
        // A flat grid (many equal codes), doubled (equal centroids), and a random soup.
        let mut big = grid_mesh(160);
        let copy = big.clone();
        big.append(&copy);
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut r = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let vertices: Vec<DVec3> = (0..30_000).map(|_| DVec3::new(r(), r(), r())).collect();
        let triangles: Vec<[u32; 3]> = (0..90_000u32)
            .map(|t| [t % 30_000, (t * 7 + 1) % 30_000, (t * 13 + 5) % 30_000])
            .collect();
        let soup = TriMesh::new(vertices, triangles).unwrap();
        for m in [grid_mesh(3), grid_mesh(40), big, soup] {
            let (built, spliced) = (TriangleBvh::new_linear(&m), linear_by_splicing(&m));
            assert_eq!(built.nodes.len(), spliced.nodes.len());
            assert_eq!(built.tri_ids, spliced.tri_ids);
            assert_eq!(built.tris, spliced.tris);
            assert!(same_tree(&built, 0, &spliced, 0));
            check_tree(&m, &built);
        }
    }

    #[test]
    fn axis_rays_in_a_slab_plane_meet_the_box() {
        let b = Aabb {
            min: DVec3::ZERO,
            max: DVec3::ONE,
        };
        for d in [DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Z] {
            // Origins on a face plane of the box (and on an edge), the ray running in that plane.
            for o in [
                DVec3::new(0.5, 0.0, 0.5),
                DVec3::new(0.5, 1.0, 1.0),
                DVec3::new(0.0, 0.5, 0.0),
            ] {
                let o = o - 2.0 * d;
                assert!(ray_meets_box(&b, o, d.recip(), 10.0), "{o} + t {d}");
            }
            let away = DVec3::new(2.0, 2.0, 2.0) - 2.0 * d;
            assert!(!ray_meets_box(&b, away, d.recip(), 10.0));
        }
    }

    fn grid_mesh(n: usize) -> TriMesh {
        // A flat n x n grid of triangles in z = 0.
        let mut v = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                v.push(DVec3::new(i as f64, j as f64, 0.0));
            }
        }
        let mut t = Vec::new();
        let w = (n + 1) as u32;
        for j in 0..n as u32 {
            for i in 0..n as u32 {
                let a = j * w + i;
                t.push([a, a + 1, a + w + 1]);
                t.push([a, a + w + 1, a + w]);
            }
        }
        TriMesh::new(v, t).unwrap()
    }

    #[test]
    fn every_triangle_is_in_one_leaf_and_boxes_contain_children() {
        let m = grid_mesh(20);
        for bvh in [TriangleBvh::new_ploc(&m), TriangleBvh::new_linear(&m)] {
            check_tree(&m, &bvh);
        }
        // Large enough for the linear build's parallel runs, with repeated centroids.
        let mut big = grid_mesh(160);
        let copy = big.clone();
        big.append(&copy);
        check_tree(&big, &TriangleBvh::new_linear(&big));
    }

    fn check_tree(m: &TriMesh, bvh: &TriangleBvh) {
        let mut ids = bvh.tri_ids.clone();
        ids.sort();
        assert_eq!(ids, (0..m.triangles.len() as u32).collect::<Vec<_>>());
        for (slot, &id) in bvh.tri_ids.iter().enumerate() {
            assert_eq!(bvh.tris[slot], m.corners(id as usize));
        }
        for node in &bvh.nodes {
            if node.is_leaf() {
                let s = node.first as usize;
                for t in &bvh.tris[s..s + node.count as usize] {
                    assert!(t.iter().all(|&v| node.bounds.contains(v)));
                }
            } else {
                for c in [node.first, node.first + 1] {
                    let cb = bvh.nodes[c as usize].bounds;
                    assert!(node.bounds.contains(cb.min) && node.bounds.contains(cb.max));
                }
            }
        }
    }

    #[test]
    fn box_query_finds_exactly_the_overlapping_triangles() {
        let m = grid_mesh(10);
        for bvh in [TriangleBvh::new_ploc(&m), TriangleBvh::new_linear(&m)] {
            box_query(&m, &bvh);
        }
    }

    fn box_query(m: &TriMesh, bvh: &TriangleBvh) {
        let q = Aabb {
            min: DVec3::new(2.5, 2.5, -1.0),
            max: DVec3::new(4.5, 3.5, 1.0),
        };
        let mut found = Vec::new();
        bvh.box_leaves(&q, |s| {
            let t = bvh.tris[s];
            if Aabb::of_points(&t).overlaps(&q) {
                found.push(bvh.tri_ids[s]);
            }
        });
        found.sort();
        let brute: Vec<u32> = (0..m.triangles.len())
            .filter(|&t| Aabb::of_points(&m.corners(t)).overlaps(&q))
            .map(|t| t as u32)
            .collect();
        assert_eq!(found, brute);
    }
}

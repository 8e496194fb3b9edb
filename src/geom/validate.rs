//! Mesh validation: the report (counts, bounds, closedness, manifoldness, orientation, degeneracy, volume, components) and the strict closed-manifold check.

use std::borrow::Cow;

use glam::DVec3;
use rayon::prelude::*;

use crate::geom::mesh::TriMesh;

/// What a mesh is, as a solid modeller needs to know before trusting it.
///
/// Topology is computed after welding vertices closer than `weld_tolerance`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MeshReport {
    /// Vertices as given.
    pub vertices: usize,
    /// Triangles as given.
    pub triangles: usize,
    /// Minimum corner of the bounding box.
    pub bbox_min: [f64; 3],
    /// Maximum corner of the bounding box.
    pub bbox_max: [f64; 3],
    /// Distance below which two vertices are the same (1e-9 of the box diagonal).
    pub weld_tolerance: f64,
    /// Vertices merged into another by welding.
    pub duplicate_vertices: usize,
    /// Vertices that no triangle uses.
    pub unused_vertices: usize,
    /// Triangles with a repeated vertex (after welding) or zero area.
    pub degenerate_triangles: usize,
    /// Edges used by exactly one triangle.
    pub boundary_edges: usize,
    /// Edges used by more than two triangles.
    pub non_manifold_edges: usize,
    /// Vertices whose triangles form more than one fan.
    pub non_manifold_vertices: usize,
    /// Two-triangle edges traversed in the same direction by both (orientation flips).
    pub inconsistent_edges: usize,
    /// Every edge in exactly two triangles.
    pub closed: bool,
    /// No non-manifold edges or vertices.
    pub manifold: bool,
    /// Every two-triangle edge traversed once in each direction.
    pub consistently_oriented: bool,
    /// Signed volume by the divergence theorem (meaningful when closed).
    pub signed_volume: f64,
    /// Total area.
    pub area: f64,
    /// Connected components (triangles sharing a vertex).
    pub components: usize,
    /// Genus (for a closed, manifold, oriented mesh: from the Euler characteristic, summed over components).
    pub genus: Option<i64>,
}

impl MeshReport {
    /// Validate `mesh`, which must pass [`TriMesh::check`] (every loader guarantees it).
    pub fn of(mesh: &TriMesh) -> MeshReport {
        Self::with_welded(mesh).0
    }

    /// As [`MeshReport::of`], also returning the mesh welded at the report's `weld_tolerance`
    /// (degenerate triangles kept), so that a caller need not weld again.
    pub fn with_welded(mesh: &TriMesh) -> (MeshReport, TriMesh) {
        let (report, w) = Self::with_welded_or_same(mesh);
        (report, w.into_owned())
    }

    /// As [`MeshReport::with_welded`], borrowing `mesh` itself where welding merges nothing.
    pub(crate) fn with_welded_or_same(mesh: &TriMesh) -> (MeshReport, Cow<'_, TriMesh>) {
        let weld_tolerance = Self::weld_tolerance_of(mesh);
        let (w, duplicate_vertices) = mesh.welded_or_same(weld_tolerance);
        (Self::of_welded(mesh, &w, duplicate_vertices), w)
    }

    /// The distance below which two vertices of `mesh` are the same: 1e-9 of its box diagonal.
    pub(crate) fn weld_tolerance_of(mesh: &TriMesh) -> f64 {
        if mesh.vertices.is_empty() {
            0.0
        } else {
            1e-9 * mesh.bounds().size().length()
        }
    }

    /// The report of `mesh` from `w`, the mesh welded at [`MeshReport::weld_tolerance_of`] with
    /// `duplicate_vertices` merged.
    pub(crate) fn of_welded(mesh: &TriMesh, w: &TriMesh, duplicate_vertices: usize) -> MeshReport {
        let mut lp = crate::geom::Lap::new("report");
        let b = mesh.bounds();
        let diag = if mesh.vertices.is_empty() {
            0.0
        } else {
            b.size().length()
        };
        let weld_tolerance = 1e-9 * diag;
        let nv = w.vertices.len();
        let area_eps = (diag * 1e-12).powi(2);
        // The per-vertex counts in parallel, beside the serial sums (kept in their order, so
        // that the volume and area are the same to the last bit).
        let ((unused_vertices, counts), (components, (signed_volume, area, degenerate_triangles))) =
            rayon::join(
                || {
                    let mut l2 = crate::geom::Lap::new("report");
                    let inc = Incidence::of(w);
                    l2.lap("incidence");
                    let unused = (0..nv).filter(|&v| inc.around(v).is_empty()).count();
                    let counts = (0..nv)
                        .into_par_iter()
                        .with_min_len(1024)
                        .map_init(VertexScratch::default, |scratch, v| {
                            scratch.examine(inc.around(v), v as u32)
                        })
                        .reduce(VertexCounts::default, VertexCounts::add);
                    l2.lap("vertices");
                    (unused, counts)
                },
                || {
                    let mut l3 = crate::geom::Lap::new("report");
                    let c = count_components(w);
                    l3.lap("components");
                    let v = w.volume_area_degenerate(area_eps);
                    l3.lap("volume area");
                    (c, v)
                },
            );
        lp.lap("counts etc");
        let VertexCounts {
            edges: n_edges,
            boundary_edges,
            non_manifold_edges,
            inconsistent_edges,
            non_manifold_vertices,
        } = counts;
        let closed = boundary_edges == 0 && non_manifold_edges == 0 && !w.triangles.is_empty();
        let manifold = non_manifold_edges == 0 && non_manifold_vertices == 0;
        let consistently_oriented = inconsistent_edges == 0;
        let genus = (closed && manifold && consistently_oriented).then(|| {
            let v = (nv - unused_vertices) as i64;
            let chi = v - n_edges as i64 + w.triangles.len() as i64;
            (2 * components as i64 - chi) / 2
        });
        MeshReport {
            vertices: mesh.vertices.len(),
            triangles: mesh.triangles.len(),
            bbox_min: finite_or_zero(b.min).to_array(),
            bbox_max: finite_or_zero(b.max).to_array(),
            weld_tolerance,
            duplicate_vertices,
            unused_vertices,
            degenerate_triangles,
            boundary_edges,
            non_manifold_edges,
            non_manifold_vertices,
            inconsistent_edges,
            closed,
            manifold,
            consistently_oriented,
            signed_volume,
            area,
            components,
            genus,
        }
    }

    /// Closed, manifold and consistently oriented: ray parity is exact and the volume is meaningful.
    pub fn is_watertight(&self) -> bool {
        self.closed && self.manifold && self.consistently_oriented
    }

    /// Every edge in exactly two triangles: ray parity is exact (orientation does not matter).
    pub fn parity_ok(&self) -> bool {
        self.closed
    }

    /// Absolute volume.
    pub fn volume(&self) -> f64 {
        self.signed_volume.abs()
    }

    /// A human-readable multi-line summary.
    pub fn summary(&self) -> String {
        let yn = |b: bool| if b { "yes" } else { "no" };
        let mut s = String::new();
        s += &format!(
            "vertices {}  triangles {}  components {}\n",
            self.vertices, self.triangles, self.components
        );
        s += &format!(
            "bbox min [{:.6}, {:.6}, {:.6}]  max [{:.6}, {:.6}, {:.6}]\n",
            self.bbox_min[0],
            self.bbox_min[1],
            self.bbox_min[2],
            self.bbox_max[0],
            self.bbox_max[1],
            self.bbox_max[2]
        );
        s += &format!(
            "closed {}  manifold {}  consistently oriented {}{}\n",
            yn(self.closed),
            yn(self.manifold),
            yn(self.consistently_oriented),
            self.genus
                .map(|g| format!("  genus {g}"))
                .unwrap_or_default()
        );
        s += &format!(
            "boundary edges {}  non-manifold edges {}  non-manifold vertices {}  flipped edges {}\n",
            self.boundary_edges,
            self.non_manifold_edges,
            self.non_manifold_vertices,
            self.inconsistent_edges
        );
        s += &format!(
            "duplicate vertices {} (weld tolerance {:.3e})  unused vertices {}  degenerate triangles {}\n",
            self.duplicate_vertices,
            self.weld_tolerance,
            self.unused_vertices,
            self.degenerate_triangles
        );
        s += &format!(
            "signed volume {:.9}  area {:.9}\n",
            self.signed_volume, self.area
        );
        s += &format!(
            "point membership: {}\n",
            if self.parity_ok() {
                "ray parity (closed)"
            } else {
                "winding number (open or non-manifold)"
            }
        );
        s
    }
}

fn finite_or_zero(v: DVec3) -> DVec3 {
    if v.is_finite() { v } else { DVec3::ZERO }
}

/// The triangles around every vertex, in one flat array: for each triangle at a vertex `v`, the
/// two corners that follow `v` in it, `(a, b)` for the triangle `(v, a, b)` (the same triangle,
/// turned to start at `v`, so the same directed edges `v→a`, `a→b`, `b→v`).
///
/// A triangle that repeats `v` is listed once, at the first corner that is `v`; its other
/// corners at `v` read [`Incidence::REPEAT`].
struct Incidence {
    start: Vec<usize>,
    next: Vec<[u32; 2]>,
}

impl Incidence {
    /// What the extra corners of a triangle that repeats a vertex read.
    const REPEAT: [u32; 2] = [u32::MAX, u32::MAX];

    /// Corners are counted and placed in one sequential pass each.
    fn of(m: &TriMesh) -> Incidence {
        let nv = m.vertices.len();
        let mut start = vec![0usize; nv + 1];
        for t in &m.triangles {
            for &i in t {
                start[i as usize + 1] += 1;
            }
        }
        for i in 0..nv {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut next = vec![[0u32; 2]; start[nv]];
        for t in &m.triangles {
            for (c, &i) in t.iter().enumerate() {
                next[fill[i as usize]] = if t[..c].contains(&i) {
                    Self::REPEAT
                } else {
                    [t[(c + 1) % 3], t[(c + 2) % 3]]
                };
                fill[i as usize] += 1;
            }
        }
        Incidence { start, next }
    }

    /// The triangles around `v`, each as the two corners after `v` (or [`Incidence::REPEAT`]).
    fn around(&self, v: usize) -> &[[u32; 2]] {
        &self.next[self.start[v]..self.start[v + 1]]
    }
}

/// Edge and vertex counts of the report, summed over vertices.
#[derive(Default, Clone, Copy, PartialEq, Eq, Debug)]
struct VertexCounts {
    /// Distinct undirected edges.
    edges: usize,
    boundary_edges: usize,
    non_manifold_edges: usize,
    inconsistent_edges: usize,
    non_manifold_vertices: usize,
}

impl VertexCounts {
    fn add(self, o: VertexCounts) -> VertexCounts {
        VertexCounts {
            edges: self.edges + o.edges,
            boundary_edges: self.boundary_edges + o.boundary_edges,
            non_manifold_edges: self.non_manifold_edges + o.non_manifold_edges,
            inconsistent_edges: self.inconsistent_edges + o.inconsistent_edges,
            non_manifold_vertices: self.non_manifold_vertices + o.non_manifold_vertices,
        }
    }
}

/// Per-thread buffers for [`VertexScratch::examine`].
#[derive(Default)]
struct VertexScratch {
    /// (other end, +1 if traversed from the lower end), for edges whose lower end is the vertex.
    ends: Vec<(u32, i8)>,
    link: Vec<(u32, u32)>,
    ids: Vec<u32>,
    parent: Vec<usize>,
}

impl VertexScratch {
    /// The edges whose lower end is `v` (each counted once, at that end) and whether the
    /// triangles around `v` (`around`, as [`Incidence::around`] lists them) form one
    /// edge-connected fan.
    fn examine(&mut self, around: &[[u32; 2]], v: u32) -> VertexCounts {
        if let Some(edges) = oriented_disc(around, v) {
            return VertexCounts {
                edges,
                ..VertexCounts::default()
            };
        }
        self.examine_any(around, v)
    }

    /// [`VertexScratch::examine`] for any vertex: its edges sorted and counted, its link
    /// searched.
    fn examine_any(&mut self, around: &[[u32; 2]], v: u32) -> VertexCounts {
        let mut out = VertexCounts::default();
        self.ends.clear();
        for &[a, b] in around {
            if [a, b] == Incidence::REPEAT {
                continue;
            }
            // The directed edges v→a, a→b, b→v of the triangle (v, a, b).
            for (p, q) in [(v, a), (a, b), (b, v)] {
                if p != q && p.min(q) == v {
                    self.ends.push(if p < q { (q, 1) } else { (p, -1) });
                }
            }
        }
        self.ends.sort_unstable();
        let mut i = 0;
        while i < self.ends.len() {
            let mut j = i;
            let mut dsum = 0i64;
            while j < self.ends.len() && self.ends[j].0 == self.ends[i].0 {
                dsum += self.ends[j].1 as i64;
                j += 1;
            }
            out.edges += 1;
            match j - i {
                1 => out.boundary_edges += 1,
                2 => out.inconsistent_edges += (dsum != 0) as usize,
                _ => out.non_manifold_edges += 1,
            }
            i = j;
        }
        out.non_manifold_vertices = self.pinched(around, v) as usize;
        out
    }

    /// Whether the triangles around `v` do not form a single edge-connected fan: the link of `v`
    /// (for each face (v, a, b), the edge a–b) is disconnected.
    fn pinched(&mut self, around: &[[u32; 2]], v: u32) -> bool {
        let listed = || around.iter().filter(|&&n| n != Incidence::REPEAT);
        if listed().count() < 2 {
            return false;
        }
        self.link.clear();
        self.link.extend(
            listed()
                .filter(|&&[a, b]| a != v && b != v)
                .map(|&[a, b]| (a, b)),
        );
        if self.link.len() <= 64 {
            return !link_connected(&self.link);
        }
        self.link_components() > 1
    }

    /// How many connected components the edges of `self.link` form (edges meet at shared ends),
    /// by union–find over their ends.
    fn link_components(&mut self) -> usize {
        self.ids.clear();
        for &(a, b) in &self.link {
            self.ids.push(a);
            self.ids.push(b);
        }
        self.ids.sort_unstable();
        self.ids.dedup();
        self.parent.clear();
        self.parent.extend(0..self.ids.len());
        let find = |parent: &mut Vec<usize>, mut x: usize| {
            while parent[x] != x {
                parent[x] = parent[parent[x]];
                x = parent[x];
            }
            x
        };
        let mut comps = self.ids.len();
        for &(a, b) in &self.link {
            let ia = self.ids.binary_search(&a).unwrap_or(0);
            let ib = self.ids.binary_search(&b).unwrap_or(0);
            let (ra, rb) = (find(&mut self.parent, ia), find(&mut self.parent, ib));
            if ra != rb {
                self.parent[ra] = rb;
                comps -= 1;
            }
        }
        comps
    }
}

/// The edges whose lower end is `v` if the triangles around `v` (`around`, as
/// [`Incidence::around`] lists them) form one closed, consistently oriented fan; `None` if they
/// may not (then [`VertexScratch::examine_any`] decides).
///
/// For the triangles `(v, a_i, b_i)`, the map `a_i ↦ b_i` is walked from `a_0`, each step to the
/// first triangle whose `a` is the last `b`. If the walk meets every triangle once and comes
/// back to `a_0`, the `a`s are distinct (a repeated `a` is never the first match), the `b`s are
/// the same set, and no `a_i = b_i` (that step would meet triangle `i` again). So each edge
/// `v–x` is in exactly two triangles at `v`, once as `v→x` and once as `x→v`: closed, manifold
/// and consistent at `v`, with a link that is one cycle (not pinched). Its edges counted at `v`
/// are those to an `a > v`.
#[inline]
fn oriented_disc(around: &[[u32; 2]], v: u32) -> Option<usize> {
    let k = around.len();
    if !(2..=64).contains(&k) {
        return None;
    }
    let mut seen = 0u64;
    let mut at = 0;
    for _ in 0..k {
        if seen >> at & 1 == 1 {
            return None;
        }
        seen |= 1 << at;
        let b = around[at][1];
        at = around.iter().position(|n| n[0] == b)?;
    }
    // (k steps without a repeat met all k triangles.)
    if at != 0 {
        return None;
    }
    // (Triangles that repeat `v` are left to the general path.)
    if around
        .iter()
        .any(|&[a, b]| a == v || b == v || [a, b] == Incidence::REPEAT)
    {
        return None;
    }
    Some(around.iter().filter(|n| n[0] > v).count())
}

/// Whether the edges `link` (at most 64; none or one count as connected) form one connected
/// graph, edges meeting at shared ends: a search over a bit set of the edges reached.
fn link_connected(link: &[(u32, u32)]) -> bool {
    let k = link.len();
    debug_assert!(k <= 64);
    if k <= 1 {
        return true;
    }
    let all = u64::MAX >> (64 - k);
    let (mut reached, mut frontier) = (1u64, 1u64);
    while frontier != 0 {
        let (a, b) = link[frontier.trailing_zeros() as usize];
        frontier &= frontier - 1;
        let mut rest = all & !reached;
        while rest != 0 {
            let f = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let (c, d) = link[f];
            if c == a || c == b || d == a || d == b {
                reached |= 1 << f;
                frontier |= 1 << f;
            }
        }
    }
    reached == all
}

/// Connected components of used vertices (those of some triangle), joined by triangles.
fn count_components(m: &TriMesh) -> usize {
    let mut parent: Vec<u32> = (0..m.vertices.len() as u32).collect();
    let mut used = vec![false; m.vertices.len()];
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for t in &m.triangles {
        let r0 = find(&mut parent, t[0]);
        used[t[0] as usize] = true;
        for &i in &t[1..] {
            used[i as usize] = true;
            let r = find(&mut parent, i);
            if r != r0 {
                parent[r as usize] = r0;
            }
        }
    }
    (0..m.vertices.len() as u32)
        .filter(|&v| used[v as usize] && find(&mut parent, v) == v)
        .count()
}

/// Check that `mesh` is a closed, consistently oriented 2-manifold: every directed edge occurs
/// exactly once and its reverse once (so every edge is in exactly two triangles, traversed in
/// opposite directions), no triangle repeats a vertex, every vertex is used, and the triangles
/// around every vertex form a single fan. Returns what is wrong first.
pub fn check_closed_manifold(mesh: &TriMesh) -> std::result::Result<(), String> {
    use std::collections::HashMap;
    let nv = mesh.vertices.len();
    let mut directed: HashMap<(u32, u32), usize> = HashMap::with_capacity(3 * mesh.triangles.len());
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if tri.iter().any(|&v| v as usize >= nv) {
            return Err(format!("triangle {t} {tri:?} indexes past {nv} vertices"));
        }
        if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
            return Err(format!("triangle {t} {tri:?} repeats a vertex"));
        }
        for e in 0..3 {
            let key = (tri[e], tri[(e + 1) % 3]);
            if let Some(other) = directed.insert(key, t) {
                return Err(format!(
                    "directed edge {key:?} is in triangles {other} and {t}: non-manifold or inconsistently oriented"
                ));
            }
        }
    }
    for &(a, b) in directed.keys() {
        if !directed.contains_key(&(b, a)) {
            return Err(format!(
                "edge ({a}, {b}) has no opposite half: boundary or orientation flip"
            ));
        }
    }
    // Vertex fans: the link of v (edge b -> c of each triangle (v, b, c)) must be one cycle.
    let mut link: Vec<Vec<(u32, u32)>> = vec![Vec::new(); nv];
    for tri in &mesh.triangles {
        for e in 0..3 {
            link[tri[e] as usize].push((tri[(e + 1) % 3], tri[(e + 2) % 3]));
        }
    }
    for (v, edges) in link.iter().enumerate() {
        if edges.is_empty() {
            return Err(format!("vertex {v} is used by no triangle"));
        }
        let next: HashMap<u32, u32> = edges.iter().copied().collect();
        let start = edges[0].0;
        let (mut cur, mut steps) = (start, 0);
        loop {
            cur = match next.get(&cur) {
                Some(&n) => n,
                None => return Err(format!("vertex {v}: its fan is open")),
            };
            steps += 1;
            if cur == start || steps > edges.len() {
                break;
            }
        }
        if steps != edges.len() {
            return Err(format!(
                "vertex {v}: its {} triangles form more than one fan (pinched)",
                edges.len()
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::grid::{GridSpec, Occupancy};
    use crate::geom::isosurface::occupancy_surface;

    fn spec(dims: [usize; 3], h: f64) -> GridSpec {
        GridSpec::new(DVec3::new(-0.3, 0.2, -0.1), h, dims).unwrap()
    }

    /// A xorshift generator from `seed`: each call gives a number below its argument.
    fn below(mut s: u64) -> impl FnMut(u64) -> u64 {
        move |m| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) % m
        }
    }

    #[test]
    fn the_bit_set_search_of_a_link_agrees_with_union_find() {
        // Random small links over few ends, so that both connected and split ones occur.
        let mut r = below(0x2545_f491_4f6c_dd1d);
        let mut scratch = VertexScratch::default();
        let (mut split, mut joined) = (0, 0);
        for trial in 0..20_000 {
            let k = [0, 1, 2, 3, 5, 8, 13, 40, 63, 64][trial % 10];
            let ends = 2 + r(2 * k as u64 + 2);
            scratch.link.clear();
            for _ in 0..k {
                scratch.link.push((r(ends) as u32 * 7, r(ends) as u32 * 7));
            }
            let connected = link_connected(&scratch.link);
            let comps = scratch.link_components();
            assert_eq!(connected, comps <= 1, "{:?}", scratch.link);
            if connected { joined += 1 } else { split += 1 }
        }
        assert!(
            split > 1000 && joined > 1000,
            "{split} split, {joined} joined"
        );
    }

    #[test]
    fn the_fan_walk_counts_every_vertex_as_the_general_examination_does() {
        // Random fans: one cycle of a permutation (a closed, oriented disc), then broken by
        // flipping, dropping, doubling or splicing triangles, or by a corner at `v` itself.
        let mut r = below(0x9e37_79b9_7f4a_7c15);
        let mut scratch = VertexScratch::default();
        let mut fast = 0;
        for trial in 0..50_000 {
            let k = 2 + r(12) as usize;
            let v = 5 + r(40) as u32;
            let mut ring: Vec<u32> = (0..k as u32).map(|i| 2 * i + r(2) as u32 * 60).collect();
            ring.sort_unstable();
            ring.dedup();
            for i in (1..ring.len()).rev() {
                ring.swap(i, r(i as u64 + 1) as usize);
            }
            let n = ring.len();
            if n < 2 {
                continue;
            }
            let mut around: Vec<[u32; 2]> = (0..n).map(|i| [ring[i], ring[(i + 1) % n]]).collect();
            // Two cycles at once (a pinched vertex) when split.
            if trial % 8 == 1 && n >= 4 {
                let h = n / 2;
                around[h - 1][1] = ring[0];
                around[n - 1][1] = ring[h];
            }
            match trial % 8 {
                2 => around[r(n as u64) as usize].reverse(),
                // A walk through `v` itself: (v, x, v) and (v, v, y) in place of (v, x, c), (v, c, y).
                7 => {
                    let i = r(n as u64) as usize;
                    around[i][1] = v;
                    around[(i + 1) % n][0] = v;
                }
                3 => {
                    around.remove(r(n as u64) as usize);
                }
                4 => around.push(around[r(n as u64) as usize]),
                5 => around[r(n as u64) as usize][r(2) as usize] = v,
                6 => around[r(n as u64) as usize] = Incidence::REPEAT,
                _ => {}
            }
            for i in (1..around.len()).rev() {
                around.swap(i, r(i as u64 + 1) as usize);
            }
            let general = scratch.examine_any(&around, v);
            assert_eq!(scratch.examine(&around, v), general, "{around:?} at {v}");
            fast += oriented_disc(&around, v).is_some() as usize;
        }
        assert!(fast > 5000 && fast < 40_000, "{fast} fast");
    }

    #[test]
    fn checker_rejects_broken_meshes() {
        let occ = Occupancy::filled(spec([1, 1, 1], 1.0), true);
        let mut m = occupancy_surface(&occ).unwrap();
        m.triangles.pop();
        assert!(check_closed_manifold(&m).is_err());
        let mut m = occupancy_surface(&occ).unwrap();
        m.triangles[0].swap(0, 1);
        assert!(check_closed_manifold(&m).is_err());
        // Two tetrahedra sharing one vertex: closed and oriented, but pinched.
        let x = DVec3::X;
        let (y, z) = (DVec3::Y, DVec3::Z);
        let tet = TriMesh {
            vertices: vec![DVec3::ZERO, x, y, z],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        };
        check_closed_manifold(&tet).unwrap();
        assert!(tet.signed_volume() > 0.0);
        let two = TriMesh {
            vertices: vec![DVec3::ZERO, x, y, z, -x, -y, -z],
            triangles: vec![
                [0, 2, 1],
                [0, 1, 3],
                [0, 3, 2],
                [1, 2, 3],
                [0, 4, 5],
                [0, 6, 4],
                [0, 5, 6],
                [4, 6, 5],
            ],
        };
        let err = check_closed_manifold(&two).unwrap_err();
        assert!(err.contains("fan"), "{err}");
        assert!((two.signed_volume() - 2.0 / 6.0).abs() < 1e-12);
    }
}

//! Triangle meshes: f64 vertices, u32 triangles, and the validation report (closed, manifold, oriented, volume …).

use std::borrow::Cow;

use rustc_hash::FxHashMap as HashMap;

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{Error, Result};

/// An indexed triangle mesh. Triangles are counter-clockwise seen from outside for a solid.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<DVec3>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
}

/// Axis-aligned bounding box in f64.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Aabb {
    /// Minimum corner.
    pub min: DVec3,
    /// Maximum corner.
    pub max: DVec3,
}

impl Aabb {
    /// The empty box (min = +inf, max = -inf), neutral for [`Aabb::grow`].
    pub const EMPTY: Aabb = Aabb {
        min: DVec3::INFINITY,
        max: DVec3::NEG_INFINITY,
    };

    /// Box of a set of points.
    pub fn of_points<'a>(pts: impl IntoIterator<Item = &'a DVec3>) -> Aabb {
        pts.into_iter().fold(Aabb::EMPTY, |b, &p| b.grow(p))
    }

    /// The box grown to contain `p`.
    #[inline]
    pub fn grow(self, p: DVec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// Union of two boxes.
    #[inline]
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// Extent `max - min`.
    pub fn size(&self) -> DVec3 {
        self.max - self.min
    }

    /// Centre point.
    pub fn center(&self) -> DVec3 {
        0.5 * (self.min + self.max)
    }

    /// Whether `p` lies in the closed box.
    #[inline]
    pub fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Whether two closed boxes overlap.
    #[inline]
    pub fn overlaps(&self, o: &Aabb) -> bool {
        self.min.cmple(o.max).all() && o.min.cmple(self.max).all()
    }

    /// Squared distance from `p` to the box (0 inside).
    #[inline]
    pub fn distance_squared(&self, p: DVec3) -> f64 {
        let d = (self.min - p).max(p - self.max).max(DVec3::ZERO);
        d.length_squared()
    }
}

impl TriMesh {
    /// A mesh from vertices and triangles, checking finiteness and index range.
    pub fn new(vertices: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        let m = TriMesh {
            vertices,
            triangles,
        };
        m.check()?;
        Ok(m)
    }

    /// Check that every coordinate is finite and every index is in range.
    pub fn check(&self) -> Result<()> {
        if let Some((i, v)) = self
            .vertices
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(Error::Invalid(format!(
                "vertex {i} has a non-finite coordinate ({v}); fix or remove it"
            )));
        }
        let n = self.vertices.len();
        if let Some((t, tri)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&i| i as usize >= n))
        {
            return Err(Error::Invalid(format!(
                "triangle {t} refers to vertex {tri:?} but the mesh has only {n} vertices"
            )));
        }
        Ok(())
    }

    /// The three corner positions of triangle `t`.
    #[inline]
    pub fn corners(&self, t: usize) -> [DVec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Bounding box of the vertices used by triangles (all vertices if there are no triangles).
    pub fn bounds(&self) -> Aabb {
        // In parallel for large meshes (minima and maxima do not depend on the order).
        if self.vertices.len() < 1 << 16 {
            return Aabb::of_points(&self.vertices);
        }
        self.vertices
            .par_iter()
            .with_min_len(1 << 14)
            .fold(|| Aabb::EMPTY, |b, &p| b.grow(p))
            .reduce(|| Aabb::EMPTY, Aabb::union)
    }

    /// Signed volume (divergence theorem); positive for an outward-oriented closed mesh.
    pub fn signed_volume(&self) -> f64 {
        self.volume_area_degenerate(0.0).0
    }

    /// [`TriMesh::signed_volume`] (accumulated relative to the box centre, compensated, to limit
    /// cancellation), [`TriMesh::area`] and the number of triangles whose doubled area is at
    /// most `2 sqrt(area_eps)` or that repeat a vertex, in one pass over the corners.
    pub(crate) fn volume_area_degenerate(&self, area_eps: f64) -> (f64, f64, usize) {
        let c = self.bounds().center();
        let c = if c.is_finite() { c } else { DVec3::ZERO };
        let mut volume = KahanSum::default();
        let mut area = 0.0;
        let mut degenerate = 0;
        for (t, tri) in self.triangles.iter().enumerate() {
            let [a, b, cc] = self.corners(t);
            volume.add((a - c).dot((b - c).cross(cc - c)) / 6.0);
            let n = (b - a).cross(cc - a);
            area += 0.5 * n.length();
            let repeats = tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2];
            degenerate += (repeats || n.length_squared() <= 4.0 * area_eps) as usize;
        }
        (volume.value(), area, degenerate)
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        self.volume_area_degenerate(0.0).1
    }

    /// Merge vertices closer than `tol` (sorted grid buckets, in parallel); returns the welded mesh and the number merged.
    /// Triangles that become degenerate (two equal indices) are dropped.
    pub fn welded(&self, tol: f64) -> (TriMesh, usize) {
        let (mut m, merged) = self.welded_keep_degenerate(tol);
        m.triangles
            .retain(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
        (m, merged)
    }

    /// Merge vertices closer than `tol`, keeping every triangle (even those that collapse).
    pub fn welded_keep_degenerate(&self, tol: f64) -> (TriMesh, usize) {
        let (m, merged) = self.welded_or_same(tol);
        (m.into_owned(), merged)
    }

    /// As [`TriMesh::welded_keep_degenerate`], borrowing the mesh itself when `tol > 0` and no
    /// two vertices are within `tol` (nothing to merge, so the welded mesh is this one).
    pub(crate) fn welded_or_same(&self, tol: f64) -> (Cow<'_, TriMesh>, usize) {
        let mut remap = vec![0u32; self.vertices.len()];
        let mut out: Vec<DVec3> = Vec::with_capacity(self.vertices.len());
        if tol.is_nan() || tol <= 0.0 {
            // Exact duplicates only: hash the bit patterns (-0.0 and 0.0 are the same point).
            let mut seen: HashMap<[u64; 3], u32> =
                HashMap::with_capacity_and_hasher(self.vertices.len(), Default::default());
            for (i, &p) in self.vertices.iter().enumerate() {
                let k = (p + DVec3::ZERO).to_array().map(f64::to_bits);
                remap[i] = *seen.entry(k).or_insert_with(|| {
                    out.push(p);
                    out.len() as u32 - 1
                });
            }
        } else {
            let close = self.close_pairs(tol);
            if close.is_empty() {
                // Nothing to merge (the common case of an indexed mesh): the mesh as it is.
                return (Cow::Borrowed(self), 0);
            }
            // Greedy in vertex order: a vertex joins the earliest kept vertex within tol, if any.
            let mut kept = vec![u32::MAX; self.vertices.len()];
            let mut next = close.iter().peekable();
            for (i, &p) in self.vertices.iter().enumerate() {
                let mut found: Option<u32> = None;
                while let Some(&&(a, j)) = next.peek() {
                    if a as usize != i {
                        break;
                    }
                    let k = kept[j as usize];
                    if k != u32::MAX && found.is_none_or(|f| k < f) {
                        found = Some(k);
                    }
                    next.next();
                }
                remap[i] = match found {
                    Some(j) => j,
                    None => {
                        let j = out.len() as u32;
                        out.push(p);
                        kept[i] = j;
                        j
                    }
                };
            }
        }
        let merged = self.vertices.len() - out.len();
        let triangles = self
            .triangles
            .par_iter()
            .map(|t| t.map(|i| remap[i as usize]))
            .collect();
        (
            Cow::Owned(TriMesh {
                vertices: out,
                triangles,
            }),
            merged,
        )
    }

    /// Every pair `(i, j)`, `j < i`, of vertices at most `tol > 0` apart, sorted.
    ///
    /// Vertices are bucketed in parallel into cubes of side `g ≥ 4 tol`; a close pair lies in
    /// one cube, or in two neighbouring cubes along the axes where both vertices lie within
    /// `2 tol` of a face. First the cubes alone are sorted (8-byte keys), to find the *busy*
    /// ones: those holding two vertices, and those next to the cube of a vertex near its face
    /// that hold a vertex (with that vertex's own cube). Only the vertices of busy cubes are
    /// then compared: with the others of their cube, and with those of the neighbouring cubes
    /// along the axes where they lie near a face. Most meshes have no busy cube at all.
    fn close_pairs(&self, tol: f64) -> Vec<(u32, u32)> {
        let mut lp = crate::geom::Lap::new("weld");
        let b = self.bounds();
        lp.lap("bounds");
        // At most 2^20 cubes along an axis, so that a key packs into 3 × 21 bits.
        let g = (b.size().max_element() / (1u64 << 20) as f64).max(4.0 * tol);
        let inv = 1.0 / g;
        // (Truncation is the floor here: every coordinate is at least the box's, and below
        // 2^21 cubes from it.)
        let cell = |p: DVec3| {
            let q = (p - b.min) * inv;
            [q.x as i64 as u64, q.y as i64 as u64, q.z as i64 as u64]
        };
        let pack = |c: [u64; 3]| c[0] << 42 | c[1] << 21 | c[2];
        // A vertex is near a face of its cube when within 2 tol of it: the fraction of the cube
        // within `near` of the face (a rounding of 2 tol / g, far inside the 2× slack).
        let near = 2.0 * tol * inv;
        // Which axes' neighbour cubes a vertex must look into (-1, 0 or +1 per axis).
        let steps = |p: DVec3| {
            let q = (p - b.min) * inv;
            let c = cell(p);
            let mut step = [0i64; 3];
            for a in 0..3 {
                let f = q[a] - c[a] as f64;
                if f <= near {
                    step[a] = -1;
                } else if 1.0 - f <= near {
                    step[a] = 1;
                }
            }
            step
        };
        let is_near = |p: DVec3| steps(p) != [0; 3];
        // The keys of the neighbour cubes of a vertex near a face of its cube.
        let neighbours = |p: DVec3, visit: &mut dyn FnMut(u64)| {
            let (c, step) = (cell(p), steps(p));
            if step == [0; 3] {
                return;
            }
            for corner in 1..8usize {
                let mut n = c.map(|v| v as i64);
                let mut ok = true;
                for a in 0..3 {
                    if corner >> a & 1 == 1 {
                        ok &= step[a] != 0;
                        n[a] += step[a];
                    }
                }
                if ok && n.iter().all(|&v| (0..1 << 21).contains(&v)) {
                    visit(pack(n.map(|v| v as u64)));
                }
            }
        };
        // The cubes alone, sorted, and the vertices near a face of their cube.
        let (mut cubes, near_vertices): (Vec<u64>, Vec<u32>) = rayon::join(
            || self.vertices.par_iter().map(|&p| pack(cell(p))).collect(),
            || {
                (0..self.vertices.len() as u32)
                    .into_par_iter()
                    .with_min_len(4096)
                    .filter(|&i| is_near(self.vertices[i as usize]))
                    .collect()
            },
        );
        lp.lap("keys");
        crate::geom::morton::sort_keys(&mut cubes);
        lp.lap("sort");
        let mut busy: Vec<u64> = (1..cubes.len())
            .into_par_iter()
            .with_min_len(4096)
            .filter(|&at| cubes[at - 1] == cubes[at])
            .map(|at| cubes[at])
            .collect();
        // The neighbour cubes of the near vertices (each with the vertex's own cube), sorted,
        // then met with the occupied cubes in one merge.
        let mut asked: Vec<(u64, u64)> = near_vertices
            .par_iter()
            .flat_map_iter(|&i| {
                let p = self.vertices[i as usize];
                let own = pack(cell(p));
                let mut found = Vec::new();
                neighbours(p, &mut |nk| found.push((nk, own)));
                found
            })
            .collect();
        asked.par_sort_unstable();
        let mut at = 0;
        for &(nk, own) in &asked {
            // (A galloping search from the last place: the asked cubes ascend.)
            let mut step = 1;
            while at + step < cubes.len() && cubes[at + step] < nk {
                step *= 2;
            }
            let end = (at + step + 1).min(cubes.len());
            at += cubes[at..end].partition_point(|&k| k < nk);
            if cubes.get(at) == Some(&nk) {
                busy.extend([nk, own]);
            }
        }
        lp.lap("busy cubes");
        if busy.is_empty() {
            return Vec::new();
        }
        busy.par_sort_unstable();
        busy.dedup();
        drop(cubes);
        // The vertices of the busy cubes, by cube.
        let mut keys: Vec<(u64, u32)> = self
            .vertices
            .par_iter()
            .enumerate()
            .filter_map(|(i, &p)| {
                let k = pack(cell(p));
                busy.binary_search(&k).is_ok().then_some((k, i as u32))
            })
            .collect();
        keys.par_sort_unstable();
        let mut pairs: Vec<(u32, u32)> = (0..keys.len())
            .into_par_iter()
            .flat_map_iter(|at| {
                let (key, i) = keys[at];
                let p = self.vertices[i as usize];
                let mut found = Vec::new();
                let mut take = |j: u32| {
                    if j < i && self.vertices[j as usize].distance(p) <= tol {
                        found.push((i, j));
                    }
                };
                // The own cube: the run of equal keys about `at`.
                let same = |k: &&(u64, u32)| k.0 == key;
                keys[..at]
                    .iter()
                    .rev()
                    .take_while(same)
                    .for_each(|k| take(k.1));
                keys[at + 1..]
                    .iter()
                    .take_while(same)
                    .for_each(|k| take(k.1));
                if is_near(p) {
                    neighbours(p, &mut |nk| {
                        let lo = keys.partition_point(|k| k.0 < nk);
                        keys[lo..]
                            .iter()
                            .take_while(|k| k.0 == nk)
                            .for_each(|k| take(k.1));
                    });
                }
                found
            })
            .collect();
        pairs.par_sort_unstable();
        pairs
    }

    /// Append another mesh.
    pub fn append(&mut self, other: &TriMesh) {
        let off = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + off)));
    }

    /// Apply a transform to every vertex (flipping orientation if it mirrors).
    pub fn transformed(&self, m: &glam::DAffine3) -> TriMesh {
        let flip = m.matrix3.determinant() < 0.0;
        TriMesh {
            vertices: self
                .vertices
                .iter()
                .map(|&p| m.transform_point3(p))
                .collect(),
            triangles: self
                .triangles
                .iter()
                .map(|&[a, b, c]| if flip { [a, c, b] } else { [a, b, c] })
                .collect(),
        }
    }
}

/// Compensated summation, for volumes of meshes with many small triangles.
#[derive(Default, Clone, Copy)]
pub(crate) struct KahanSum {
    sum: f64,
    c: f64,
}

impl KahanSum {
    pub(crate) fn add(&mut self, x: f64) {
        let y = x - self.c;
        let t = self.sum + y;
        self.c = (t - self.sum) - y;
        self.sum = t;
    }
    pub(crate) fn value(&self) -> f64 {
        self.sum
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Greedy welding by brute force: each vertex joins the earliest kept vertex within `tol`.
    fn weld_brute(v: &[DVec3], tol: f64) -> Vec<u32> {
        let mut kept: Vec<DVec3> = Vec::new();
        v.iter()
            .map(|&p| match kept.iter().position(|k| k.distance(p) <= tol) {
                Some(j) => j as u32,
                None => {
                    kept.push(p);
                    kept.len() as u32 - 1
                }
            })
            .collect()
    }

    #[test]
    fn a_mesh_with_nothing_to_merge_is_its_own_weld() {
        // A jittered lattice: no two vertices within tol, so the brute-force weld keeps them all.
        let mut v = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let w = 1e-3 * ((i * 7 + j * 3) % 11) as f64;
                v.push(DVec3::new(i as f64 * 0.01 + w, j as f64 * 0.01, w));
            }
        }
        let triangles: Vec<[u32; 3]> = (0..v.len() as u32 - 2).map(|i| [i, i + 1, i + 2]).collect();
        let mesh = TriMesh::new(v.clone(), triangles).unwrap();
        let tol = 1e-4;
        let brute = weld_brute(&v, tol);
        assert_eq!(brute, (0..v.len() as u32).collect::<Vec<_>>());
        let (same, merged) = mesh.welded_or_same(tol);
        assert!(matches!(same, Cow::Borrowed(_)));
        assert_eq!((&*same, merged), (&mesh, 0));
        // One vertex moved within tol of another: now it is merged, into a mesh of its own.
        let mut near = mesh.clone();
        near.vertices[5] = near.vertices[4] + DVec3::splat(1e-5);
        let (welded, merged) = near.welded_or_same(tol);
        assert!(matches!(welded, Cow::Owned(_)));
        assert_eq!(merged, 1);
        assert_eq!(welded.triangles[3], [3, 4, 4]);
    }

    #[test]
    fn close_pairs_across_cube_faces_are_found_when_no_cube_holds_two_vertices() {
        // The box [0, 1]^3 and tol 1e-3 make cubes of side 4e-3: pairs straddle a face, an
        // edge or a corner of a cube, each vertex alone in its cube; lone vertices near faces
        // whose neighbour cubes are empty or hold a vertex too far away.
        let tol = 1e-3;
        let g = 4e-3;
        let mut v = vec![DVec3::ZERO, DVec3::ONE];
        for k in 0..60 {
            let f = DVec3::new(0.1, 0.3, 0.5) + DVec3::splat(g * (3 * k) as f64);
            let axes = [DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::ONE][k % 3];
            let d = 0.25 * tol * axes;
            let centre = |a: DVec3| a + 0.5 * g * (DVec3::ONE - axes);
            v.extend([centre(f - d), centre(f + d)]);
            // Near a face, but the vertex across it is beyond tol.
            v.extend([
                centre(f + 0.6 * g * DVec3::Y) - d,
                centre(f + 0.6 * g * DVec3::Y) + 1.2 * tol * axes,
            ]);
        }
        let mesh = TriMesh {
            vertices: v.clone(),
            triangles: Vec::new(),
        };
        let pairs = mesh.close_pairs(tol);
        let mut brute = Vec::new();
        for i in 0..v.len() {
            for j in 0..i {
                if v[i].distance(v[j]) <= tol {
                    brute.push((i as u32, j as u32));
                }
            }
        }
        brute.sort_unstable();
        assert!(brute.len() >= 60, "{}", brute.len());
        assert_eq!(pairs, brute);
        let (w, merged) = mesh.welded_keep_degenerate(tol);
        assert_eq!(merged, v.len() - w.vertices.len());
        assert_eq!(
            w.vertices.len(),
            1 + weld_brute(&v, tol).into_iter().max().unwrap() as usize
        );
    }

    #[test]
    fn welding_matches_a_brute_force_greedy_weld() {
        // Clusters of near-coincident points, some straddling bucket faces, and exact repeats.
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut r = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let tol = 1e-3;
        let mut v = Vec::new();
        for _ in 0..400 {
            let c = DVec3::new(r(), r(), r());
            for _ in 0..(1 + (r() * 4.0) as usize) {
                let d = DVec3::new(r() - 0.5, r() - 0.5, r() - 0.5) * (2.0 * tol);
                v.push(c + d);
            }
            if r() < 0.3 {
                v.push(c);
            }
        }
        // Points on a lattice of the bucket size, so that many sit on bucket faces.
        for i in 0..200 {
            v.push(DVec3::new(i as f64 * 4e-3, 0.5, 0.5));
            v.push(DVec3::new(i as f64 * 4e-3 + 0.9 * tol, 0.5, 0.5));
        }
        let mesh = TriMesh {
            vertices: v.clone(),
            triangles: Vec::new(),
        };
        let (w, merged) = mesh.welded_keep_degenerate(tol);
        let brute = weld_brute(&v, tol);
        let kept = brute.iter().copied().max().map_or(0, |m| m as usize + 1);
        assert_eq!(merged, v.len() - kept);
        assert_eq!(w.vertices.len(), kept);
        // Same partition: the welded mesh of one triangle per vertex triple agrees index by index.
        let tri: Vec<[u32; 3]> = (0..v.len() as u32 / 3)
            .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
            .collect();
        let with_tris = TriMesh {
            vertices: v.clone(),
            triangles: tri.clone(),
        };
        let (wt, _) = with_tris.welded_keep_degenerate(tol);
        for (t, wt) in tri.iter().zip(&wt.triangles) {
            assert_eq!(t.map(|i| brute[i as usize]), *wt);
        }
    }
}

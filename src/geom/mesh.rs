//! Triangle meshes: f64 vertices, u32 triangles, and the validation report (closed, manifold, oriented, volume …).

use rustc_hash::FxHashMap as HashMap;

use glam::DVec3;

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
        Aabb::of_points(&self.vertices)
    }

    /// Signed volume (divergence theorem); positive for an outward-oriented closed mesh.
    pub fn signed_volume(&self) -> f64 {
        // Accumulate relative to the box centre to limit cancellation.
        let c = self.bounds().center();
        let c = if c.is_finite() { c } else { DVec3::ZERO };
        let mut acc = KahanSum::default();
        for t in 0..self.triangles.len() {
            let [a, b, cc] = self.corners(t);
            acc.add((a - c).dot((b - c).cross(cc - c)) / 6.0);
        }
        acc.value()
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum()
    }

    /// Merge vertices closer than `tol` (grid hashing); returns the welded mesh and the number merged.
    /// Triangles that become degenerate (two equal indices) are dropped.
    pub fn welded(&self, tol: f64) -> (TriMesh, usize) {
        let (mut m, merged) = self.welded_keep_degenerate(tol);
        m.triangles
            .retain(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
        (m, merged)
    }

    /// Merge vertices closer than `tol`, keeping every triangle (even those that collapse).
    pub fn welded_keep_degenerate(&self, tol: f64) -> (TriMesh, usize) {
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
            // Buckets of side 2·tol: the tol-ball about a point meets at most two per axis, its
            // own and the neighbour on the side it is nearer. Each bucket is a list threaded
            // through `next`; the earliest kept vertex within tol wins.
            let base = self.bounds().min;
            let inv = 0.5 / tol;
            let mut head: HashMap<[i64; 3], u32> =
                HashMap::with_capacity_and_hasher(self.vertices.len(), Default::default());
            let mut next: Vec<u32> = Vec::with_capacity(self.vertices.len());
            for (i, &p) in self.vertices.iter().enumerate() {
                let q = (p - base) * inv;
                let f = q.floor();
                let k = [f.x as i64, f.y as i64, f.z as i64];
                let side = (q - f).to_array().map(|t| if t < 0.5 { -1 } else { 1 });
                let mut found: Option<u32> = None;
                for corner in 0..8 {
                    let mut key = k;
                    for (a, s) in side.iter().enumerate() {
                        if corner >> a & 1 == 1 {
                            key[a] += s;
                        }
                    }
                    let mut j = head.get(&key).copied().unwrap_or(u32::MAX);
                    while j != u32::MAX {
                        if out[j as usize].distance(p) <= tol && found.is_none_or(|f| j < f) {
                            found = Some(j);
                        }
                        j = next[j as usize];
                    }
                }
                remap[i] = match found {
                    Some(j) => j,
                    None => {
                        let j = out.len() as u32;
                        out.push(p);
                        next.push(head.insert(k, j).unwrap_or(u32::MAX));
                        j
                    }
                };
            }
        }
        let merged = self.vertices.len() - out.len();
        let triangles = self
            .triangles
            .iter()
            .map(|t| t.map(|i| remap[i as usize]))
            .collect();
        (
            TriMesh {
                vertices: out,
                triangles,
            },
            merged,
        )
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

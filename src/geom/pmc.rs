//! Point membership for triangle meshes: exact ray parity for closed meshes, fast winding numbers otherwise.
//!
//! * **Ray parity** (closed, manifold, oriented meshes): a ray in a fixed, slightly irrational
//!   direction, traversed through the BVH, tested against triangles with the watertight test of
//!   Woop, Benthin and Wald (2013). Shared edges are evaluated from the same transformed vertices,
//!   so their edge functions are exact negatives of each other and a ray through an edge counts
//!   once; a ray that hits an edge or vertex exactly (an edge function of exactly zero) is cast
//!   again in another direction. Batches are accelerated by a coarse cell grid: cells that no
//!   triangle touches are classified once per connected region, so most points need no ray.
//! * **Generalized winding number** (open or self-intersecting meshes): Barill et al. 2018, with a
//!   second-order far-field expansion per BVH node (β = 2) and exact solid angles
//!   (Van Oosterom–Strackee) near the query; inside when w > 0.5.

use std::collections::VecDeque;

use glam::{DMat3, DVec3};

use crate::error::{Error, Result};
use crate::geom::bvh::TriangleBvh;
use crate::geom::mesh::{Aabb, TriMesh};
use crate::geom::solid::Solid;
use crate::geom::validate::MeshReport;

/// How a [`MeshSolid`] decides membership.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PmcMethod {
    /// Ray parity if the mesh is closed, manifold and consistently oriented, else winding number.
    #[default]
    Auto,
    /// Ray parity (exact for closed meshes).
    Parity,
    /// Generalized winding number, inside when w > 0.5.
    Winding,
}

impl std::str::FromStr for PmcMethod {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(PmcMethod::Auto),
            "parity" => Ok(PmcMethod::Parity),
            "winding" => Ok(PmcMethod::Winding),
            _ => Err(Error::Invalid(format!(
                "unknown point-membership method `{s}`; use auto, parity or winding"
            ))),
        }
    }
}

impl std::fmt::Display for PmcMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PmcMethod::Auto => "auto",
            PmcMethod::Parity => "parity",
            PmcMethod::Winding => "winding",
        })
    }
}

/// The main ray direction and its fallbacks: unit vectors in no axis plane.
const RAY_DIRS: [[f64; 3]; 4] = [
    [0.5773502691896258, 0.6180339887498949, 0.5338118741358502],
    [-0.3819660112501051, 0.8090169943749475, -0.4472135954999579],
    [0.7071067811865476, -0.2360679774997897, 0.6666666666666666],
    [-0.6180339887498949, -0.5773502691896258, 0.5338118741358502],
];

/// A ray prepared for the watertight test: axis permutation and shear (Woop et al. 2013).
#[derive(Clone, Copy)]
struct WatertightRay {
    o: DVec3,
    k: [usize; 3],
    s: [f64; 3],
}

/// Outcome of one ray–triangle test.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Hit {
    Miss,
    Hit,
    /// The ray meets an edge or vertex exactly, or lies in the triangle's plane: cast again.
    Degenerate,
    /// The origin lies on the triangle.
    OnSurface,
}

impl WatertightRay {
    fn new(o: DVec3, d: DVec3) -> Self {
        let a = d.abs();
        let kz = if a.x > a.y {
            if a.x > a.z { 0 } else { 2 }
        } else if a.y > a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Self {
            o,
            k: [kx, ky, kz],
            s: [d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]],
        }
    }

    /// Test against a triangle; hits with parameter in `(0, t_max]` count.
    #[inline]
    fn intersect(&self, tri: &[DVec3; 3], t_max: f64) -> Hit {
        let [kx, ky, kz] = self.k;
        let [sx, sy, sz] = self.s;
        let a = tri[0] - self.o;
        let b = tri[1] - self.o;
        let c = tri[2] - self.o;
        let ax = a[kx] - sx * a[kz];
        let ay = a[ky] - sy * a[kz];
        let bx = b[kx] - sx * b[kz];
        let by = b[ky] - sy * b[kz];
        let cx = c[kx] - sx * c[kz];
        let cy = c[ky] - sy * c[kz];
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return Hit::Miss;
        }
        let det = u + v + w;
        let az = sz * a[kz];
        let bz = sz * b[kz];
        let cz = sz * c[kz];
        let t = u * az + v * bz + w * cz;
        let (t, det_abs) = if det < 0.0 { (-t, -det) } else { (t, det) };
        if t < 0.0 || t > t_max * det_abs {
            return Hit::Miss;
        }
        if u == 0.0 || v == 0.0 || w == 0.0 || det == 0.0 {
            // On an edge or vertex of the projection: ambiguous for parity.
            if t == 0.0 {
                return Hit::OnSurface;
            }
            return Hit::Degenerate;
        }
        if t == 0.0 {
            return Hit::OnSurface;
        }
        Hit::Hit
    }
}

/// Exact solid angle of triangle `t` seen from `q` (Van Oosterom–Strackee), signed by orientation.
#[inline]
pub fn solid_angle(tri: &[DVec3; 3], q: DVec3) -> f64 {
    let a = tri[0] - q;
    let b = tri[1] - q;
    let c = tri[2] - q;
    let la = a.length();
    let lb = b.length();
    let lc = c.length();
    let det = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * det.atan2(den)
}

/// Far-field data of a BVH node for the fast winding number.
#[derive(Clone, Copy, Debug)]
struct Moments {
    /// Area-weighted centroid.
    p: DVec3,
    /// Sum of area-weighted normals (half the sum of edge cross products).
    n: DVec3,
    /// Sum of area * (centroid - p) ⊗ normal.
    c: DMat3,
    /// For each normal component i, the symmetric matrix ∫ n_i (x - p)(x - p)ᵀ dA.
    m: [DMat3; 3],
    /// Radius of a ball about `p` holding every triangle of the node.
    r: f64,
    /// Total triangle area.
    area: f64,
}

/// Ray parity, winding number and a coarse cell cache over one mesh.
#[derive(Clone, Debug)]
pub struct MeshSolid {
    bvh: TriangleBvh,
    method: PmcMethod,
    moments: Vec<Moments>,
    cache: Option<CellCache>,
    beta: f64,
}

impl MeshSolid {
    /// Weld, validate and index `mesh`; `method` [`PmcMethod::Auto`] picks parity for closed meshes.
    pub fn new(mesh: &TriMesh, method: PmcMethod) -> Result<Self> {
        let report = MeshReport::of(mesh);
        Self::with_report(mesh, &report, method)
    }

    /// As [`MeshSolid::new`], reusing a validation report already computed for `mesh`.
    pub fn with_report(mesh: &TriMesh, report: &MeshReport, method: PmcMethod) -> Result<Self> {
        mesh.check()?;
        if mesh.triangles.is_empty() {
            return Err(Error::Invalid(
                "the mesh has no triangles, so it bounds no solid".into(),
            ));
        }
        let method = match method {
            PmcMethod::Auto if report.parity_ok() => PmcMethod::Parity,
            PmcMethod::Auto => PmcMethod::Winding,
            m => m,
        };
        let (welded, _) = mesh.welded(report.weld_tolerance);
        let bvh = TriangleBvh::new(&welded);
        let mut s = Self {
            bvh,
            method,
            moments: Vec::new(),
            cache: None,
            beta: 2.0,
        };
        match method {
            PmcMethod::Parity => s.cache = Some(CellCache::build(&s)),
            _ => s.moments = s.compute_moments(),
        }
        Ok(s)
    }

    /// Far-field accuracy of the fast winding number: a node is expanded when the query is farther
    /// than `beta` times its radius (default 2, as in Barill et al. 2018; larger is slower and more accurate).
    pub fn with_beta(mut self, beta: f64) -> Self {
        self.beta = beta.max(1.0);
        self
    }

    /// The method in use (never `Auto`).
    pub fn method(&self) -> PmcMethod {
        self.method
    }

    /// The triangle hierarchy.
    pub fn bvh(&self) -> &TriangleBvh {
        &self.bvh
    }

    /// Bounding box of the mesh.
    pub fn bounds(&self) -> Aabb {
        self.bvh.bounds()
    }

    /// Parity of the number of surface crossings of a ray from `p` (inside when odd).
    /// Points on the surface count as inside.
    pub fn parity_contains(&self, p: DVec3) -> bool {
        if !self.bounds().contains(p) {
            return false;
        }
        for d in RAY_DIRS {
            match self.ray_parity(p, DVec3::from_array(d), f64::INFINITY) {
                Some(inside) => return inside,
                None => continue,
            }
        }
        // Every direction was degenerate (practically impossible): decide by winding number.
        self.winding_number_exact(p) > 0.5
    }

    /// Parity of crossings along `o + t d`, `0 < t <= t_max`; `None` when degenerate.
    fn ray_parity(&self, o: DVec3, d: DVec3, t_max: f64) -> Option<bool> {
        let ray = WatertightRay::new(o, d);
        let mut odd = false;
        let mut degenerate = false;
        let mut on_surface = false;
        self.bvh.ray_leaves(o, d, t_max, |slot| {
            match ray.intersect(&self.bvh.tris[slot], t_max) {
                Hit::Miss => {}
                Hit::Hit => odd = !odd,
                Hit::Degenerate => degenerate = true,
                Hit::OnSurface => on_surface = true,
            }
            !(degenerate || on_surface)
        });
        if on_surface {
            Some(true)
        } else if degenerate {
            None
        } else {
            Some(odd)
        }
    }

    /// Generalized winding number at `p` (fast, second-order far field).
    pub fn winding_number(&self, p: DVec3) -> f64 {
        if self.moments.is_empty() {
            return self.winding_number_exact(p);
        }
        let mut sum = 0.0;
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        let beta2 = self.beta * self.beta;
        while let Some(i) = stack.pop() {
            let node = &self.bvh.nodes[i as usize];
            let m = &self.moments[i as usize];
            let r = m.p - p;
            let d2 = r.length_squared();
            if d2 > beta2 * m.r * m.r {
                sum += far_field(m, r, d2);
            } else if node.is_leaf() {
                let s = node.first as usize;
                for t in &self.bvh.tris[s..s + node.count as usize] {
                    sum += solid_angle(t, p);
                }
            } else {
                stack.push(node.first);
                stack.push(node.first + 1);
            }
        }
        sum / (4.0 * std::f64::consts::PI)
    }

    /// Generalized winding number at `p`, summed exactly over every triangle (O(n), for tests).
    pub fn winding_number_exact(&self, p: DVec3) -> f64 {
        self.bvh.tris.iter().map(|t| solid_angle(t, p)).sum::<f64>() / (4.0 * std::f64::consts::PI)
    }

    fn compute_moments(&self) -> Vec<Moments> {
        let nodes = &self.bvh.nodes;
        let mut out = vec![
            Moments {
                p: DVec3::ZERO,
                n: DVec3::ZERO,
                c: DMat3::ZERO,
                m: [DMat3::ZERO; 3],
                r: 0.0,
                area: 0.0,
            };
            nodes.len()
        ];
        if nodes.is_empty() {
            return out;
        }
        let mut stack: Vec<(u32, bool)> = vec![(0, false)];
        while let Some((i, done)) = stack.pop() {
            let node = nodes[i as usize];
            let bounds = node.bounds;
            if node.is_leaf() {
                let s = node.first as usize;
                let tris = &self.bvh.tris[s..s + node.count as usize];
                let mut area = 0.0;
                let mut pc = DVec3::ZERO;
                let mut n = DVec3::ZERO;
                for t in tris {
                    let an = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]);
                    let a = an.length();
                    area += a;
                    pc += a * (t[0] + t[1] + t[2]) / 3.0;
                    n += an;
                }
                let p = if area > 0.0 {
                    pc / area
                } else {
                    bounds.center()
                };
                let mut c = DMat3::ZERO;
                let mut mm = [DMat3::ZERO; 3];
                let mut r: f64 = 0.0;
                for t in tris {
                    let an = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]);
                    let cen = (t[0] + t[1] + t[2]) / 3.0;
                    c += outer(cen - p, an);
                    // ∫_T d dᵀ dA = A/12 (Σ d_i d_iᵀ + s sᵀ), d_i = v_i - p, s = Σ d_i.
                    let d = [t[0] - p, t[1] - p, t[2] - p];
                    let s = d[0] + d[1] + d[2];
                    let second =
                        (outer(d[0], d[0]) + outer(d[1], d[1]) + outer(d[2], d[2]) + outer(s, s))
                            * (1.0 / 12.0);
                    for (k, mk) in mm.iter_mut().enumerate() {
                        *mk += second * an[k];
                    }
                    for v in t {
                        r = r.max(v.distance(p));
                    }
                }
                out[i as usize] = Moments {
                    p,
                    n,
                    c,
                    m: mm,
                    r,
                    area,
                };
            } else if done {
                let a = out[node.first as usize];
                let b = out[node.first as usize + 1];
                let area = a.area + b.area;
                let p = if area > 0.0 {
                    (a.area * a.p + b.area * b.p) / area
                } else {
                    bounds.center()
                };
                let c = a.c + outer(a.p - p, a.n) + b.c + outer(b.p - p, b.n);
                let mut mm = [DMat3::ZERO; 3];
                for child in [&a, &b] {
                    let e = child.p - p;
                    for (k, mk) in mm.iter_mut().enumerate() {
                        let u = child.c.col(k);
                        *mk += child.m[k] + outer(u, e) + outer(e, u) + outer(e, e) * child.n[k];
                    }
                }
                let r_children = (a.p.distance(p) + a.r).max(b.p.distance(p) + b.r);
                let r_box = corners(&bounds)
                    .iter()
                    .map(|v| v.distance(p))
                    .fold(0.0, f64::max);
                out[i as usize] = Moments {
                    p,
                    n: a.n + b.n,
                    c,
                    m: mm,
                    r: r_children.min(r_box),
                    area,
                };
            } else {
                stack.push((i, true));
                stack.push((node.first, false));
                stack.push((node.first + 1, false));
            }
        }
        out
    }
}

/// Second-order far-field solid angle of a node (r = p_node - q).
#[inline]
fn far_field(m: &Moments, r: DVec3, d2: f64) -> f64 {
    let d = d2.sqrt();
    let inv3 = 1.0 / (d2 * d);
    let inv5 = inv3 / d2;
    let first = r.dot(m.n) * inv3;
    let tr = m.c.x_axis.x + m.c.y_axis.y + m.c.z_axis.z;
    // r^T C r with C stored column-major: C = sum (c - p) n^T, so column j is n_j (c - p).
    let cr = m.c * r;
    let second = tr * inv3 - 3.0 * r.dot(cr) * inv5;
    first + second + third_order(m, r, d2, inv5)
}

/// Third-order far-field term: ½ Σ H_ijk M_ijk with H the Hessian of (x - q)/|x - q|³.
#[inline]
fn third_order(m: &Moments, r: DVec3, d2: f64, inv5: f64) -> f64 {
    let inv7 = inv5 / d2;
    let mut lin = 0.0; // Σ_i (M_i r)_i
    let mut tr = 0.0; // Σ_i r_i tr(M_i)
    let mut cub = 0.0; // Σ_i r_i rᵀ M_i r
    for k in 0..3 {
        let mr = m.m[k] * r;
        lin += mr[k];
        tr += r[k] * (m.m[k].x_axis.x + m.m[k].y_axis.y + m.m[k].z_axis.z);
        cub += r[k] * r.dot(mr);
    }
    0.5 * (-3.0 * inv5 * (2.0 * lin + tr) + 15.0 * inv7 * cub)
}

/// Outer product `a ⊗ b` (a bᵀ).
#[inline]
fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

fn corners(b: &Aabb) -> [DVec3; 8] {
    let mut out = [DVec3::ZERO; 8];
    for (i, o) in out.iter_mut().enumerate() {
        *o = DVec3::new(
            if i & 1 == 0 { b.min.x } else { b.max.x },
            if i & 2 == 0 { b.min.y } else { b.max.y },
            if i & 4 == 0 { b.min.z } else { b.max.z },
        );
    }
    out
}

impl Solid for MeshSolid {
    fn contains(&self, p: DVec3) -> bool {
        match self.method {
            PmcMethod::Winding => self.winding_number(p) > 0.5,
            _ => match &self.cache {
                Some(cache) => match cache.lookup(p) {
                    CellState::Outside => false,
                    CellState::Inside => true,
                    CellState::Surface => self.parity_contains(p),
                },
                None => self.parity_contains(p),
            },
        }
    }
}

/// State of a cell of the cache grid.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
#[repr(u8)]
enum CellState {
    Outside = 0,
    Inside = 1,
    /// Some triangle may touch the cell: cast a ray.
    Surface = 2,
}

/// A coarse grid over the mesh box: cells free of the surface carry their inside/outside state.
#[derive(Clone, Debug)]
struct CellCache {
    origin: DVec3,
    /// Inverse cell size per axis.
    inv: DVec3,
    dims: [usize; 3],
    state: Vec<CellState>,
}

impl CellCache {
    fn build(solid: &MeshSolid) -> CellCache {
        let b = solid.bounds();
        let size = b.size().max(DVec3::splat(1e-300));
        let pad = size * 1e-6 + DVec3::splat(1e-12 * size.max_element());
        let min = b.min - pad;
        let ext = size + 2.0 * pad;
        // About 8 cells per triangle, at most 128 along an axis.
        let target = (8 * solid.bvh.tris.len()).clamp(4096, 1 << 21) as f64;
        let h = (ext.x * ext.y * ext.z / target)
            .cbrt()
            .max(ext.max_element() / 128.0);
        let dims = [
            ((ext.x / h).ceil() as usize).clamp(1, 256),
            ((ext.y / h).ceil() as usize).clamp(1, 256),
            ((ext.z / h).ceil() as usize).clamp(1, 256),
        ];
        let hs = DVec3::new(
            ext.x / dims[0] as f64,
            ext.y / dims[1] as f64,
            ext.z / dims[2] as f64,
        );
        let n = dims[0] * dims[1] * dims[2];
        let idx = |i: usize, j: usize, k: usize| i + dims[0] * (j + dims[1] * k);
        let mut surface = vec![false; n];
        for tri in &solid.bvh.tris {
            let tb = Aabb::of_points(tri);
            let lo = ((tb.min - min) / hs).floor() - DVec3::ONE;
            let hi = ((tb.max - min) / hs).floor() + DVec3::ONE;
            let clamp = |v: f64, d: usize| (v.max(0.0) as usize).min(d - 1);
            let (i0, i1) = (clamp(lo.x, dims[0]), clamp(hi.x, dims[0]));
            let (j0, j1) = (clamp(lo.y, dims[1]), clamp(hi.y, dims[1]));
            let (k0, k1) = (clamp(lo.z, dims[2]), clamp(hi.z, dims[2]));
            let nrm = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
            for k in k0..=k1 {
                for j in j0..=j1 {
                    for i in i0..=i1 {
                        let cmin = min + DVec3::new(i as f64, j as f64, k as f64) * hs;
                        let cell = Aabb {
                            min: cmin,
                            max: cmin + hs,
                        };
                        if cell_touches_triangle(&cell, tri, nrm) {
                            surface[idx(i, j, k)] = true;
                        }
                    }
                }
            }
        }
        // Flood the surface-free cells; one ray per connected region decides its state.
        let mut state = vec![CellState::Surface; n];
        let mut seen = surface.clone();
        let mut queue = VecDeque::new();
        for start in 0..n {
            if seen[start] {
                continue;
            }
            let i = start % dims[0];
            let j = (start / dims[0]) % dims[1];
            let k = start / (dims[0] * dims[1]);
            let c = min + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * hs;
            let s = if solid.parity_contains(c) {
                CellState::Inside
            } else {
                CellState::Outside
            };
            seen[start] = true;
            queue.push_back(start);
            while let Some(cur) = queue.pop_front() {
                state[cur] = s;
                let i = cur % dims[0];
                let j = (cur / dims[0]) % dims[1];
                let k = cur / (dims[0] * dims[1]);
                let mut push = |nb: usize| {
                    if !seen[nb] {
                        seen[nb] = true;
                        queue.push_back(nb);
                    }
                };
                if i > 0 {
                    push(cur - 1);
                }
                if i + 1 < dims[0] {
                    push(cur + 1);
                }
                if j > 0 {
                    push(cur - dims[0]);
                }
                if j + 1 < dims[1] {
                    push(cur + dims[0]);
                }
                if k > 0 {
                    push(cur - dims[0] * dims[1]);
                }
                if k + 1 < dims[2] {
                    push(cur + dims[0] * dims[1]);
                }
            }
        }
        CellCache {
            origin: min,
            inv: hs.recip(),
            dims,
            state,
        }
    }

    #[inline]
    fn lookup(&self, p: DVec3) -> CellState {
        let q = (p - self.origin) * self.inv;
        if !(q.x >= 0.0 && q.y >= 0.0 && q.z >= 0.0) {
            return CellState::Outside;
        }
        let (i, j, k) = (q.x as usize, q.y as usize, q.z as usize);
        if i >= self.dims[0] || j >= self.dims[1] || k >= self.dims[2] {
            return CellState::Outside;
        }
        self.state[i + self.dims[0] * (j + self.dims[1] * k)]
    }
}

/// Conservative triangle–box overlap: bounding boxes overlap and the triangle's plane meets the box.
fn cell_touches_triangle(cell: &Aabb, tri: &[DVec3; 3], nrm: DVec3) -> bool {
    let eps = cell.size() * 1e-9;
    let grown = Aabb {
        min: cell.min - eps,
        max: cell.max + eps,
    };
    if !Aabb::of_points(tri).overlaps(&grown) {
        return false;
    }
    let e = 0.5 * cell.size() + eps;
    let dist = nrm.dot(cell.center() - tri[0]);
    let rad = e.x * nrm.x.abs() + e.y * nrm.y.abs() + e.z * nrm.z.abs();
    dist.abs() <= rad * (1.0 + 1e-9)
}

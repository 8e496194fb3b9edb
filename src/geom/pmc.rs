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
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geom::bvh::TriangleBvh;
use crate::geom::grid::{GridSpec, Occupancy};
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
    [0.7236067977499789, -0.2360679774997897, 0.6490711984999862],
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
    /// A proper crossing.
    Cross,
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
        self.intersect_t(tri, t_max).0
    }

    /// As [`WatertightRay::intersect`], also returning the ray parameter of a crossing.
    #[inline]
    fn intersect_t(&self, tri: &[DVec3; 3], t_max: f64) -> (Hit, f64) {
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
            return (Hit::Miss, 0.0);
        }
        let det = u + v + w;
        let az = sz * a[kz];
        let bz = sz * b[kz];
        let cz = sz * c[kz];
        let t = u * az + v * bz + w * cz;
        let (t, det_abs) = if det < 0.0 { (-t, -det) } else { (t, det) };
        if t < 0.0 || t > t_max * det_abs {
            return (Hit::Miss, 0.0);
        }
        if u == 0.0 || v == 0.0 || w == 0.0 || det == 0.0 {
            // On an edge or vertex of the projection: ambiguous for parity.
            if t == 0.0 {
                return (Hit::OnSurface, 0.0);
            }
            return (Hit::Degenerate, 0.0);
        }
        if t == 0.0 {
            return (Hit::OnSurface, 0.0);
        }
        (Hit::Cross, t / det_abs)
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
    /// Per node, for traversal: expansion centre, (β r)² and children/triangles (compact, hot).
    wnodes: Vec<WindingNode>,
    /// Per node: far-field coefficients in f32 (cold, read only when a node is expanded).
    expansions: Vec<Expansion>,
    cache: Option<CellCache>,
    beta: f64,
}

impl MeshSolid {
    /// Weld, validate and index `mesh`; `method` [`PmcMethod::Auto`] picks parity for closed meshes.
    pub fn new(mesh: &TriMesh, method: PmcMethod) -> Result<Self> {
        mesh.check()?;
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
            wnodes: Vec::new(),
            expansions: Vec::new(),
            cache: None,
            beta: 2.0,
        };
        match method {
            PmcMethod::Parity => s.cache = Some(CellCache::build(&s)),
            _ => {
                s.moments = s.compute_moments();
                s.update_reach();
            }
        }
        Ok(s)
    }

    /// Far-field accuracy of the fast winding number: a node is expanded when the query is farther
    /// than `beta` times its radius (default 2, as in Barill et al. 2018; larger is slower and more accurate).
    pub fn with_beta(mut self, beta: f64) -> Self {
        self.beta = beta.max(1.0);
        self.update_reach();
        self
    }

    fn update_reach(&mut self) {
        let b2 = self.beta * self.beta;
        self.wnodes = self
            .moments
            .iter()
            .zip(&self.bvh.nodes)
            .map(|(m, n)| WindingNode {
                p: m.p,
                reach2: b2 * m.r * m.r,
                reach: self.beta * m.r,
                first: n.first,
                count: n.count,
            })
            .collect();
        self.expansions = self.moments.iter().map(Expansion::from).collect();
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

    /// Whether the closed segment `a`–`b` meets the surface (touching counts, conservatively).
    pub fn segment_meets_surface(&self, a: DVec3, b: DVec3) -> bool {
        let d = b - a;
        if d == DVec3::ZERO {
            return false;
        }
        let ray = WatertightRay::new(a, d);
        let mut hit = false;
        self.bvh.ray_leaves(a, d, 1.0, |slot| {
            hit = ray.intersect(&self.bvh.tris[slot], 1.0) != Hit::Miss;
            !hit
        });
        hit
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
                Hit::Cross => odd = !odd,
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

    /// Occupancy of cell centres by casting one ray per grid row along +x (parity mode): every
    /// crossing of the row is found once and the centres between crossings are filled. A row whose
    /// ray meets an edge or vertex exactly falls back to per-centre queries.
    fn voxelize_rows(&self, spec: GridSpec) -> Occupancy {
        let [nx, ny, _] = spec.dims;
        let b = self.bounds();
        let x0 = b.min.x.min(spec.origin.x) - spec.spacing;
        let mut cells = vec![false; spec.len()];
        cells
            .par_chunks_mut(nx)
            .enumerate()
            .for_each(|(row, out)| {
                let (j, k) = (row % ny, row / ny);
                let c = spec.center(0, j, k);
                if c.y < b.min.y || c.y > b.max.y || c.z < b.min.z || c.z > b.max.z {
                    return;
                }
                let o = DVec3::new(x0, c.y, c.z);
                let ray = WatertightRay::new(o, DVec3::X);
                let mut ts: Vec<f64> = Vec::new();
                let mut clean = true;
                self.bvh.ray_leaves(o, DVec3::X, f64::INFINITY, |slot| {
                    match ray.intersect_t(&self.bvh.tris[slot], f64::INFINITY) {
                        (Hit::Miss, _) => {}
                        (Hit::Cross, t) => ts.push(x0 + t),
                        _ => clean = false,
                    }
                    clean
                });
                if !clean {
                    for (i, v) in out.iter_mut().enumerate() {
                        *v = self.contains(spec.center(i, j, k));
                    }
                    return;
                }
                ts.sort_unstable_by(f64::total_cmp);
                let mut next = 0;
                for (i, v) in out.iter_mut().enumerate() {
                    let x = spec.center(i, j, k).x;
                    while next < ts.len() && ts[next] < x {
                        next += 1;
                    }
                    *v = next % 2 == 1;
                }
            });
        Occupancy { spec, cells }
    }

    /// Generalized winding number at `p` (fast, second-order far field).
    pub fn winding_number(&self, p: DVec3) -> f64 {
        if self.moments.is_empty() {
            return self.winding_number_exact(p);
        }
        let mut sum = 0.0;
        let mut stack = [0u32; 96];
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let i = stack[sp] as usize;
            let node = &self.wnodes[i];
            let r = node.p - p;
            let d2 = r.length_squared();
            if d2 > node.reach2 {
                let e = &self.expansions[i];
                sum += if d2 > 4.0 * node.reach2 {
                    e.low(r, d2)
                } else {
                    e.full(r, d2)
                };
            } else if node.count > 0 {
                let s = node.first as usize;
                for t in &self.bvh.tris[s..s + node.count as usize] {
                    sum += solid_angle(t, p);
                }
            } else if sp + 2 <= stack.len() {
                stack[sp] = node.first;
                stack[sp + 1] = node.first + 1;
                sp += 2;
            } else {
                // Deeper than the fixed stack: finish this subtree exactly.
                sum += self.subtree_exact(node.first, p) + self.subtree_exact(node.first + 1, p);
            }
        }
        sum / (4.0 * std::f64::consts::PI)
    }

    /// Winding numbers of a few nearby points at once: the tree is walked once for the group, and a
    /// node is expanded for all of them when it is far from the group's bounding sphere.
    fn winding_numbers_group(&self, pts: &[DVec3], out: &mut [f64]) {
        let n = pts.len();
        let g = pts.iter().copied().sum::<DVec3>() / n as f64;
        let rho = pts.iter().map(|p| p.distance(g)).fold(0.0, f64::max);
        out.iter_mut().for_each(|w| *w = 0.0);
        let mut stack = [0u32; 96];
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let i = stack[sp] as usize;
            let node = &self.wnodes[i];
            let dg = node.p.distance(g);
            if dg > node.reach + rho {
                let e = &self.expansions[i];
                for (w, &p) in out.iter_mut().zip(pts) {
                    let r = node.p - p;
                    let d2 = r.length_squared();
                    *w += if d2 > 4.0 * node.reach2 {
                        e.low(r, d2)
                    } else {
                        e.full(r, d2)
                    };
                }
            } else if node.count > 0 {
                let s = node.first as usize;
                let tris = &self.bvh.tris[s..s + node.count as usize];
                let e = &self.expansions[i];
                for (w, &p) in out.iter_mut().zip(pts) {
                    let r = node.p - p;
                    let d2 = r.length_squared();
                    if d2 > node.reach2 {
                        *w += e.full(r, d2);
                    } else {
                        *w += tris.iter().map(|t| solid_angle(t, p)).sum::<f64>();
                    }
                }
            } else if sp + 2 <= stack.len() {
                stack[sp] = node.first;
                stack[sp + 1] = node.first + 1;
                sp += 2;
            } else {
                for (w, &p) in out.iter_mut().zip(pts) {
                    *w += self.subtree_exact(node.first, p) + self.subtree_exact(node.first + 1, p);
                }
            }
        }
        out.iter_mut()
            .for_each(|w| *w /= 4.0 * std::f64::consts::PI);
    }

    /// Winding numbers of many points (Morton-ordered groups, in parallel).
    pub fn winding_numbers(&self, points: &[DVec3]) -> Vec<f64> {
        if self.moments.is_empty() {
            return points
                .par_iter()
                .map(|&p| self.winding_number_exact(p))
                .collect();
        }
        const GROUP: usize = 8;
        let order = morton_order(points, &self.bounds());
        let sorted: Vec<DVec3> = order.iter().map(|&i| points[i as usize]).collect();
        let mut w_sorted = vec![0.0; points.len()];
        w_sorted
            .par_chunks_mut(GROUP)
            .zip(sorted.par_chunks(GROUP))
            .with_min_len(32)
            .for_each(|(w, p)| self.winding_numbers_group(p, w));
        let mut out = vec![0.0; points.len()];
        for (&i, &w) in order.iter().zip(&w_sorted) {
            out[i as usize] = w;
        }
        out
    }

    fn subtree_exact(&self, root: u32, p: DVec3) -> f64 {
        let mut sum = 0.0;
        let mut stack = vec![root];
        while let Some(i) = stack.pop() {
            let node = &self.bvh.nodes[i as usize];
            if node.is_leaf() {
                let s = node.first as usize;
                for t in &self.bvh.tris[s..s + node.count as usize] {
                    sum += solid_angle(t, p);
                }
            } else {
                stack.push(node.first);
                stack.push(node.first + 1);
            }
        }
        sum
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

/// Traversal data of a node for the fast winding number.
#[derive(Clone, Copy, Debug)]
struct WindingNode {
    /// Expansion centre.
    p: DVec3,
    /// (β r)²: beyond this squared distance the node is expanded instead of opened.
    reach2: f64,
    /// β r.
    reach: f64,
    /// As [`crate::geom::bvh::Node`].
    first: u32,
    /// As [`crate::geom::bvh::Node`].
    count: u32,
}

/// Far-field coefficients of a node, f32 (their error is far below the truncation error).
#[derive(Clone, Copy, Debug)]
struct Expansion {
    /// Σ area-weighted normals.
    n: [f32; 3],
    /// Σ a (c - p) ⊗ n, row-major.
    c: [f32; 9],
    /// For each normal component i, the symmetric matrix ∫ n_i d dᵀ (xx, yy, zz, xy, xz, yz).
    m: [[f32; 6]; 3],
}

impl From<&Moments> for Expansion {
    fn from(m: &Moments) -> Self {
        let c = m.c.transpose().to_cols_array(); // rows of C
        let sym = |a: &DMat3| {
            [
                a.x_axis.x, a.y_axis.y, a.z_axis.z, a.y_axis.x, a.z_axis.x, a.z_axis.y,
            ]
            .map(|v| v as f32)
        };
        Expansion {
            n: m.n.to_array().map(|v| v as f32),
            c: c.map(|v| v as f32),
            m: [sym(&m.m[0]), sym(&m.m[1]), sym(&m.m[2])],
        }
    }
}

impl Expansion {
    #[inline]
    fn n(&self) -> DVec3 {
        DVec3::new(self.n[0] as f64, self.n[1] as f64, self.n[2] as f64)
    }

    /// r · (C r) and tr C.
    #[inline]
    fn c_terms(&self, r: DVec3) -> (f64, f64) {
        let c = self.c.map(|v| v as f64);
        let cr = DVec3::new(
            c[0] * r.x + c[1] * r.y + c[2] * r.z,
            c[3] * r.x + c[4] * r.y + c[5] * r.z,
            c[6] * r.x + c[7] * r.y + c[8] * r.z,
        );
        (r.dot(cr), c[0] + c[4] + c[8])
    }

    /// Solid angle to second order (dipole and first moment): for distant nodes.
    #[inline]
    fn low(&self, r: DVec3, d2: f64) -> f64 {
        let inv3 = 1.0 / (d2 * d2.sqrt());
        let (rcr, tr) = self.c_terms(r);
        (r.dot(self.n()) + tr) * inv3 - 3.0 * rcr * inv3 / d2
    }

    /// Solid angle to third order (Barill et al. 2018, eq. 17–19).
    #[inline]
    fn full(&self, r: DVec3, d2: f64) -> f64 {
        let inv3 = 1.0 / (d2 * d2.sqrt());
        let inv5 = inv3 / d2;
        let inv7 = inv5 / d2;
        let (rcr, tr) = self.c_terms(r);
        let first = r.dot(self.n()) * inv3;
        let second = tr * inv3 - 3.0 * rcr * inv5;
        // ½ Σ H_ijk M_ijk, H the Hessian of (x - q)/|x - q|³.
        let (mut lin, mut trm, mut cub) = (0.0, 0.0, 0.0);
        for (k, m) in self.m.iter().enumerate() {
            let [xx, yy, zz, xy, xz, yz] = m.map(|v| v as f64);
            let mr = DVec3::new(
                xx * r.x + xy * r.y + xz * r.z,
                xy * r.x + yy * r.y + yz * r.z,
                xz * r.x + yz * r.y + zz * r.z,
            );
            lin += mr[k];
            trm += r[k] * (xx + yy + zz);
            cub += r[k] * r.dot(mr);
        }
        let third = 0.5 * (-3.0 * inv5 * (2.0 * lin + trm) + 15.0 * inv7 * cub);
        first + second + third
    }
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
    fn voxelize(&self, spec: GridSpec) -> Occupancy {
        match self.method {
            PmcMethod::Parity => self.voxelize_rows(spec),
            _ => crate::geom::grid::voxelize_by_slabs(self, spec),
        }
    }

    /// Classify in Morton (Z-curve) order, so that neighbouring queries share BVH nodes in cache.
    fn classify(&self, points: &[DVec3]) -> Vec<bool> {
        if points.len() < 4096 {
            return points.par_iter().map(|&p| self.contains(p)).collect();
        }
        if self.method == PmcMethod::Winding && std::env::var_os("NOGROUP").is_none() {
            return self
                .winding_numbers(points)
                .into_iter()
                .map(|w| w > 0.5)
                .collect();
        }
        let order = morton_order(points, &self.bounds());
        let sorted: Vec<bool> = order
            .par_iter()
            .with_min_len(256)
            .map(|&i| self.contains(points[i as usize]))
            .collect();
        let mut out = vec![false; points.len()];
        for (&i, &v) in order.iter().zip(&sorted) {
            out[i as usize] = v;
        }
        out
    }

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

/// Indices of `points` sorted along a Z-order curve over `bounds` (points outside are clamped).
fn morton_order(points: &[DVec3], bounds: &Aabb) -> Vec<u32> {
    let top = (1u64 << 21) as f64 - 1.0;
    let scale = DVec3::splat(top) / bounds.size().max(DVec3::splat(1e-300));
    let spread = |v: u64| -> u64 {
        let mut x = v & 0x1f_ffff;
        x = (x | x << 32) & 0x1f_0000_0000_ffff;
        x = (x | x << 16) & 0x1f_0000_ff00_00ff;
        x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
        x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
        x = (x | x << 2) & 0x1249_2492_4924_9249;
        x
    };
    let mut keyed: Vec<(u64, u32)> = points
        .par_iter()
        .enumerate()
        .map(|(i, &p)| {
            let q = ((p - bounds.min) * scale).clamp(DVec3::ZERO, DVec3::splat(top));
            let code = spread(q.x as u64) | spread(q.y as u64) << 1 | spread(q.z as u64) << 2;
            (code, i as u32)
        })
        .collect();
    keyed.par_sort_unstable_by_key(|k| k.0);
    keyed.into_iter().map(|k| k.1).collect()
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The surface of the cube [0, n]^3 split into unit squares (vertices on the integer lattice).
    fn lattice_cube(n: u32) -> TriMesh {
        let mut m = TriMesh::default();
        let mut idx = std::collections::HashMap::new();
        let mut v = |m: &mut TriMesh, p: [u32; 3]| -> u32 {
            *idx.entry(p).or_insert_with(|| {
                m.vertices.push(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                m.vertices.len() as u32 - 1
            })
        };
        for axis in 0..3 {
            for side in [0, n] {
                for a in 0..n {
                    for b in 0..n {
                        let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
                        let corner = |da: u32, db: u32| {
                            let mut p = [0; 3];
                            p[axis] = side;
                            p[u] = a + da;
                            p[w] = b + db;
                            p
                        };
                        let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                        let q: Vec<u32> = q.iter().map(|&p| v(&mut m, p)).collect();
                        // (u, w, axis) is right-handed: CCW in (u, w) faces +axis.
                        if side == n {
                            m.triangles.push([q[0], q[1], q[2]]);
                            m.triangles.push([q[0], q[2], q[3]]);
                        } else {
                            m.triangles.push([q[0], q[2], q[1]]);
                            m.triangles.push([q[0], q[3], q[2]]);
                        }
                    }
                }
            }
        }
        m
    }

    #[test]
    fn rays_through_edges_and_vertices_never_miscount() {
        let n = 4;
        let mesh = lattice_cube(n);
        let report = MeshReport::of(&mesh);
        assert!(report.is_watertight(), "{}", report.summary());
        assert!((report.signed_volume - (n * n * n) as f64).abs() < 1e-12);
        let solid = MeshSolid::new(&mesh, PmcMethod::Parity).unwrap();
        // Axis-aligned rays along lattice lines hit edges and vertices exactly: they must be
        // detected as degenerate, never counted twice.
        let ray = WatertightRay::new(DVec3::new(-1.0, 1.0, 1.0), DVec3::X);
        let hits: Vec<Hit> = solid.bvh.tris.iter().map(|t| ray.intersect(t, f64::INFINITY)).collect();
        assert!(hits.contains(&Hit::Degenerate));
        // Cell centres on a half-integer lattice: rows along +x run exactly through mesh vertices
        // at y, z integer; all must match the analytic answer.
        let spec = GridSpec::new(DVec3::splat(-1.25), 0.5, [14, 14, 14]).unwrap();
        let occ = solid.voxelize(spec);
        for idx in 0..spec.len() {
            let c = spec.center_of(idx);
            let inside = c.cmpgt(DVec3::ZERO).all() && c.cmplt(DVec3::splat(n as f64)).all();
            let on = c.to_array().iter().any(|&x| x == 0.0 || x == n as f64)
                && c.cmpge(DVec3::ZERO).all()
                && c.cmple(DVec3::splat(n as f64)).all();
            if !on {
                assert_eq!(occ.cells[idx], inside, "row voxelization wrong at {c}");
                assert_eq!(solid.parity_contains(c), inside, "parity wrong at {c}");
            }
        }
    }
}

//! Generalized winding numbers: Barill et al. 2018 far-field expansions over the BVH, exact solid angles near.

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::curve::BoundaryCurve;
use super::{Index, MeshSolid};
use crate::geom::bvh::TriangleBvh;
use crate::geom::mesh::{Aabb, TriMesh};
use crate::geom::morton::{morton_keys, morton_order};

/// Cells of at most this many queries are evaluated point by point.
const CELL_MIN_POINTS: usize = 1;
/// Cells the surface passes through are split until they hold at most this many queries; then
/// each query is decided from the centre's winding number and the surface crossings between.
/// (A short segment test per query is cheaper than the centre's winding number of every
/// smaller cell: 512 rather than 32 took the open rocker arm's query from 0.33 s to 0.14 s and
/// the open bunny's from 0.98 s to 0.78 s, with the same labels.)
const CROSSING_MAX_POINTS: usize = 512;
/// Cells holding more queries than this are split across rayon tasks.
const CELL_PAR_POINTS: usize = 1 << 14;
/// β of Barill et al. 2018: a node is expanded beyond β times its radius.
pub(super) const DEFAULT_BETA: f64 = 2.0;
/// Allowance in w for the far-field truncation error at a cell centre (the measured worst is 4e-3 at β = 2).
const FAR_FIELD_SLACK: f64 = 0.01;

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

/// The winding-number index of a mesh: far-field data per BVH node and the boundary curve.
#[derive(Clone, Debug)]
pub(super) struct WindingIndex {
    moments: Vec<Moments>,
    /// Per node, for traversal: expansion centre, (β r)² and children/triangles (compact, hot).
    wnodes: Vec<WindingNode>,
    /// The mesh's boundary curve, which bounds how fast the winding number varies off the surface.
    boundary: BoundaryCurve,
    /// Per node: far-field coefficients in f32 (cold, read only when a node is expanded).
    expansions: Vec<Expansion>,
    beta: f64,
}

impl WindingIndex {
    /// Index the triangles of `bvh`, built over `welded`, at β = 2.
    pub(super) fn build(bvh: &TriangleBvh, welded: &TriMesh) -> Self {
        let mut w = WindingIndex {
            boundary: BoundaryCurve::of(welded),
            moments: compute_moments(bvh),
            wnodes: Vec::new(),
            expansions: Vec::new(),
            beta: DEFAULT_BETA,
        };
        w.update_reach(bvh);
        w
    }

    /// Index the triangles of `bvh` at `beta`, with `boundary` the boundary curve of their mesh
    /// (its orientation is irrelevant: only the weighted lengths and |field| are used).
    pub(super) fn with_curve(bvh: &TriangleBvh, boundary: BoundaryCurve, beta: f64) -> Self {
        let mut w = WindingIndex {
            boundary,
            moments: compute_moments(bvh),
            wnodes: Vec::new(),
            expansions: Vec::new(),
            beta,
        };
        w.update_reach(bvh);
        w
    }

    /// Change the far-field accuracy β (see [`MeshSolid::with_beta`]).
    pub(super) fn set_beta(&mut self, bvh: &TriangleBvh, beta: f64) {
        self.beta = beta.max(1.0);
        self.update_reach(bvh);
    }

    /// The fast winding number at `p` of the triangles of `bvh` (the hierarchy this index was
    /// built over): far-field expansions beyond β r, exact solid angles nearer.
    pub(super) fn winding_number(&self, bvh: &TriangleBvh, p: DVec3) -> f64 {
        if self.moments.is_empty() {
            return winding_number_exact(bvh, p);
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
                for t in &bvh.tris[s..s + node.count as usize] {
                    sum += solid_angle(t, p);
                }
            } else if sp + 2 <= stack.len() {
                stack[sp] = node.first;
                stack[sp + 1] = node.first + 1;
                sp += 2;
            } else {
                // Deeper than the fixed stack: finish this subtree exactly.
                sum += subtree_exact(bvh, node.first, p) + subtree_exact(bvh, node.first + 1, p);
            }
        }
        sum / (4.0 * std::f64::consts::PI)
    }

    fn update_reach(&mut self, bvh: &TriangleBvh) {
        let b2 = self.beta * self.beta;
        self.wnodes = self
            .moments
            .iter()
            .zip(&bvh.nodes)
            .map(|(m, n)| WindingNode {
                p: m.p,
                reach2: b2 * m.r * m.r,
                first: n.first,
                count: n.count,
            })
            .collect();
        self.expansions = self.moments.iter().map(Expansion::from).collect();
    }
}

impl MeshSolid {
    /// Far-field accuracy of the fast winding number: a node is expanded when the query is farther
    /// than `beta` times its radius (default 2, as in Barill et al. 2018; larger is slower and more accurate).
    pub fn with_beta(mut self, beta: f64) -> Self {
        match &mut self.index {
            Index::Winding(w) => w.set_beta(&self.bvh, beta),
            Index::Capped(c) => c.set_beta(&self.bvh, beta),
            Index::Parity(_) => {}
        }
        self
    }

    /// The winding-number index, if this solid has one with far-field data.
    fn winding_index(&self) -> Option<&WindingIndex> {
        match &self.index {
            Index::Winding(w) if !w.moments.is_empty() => Some(w),
            Index::Capped(c) => Some(c.plain(&self.bvh)),
            _ => None,
        }
    }

    /// Generalized winding number at `p` (fast, second-order far field).
    pub fn winding_number(&self, p: DVec3) -> f64 {
        match self.winding_index() {
            Some(ix) => ix.winding_number(&self.bvh, p),
            None => self.winding_number_exact(p),
        }
    }

    /// Winding numbers of many points (Morton order, in parallel).
    pub fn winding_numbers(&self, points: &[DVec3]) -> Vec<f64> {
        let order = morton_order(points, &self.bounds());
        let sorted: Vec<f64> = order
            .par_iter()
            .with_min_len(256)
            .map(|&i| self.winding_number(points[i as usize]))
            .collect();
        let mut out = vec![0.0; points.len()];
        for (&i, &w) in order.iter().zip(&sorted) {
            out[i as usize] = w;
        }
        out
    }

    /// Inside (w > 0.5) or outside for many points at once.
    ///
    /// The queries are sorted along a Z-order curve and split as an octree. A cell of queries is
    /// decided as a whole when the winding number at its centre, plus a bound on how much w can
    /// vary over the cell, stays clear of 0.5: every point then gets the same answer as it would
    /// alone (up to the far-field error, which the bound allows for). Other cells are split; once
    /// small, a cell the surface passes through is decided point by point from its centre and
    /// the surface crossings in between (see `decide_ball`). What is left — points where w is
    /// near 0.5 or the boundary curve is near — is evaluated one point at a time.
    pub fn classify_winding(&self, points: &[DVec3]) -> Vec<bool> {
        let bounds = Aabb::of_points(points.iter().filter(|p| p.is_finite()));
        let mut keys = morton_keys(points, &bounds);
        // A point with a NaN or infinite coordinate is in no solid.
        keys.retain(|k| points[k.1 as usize].is_finite());
        let mut sorted = vec![false; keys.len()];
        self.decide_cell(points, &keys, &mut sorted);
        let mut out = vec![false; points.len()];
        for (k, &v) in keys.iter().zip(&sorted) {
            out[k.1 as usize] = v;
        }
        out
    }

    /// Decide the queries `keys` (a run of Morton-sorted keys) into `out`.
    fn decide_cell(&self, points: &[DVec3], keys: &[(u64, u32)], out: &mut [bool]) {
        let (Some(first), Some(last)) = (keys.first(), keys.last()) else {
            return;
        };
        if keys.len() > CELL_MIN_POINTS {
            let c = Aabb::of_points(keys.iter().map(|k| &points[k.1 as usize])).center();
            let rho = keys
                .iter()
                .map(|k| points[k.1 as usize].distance_squared(c))
                .fold(0.0, f64::max)
                .sqrt();
            if self.decide_ball(points, keys, out, c, rho) {
                return;
            }
        }
        if keys.len() <= CELL_MIN_POINTS || first.0 == last.0 {
            for (o, k) in out.iter_mut().zip(keys) {
                *o = self.winding_number(points[k.1 as usize]) > 0.5;
            }
            return;
        }
        // Split at the highest Morton digit in which the run differs.
        let shift = 3 * ((63 - (first.0 ^ last.0).leading_zeros()) / 3);
        let mut parts = Vec::with_capacity(8);
        let (mut keys, mut out) = (keys, out);
        for digit in 0..8u64 {
            let m = keys.partition_point(|k| (k.0 >> shift) & 7 <= digit);
            let (ka, kb) = keys.split_at(m);
            let (oa, ob) = out.split_at_mut(m);
            if !ka.is_empty() {
                parts.push((ka, oa));
            }
            (keys, out) = (kb, ob);
        }
        if parts.iter().map(|p| p.0.len()).sum::<usize>() > CELL_PAR_POINTS {
            parts
                .into_par_iter()
                .for_each(|(k, o)| self.decide_cell(points, k, o));
        } else {
            for (k, o) in parts {
                self.decide_cell(points, k, o);
            }
        }
    }

    /// Decide the queries `keys`, all within `rho` of `c`, from the winding number at `c`; false
    /// (and `out` untouched) when that cannot be done.
    ///
    /// Off the surface, w changes by at most the boundary curve's Biot–Savart bound along a path
    /// of length ρ (zero for a closed mesh), and by exactly ±1 where the path crosses a triangle.
    /// A ball free of the surface is decided as a whole if w at `c` clears 0.5 by that bound (and
    /// the far-field slack). A small ball that the surface passes through is decided point by
    /// point: w(x) = w(c) + the signed crossings of the segment from `c` to x, within the bound;
    /// the rare point whose segment meets an edge exactly, or whose w lands near 0.5, is
    /// evaluated alone.
    fn decide_ball(
        &self,
        points: &[DVec3],
        keys: &[(u64, u32)],
        out: &mut [bool],
        c: DVec3,
        rho: f64,
    ) -> bool {
        use std::f64::consts::PI;
        let Some(ix) = self.winding_index() else {
            return false;
        };
        let limit = 0.5 - FAR_FIELD_SLACK;
        let var = ix.boundary.variation(c, rho, 4.0 * PI * limit) / (4.0 * PI) + FAR_FIELD_SLACK;
        if var >= 0.5 {
            return false;
        }
        let free = !self.bvh.any_within(c, rho * (1.0 + 1e-9));
        // Crossings are counted from `c`: it must be clearly off the surface, so that the side the
        // solid angles put it on is the side the crossing test sees (a cell of lattice points
        // straddling a planar face has its centre exactly on the face).
        if !free && (keys.len() > CROSSING_MAX_POINTS || self.bvh.any_within(c, 1e-9 * rho)) {
            return false;
        }
        let w = self.winding_number(c);
        if free {
            if (w - 0.5).abs() <= var {
                return false;
            }
            out.fill(w > 0.5);
            return true;
        }
        for (o, k) in out.iter_mut().zip(keys) {
            let x = points[k.1 as usize];
            *o = match self.signed_crossings(c, x) {
                Some(jump) if (w + jump as f64 - 0.5).abs() > var => w + jump as f64 > 0.5,
                _ => self.winding_number(x) > 0.5,
            };
        }
        true
    }

    /// Generalized winding number at `p`, summed exactly over every triangle (O(n), for tests).
    pub fn winding_number_exact(&self, p: DVec3) -> f64 {
        winding_number_exact(&self.bvh, p)
    }
}

/// Σ of the exact solid angles of the triangles below node `root` of `bvh`, seen from `p`.
fn subtree_exact(bvh: &TriangleBvh, root: u32, p: DVec3) -> f64 {
    let mut sum = 0.0;
    let mut stack = vec![root];
    while let Some(i) = stack.pop() {
        let node = &bvh.nodes[i as usize];
        if node.is_leaf() {
            let s = node.first as usize;
            for t in &bvh.tris[s..s + node.count as usize] {
                sum += solid_angle(t, p);
            }
        } else {
            stack.push(node.first);
            stack.push(node.first + 1);
        }
    }
    sum
}

/// Generalized winding number at `p`, summed exactly over every triangle of `bvh`.
pub(super) fn winding_number_exact(bvh: &TriangleBvh, p: DVec3) -> f64 {
    bvh.tris.iter().map(|t| solid_angle(t, p)).sum::<f64>() / (4.0 * std::f64::consts::PI)
}

/// Far-field data of every node of `bvh`, bottom up.
fn compute_moments(bvh: &TriangleBvh) -> Vec<Moments> {
    let nodes = &bvh.nodes;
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
            let tris = &bvh.tris[s..s + node.count as usize];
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

/// Traversal data of a node for the fast winding number.
#[derive(Clone, Copy, Debug)]
struct WindingNode {
    /// Expansion centre.
    p: DVec3,
    /// (β r)²: beyond this squared distance the node is expanded instead of opened.
    reach2: f64,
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

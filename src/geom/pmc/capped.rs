//! Winding numbers of open meshes through caps: w_M = w_S − w_C, with S = M ∪ C closed.
//!
//! The boundary of a triangle mesh M is a 1-cycle (the edges whose triangles do not cancel, with
//! their net multiplicity; see `curve`). A cone over each connected component of it, from the
//! component's centroid o (a triangle (o, y, x) for every boundary edge x → y, repeated per unit
//! of multiplicity; a component that is a single triangle's loop is capped by that triangle),
//! is a 2-chain C with ∂C = −∂M. So S = M + C has no boundary, and by additivity of the solid
//! angle, for every point off M and C
//!
//! ```text
//! w_M(p) = w_S(p) − w_C(p),   w_S(p) ∈ ℤ.
//! ```
//!
//! No cap needs to be embedded, planar or free of M: S may fold or cross itself, which is why
//! w_S is a signed count of crossings (+1 against a triangle's normal, −1 along it) and never a
//! parity. Every triangle of C reuses M's vertex coordinates on the boundary, so the watertight
//! ray test (`ray`) sees S as one watertight surface.
//!
//! * **w_S**: a grid of cubes over S (about 8 per triangle, at most 128 a side) caches the
//!   integer w_S of every cube's centre, found with one ray along each row of centres (the
//!   crossings are found from the triangles, each tested against the rows through its box). A
//!   point in a cube no triangle of S touches has the centre's w_S; in a cube S passes through,
//!   the centre's w_S plus the signed crossings of the segment to the point. A row or segment that
//!   meets an edge or a vertex exactly, or a centre within rounding of a triangle's plane, gets a
//!   full ray from the point in another direction.
//! * **w_C**: |w_C(p)| ≤ Σ_t A_t / (4π d_t²) (a triangle of area A at distance d subtends at
//!   most A / d²). The cap triangles are rasterized into a coarser grid of the same origin: a cube
//!   within R = √(A_C / 4πτ) of a cap triangle (A_C the caps' total area) adds that triangle's
//!   bound at the box distance; the triangles beyond R add at most τ = 0.05 together. Where the
//!   sum stays under 0.45, |w_C| < 0.5, so w_M > 0.5 exactly when w_S ≥ 1 and nothing is
//!   evaluated. Elsewhere w_C is the fast winding number of C (Barill et al. 2018, as `winding`,
//!   over a BVH of the caps); where w_S − w_C is within the far-field slack 0.01 of 0.5 it is
//!   summed exactly, and where that is within 1e-9 of 0.5 (or the point is within rounding of a
//!   cap, or no ray was clean) the point gets the plain fast winding number of M.
//!
//! Invariant: each answer is w_M > 0.5 for the w_M of the definition, up to the far-field slack
//! that the plain path (`winding`) also assumes; within 1e-9 of 0.5, and on M itself (within
//! rounding), the answer is the plain path's. The plain index of M (its far-field expansions) is
//! built only on the first point that needs it.
//!
//! Fallback: meshes whose caps would have more than a quarter as many triangles as the mesh
//! (and more than [`MAX_SMALL_CAPS`]; e.g. triangle soups, where every triangle is its own
//! boundary component) use the plain path (`winding`) alone, which computes the same w_M.
//!
//! Sources: the additivity of the generalized winding number and its integer value on closed
//! surfaces (Jacobson, Kavan and Sorkine-Hornung 2013, "Robust inside-outside segmentation using
//! generalized winding numbers"); Barill et al. 2018 for the far field; Woop, Benthin and Wald
//! 2013 for the watertight crossings.

use std::sync::OnceLock;

use glam::DVec3;
use rayon::prelude::*;
use rustc_hash::FxHashMap;

use super::curve::{BoundaryCurve, boundary_edges};
use super::parity::touched_cells;
use super::ray::{Hit, WatertightRay};
use super::winding::{WindingIndex, winding_number_exact};
use crate::geom::bvh::TriangleBvh;
use crate::geom::mesh::{Aabb, TriMesh};
use crate::geom::morton::morton_order;

/// Directions of full rays: unit vectors in no axis plane.
const RAY_DIRS: [[f64; 3]; 4] = [
    [0.5773502691896258, 0.6180339887498949, 0.5338118741358502],
    [-0.3819660112501051, 0.8090169943749475, -0.4472135954999579],
    [0.7236067977499789, -0.2360679774997897, 0.6490711984999862],
    [-0.6180339887498949, -0.5773502691896258, 0.5338118741358502],
];

/// Caps of at most this many triangles are always used (see the module doc's fallback).
pub(super) const MAX_SMALL_CAPS: usize = 256;
/// The bound on |w_C| that the cap triangles beyond the rasterization radius add together.
const CAP_TAIL: f64 = 0.05;
/// Cubes whose bound on |w_C| reaches this evaluate w_C (below 0.5 by a margin for rounding).
const CAP_NEAR: f64 = 0.45;
/// Most cube visits the rasterization of the cap bound may take; coarser cubes beyond.
const CAP_RASTER_BUDGET: f64 = (1u64 << 22) as f64;
/// Allowance in w for the far-field error of the caps' fast winding number (as `winding`).
const CAP_SLACK: f64 = 0.01;
/// Within this of 0.5 the exact w_M is left to the plain path.
const TIE: f64 = 1e-9;

/// Cell flag: a triangle of S may touch the cube.
const TOUCHED: i8 = 1;
/// Cell flag: the centre's w_S cannot be trusted (within rounding of a plane, or no clean ray).
const UNSAFE: i8 = 2;
/// Cell flag: the caps may matter (their bound on |w_C| reaches [`CAP_NEAR`]).
const NEAR: i8 = 4;
/// Bits of the flags in a cell's value; w_S of the centre is the value shifted right by these
/// (a centre whose w_S does not fit, |w_S| > 15, is marked [`UNSAFE`]: its points get full rays).
const FLAG_BITS: u32 = 3;

/// The capped index of an open mesh: the caps, their fast winding number and the grid of w_S.
#[derive(Clone, Debug)]
pub(super) struct CappedIndex {
    /// The cap triangles (over M's boundary vertices and one apex per component).
    cap_mesh: TriMesh,
    /// A BVH over the cap triangles (empty for a closed mesh).
    caps: TriangleBvh,
    /// Far-field expansions over `caps`.
    cap_winding: WindingIndex,
    /// Minimum corner of cube (0, 0, 0).
    origin: DVec3,
    /// Cube size.
    h: f64,
    dims: [usize; 3],
    /// Per cube: w_S of the centre << [`FLAG_BITS`] | flags (one byte, so that the grid stays
    /// in cache).
    cells: Vec<i8>,
    /// Per cube, the offset of its triangles in `cell_tris` (one more entry at the end).
    start: Vec<u32>,
    /// Ids of the triangles that may touch each cube: M's BVH slots, then n_M + the caps' slots.
    cell_tris: Vec<u32>,
    /// The plain winding-number index of M, built on first need.
    plain: OnceLock<WindingIndex>,
    beta: f64,
}

impl CappedIndex {
    /// Cap the mesh `welded` (whose triangles `bvh` holds) and index it; `None` when the caps
    /// would be too large (see the module doc).
    pub(super) fn build(bvh: &TriangleBvh, welded: &TriMesh, beta: f64) -> Option<Self> {
        let cap_mesh = cap_mesh(welded);
        let nc = cap_mesh.triangles.len();
        if nc > MAX_SMALL_CAPS && 4 * nc > welded.triangles.len() {
            return None;
        }
        Some(Self::with_caps(bvh, cap_mesh, beta))
    }

    /// Index M (the triangles of `bvh`) capped by `cap_mesh`, whose boundary must be M's
    /// reversed (as [`cap_mesh`] makes it).
    fn with_caps(bvh: &TriangleBvh, cap_mesh: TriMesh, beta: f64) -> Self {
        let caps = TriangleBvh::new(&cap_mesh);
        let cap_winding = WindingIndex::with_curve(&caps, BoundaryCurve::of(&cap_mesh), beta);
        let b = bvh.bounds().union(caps.bounds());
        let size = b.size().max(DVec3::splat(1e-300));
        let pad = size * 1e-6 + DVec3::splat(1e-12 * size.max_element());
        let origin = b.min - pad;
        let ext = size + 2.0 * pad;
        let n_all = bvh.tris.len() + caps.tris.len();
        let target = (8 * n_all).clamp(4096, 1 << 21) as f64;
        let h = (ext.x * ext.y * ext.z / target)
            .cbrt()
            .max(ext.max_element() / 128.0);
        let dims = [0, 1, 2].map(|a| ((ext[a] / h).ceil() as usize).clamp(1, 129));
        let mut index = CappedIndex {
            cap_mesh,
            caps,
            cap_winding,
            origin,
            h,
            dims,
            cells: Vec::new(),
            start: Vec::new(),
            cell_tris: Vec::new(),
            plain: OnceLock::new(),
            beta,
        };
        let (marks, start, cell_tris) = index.touched(bvh);
        index.start = start;
        index.cell_tris = cell_tris;
        index.cells = index.centre_windings(bvh, marks);
        index.mark_near_caps();
        index
    }

    /// Change β of the far-field expansions (caps and, once built, the plain index).
    pub(super) fn set_beta(&mut self, bvh: &TriangleBvh, beta: f64) {
        self.beta = beta.max(1.0);
        self.cap_winding.set_beta(&self.caps, self.beta);
        if let Some(p) = self.plain.get_mut() {
            p.set_beta(bvh, self.beta);
        }
    }

    /// The plain winding-number index of M (over `bvh`), built on the first call.
    pub(super) fn plain(&self, bvh: &TriangleBvh) -> &WindingIndex {
        // The caps' boundary is M's, reversed; the curve's bounds do not depend on orientation.
        self.plain.get_or_init(|| {
            WindingIndex::with_curve(bvh, BoundaryCurve::of(&self.cap_mesh), self.beta)
        })
    }

    /// The cube holding `p` (index into `cells`) and its centre, `None` beyond the grid.
    #[inline]
    fn cell(&self, p: DVec3) -> Option<(usize, DVec3)> {
        let q = (p - self.origin) / self.h;
        if !(q.x >= 0.0 && q.y >= 0.0 && q.z >= 0.0) {
            return None;
        }
        let (i, j, k) = (q.x as usize, q.y as usize, q.z as usize);
        if i >= self.dims[0] || j >= self.dims[1] || k >= self.dims[2] {
            return None;
        }
        let centre = self.origin + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * self.h;
        Some((i + self.dims[0] * (j + self.dims[1] * k), centre))
    }

    /// The answer from the cube alone, where the cube is free of S and far from the caps.
    #[inline]
    fn quick(&self, p: DVec3) -> Option<bool> {
        if !p.is_finite() {
            return Some(false);
        }
        let (c, _) = self.cell(p)?;
        let v = self.cells[c];
        (v & ((1 << FLAG_BITS) - 1) == 0).then_some(v >> FLAG_BITS >= 1)
    }

    /// Inside (w_M > 0.5) or not, for one point of M's `bvh`.
    pub(super) fn contains(&self, bvh: &TriangleBvh, p: DVec3) -> bool {
        if !p.is_finite() {
            return false;
        }
        let (ws, near) = match self.cell(p) {
            // Beyond the box of S, no ray from p meets S.
            None => (Some(0), true),
            Some((c, centre)) => {
                let v = self.cells[c];
                let w = (v >> FLAG_BITS) as i32;
                let ws = if v & UNSAFE != 0 {
                    self.full_ray(bvh, p)
                } else if v & TOUCHED != 0 {
                    match self.cell_crossings(bvh, c, centre, p) {
                        Some(j) => Some(w + j),
                        None => self.full_ray(bvh, p),
                    }
                } else {
                    Some(w)
                };
                (ws, v & NEAR != 0)
            }
        };
        let Some(ws) = ws else {
            return self.plain(bvh).winding_number(bvh, p) > 0.5;
        };
        if !near {
            // |w_C| < 0.5 and w_S is an integer.
            return ws >= 1;
        }
        let wm = ws as f64 - self.cap_winding.winding_number(&self.caps, p);
        if (wm - 0.5).abs() > CAP_SLACK && !self.on_cap(p) {
            return wm > 0.5;
        }
        let wm = ws as f64 - winding_number_exact(&self.caps, p);
        if (wm - 0.5).abs() > TIE && !self.on_cap(p) {
            return wm > 0.5;
        }
        self.plain(bvh).winding_number(bvh, p) > 0.5
    }

    /// Whether `p` is within rounding of a cap triangle (where w_S and w_C may disagree on the side).
    fn on_cap(&self, p: DVec3) -> bool {
        let scale = self.h * self.dims.iter().copied().max().unwrap_or(1) as f64;
        self.caps.any_within(p, 1e-9 * scale)
    }

    /// Classify many points: cubes answer most at once; the rest go in Z order.
    pub(super) fn classify(&self, bvh: &TriangleBvh, points: &[DVec3]) -> Vec<bool> {
        let quick: Vec<Option<bool>> = points
            .par_iter()
            .with_min_len(4096)
            .map(|&p| self.quick(p))
            .collect();
        let todo: Vec<u32> = quick
            .par_iter()
            .enumerate()
            .with_min_len(4096)
            .filter(|(_, q)| q.is_none())
            .map(|(i, _)| i as u32)
            .collect();
        let pts: Vec<DVec3> = todo.iter().map(|&i| points[i as usize]).collect();
        let order = morton_order(&pts, &Aabb::of_points(&pts));
        let decided: Vec<(u32, bool)> = order
            .par_iter()
            .with_min_len(256)
            .map(|&k| (todo[k as usize], self.contains(bvh, pts[k as usize])))
            .collect();
        let mut out: Vec<bool> = quick.into_par_iter().map(|q| q.unwrap_or(false)).collect();
        for (i, v) in decided {
            out[i as usize] = v;
        }
        out
    }

    /// The jump of w_S from `a` to `b`, both in cube `c`: +1 per crossing against a triangle's
    /// normal, −1 along it, over the triangles that may touch the cube (the segment stays in
    /// it); `None` when the segment meets an edge, a vertex or a plane exactly, or ends on S.
    fn cell_crossings(&self, bvh: &TriangleBvh, c: usize, a: DVec3, b: DVec3) -> Option<i32> {
        let d = b - a;
        if d == DVec3::ZERO {
            return Some(0);
        }
        let ray = WatertightRay::new(a, d);
        // Look a little past `b`, so that a crossing at `b` itself is seen whichever way it rounds.
        let reach = 1.0 + 1e-9;
        let nm = bvh.tris.len();
        let mut net = 0i32;
        for &t in &self.cell_tris[self.start[c] as usize..self.start[c + 1] as usize] {
            let t = t as usize;
            let tri = if t < nm {
                &bvh.tris[t]
            } else {
                &self.caps.tris[t - nm]
            };
            match ray.intersect_signed(tri, reach) {
                (Hit::Miss, _, _) => {}
                (Hit::Cross, t, along) if t < 1.0 - 1e-9 => net += if along { -1 } else { 1 },
                _ => return None,
            }
        }
        Some(net)
    }

    /// w_S at `p` from the signed crossings of a ray to infinity; `None` when every direction is
    /// degenerate or `p` is on S.
    fn full_ray(&self, bvh: &TriangleBvh, p: DVec3) -> Option<i32> {
        'dirs: for d in RAY_DIRS {
            let d = DVec3::from_array(d);
            let ray = WatertightRay::new(p, d);
            let mut net = 0i32;
            for tree in [bvh, &self.caps] {
                let mut hit = Hit::Miss;
                tree.ray_leaves(p, d, f64::INFINITY, |slot| {
                    match ray.intersect_signed(&tree.tris[slot], f64::INFINITY) {
                        (Hit::Miss, _, _) => {}
                        (Hit::Cross, _, along) => net += if along { -1 } else { 1 },
                        (h, _, _) => hit = h,
                    }
                    hit == Hit::Miss
                });
                match hit {
                    Hit::Miss => {}
                    Hit::OnSurface => return None,
                    _ => continue 'dirs,
                }
            }
            // w(∞) = 0 = w(p) + net.
            return Some(-net);
        }
        None
    }

    /// All triangles of S: M's (from `bvh`) and the caps.
    fn all_tris<'a>(
        &'a self,
        bvh: &'a TriangleBvh,
    ) -> impl IndexedParallelIterator<Item = &'a [DVec3; 3]> {
        bvh.tris.par_iter().chain(self.caps.tris.par_iter())
    }

    /// Per cube: [`TOUCHED`] if a triangle of S may touch it, with [`UNSAFE`] if its centre is
    /// within rounding of such a triangle's plane; and the triangles that may touch each cube
    /// (as offsets into a list of triangle ids: M's slots, then the caps' after them).
    fn touched(&self, bvh: &TriangleBvh) -> (Vec<u8>, Vec<u32>, Vec<u32>) {
        let (min, h, dims) = (self.origin, self.h, self.dims);
        let n = dims[0] * dims[1] * dims[2];
        // (cube << 32) | (triangle << 1) | unsafe, sorted.
        let lists = self
            .all_tris(bvh)
            .enumerate()
            .with_min_len(1024)
            .fold(Vec::new, |mut out: Vec<u64>, (t, tri)| {
                let tb = Aabb::of_points(tri);
                touched_cells(tri, &tb, min, h, dims, |c, near_plane| {
                    out.push(((c as u64) << 32) | ((t as u64) << 1) | near_plane as u64);
                });
                out
            })
            .collect_vec_list();
        let mut pairs: Vec<u64> = Vec::with_capacity(lists.iter().flatten().map(Vec::len).sum());
        for v in lists.into_iter().flatten() {
            pairs.extend(v);
        }
        pairs.par_sort_unstable();
        let mut marks = vec![0u8; n];
        let mut start = vec![0u32; n + 1];
        let mut tris = Vec::with_capacity(pairs.len());
        for &p in &pairs {
            let c = (p >> 32) as usize;
            marks[c] |= if p & 1 == 1 {
                (TOUCHED | UNSAFE) as u8
            } else {
                TOUCHED as u8
            };
            start[c + 1] += 1;
            tris.push(((p & 0xffff_ffff) >> 1) as u32);
        }
        for c in 0..n {
            start[c + 1] += start[c];
        }
        (marks, start, tris)
    }

    /// The cubes' values: w_S of every centre, by one ray along +x per row of centres, its
    /// crossings found from the triangles (each tested against the rows through its box), with
    /// the flags `marks`; [`UNSAFE`] where the row's ray meets an edge or vertex exactly and a
    /// full ray from the centre fails too, or w_S does not fit.
    fn centre_windings(&self, bvh: &TriangleBvh, marks: Vec<u8>) -> Vec<i8> {
        let encode = |w: Option<i32>, m: &mut i8| {
            *m = match w {
                Some(w) if (-16..16).contains(&w) => ((w as i8) << FLAG_BITS) | *m,
                _ => UNSAFE | TOUCHED,
            }
        };
        let [nx, ny, nz] = self.dims;
        let (o, h) = (self.origin, self.h);
        let x0 = o.x - h;
        let eps = 1e-6 * h;
        let centre =
            |i: usize, j: usize, k: usize| o + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * h;
        // Rows of centres whose y (or z) lies in [lo - eps, hi + eps].
        let span = |lo: f64, hi: f64, o: f64, n: usize| {
            let a = ((lo - eps - o) / h - 0.5).ceil().max(0.0);
            let b = ((hi + eps - o) / h - 0.5).floor().min(n as f64 - 1.0);
            (a as usize, b as usize, a <= b)
        };
        type Found = (Vec<(u32, f64, i32)>, Vec<u32>);
        let found = self
            .all_tris(bvh)
            .with_min_len(1024)
            .fold(
                || (Vec::new(), Vec::new()),
                |(mut hits, mut bad): Found, tri| {
                    let lo = tri[0].min(tri[1]).min(tri[2]);
                    let hi = tri[0].max(tri[1]).max(tri[2]);
                    let (j0, j1, jy) = span(lo.y, hi.y, o.y, ny);
                    let (k0, k1, kz) = span(lo.z, hi.z, o.z, nz);
                    if !(jy && kz) {
                        return (hits, bad);
                    }
                    for k in k0..k1 + 1 {
                        for j in j0..j1 + 1 {
                            let c = centre(0, j, k);
                            let ray = WatertightRay::new(DVec3::new(x0, c.y, c.z), DVec3::X);
                            let row = (j + ny * k) as u32;
                            match ray.intersect_signed(tri, f64::INFINITY) {
                                (Hit::Miss, _, _) => {}
                                (Hit::Cross, t, along) => {
                                    hits.push((row, x0 + t, if along { -1 } else { 1 }))
                                }
                                _ => bad.push(row),
                            }
                        }
                    }
                    (hits, bad)
                },
            )
            .collect_vec_list();
        let (mut hits, mut bad): Found = (Vec::new(), Vec::new());
        for (h, b) in found.into_iter().flatten() {
            hits.extend(h);
            bad.extend(b);
        }
        hits.par_sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        bad.sort_unstable();
        bad.dedup();
        let mut cells: Vec<i8> = marks.into_iter().map(|m| m as i8).collect();
        cells.par_chunks_mut(nx).enumerate().for_each(|(row, out)| {
            let (j, k) = (row % ny, row / ny);
            if bad.binary_search(&(row as u32)).is_ok() {
                for (i, v) in out.iter_mut().enumerate() {
                    encode(self.full_ray(bvh, centre(i, j, k)), v);
                }
                return;
            }
            let a = hits.partition_point(|h| (h.0 as usize) < row);
            let b = hits.partition_point(|h| (h.0 as usize) <= row);
            let ts = &hits[a..b];
            let (mut next, mut w) = (0, 0);
            for (i, v) in out.iter_mut().enumerate() {
                let x = centre(i, j, k).x;
                while next < ts.len() && ts[next].1 < x {
                    w += ts[next].2;
                    next += 1;
                }
                encode(Some(w), v);
            }
        });
        cells
    }

    /// Flag [`NEAR`] every cube where the bound on |w_C| reaches [`CAP_NEAR`] (see the module
    /// doc), found on cubes of `m` × `m` × `m` cells, `m` a power of two as small as the budget
    /// allows.
    fn mark_near_caps(&mut self) {
        let tris = &self.caps.tris;
        let area = |t: &[DVec3; 3]| 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
        let total: f64 = tris.iter().map(area).sum();
        if tris.is_empty() {
            return;
        }
        let r = (total / (4.0 * std::f64::consts::PI * CAP_TAIL)).sqrt();
        let boxes: Vec<Aabb> = tris.iter().map(Aabb::of_points).collect();
        let mut m = 1usize;
        loop {
            let hc = m as f64 * self.h;
            let cost: f64 = boxes
                .iter()
                .map(|b| {
                    let s = (b.size() + DVec3::splat(2.0 * r)) / hc + DVec3::splat(2.0);
                    s.x * s.y * s.z
                })
                .sum();
            if cost <= CAP_RASTER_BUDGET || m >= self.dims.iter().copied().max().unwrap_or(1) {
                break;
            }
            m *= 2;
        }
        let hc = m as f64 * self.h;
        let cd = self.dims.map(|d| d.div_ceil(m));
        let four_pi = 4.0 * std::f64::consts::PI;
        let mut bound = vec![0.0f64; cd[0] * cd[1] * cd[2]];
        bound
            .par_chunks_mut(cd[0] * cd[1])
            .enumerate()
            .for_each(|(kc, layer)| {
                let z0 = self.origin.z + kc as f64 * hc;
                for (t, b) in tris.iter().zip(&boxes) {
                    if b.min.z - r > z0 + hc || b.max.z + r < z0 {
                        continue;
                    }
                    let a = area(t);
                    let lo = ((b.min - DVec3::splat(r) - self.origin) / hc).floor();
                    let hi = ((b.max + DVec3::splat(r) - self.origin) / hc).floor();
                    let clamp = |v: f64, d: usize| (v.max(0.0) as usize).min(d - 1);
                    for jc in clamp(lo.y, cd[1])..clamp(hi.y, cd[1]) + 1 {
                        for ic in clamp(lo.x, cd[0])..clamp(hi.x, cd[0]) + 1 {
                            let cmin =
                                self.origin + DVec3::new(ic as f64, jc as f64, kc as f64) * hc;
                            let cell = Aabb {
                                min: cmin,
                                max: cmin + DVec3::splat(hc),
                            };
                            let d = box_distance(&cell, b);
                            if d < r {
                                layer[ic + cd[0] * jc] += if d > 0.0 {
                                    a / (four_pi * d * d)
                                } else {
                                    f64::INFINITY
                                };
                            }
                        }
                    }
                }
            });
        let [nx, ny, nz] = self.dims;
        for (c, &b) in bound.iter().enumerate() {
            // Rounding of the distances: a relative margin on top of CAP_NEAR < 0.5.
            if b * (1.0 + 1e-9) + CAP_TAIL < CAP_NEAR {
                continue;
            }
            let (ic, jc, kc) = (c % cd[0], c / cd[0] % cd[1], c / (cd[0] * cd[1]));
            for k in kc * m..((kc + 1) * m).min(nz) {
                for j in jc * m..((jc + 1) * m).min(ny) {
                    for i in ic * m..((ic + 1) * m).min(nx) {
                        self.cells[i + nx * (j + ny * k)] |= NEAR;
                    }
                }
            }
        }
    }
}

/// Distance between two boxes (0 when they overlap), rounded down a little.
fn box_distance(a: &Aabb, b: &Aabb) -> f64 {
    let gap = (a.min - b.max).max(b.min - a.max).max(DVec3::ZERO);
    gap.length() * (1.0 - 1e-12)
}

/// The caps of `mesh`: a cone over each connected component of its boundary 1-cycle, reversed,
/// as triangles over the boundary vertices of `mesh` plus one apex per component (see the
/// module doc).
pub(super) fn cap_mesh(mesh: &TriMesh) -> TriMesh {
    // Boundary edges x → y with their multiplicity, in a deterministic order.
    let edges = boundary_edges(mesh);
    let mut triangles = Vec::new();
    if edges.is_empty() {
        return TriMesh {
            vertices: Vec::new(),
            triangles,
        };
    }
    // Components: union–find over the boundary vertices, numbered as the caps' vertices.
    let mut slot: FxHashMap<u32, u32> = FxHashMap::default();
    let mut vertices: Vec<DVec3> = Vec::new();
    for &(a, b, _) in &edges {
        for v in [a, b] {
            slot.entry(v).or_insert_with(|| {
                vertices.push(mesh.vertices[v as usize]);
                vertices.len() as u32 - 1
            });
        }
    }
    let edges: Vec<(u32, u32, u32)> = edges
        .into_iter()
        .map(|(a, b, k)| (slot[&a], slot[&b], k))
        .collect();
    let mut parent: Vec<usize> = (0..vertices.len()).collect();
    fn find(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    for &(a, b, _) in &edges {
        let (ra, rb) = (find(&mut parent, a as usize), find(&mut parent, b as usize));
        if ra != rb {
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    let mut groups: FxHashMap<usize, Vec<(u32, u32, u32)>> = FxHashMap::default();
    for &e in &edges {
        let r = find(&mut parent, e.0 as usize);
        groups.entry(r).or_default().push(e);
    }
    let mut groups: Vec<Vec<(u32, u32, u32)>> = groups.into_values().collect();
    groups.sort_unstable_by_key(|g| g[0]);
    for g in groups {
        if g.len() == 3 && g.iter().all(|e| e.2 == 1) {
            // The loop of one triangle: x → y, y → z, z → x; capped by (y, x, z).
            let (x, y, _) = g[0];
            if let Some(&(_, z, _)) = g.iter().find(|e| e.0 == y)
                && g.iter().any(|e| e.0 == z && e.1 == x)
            {
                triangles.push([y, x, z]);
                continue;
            }
        }
        // Apex: the centroid of the curve (edge midpoints weighted by length).
        let (mut sum, mut len) = (DVec3::ZERO, 0.0);
        for &(x, y, k) in &g {
            let (p, q) = (vertices[x as usize], vertices[y as usize]);
            let l = k as f64 * p.distance(q);
            sum += l * 0.5 * (p + q);
            len += l;
        }
        let apex = if len > 0.0 {
            sum / len
        } else {
            vertices[g[0].0 as usize]
        };
        let o = vertices.len() as u32;
        vertices.push(apex);
        for &(x, y, k) in &g {
            for _ in 0..k {
                triangles.push([o, y, x]);
            }
        }
    }
    TriMesh {
        vertices,
        triangles,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::pmc::{Index, MeshSolid, PmcMethod};
    use crate::geom::solid::Solid;

    /// A bumpy UV sphere (`n` bands of latitude, 2n of longitude), outward.
    fn bumpy_sphere(n: usize) -> TriMesh {
        let mut vertices = vec![DVec3::new(0.0, 0.0, 1.0)];
        for i in 1..n {
            let th = std::f64::consts::PI * i as f64 / n as f64;
            for j in 0..2 * n {
                let ph = std::f64::consts::PI * j as f64 / n as f64;
                let d = DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                let r = 1.0 + 0.15 * (6.0 * d.x).sin() * (6.0 * d.y).sin() * (6.0 * d.z).sin();
                vertices.push(r * d);
            }
        }
        vertices.push(DVec3::new(0.0, 0.0, -1.0));
        let ring = |i: usize, j: usize| (1 + (i - 1) * 2 * n + j % (2 * n)) as u32;
        let south = vertices.len() as u32 - 1;
        let mut triangles = Vec::new();
        for j in 0..2 * n {
            triangles.push([0, ring(1, j), ring(1, j + 1)]);
            triangles.push([south, ring(n - 1, j + 1), ring(n - 1, j)]);
        }
        for i in 1..n - 1 {
            for j in 0..2 * n {
                let (a, b, c, d) = (
                    ring(i, j),
                    ring(i, j + 1),
                    ring(i + 1, j),
                    ring(i + 1, j + 1),
                );
                triangles.push([a, c, d]);
                triangles.push([a, d, b]);
            }
        }
        TriMesh {
            vertices,
            triangles,
        }
    }

    /// `mesh` without the triangles for which `drop` holds (by index and centroid).
    fn without(mesh: &TriMesh, drop: impl Fn(usize, DVec3) -> bool) -> TriMesh {
        let mut m = mesh.clone();
        m.triangles = mesh
            .triangles
            .iter()
            .enumerate()
            .filter(|(i, _)| !drop(*i, mesh.corners(*i).iter().sum::<DVec3>() / 3.0))
            .map(|(_, t)| *t)
            .collect();
        m
    }

    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn point(&mut self, b: &Aabb) -> DVec3 {
            let t = DVec3::new(self.next(), self.next(), self.next());
            b.min + t * b.size()
        }
    }

    /// Random points in the padded box, points near the caps (around the boundary and the
    /// apexes) and points just off the mesh on both sides.
    fn probes(mesh: &TriMesh, caps: &TriMesh, seed: u64) -> Vec<DVec3> {
        let mut rng = Lcg(seed);
        let b = mesh.bounds();
        let pad = 0.2 * b.size();
        let padded = Aabb {
            min: b.min - pad,
            max: b.max + pad,
        };
        let mut pts: Vec<DVec3> = (0..4000).map(|_| rng.point(&padded)).collect();
        let scale = b.size().length();
        for t in caps.triangles.iter().take(400) {
            let c = t.map(|i| caps.vertices[i as usize]);
            let n = (c[1] - c[0]).cross(c[2] - c[0]).normalize_or_zero();
            for s in [1e-4, 1e-3, 1e-2, 5e-2] {
                let u = rng.next();
                let v = rng.next() * (1.0 - u);
                let q = c[0] + u * (c[1] - c[0]) + v * (c[2] - c[0]);
                let off = DVec3::new(rng.next(), rng.next(), rng.next()) - 0.5;
                pts.push(q + s * scale * (n + off));
                pts.push(q - s * scale * (n + off));
            }
        }
        for i in (0..mesh.triangles.len()).step_by(7) {
            let c = mesh.corners(i);
            let n = (c[1] - c[0]).cross(c[2] - c[0]).normalize_or_zero();
            let q = (c[0] + c[1] + c[2]) / 3.0;
            pts.push(q + 1e-5 * scale * n);
            pts.push(q - 1e-5 * scale * n);
        }
        pts
    }

    /// Check the capped classification of `mesh` against the exact winding number (wherever it
    /// is clear of 0.5 by 0.02) and against the plain fast path point by point and batched.
    fn check(name: &str, mesh: &TriMesh) {
        let solid = MeshSolid::new(mesh, PmcMethod::Winding).unwrap();
        let Index::Capped(capped) = &solid.index else {
            panic!("{name}: not capped");
        };
        let pts = probes(mesh, &capped.cap_mesh, 5);
        let got = solid.classify(&pts);
        let plain = solid.classify_winding(&pts);
        let mut near_half = 0;
        for (i, p) in pts.iter().enumerate() {
            assert_eq!(
                got[i],
                capped.contains(&solid.bvh, *p),
                "{name}: batch vs one at {p}"
            );
            let w = solid.winding_number_exact(*p);
            if (w - 0.5).abs() < 0.02 {
                near_half += 1;
                continue;
            }
            assert_eq!(
                got[i],
                w > 0.5,
                "{name}: capped {} at {p}, exact w = {w}",
                got[i]
            );
            assert_eq!(
                got[i], plain[i],
                "{name}: plain path differs at {p}, exact w = {w}"
            );
            assert_eq!(
                got[i],
                solid.winding_number(*p) > 0.5,
                "{name}: pointwise at {p}"
            );
        }
        assert!(
            near_half * 10 < pts.len(),
            "{name}: {near_half} probes near w = 0.5"
        );
    }

    #[test]
    fn capped_winding_gives_the_winding_numbers_classification_with_small_holes() {
        let sphere = bumpy_sphere(24);
        // Single triangles (capped by themselves) and pairs (a quad's loop: a fan).
        let mesh = without(&sphere, |i, _| i % 97 == 5 || i % 131 == 7 || i % 131 == 8);
        let caps = cap_mesh(&mesh);
        assert!(caps.triangles.len() > 10);
        check("small holes", &mesh);
    }

    #[test]
    fn capped_winding_gives_the_winding_numbers_classification_with_large_holes() {
        let sphere = bumpy_sphere(24);
        // An open bowl (everything above z = 0.4 gone) with a window in its side.
        let bowl = without(&sphere, |_, c| c.z > 0.4 || (c.x > 0.5 && c.y.abs() < 0.3));
        check("bowl", &bowl);
        check("bowl facing +x", &without(&sphere, |_, c| c.x > 0.4));
        // Two coincident bowls: boundary of multiplicity 2, w up to 2.
        let mut twice = bowl.clone();
        twice.triangles.extend(bowl.triangles.clone());
        check("two bowls", &twice);
        // A bowl turned inside out: w down to −1, never inside.
        let mut inverted = bowl.clone();
        for t in &mut inverted.triangles {
            t.swap(1, 2);
        }
        check("inverted bowl", &inverted);
    }

    #[test]
    fn caps_of_the_wrong_orientation_give_wrong_answers() {
        // The check above can fail: with the caps reversed, the rows of centres through the
        // hole (which faces +x) count the cap the wrong way, so w_S is 2 beyond it.
        let sphere = bumpy_sphere(24);
        let bowl = without(&sphere, |_, c| c.x > 0.4);
        let solid = MeshSolid::new(&bowl, PmcMethod::Winding).unwrap();
        let mut caps = cap_mesh(&bowl);
        for t in &mut caps.triangles {
            t.swap(1, 2);
        }
        let pts = probes(&bowl, &caps, 9);
        let wrong = CappedIndex::with_caps(&solid.bvh, caps, 2.0);
        let bad = pts
            .iter()
            .filter(|&&p| {
                let w = solid.winding_number_exact(p);
                (w - 0.5).abs() > 0.02 && wrong.contains(&solid.bvh, p) != (w > 0.5)
            })
            .count();
        assert!(bad * 50 > pts.len(), "only {bad} of {} wrong", pts.len());
    }

    #[test]
    fn the_caps_close_the_mesh() {
        let sphere = bumpy_sphere(16);
        for mesh in [
            without(&sphere, |i, _| i % 37 == 3),
            without(&sphere, |_, c| c.z > 0.2 || c.x > 0.6),
        ] {
            let caps = cap_mesh(&mesh);
            // M + C as one soup, welded by coordinates: every edge cancels.
            let mut all = TriMesh::default();
            let mut ids: FxHashMap<[u64; 3], u32> = FxHashMap::default();
            let mut id = |v: DVec3, all: &mut TriMesh| {
                *ids.entry(v.to_array().map(f64::to_bits))
                    .or_insert_with(|| {
                        all.vertices.push(v);
                        all.vertices.len() as u32 - 1
                    })
            };
            for (m, n) in [(&mesh, mesh.triangles.len()), (&caps, caps.triangles.len())] {
                for i in 0..n {
                    let t = m.corners(i).map(|v| id(v, &mut all));
                    all.triangles.push(t);
                }
            }
            assert!(!BoundaryCurve::of(&mesh).is_empty());
            assert!(BoundaryCurve::of(&all).is_empty(), "caps leave a boundary");
        }
    }

    #[test]
    fn lattice_points_on_a_planar_cap_get_the_winding_numbers_answer() {
        // The box [0, 4] × [0, 3] × [0, 2] without its top: the cap lies in z = 2, where half
        // of the lattice below sits; the answer there is the open box's w, not the cap's side.
        let b = crate::geom::Cuboid::new(DVec3::ZERO, DVec3::new(4.0, 3.0, 2.0)).unwrap();
        let full = b.mesh();
        let open = without(&full, |i, _| {
            let c = full.corners(i);
            c.iter().all(|v| v.z == 2.0)
        });
        assert_eq!(open.triangles.len() + 2, full.triangles.len());
        let solid = MeshSolid::new(&open, PmcMethod::Winding).unwrap();
        assert!(matches!(solid.index, Index::Capped(_)));
        let mut pts = Vec::new();
        for k in 0..=12 {
            for j in 0..=14 {
                for i in 0..=18 {
                    pts.push(DVec3::new(i as f64, j as f64, k as f64) * 0.25 - DVec3::splat(0.5));
                }
            }
        }
        let got = solid.classify(&pts);
        for (p, &g) in pts.iter().zip(&got) {
            let on_mesh = (0..open.triangles.len()).any(|t| {
                let [a, b, c] = open.corners(t);
                crate::geom::distance::point_triangle_distance(*p, a, b, c) < 1e-12
            });
            let w = solid.winding_number_exact(*p);
            if on_mesh || (w - 0.5).abs() < 0.02 {
                continue;
            }
            assert_eq!(g, w > 0.5, "at {p}: w = {w}");
        }
    }

    #[test]
    fn triangle_soups_fall_back_to_the_plain_winding_number() {
        let sphere = bumpy_sphere(24);
        let mut soup = TriMesh::default();
        for i in 0..sphere.triangles.len() {
            let n = soup.vertices.len() as u32;
            soup.vertices.extend(sphere.corners(i));
            soup.triangles.push([n, n + 1, n + 2]);
        }
        // Unwelded (MeshSolid welds, so jitter the copies apart a little).
        for (i, v) in soup.vertices.iter_mut().enumerate() {
            *v *= 1.0 + 1e-3 * (i % 3) as f64;
        }
        let solid = MeshSolid::new(&soup, PmcMethod::Winding).unwrap();
        assert!(matches!(solid.index, Index::Winding(_)));
        assert_eq!(solid.method(), PmcMethod::Winding);
    }
}

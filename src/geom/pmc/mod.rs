//! Point membership for triangle meshes: exact ray parity for closed meshes, fast winding numbers otherwise.
//!
//! * **Ray parity** (closed, manifold, oriented meshes): a ray in a fixed, slightly irrational
//!   direction, traversed through the BVH, tested against triangles with the watertight test of
//!   Woop, Benthin and Wald (2013). Shared edges are evaluated from the same transformed vertices,
//!   so their edge functions are exact negatives of each other and a ray through an edge counts
//!   once; a ray that hits an edge or vertex exactly (an edge function of exactly zero) is cast
//!   again in another direction. A coarse grid of cubes caches the state of every cube's centre
//!   (one ray per row of cubes): a point in a cube no triangle touches needs no ray at all, and a
//!   point in a cube the surface passes through needs only the short segment from the centre.
//! * **Generalized winding number** (open or self-intersecting meshes, `winding`): Barill et al.
//!   2018, with a third-order far-field expansion per BVH node (β = 2) and exact solid angles
//!   (Van Oosterom–Strackee) near the query; inside when w > 0.5. Batches are decided a whole
//!   octree cell at a time where the mesh's boundary curve (`curve`) bounds how much w can vary.
//!
//! A point on the surface itself (within rounding) may be reported either way.

mod curve;
mod winding;

use curve::BoundaryCurve;

pub use winding::solid_angle;
use winding::{Expansion, Moments, WindingNode};

use std::sync::atomic::{AtomicU8, Ordering};

use glam::DVec3;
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
        let (hit, t, _) = self.intersect_signed(tri, t_max);
        (hit, t)
    }

    /// As [`WatertightRay::intersect_t`], also telling whether the ray runs along the triangle's
    /// normal (true) or against it.
    #[inline]
    fn intersect_signed(&self, tri: &[DVec3; 3], t_max: f64) -> (Hit, f64, bool) {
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
            return (Hit::Miss, 0.0, false);
        }
        let det = u + v + w;
        let az = sz * a[kz];
        let bz = sz * b[kz];
        let cz = sz * c[kz];
        let t = u * az + v * bz + w * cz;
        let (t, det_abs) = if det < 0.0 { (-t, -det) } else { (t, det) };
        if t < 0.0 || t > t_max * det_abs {
            return (Hit::Miss, 0.0, false);
        }
        if u == 0.0 || v == 0.0 || w == 0.0 || det == 0.0 {
            // On an edge or vertex of the projection: ambiguous for parity.
            if t == 0.0 {
                return (Hit::OnSurface, 0.0, false);
            }
            return (Hit::Degenerate, 0.0, false);
        }
        if t == 0.0 {
            return (Hit::OnSurface, 0.0, false);
        }
        (Hit::Cross, t / det_abs, det < 0.0)
    }
}

/// Ray parity, winding number and a coarse cell cache over one mesh.
#[derive(Clone, Debug)]
pub struct MeshSolid {
    bvh: TriangleBvh,
    method: PmcMethod,
    report: MeshReport,
    moments: Vec<Moments>,
    /// Per node, for traversal: expansion centre, (β r)² and children/triangles (compact, hot).
    wnodes: Vec<WindingNode>,
    /// The mesh's boundary curve, which bounds how fast the winding number varies off the surface.
    boundary: BoundaryCurve,
    /// Per node: far-field coefficients in f32 (cold, read only when a node is expanded).
    expansions: Vec<Expansion>,
    cache: Option<CellCache>,
    beta: f64,
}

impl MeshSolid {
    /// Weld, validate and index `mesh`; `method` [`PmcMethod::Auto`] picks parity for closed meshes.
    pub fn new(mesh: &TriMesh, method: PmcMethod) -> Result<Self> {
        mesh.check()?;
        let (report, welded) = MeshReport::with_welded(mesh);
        Self::from_welded(welded, report, method)
    }

    /// As [`MeshSolid::new`], reusing a validation report already computed for `mesh`.
    pub fn with_report(mesh: &TriMesh, report: &MeshReport, method: PmcMethod) -> Result<Self> {
        mesh.check()?;
        let (welded, _) = mesh.welded_keep_degenerate(report.weld_tolerance);
        Self::from_welded(welded, report.clone(), method)
    }

    /// Index `welded`, the mesh welded at `report.weld_tolerance`.
    fn from_welded(mut welded: TriMesh, report: MeshReport, method: PmcMethod) -> Result<Self> {
        welded
            .triangles
            .retain(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
        if welded.triangles.is_empty() {
            return Err(Error::Invalid(
                "the mesh has no triangles (after merging coincident vertices), so it bounds no solid"
                    .into(),
            ));
        }
        let method = match method {
            PmcMethod::Auto if report.parity_ok() => PmcMethod::Parity,
            PmcMethod::Auto => PmcMethod::Winding,
            m => m,
        };
        let bvh = TriangleBvh::new(&welded);
        let mut s = Self {
            bvh,
            method,
            report,
            moments: Vec::new(),
            wnodes: Vec::new(),
            boundary: BoundaryCurve::default(),
            expansions: Vec::new(),
            cache: None,
            beta: 2.0,
        };
        match method {
            PmcMethod::Parity => {
                s.cache = Some(CellCache::build(&s));
            }
            _ => {
                s.boundary = BoundaryCurve::of(&welded);
                s.moments = s.compute_moments();
                s.update_reach();
            }
        }
        Ok(s)
    }

    /// The validation report of the mesh this solid was built from.
    pub fn report(&self) -> &MeshReport {
        &self.report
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

    /// The jump of the winding number from `a` to `b` across the surface: +1 for each crossing
    /// against a triangle's normal, −1 along it. `None` when the segment meets an edge, a vertex or
    /// a triangle's plane exactly, or starts or ends on the surface.
    fn signed_crossings(&self, a: DVec3, b: DVec3) -> Option<i32> {
        let d = b - a;
        if d == DVec3::ZERO {
            return Some(0);
        }
        let ray = WatertightRay::new(a, d);
        let mut net = 0i32;
        let mut ok = true;
        // Look a little past `b`, so that a crossing at `b` itself is seen whichever way it rounds.
        let reach = 1.0 + 1e-9;
        self.bvh.ray_leaves(a, d, reach, |slot| {
            match ray.intersect_signed(&self.bvh.tris[slot], reach) {
                (Hit::Miss, _, _) => {}
                (Hit::Cross, t, along) if t < 1.0 - 1e-9 => net += if along { -1 } else { 1 },
                _ => ok = false,
            }
            ok
        });
        ok.then_some(net)
    }

    /// Whether `p` is inside, given that `c` (clear of the surface) is inside or not: the state
    /// flips at each crossing of the segment from `c` to `p`. Falls back to a full ray when the
    /// segment meets an edge or vertex exactly or `p` is on (or within rounding of) the surface.
    fn parity_from(&self, c: DVec3, inside: bool, p: DVec3) -> bool {
        match self.signed_crossings(c, p) {
            // An odd number of crossings has an odd signed sum.
            Some(net) => inside != (net % 2 != 0),
            None => self.parity_contains(p),
        }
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
        cells.par_chunks_mut(nx).enumerate().for_each(|(row, out)| {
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
        if self.method == PmcMethod::Winding {
            return self.classify_winding(points);
        }
        // Points in cells free of the surface are answered by the cache at once; the rest are
        // traced in Z order so that neighbouring rays share BVH nodes.
        let cached: Vec<Option<bool>> = match &self.cache {
            Some(cache) => points
                .par_iter()
                .map(|&p| match cache.lookup(p).0 {
                    CellState::Outside => Some(false),
                    CellState::Inside => Some(true),
                    _ => None,
                })
                .collect(),
            None => vec![None; points.len()],
        };
        let todo: Vec<DVec3> = points
            .iter()
            .zip(&cached)
            .filter(|(_, c)| c.is_none())
            .map(|(p, _)| *p)
            .collect();
        let order = morton_order(&todo, &self.bounds());
        let traced: Vec<bool> = order
            .par_iter()
            .with_min_len(256)
            .map(|&i| self.contains(todo[i as usize]))
            .collect();
        let mut by_todo = vec![false; todo.len()];
        for (&i, &v) in order.iter().zip(&traced) {
            by_todo[i as usize] = v;
        }
        let mut rest = by_todo.into_iter();
        cached
            .into_iter()
            .map(|c| c.unwrap_or_else(|| rest.next().unwrap_or(false)))
            .collect()
    }

    fn contains(&self, p: DVec3) -> bool {
        match self.method {
            PmcMethod::Winding => self.winding_number(p) > 0.5,
            _ => match &self.cache {
                Some(cache) => match cache.lookup(p) {
                    (CellState::Outside, _) => false,
                    (CellState::Inside, _) => true,
                    (CellState::SurfaceOutside, c) => self.parity_from(c, false, p),
                    (CellState::SurfaceInside, c) => self.parity_from(c, true, p),
                    (CellState::Surface, _) => self.parity_contains(p),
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
    /// No triangle touches the cell, which is outside.
    Outside = 0,
    /// No triangle touches the cell, which is inside.
    Inside = 1,
    /// Triangles may touch the cell; its centre, clear of them, is outside.
    SurfaceOutside = 2,
    /// Triangles may touch the cell; its centre, clear of them, is inside.
    SurfaceInside = 3,
    /// The centre lies on (or within rounding of) a triangle's plane: cast a full ray.
    Surface = 4,
}

/// A coarse grid of cubes over the mesh box, each with the state of its centre.
///
/// A point in a cell no triangle touches has the cell's state. A point in a cell the surface
/// passes through has the centre's state flipped once per crossing of the short segment from the
/// centre to it, which meets only the few triangles near the cell.
#[derive(Clone, Debug)]
struct CellCache {
    origin: DVec3,
    /// Cell size.
    h: f64,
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
        let dims = [0, 1, 2].map(|a| ((ext[a] / h).ceil() as usize).clamp(1, 129));
        let n = dims[0] * dims[1] * dims[2];
        let idx = |i: usize, j: usize, k: usize| i + dims[0] * (j + dims[1] * k);
        // Mark (bit 0) every cell a triangle may touch: the cells its box overlaps (with a sliver
        // of slack), filtered by the plane test; and (bit 1) cells whose centre is within rounding
        // of such a triangle's plane, where the centre's state cannot be trusted.
        const TOUCHED: u8 = 1;
        const UNSAFE: u8 = 2;
        let marks: Vec<AtomicU8> = (0..n).map(|_| AtomicU8::new(0)).collect();
        solid
            .bvh
            .tris
            .par_iter()
            .with_min_len(1024)
            .for_each(|tri| {
                let tb = Aabb::of_points(tri);
                let lo = ((tb.min - min) / h - DVec3::splat(1e-6)).floor();
                let hi = ((tb.max - min) / h + DVec3::splat(1e-6)).floor();
                let clamp = |v: f64, d: usize| (v.max(0.0) as usize).min(d - 1);
                let (i0, i1) = (clamp(lo.x, dims[0]), clamp(hi.x, dims[0]));
                let (j0, j1) = (clamp(lo.y, dims[1]), clamp(hi.y, dims[1]));
                let (k0, k1) = (clamp(lo.z, dims[2]), clamp(hi.z, dims[2]));
                let nrm = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
                let clear = 1e-9 * h * nrm.length();
                for k in k0..=k1 {
                    for j in j0..=j1 {
                        for i in i0..=i1 {
                            let cmin = min + DVec3::new(i as f64, j as f64, k as f64) * h;
                            let cell = Aabb {
                                min: cmin,
                                max: cmin + DVec3::splat(h),
                            };
                            if cell_touches_triangle(&cell, tri, nrm) {
                                let off = nrm.dot(cell.center() - tri[0]).abs();
                                let m = if off > clear {
                                    TOUCHED
                                } else {
                                    TOUCHED | UNSAFE
                                };
                                marks[idx(i, j, k)].fetch_or(m, Ordering::Relaxed);
                            }
                        }
                    }
                }
            });
        // The state of every centre, by one ray along each row of cells.
        let centres = GridSpec {
            origin: min,
            spacing: h,
            dims,
        };
        let inside = solid.voxelize_rows(centres).cells;
        let state = marks
            .into_iter()
            .zip(inside)
            .map(|(m, inside)| match (m.into_inner(), inside) {
                (0, false) => CellState::Outside,
                (0, true) => CellState::Inside,
                (TOUCHED, false) => CellState::SurfaceOutside,
                (TOUCHED, true) => CellState::SurfaceInside,
                _ => CellState::Surface,
            })
            .collect();
        CellCache {
            origin: min,
            h,
            dims,
            state,
        }
    }

    /// The state of the cell holding `p` and that cell's centre (`Outside` beyond the grid).
    #[inline]
    fn lookup(&self, p: DVec3) -> (CellState, DVec3) {
        let q = (p - self.origin) / self.h;
        if !(q.x >= 0.0 && q.y >= 0.0 && q.z >= 0.0) {
            return (CellState::Outside, p);
        }
        let (i, j, k) = (q.x as usize, q.y as usize, q.z as usize);
        if i >= self.dims[0] || j >= self.dims[1] || k >= self.dims[2] {
            return (CellState::Outside, p);
        }
        let centre = self.origin + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * self.h;
        (
            self.state[i + self.dims[0] * (j + self.dims[1] * k)],
            centre,
        )
    }
}

/// Indices of `points` sorted along a Z-order curve over `bounds` (points outside are clamped).
fn morton_order(points: &[DVec3], bounds: &Aabb) -> Vec<u32> {
    morton_keys(points, bounds)
        .into_iter()
        .map(|k| k.1)
        .collect()
}

/// (Morton code, index) of each point, 21 bits per axis over `bounds` (outside clamped), sorted by code.
fn morton_keys(points: &[DVec3], bounds: &Aabb) -> Vec<(u64, u32)> {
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
    keyed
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
                m.vertices
                    .push(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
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
    fn crossings_are_signed_by_the_normal() {
        // The triangle's normal is +z; the winding number drops by one crossing it along +z.
        let m = TriMesh {
            vertices: vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
            ],
            triangles: vec![[0, 1, 2]],
        };
        let s = MeshSolid::new(&m, PmcMethod::Winding).unwrap();
        let (lo, hi) = (DVec3::new(0.2, 0.3, -1.0), DVec3::new(0.2, 0.3, 1.0));
        assert_eq!(s.signed_crossings(lo, hi), Some(-1));
        assert_eq!(s.signed_crossings(hi, lo), Some(1));
        assert_eq!(s.signed_crossings(lo, DVec3::new(0.2, 0.3, -0.5)), Some(0));
        // Ending on the surface, or through an edge, is left undecided.
        assert_eq!(s.signed_crossings(lo, DVec3::new(0.2, 0.3, 0.0)), None);
        assert_eq!(
            s.signed_crossings(DVec3::new(0.5, 0.0, -1.0), DVec3::new(0.5, 0.0, 1.0)),
            None
        );
        let (above, below) = (DVec3::new(0.2, 0.3, 1e-7), DVec3::new(0.2, 0.3, -1e-7));
        let jump = s.winding_number_exact(above) - s.winding_number_exact(below);
        assert!((jump - -1.0).abs() < 1e-6, "jump {jump}");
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
        let hits: Vec<Hit> = solid
            .bvh
            .tris
            .iter()
            .map(|t| ray.intersect(t, f64::INFINITY))
            .collect();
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

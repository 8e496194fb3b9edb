//! Ray parity for closed, manifold, consistently oriented meshes, and its index: a coarse grid
//! of cubes caching the state of every cube's centre.
//!
//! A ray in a fixed, slightly irrational direction is traversed through the BVH and tested
//! against triangles with the watertight test (`super::ray`); a ray that meets an edge or a
//! vertex exactly is cast again in another direction. The cache ([`ParityIndex`]) holds the state
//! of every cube's centre, found with one ray per row of cubes: a point in a cube no triangle
//! touches needs no ray at all, and a point in a cube the surface passes through needs only the
//! short segment from the centre, whose crossings flip the centre's state.

use std::sync::atomic::{AtomicU8, Ordering};

use glam::DVec3;
use rayon::prelude::*;

use super::MeshSolid;
use super::ray::{Hit, WatertightRay};
use super::winding::winding_number_exact;
use crate::geom::bvh::TriangleBvh;
use crate::geom::grid::{GridSpec, Occupancy};
use crate::geom::mesh::Aabb;

/// The main ray direction and its fallbacks: unit vectors in no axis plane.
const RAY_DIRS: [[f64; 3]; 4] = [
    [0.5773502691896258, 0.6180339887498949, 0.5338118741358502],
    [-0.3819660112501051, 0.8090169943749475, -0.4472135954999579],
    [0.7236067977499789, -0.2360679774997897, 0.6490711984999862],
    [-0.6180339887498949, -0.5773502691896258, 0.5338118741358502],
];

impl MeshSolid {
    /// Parity of the number of surface crossings of a ray from `p` (inside when odd).
    /// Points on the surface count as inside.
    pub fn parity_contains(&self, p: DVec3) -> bool {
        parity_contains(&self.bvh, p)
    }

    /// Whether `p` is inside, given that `c` (clear of the surface) is inside or not: the state
    /// flips at each crossing of the segment from `c` to `p`. Falls back to a full ray when the
    /// segment meets an edge or vertex exactly or `p` is on (or within rounding of) the surface.
    pub(super) fn parity_from(&self, c: DVec3, inside: bool, p: DVec3) -> bool {
        match self.signed_crossings(c, p) {
            // An odd number of crossings has an odd signed sum.
            Some(net) => inside != (net % 2 != 0),
            None => self.parity_contains(p),
        }
    }
}

/// [`MeshSolid::parity_contains`] over the triangles of `bvh`.
fn parity_contains(bvh: &TriangleBvh, p: DVec3) -> bool {
    if !bvh.bounds().contains(p) {
        return false;
    }
    for d in RAY_DIRS {
        match ray_parity(bvh, p, DVec3::from_array(d), f64::INFINITY) {
            Some(inside) => return inside,
            None => continue,
        }
    }
    // Every direction was degenerate (practically impossible): decide by winding number.
    winding_number_exact(bvh, p) > 0.5
}

/// Parity of crossings along `o + t d`, `0 < t <= t_max`; `None` when degenerate.
fn ray_parity(bvh: &TriangleBvh, o: DVec3, d: DVec3, t_max: f64) -> Option<bool> {
    let ray = WatertightRay::new(o, d);
    let mut odd = false;
    let mut degenerate = false;
    let mut on_surface = false;
    bvh.ray_leaves(o, d, t_max, |slot| {
        match ray.intersect(&bvh.tris[slot], t_max) {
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
/// ray meets an edge or vertex exactly falls back to per-centre queries by `fallback`.
pub(super) fn voxelize_rows<F>(bvh: &TriangleBvh, spec: GridSpec, fallback: F) -> Occupancy
where
    F: Fn(DVec3) -> bool + Sync,
{
    let [nx, ny, _] = spec.dims;
    let b = bvh.bounds();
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
        bvh.ray_leaves(o, DVec3::X, f64::INFINITY, |slot| {
            match ray.intersect_t(&bvh.tris[slot], f64::INFINITY) {
                (Hit::Miss, _) => {}
                (Hit::Cross, t) => ts.push(x0 + t),
                _ => clean = false,
            }
            clean
        });
        if !clean {
            for (i, v) in out.iter_mut().enumerate() {
                *v = fallback(spec.center(i, j, k));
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

/// Whether each cell centre of `spec` is inside, as [`voxelize_rows`] finds it, but with the
/// crossings of every row's ray found from the triangles: each is tested only against the rows
/// whose centre line passes through its box, instead of one BVH traversal per row. A row whose ray
/// meets an edge or vertex exactly is decided centre by centre with a full ray.
#[cfg(test)]
fn centre_states(bvh: &TriangleBvh, spec: GridSpec) -> Vec<bool> {
    let rows = Rows::new(bvh, spec);
    let (hits, bad) = bvh
        .tris
        .par_iter()
        .with_min_len(1024)
        .fold(Crossings::default, |mut found, tri| {
            let lo = tri[0].min(tri[1]).min(tri[2]);
            let hi = tri[0].max(tri[1]).max(tri[2]);
            rows.cross(tri, lo, hi, &mut found);
            found
        })
        .reduce(Crossings::default, Crossings::join)
        .into_parts();
    rows.states(bvh, hits, bad)
}

/// Crossings of row rays found so far: (row, x) of each proper crossing, and the rows whose ray
/// meets an edge or vertex exactly.
#[derive(Default)]
struct Crossings {
    hits: Vec<(u32, f64)>,
    bad: Vec<u32>,
}

impl Crossings {
    fn join(mut self, o: Crossings) -> Crossings {
        self.hits.extend(o.hits);
        self.bad.extend(o.bad);
        self
    }

    fn into_parts(self) -> (Vec<(u32, f64)>, Vec<u32>) {
        (self.hits, self.bad)
    }
}

/// The rows of cell centres of a grid, each with its ray along +x from `x0`, left of the mesh.
struct Rows {
    spec: GridSpec,
    x0: f64,
    eps: f64,
    inv_h: f64,
}

impl Rows {
    fn new(bvh: &TriangleBvh, spec: GridSpec) -> Rows {
        let h = spec.spacing;
        Rows {
            spec,
            x0: bvh.bounds().min.x.min(spec.origin.x) - h,
            eps: 1e-6 * h,
            inv_h: 1.0 / h,
        }
    }

    /// Rows of centres whose y (or z) lies in [lo - eps, hi + eps]: first, last, whether any.
    #[inline]
    fn span(&self, lo: f64, hi: f64, o: f64, n: usize) -> (usize, usize, bool) {
        // (A product by 1/h rounds differently from the quotient by h, far inside `eps`.)
        let a = ceil((lo - self.eps - o) * self.inv_h - 0.5).max(0.0);
        let b = floor((hi + self.eps - o) * self.inv_h - 0.5).min(n as f64 - 1.0);
        (a as usize, b as usize, a <= b)
    }

    /// Test `tri` (its box `lo`..`hi`) against the rays of the rows that pass through its box.
    #[inline]
    fn cross(&self, tri: &[DVec3; 3], lo: DVec3, hi: DVec3, found: &mut Crossings) {
        let spec = &self.spec;
        let [_, ny, nz] = spec.dims;
        let (j0, j1, jy) = self.span(lo.y, hi.y, spec.origin.y, ny);
        let (k0, k1, kz) = self.span(lo.z, hi.z, spec.origin.z, nz);
        if !(jy && kz) {
            return;
        }
        // (Exclusive ranges: an inclusive one costs a flag test per step in the inner loops.)
        for k in k0..k1 + 1 {
            for j in j0..j1 + 1 {
                let c = spec.center(0, j, k);
                let ray = WatertightRay::new(DVec3::new(self.x0, c.y, c.z), DVec3::X);
                let row = (j + ny * k) as u32;
                match ray.intersect_t(tri, f64::INFINITY) {
                    (Hit::Miss, _) => {}
                    (Hit::Cross, t) => found.hits.push((row, self.x0 + t)),
                    _ => found.bad.push(row),
                }
            }
        }
    }

    /// Whether each centre is inside, from all crossings of the rows' rays.
    fn states(&self, bvh: &TriangleBvh, mut hits: Vec<(u32, f64)>, mut bad: Vec<u32>) -> Vec<bool> {
        let spec = self.spec;
        let [nx, ny, _] = spec.dims;
        hits.par_sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        bad.sort_unstable();
        bad.dedup();
        let mut cells = vec![false; spec.len()];
        cells.par_chunks_mut(nx).enumerate().for_each(|(row, out)| {
            let (j, k) = (row % ny, row / ny);
            if bad.binary_search(&(row as u32)).is_ok() {
                for (i, v) in out.iter_mut().enumerate() {
                    *v = parity_contains(bvh, spec.center(i, j, k));
                }
                return;
            }
            let a = hits.partition_point(|h| (h.0 as usize) < row);
            let b = hits.partition_point(|h| (h.0 as usize) <= row);
            let ts = &hits[a..b];
            let mut next = 0;
            for (i, v) in out.iter_mut().enumerate() {
                let x = spec.center(i, j, k).x;
                while next < ts.len() && ts[next].1 < x {
                    next += 1;
                }
                *v = next % 2 == 1;
            }
        });
        cells
    }
}

/// State of a cell of the cache grid.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
#[repr(u8)]
pub(super) enum CellState {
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
pub(super) struct ParityIndex {
    origin: DVec3,
    /// Cell size.
    h: f64,
    dims: [usize; 3],
    state: Vec<CellState>,
}

impl ParityIndex {
    /// Build the cache over the triangles of `bvh`.
    pub(super) fn build(bvh: &TriangleBvh) -> ParityIndex {
        let mut lp = crate::geom::Lap::new("cubes");
        let (min, h, dims) = cache_grid(bvh);
        let n = dims[0] * dims[1] * dims[2];
        let marks: Vec<AtomicU8> = (0..n).map(|_| AtomicU8::new(0)).collect();
        let centres = GridSpec {
            origin: min,
            spacing: h,
            dims,
            planar: false,
        };
        let rows = Rows::new(bvh, centres);
        lp.lap("alloc marks");
        // One pass over the triangles marks the cells and finds the crossings of the rows of
        // centres (whose states come from one ray along each row of cells).
        let (hits, bad) = bvh
            .tris
            .par_iter()
            .with_min_len(1024)
            .fold(Crossings::default, |mut found, tri| {
                let tb = Aabb::of_points(tri);
                mark_cells(tri, &tb, min, h, dims, &marks);
                rows.cross(tri, tb.min, tb.max, &mut found);
                found
            })
            .reduce(Crossings::default, Crossings::join)
            .into_parts();
        lp.lap("marks+rows");
        let inside = rows.states(bvh, hits, bad);
        lp.lap("centre_states");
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
        lp.lap("state");
        ParityIndex {
            origin: min,
            h,
            dims,
            state,
        }
    }

    /// The state of the cell holding `p` and that cell's centre (`Outside` beyond the grid).
    #[inline]
    pub(super) fn lookup(&self, p: DVec3) -> (CellState, DVec3) {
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

/// The cache grid over the triangles of `bvh`: its lower corner, cell size and cells per axis
/// (about 8 cells per triangle, at most 128 along an axis, over the box padded by a sliver).
fn cache_grid(bvh: &TriangleBvh) -> (DVec3, f64, [usize; 3]) {
    let b = bvh.bounds();
    let size = b.size().max(DVec3::splat(1e-300));
    let pad = size * 1e-6 + DVec3::splat(1e-12 * size.max_element());
    let min = b.min - pad;
    let ext = size + 2.0 * pad;
    let target = (8 * bvh.tris.len()).clamp(4096, 1 << 21) as f64;
    let h = (ext.x * ext.y * ext.z / target)
        .cbrt()
        .max(ext.max_element() / 128.0);
    let dims = [0, 1, 2].map(|a| ((ext[a] / h).ceil() as usize).clamp(1, 129));
    (min, h, dims)
}

/// A cell a triangle may touch (bit 0 of its mark).
const TOUCHED: u8 = 1;
/// A cell whose centre is within rounding of the plane of a triangle touching it (bit 1), so
/// that the centre's state cannot be trusted.
const UNSAFE: u8 = 2;

/// Mark the cells of the grid (corner `min`, cell size `h`) that `tri` (its box `tb`) may touch
/// ([`touched_cells`]), and those whose centre is within rounding of its plane as unsafe.
#[inline]
fn mark_cells(
    tri: &[DVec3; 3],
    tb: &Aabb,
    min: DVec3,
    h: f64,
    dims: [usize; 3],
    marks: &[AtomicU8],
) {
    touched_cells(tri, tb, min, h, dims, |cell, near_plane| {
        let m = if near_plane {
            TOUCHED | UNSAFE
        } else {
            TOUCHED
        };
        // Most cells are marked already by the triangle before (triangles come in Z order):
        // read before the locked write.
        let at = &marks[cell];
        if at.load(Ordering::Relaxed) & m != m {
            at.fetch_or(m, Ordering::Relaxed);
        }
    });
}

/// Visit each cell of the grid (corner `min`, cell size `h`, `dims` cells) that `tri` (its box
/// `tb`) may touch: the cells its box overlaps (with a sliver of slack), filtered by the plane
/// test ([`cell_touches_triangle`]); with the cell's index and whether its centre is within
/// rounding of the triangle's plane.
#[inline]
pub(super) fn touched_cells(
    tri: &[DVec3; 3],
    tb: &Aabb,
    min: DVec3,
    h: f64,
    dims: [usize; 3],
    mut visit: impl FnMut(usize, bool),
) {
    // (A product by 1/h rounds differently from the quotient by h, far inside the slack. The
    // cell of a coordinate is its floor, clamped to the grid: for the clamped value, the
    // conversion's truncation is the floor.)
    let inv = 1.0 / h;
    let lo = ((tb.min - min) * inv - DVec3::splat(1e-6)).to_array();
    let hi = ((tb.max - min) * inv + DVec3::splat(1e-6)).to_array();
    let clamp = |v: f64, d: usize| (v.max(0.0) as usize).min(d - 1);
    let (i0, i1) = (clamp(lo[0], dims[0]), clamp(hi[0], dims[0]));
    let (j0, j1) = (clamp(lo[1], dims[1]), clamp(hi[1], dims[1]));
    let (k0, k1) = (clamp(lo[2], dims[2]), clamp(hi[2], dims[2]));
    let nrm = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
    let clear = 1e-9 * h * nrm.length();
    // The box lies in one cell, a sliver inside its faces: the triangle touches that cell (the
    // plane test could only pass).
    let one = i0 == i1 && j0 == j1 && k0 == k1;
    // (Exclusive ranges: an inclusive one costs a flag test per step.)
    for k in k0..k1 + 1 {
        for j in j0..j1 + 1 {
            for i in i0..i1 + 1 {
                let cmin = min + DVec3::new(i as f64, j as f64, k as f64) * h;
                let cell = Aabb {
                    min: cmin,
                    max: cmin + DVec3::splat(h),
                };
                if one || cell_touches_triangle(&cell, tb, tri, nrm) {
                    let off = nrm.dot(cell.center() - tri[0]).abs();
                    // (A NaN offset counts as near.)
                    visit(
                        i + dims[0] * (j + dims[1] * k),
                        off <= clear || off.is_nan(),
                    );
                }
            }
        }
    }
}

/// `x.floor()`, without the call to the C library that baseline x86-64 makes of it: through the
/// integer conversion, exact below 2^52 in magnitude (NaN and larger values go the plain way).
#[inline]
fn floor(x: f64) -> f64 {
    if x.abs() < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        if t > x { t - 1.0 } else { t }
    } else {
        x.floor()
    }
}

/// `x.ceil()` as [`floor`] does it (but for the sign of a zero result, which no caller tells apart).
#[inline]
fn ceil(x: f64) -> f64 {
    if x.abs() < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        if t < x { t + 1.0 } else { t }
    } else {
        x.ceil()
    }
}

/// Conservative triangle–box overlap: bounding boxes (`tb` the triangle's) overlap and the
/// triangle's plane meets the box.
pub(super) fn cell_touches_triangle(cell: &Aabb, tb: &Aabb, tri: &[DVec3; 3], nrm: DVec3) -> bool {
    let eps = cell.size() * 1e-9;
    let grown = Aabb {
        min: cell.min - eps,
        max: cell.max + eps,
    };
    if !tb.overlaps(&grown) {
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
    use crate::geom::mesh::TriMesh;
    use crate::geom::pmc::PmcMethod;
    use crate::geom::solid::Solid;
    use crate::geom::validate::MeshReport;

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

    /// The mark of `cell` from `tri` (normal `nrm`, plane clearance `clear`) by the full test:
    /// 0, [`TOUCHED`], or [`TOUCHED`] | [`UNSAFE`].
    fn reference_mark(cell: &Aabb, tri: &[DVec3; 3], nrm: DVec3, clear: f64) -> u8 {
        if !cell_touches_triangle(cell, &Aabb::of_points(tri), tri, nrm) {
            0
        } else if nrm.dot(cell.center() - tri[0]).abs() > clear {
            TOUCHED
        } else {
            TOUCHED | UNSAFE
        }
    }

    /// The cache's states as they were found before the cells were marked in the same pass as
    /// the rows were crossed: marks in a pass of their own (each cell's overlap test from the
    /// triangle's box afresh, every mark a locked write), then the centres' states.
    fn states_by_separate_passes(bvh: &TriangleBvh) -> Vec<CellState> {
        let (min, h, dims) = cache_grid(bvh);
        let n = dims[0] * dims[1] * dims[2];
        let marks: Vec<AtomicU8> = (0..n).map(|_| AtomicU8::new(0)).collect();
        for tri in &bvh.tris {
            let tb = Aabb::of_points(tri);
            let lo = ((tb.min - min) / h - DVec3::splat(1e-6)).floor();
            let hi = ((tb.max - min) / h + DVec3::splat(1e-6)).floor();
            let clamp = |v: f64, d: usize| (v.max(0.0) as usize).min(d - 1);
            let nrm = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
            let clear = 1e-9 * h * nrm.length();
            for k in clamp(lo.z, dims[2])..=clamp(hi.z, dims[2]) {
                for j in clamp(lo.y, dims[1])..=clamp(hi.y, dims[1]) {
                    for i in clamp(lo.x, dims[0])..=clamp(hi.x, dims[0]) {
                        let cmin = min + DVec3::new(i as f64, j as f64, k as f64) * h;
                        let cell = Aabb {
                            min: cmin,
                            max: cmin + DVec3::splat(h),
                        };
                        let m = reference_mark(&cell, tri, nrm, clear);
                        marks[i + dims[0] * (j + dims[1] * k)].fetch_or(m, Ordering::Relaxed);
                    }
                }
            }
        }
        let spec = GridSpec {
            origin: min,
            spacing: h,
            dims,
            planar: false,
        };
        marks
            .into_iter()
            .zip(centre_states(bvh, spec))
            .map(|(m, inside)| match (m.into_inner(), inside) {
                (0, false) => CellState::Outside,
                (0, true) => CellState::Inside,
                (TOUCHED, false) => CellState::SurfaceOutside,
                (TOUCHED, true) => CellState::SurfaceInside,
                _ => CellState::Surface,
            })
            .collect()
    }

    /// A closed UV sphere of radius `r` about `c`.
    fn uv_sphere(n_lat: usize, n_lon: usize, r: f64, c: DVec3) -> TriMesh {
        let mut v = vec![c + r * DVec3::Z];
        for i in 1..n_lat {
            let th = std::f64::consts::PI * i as f64 / n_lat as f64;
            for j in 0..n_lon {
                let ph = 2.0 * std::f64::consts::PI * j as f64 / n_lon as f64;
                v.push(c + r * DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()));
            }
        }
        v.push(c - r * DVec3::Z);
        let s = |i: usize, j: usize| (1 + (i - 1) * n_lon + j % n_lon) as u32;
        let mut t = Vec::new();
        for j in 0..n_lon {
            t.push([0, s(1, j), s(1, j + 1)]);
        }
        for i in 1..n_lat - 1 {
            for j in 0..n_lon {
                t.push([s(i, j), s(i + 1, j), s(i + 1, j + 1)]);
                t.push([s(i, j), s(i + 1, j + 1), s(i, j + 1)]);
            }
        }
        let last = (v.len() - 1) as u32;
        for j in 0..n_lon {
            t.push([last, s(n_lat - 1, j + 1), s(n_lat - 1, j)]);
        }
        TriMesh::new(v, t).unwrap()
    }

    #[test]
    fn marking_cells_while_crossing_rows_gives_the_states_of_separate_passes() {
        let mut spheres = uv_sphere(60, 120, 1.0, DVec3::ZERO);
        spheres.append(&uv_sphere(30, 50, 0.4, DVec3::new(0.3, -0.2, 0.1)));
        let mut seen = Vec::new();
        for mesh in [lattice_cube(4), lattice_cube(9), spheres] {
            let bvh = TriangleBvh::new(&mesh);
            let index = ParityIndex::build(&bvh);
            let reference = states_by_separate_passes(&bvh);
            assert_eq!(index.state, reference);
            seen.extend(index.state);
        }
        // Every kind of cell occurs, so the comparison can fail.
        for kind in [
            CellState::Outside,
            CellState::Inside,
            CellState::SurfaceOutside,
            CellState::SurfaceInside,
        ] {
            assert!(seen.contains(&kind), "{kind:?}");
        }
    }

    #[test]
    fn each_triangle_marks_the_cells_that_the_full_test_marks() {
        // Triangles inside one cell (the fast path), across cells, on cell faces, and with
        // a cell centre in their plane (unsafe).
        let mut mesh = uv_sphere(20, 40, 1.0, DVec3::ZERO);
        mesh.append(&uv_sphere(60, 120, 0.1, DVec3::new(0.31, 0.22, -0.13)));
        mesh.append(&lattice_cube(3));
        let bvh = TriangleBvh::new(&mesh);
        let (min, h, dims) = cache_grid(&bvh);
        let marks: Vec<AtomicU8> = (0..dims[0] * dims[1] * dims[2])
            .map(|_| AtomicU8::new(0))
            .collect();
        // Triangles in the plane z = const of a cell centre, inside that cell and across cells.
        let mut tris = bvh.tris.clone();
        for (at, d) in [
            ([3, 4, 5], 0.1),
            ([7, 2, 6], 0.1),
            ([5, 5, 5], 0.7),
            ([2, 8, 3], 1.6),
        ] {
            let c = min + (DVec3::new(at[0] as f64, at[1] as f64, at[2] as f64) + 0.5) * h;
            let e = d * h;
            tris.push([
                c + DVec3::new(-e, -e, 0.0),
                c + DVec3::new(e, -0.5 * e, 0.0),
                c + DVec3::new(0.2 * e, e, 0.0),
            ]);
        }
        let (mut fast, mut unsafe_cells) = (0, 0);
        for tri in &tris {
            let tb = Aabb::of_points(tri);
            mark_cells(tri, &tb, min, h, dims, &marks);
            let lo = ((tb.min - min) / h - DVec3::splat(2.0)).floor();
            let hi = ((tb.max - min) / h + DVec3::splat(2.0)).floor();
            let clamp = |v: f64, d: usize| (v.max(0.0) as usize).min(d - 1);
            let nrm = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
            let clear = 1e-9 * h * nrm.length();
            let mut cells = 0;
            for k in clamp(lo.z, dims[2])..=clamp(hi.z, dims[2]) {
                for j in clamp(lo.y, dims[1])..=clamp(hi.y, dims[1]) {
                    for i in clamp(lo.x, dims[0])..=clamp(hi.x, dims[0]) {
                        let cmin = min + DVec3::new(i as f64, j as f64, k as f64) * h;
                        let cell = Aabb {
                            min: cmin,
                            max: cmin + DVec3::splat(h),
                        };
                        let want = reference_mark(&cell, tri, nrm, clear);
                        let at = &marks[i + dims[0] * (j + dims[1] * k)];
                        assert_eq!(
                            at.swap(0, Ordering::Relaxed),
                            want,
                            "{tri:?} cell {i} {j} {k}"
                        );
                        cells += (want != 0) as usize;
                        unsafe_cells += (want & UNSAFE != 0) as usize;
                    }
                }
            }
            fast += (cells == 1 && Aabb::of_points(tri).size().max_element() < 0.5 * h) as usize;
        }
        // Both paths and both marks occur, so the comparison can fail.
        assert!(fast * 5 > tris.len(), "{fast} of {}", tris.len());
        assert!(unsafe_cells >= 4, "{unsafe_cells}");
    }

    #[test]
    fn floor_and_ceil_by_integer_conversion_agree_with_the_library() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut values = vec![
            0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5e15, -2.5e15, 4.6e15, 1e300,
        ];
        values.extend([
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
        ]);
        for _ in 0..100_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let scale = [1.0, 1e3, 1e-3, 1e9, 4.5e15][(s % 5) as usize];
            let x = ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * scale;
            values.extend([x, x.floor(), x.floor() + 0.5, -x]);
            values.push(f64::from_bits(x.to_bits() + 1));
        }
        for x in values {
            // Equal, or both zero (the sign of zero is not kept), or both NaN.
            let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
            assert!(same(floor(x), x.floor()), "floor {x}");
            assert!(same(ceil(x), x.ceil()), "ceil {x}");
        }
    }

    #[test]
    fn row_states_from_triangles_match_a_traversal_per_row() {
        let mesh = lattice_cube(4);
        let bvh = TriangleBvh::new(&mesh);
        // Centres on the lattice (rows through edges and vertices: degenerate) and off it.
        for (origin, h) in [(-1.25, 0.5), (-0.9, 0.37), (-1.0, 0.25)] {
            let spec = GridSpec::new(DVec3::splat(origin), h, [17, 15, 13]).unwrap();
            let plain = voxelize_rows(&bvh, spec, |p| parity_contains(&bvh, p)).cells;
            assert_eq!(centre_states(&bvh, spec), plain, "origin {origin}, h {h}");
        }
    }
}

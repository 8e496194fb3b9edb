//! Closed, oriented, manifold isosurfaces of scalar and occupancy grids (marching tetrahedra).
//!
//! **Samples.** The value of cell `(i, j, k)` is a sample at its centre,
//! [`GridSpec::center`]. The samples are the vertices of a lattice; every lattice cube is split
//! into the same six tetrahedra (the Freudenthal/Kuhn split along the `(1,1,1)` diagonal), so
//! neighbouring cubes agree on their shared faces and the tetrahedra form one simplicial
//! complex.
//!
//! **Inside** is `value >= level` (as [`ScalarField::threshold`]); NaN is outside. For a signed
//! distance that is negative inside, pass its negation. An [`Occupancy`] is the 0/1 field at
//! level 0.5.
//!
//! **Closed by construction.** The lattice is padded by one ring of samples that are outside,
//! so the surface never runs off the grid. A crossing on an edge to a padding sample is put at
//! the edge's midpoint, which lies on the grid's bounding box: material touching the box is cut
//! flat by it. Inside every tetrahedron with a sign change the surface is one triangle (one
//! vertex on the other side) or one quadrilateral split along its shorter diagonal (two and
//! two). The surface is the level set of a piecewise-linear function at a value no vertex takes
//! (values equal to the level count as inside), so it is a closed 2-manifold (every edge in
//! two triangles, every vertex's triangles one fan), and vertices are welded exactly by keying
//! them on the lattice edge they lie on. Triangles are oriented combinatorially from the
//! tetrahedron's orientation, so normals point from inside to outside and the signed volume is
//! positive.
//!
//! **No degenerate triangles.** The crossing parameter on an edge is clamped to
//! `[CLAMP, 1 - CLAMP]`, so no surface vertex sits on a sample and every triangle has an area of
//! at least about `CLAMP^2 * spacing^2`.
//!
//! **Planar grids** (`dims[2] == 1`) are contoured in 2D and extruded to one layer (`planar`).

mod planar;

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geom::grid::{GridSpec, Occupancy, ScalarField};
use crate::geom::mesh::TriMesh;
use planar::extract_planar;

/// Crossings are kept at least this fraction of an edge away from its ends.
pub const CLAMP: f64 = 1e-3;

/// The isosurface `{value = level}` of `field`, bounding `{value >= level}`, as a closed,
/// outward-oriented, 2-manifold mesh in world coordinates. Empty when no cell is inside.
pub fn isosurface(field: &ScalarField, level: f64) -> Result<TriMesh> {
    if field.values.len() != field.spec.len() {
        return Err(Error::Invalid(format!(
            "scalar field has {} values but its grid {:?} has {} cells",
            field.values.len(),
            field.spec.dims,
            field.spec.len()
        )));
    }
    if !level.is_finite() {
        return Err(Error::Invalid(format!(
            "isosurface level {level} must be finite"
        )));
    }
    let src = Scalar {
        values: &field.values,
        level,
    };
    extract(&field.spec, &src)
}

/// The z range `[z0, z0 + thickness]` of a 2D part's plate on the planar grid `spec`: from the
/// grid's plane (its cell centres' `z`, where the problem is evaluated) up by the part's
/// thickness. Every 3D mesh of a 2D part spans it ([`map_z`]), so all of one problem's meshes
/// have the same z extent.
pub fn plate_z(spec: &GridSpec, thickness: f64) -> [f64; 2] {
    let z0 = spec.origin.z + 0.5 * spec.spacing;
    [z0, z0 + thickness]
}

/// Map the mesh's `z` affinely from the range `from` onto `to` (`[min, max]`, both increasing):
/// the one-layer extrusion of a planar isosurface (`[origin.z, origin.z + spacing]`) onto the
/// part's plate ([`plate_z`]), or a plate back onto the grid's layer. The outline is unchanged
/// and the mesh stays closed and outward-oriented (a map of positive determinant).
pub fn map_z(mesh: &mut TriMesh, from: [f64; 2], to: [f64; 2]) {
    let s = (to[1] - to[0]) / (from[1] - from[0]);
    for p in &mut mesh.vertices {
        p.z = to[0] + (p.z - from[0]) * s;
    }
}

/// The boundary of the occupied cells, as the 0.5 isosurface of the 0/1 occupancy field:
/// closed, outward-oriented and 2-manifold even where cells touch only at an edge or a corner.
/// Empty when no cell is occupied.
pub fn occupancy_surface(occ: &Occupancy) -> Result<TriMesh> {
    if occ.cells.len() != occ.spec.len() {
        return Err(Error::Invalid(format!(
            "occupancy has {} cells but its grid {:?} has {}",
            occ.cells.len(),
            occ.spec.dims,
            occ.spec.len()
        )));
    }
    extract(&occ.spec, &Binary { cells: &occ.cells })
}

/// The isosurface `{value = level}` of a field given by its sides: sample `i` is inside where
/// `inside[i]`, and `value(i)` is its value, asked only of samples with a neighbour (along a
/// lattice edge) on the other side, where it must be `>= level` exactly when `inside[i]`. The
/// same mesh as [`isosurface`] of the field with those values, without the field in full.
pub fn isosurface_of_sides(
    spec: &GridSpec,
    inside: &[bool],
    value: impl Fn(usize) -> f64 + Sync,
    level: f64,
) -> Result<TriMesh> {
    if inside.len() != spec.len() {
        return Err(Error::Invalid(format!(
            "{} inside flags for a grid {:?} of {} cells",
            inside.len(),
            spec.dims,
            spec.len()
        )));
    }
    if !level.is_finite() {
        return Err(Error::Invalid(format!(
            "isosurface level {level} must be finite"
        )));
    }
    extract(
        spec,
        &Sides {
            inside,
            value,
            level,
        },
    )
}

/// What the extraction needs of a field: which samples are inside and where an edge crosses.
trait Source: Sync {
    fn inside(&self, idx: usize) -> bool;
    /// Crossing parameter from sample `a` to sample `b` (one inside, one outside), unclamped.
    fn crossing(&self, a: usize, b: usize) -> f64;
}

struct Scalar<'a> {
    values: &'a [f64],
    level: f64,
}

impl Source for Scalar<'_> {
    #[inline]
    fn inside(&self, idx: usize) -> bool {
        self.values[idx] >= self.level
    }
    #[inline]
    fn crossing(&self, a: usize, b: usize) -> f64 {
        let (va, vb) = (self.values[a], self.values[b]);
        (va - self.level) / (va - vb)
    }
}

struct Sides<'a, F> {
    inside: &'a [bool],
    value: F,
    level: f64,
}

impl<F: Fn(usize) -> f64 + Sync> Source for Sides<'_, F> {
    #[inline]
    fn inside(&self, idx: usize) -> bool {
        self.inside[idx]
    }
    #[inline]
    fn crossing(&self, a: usize, b: usize) -> f64 {
        let (va, vb) = ((self.value)(a), (self.value)(b));
        (va - self.level) / (va - vb)
    }
}

struct Binary<'a> {
    cells: &'a [bool],
}

impl Source for Binary<'_> {
    #[inline]
    fn inside(&self, idx: usize) -> bool {
        self.cells[idx]
    }
    #[inline]
    fn crossing(&self, _: usize, _: usize) -> f64 {
        0.5
    }
}

/// Clamp a crossing parameter into `[CLAMP, 1 - CLAMP]` (NaN, from infinite values, goes to 0.5).
#[inline]
fn clamp_t(t: f64) -> f64 {
    if t.is_finite() {
        t.clamp(CLAMP, 1.0 - CLAMP)
    } else {
        0.5
    }
}

/// The padded sample lattice: `n + 2` points per axis, point `p` is cell `p - 1`.
struct Lattice {
    dims: [usize; 3],
    n: [usize; 3],
    origin: DVec3,
    h: f64,
}

impl Lattice {
    fn new(spec: &GridSpec, pad_z: bool) -> Self {
        let d = spec.dims;
        Lattice {
            dims: d,
            n: [d[0] + 2, d[1] + 2, if pad_z { d[2] + 2 } else { 1 }],
            origin: spec.origin,
            h: spec.spacing,
        }
    }
    #[inline]
    fn index(&self, p: [usize; 3]) -> usize {
        p[0] + self.n[0] * (p[1] + self.n[1] * p[2])
    }
    fn len(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }
    /// Grid cell index of lattice point `p`, or `None` for a padding point.
    #[inline]
    fn cell(&self, p: [usize; 3], planar: bool) -> Option<usize> {
        let z_ok = planar || (p[2] >= 1 && p[2] <= self.dims[2]);
        if p[0] >= 1 && p[0] <= self.dims[0] && p[1] >= 1 && p[1] <= self.dims[1] && z_ok {
            let k = if planar { 0 } else { p[2] - 1 };
            Some((p[0] - 1) + self.dims[0] * ((p[1] - 1) + self.dims[1] * k))
        } else {
            None
        }
    }
    /// World position of lattice point `p` (z taken from `z` in the planar case).
    #[inline]
    fn position(&self, p: [usize; 3]) -> DVec3 {
        self.origin + (DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) - 0.5) * self.h
    }
    /// Inside flags of every lattice point (padding is outside).
    fn inside<S: Source>(&self, src: &S, planar: bool) -> Vec<bool> {
        let mut inside = vec![false; self.len()];
        let nx = self.n[0];
        inside
            .par_chunks_mut(nx)
            .enumerate()
            .for_each(|(line, row)| {
                let (j, k) = (line % self.n[1], line / self.n[1]);
                for (i, v) in row.iter_mut().enumerate() {
                    *v = self.cell([i, j, k], planar).is_some_and(|c| src.inside(c));
                }
            });
        inside
    }
    /// Crossing point on the edge from `p` to `p + d` (one inside, one outside).
    #[inline]
    fn crossing<S: Source>(&self, src: &S, p: [usize; 3], d: [usize; 3], planar: bool) -> DVec3 {
        let q = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
        let t = match (self.cell(p, planar), self.cell(q, planar)) {
            (Some(a), Some(b)) => clamp_t(src.crossing(a, b)),
            _ => 0.5,
        };
        self.position(p).lerp(self.position(q), t)
    }
}

/// Lattice edge directions (non-negative 0/1 vectors); bit `dir_code(d)` of a point's mask.
const DIRS: [[usize; 3]; 7] = [
    [1, 0, 0],
    [0, 1, 0],
    [1, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [0, 1, 1],
    [1, 1, 1],
];

#[inline]
fn dir_code(d: [usize; 3]) -> usize {
    d[0] + 2 * d[1] + 4 * d[2] - 1
}

/// The six Kuhn tetrahedra of the unit cube: the axis order of the path from (0,0,0) to
/// (1,1,1), and the sign of that permutation (the tetrahedron's orientation).
const TETS: [([usize; 3], bool); 6] = [
    ([0, 1, 2], true),
    ([1, 2, 0], true),
    ([2, 0, 1], true),
    ([0, 2, 1], false),
    ([2, 1, 0], false),
    ([1, 0, 2], false),
];

/// Whether the permutation `p` of `0..4` is even.
#[inline]
fn even(p: [usize; 4]) -> bool {
    let mut inv = 0;
    for a in 0..4 {
        for b in a + 1..4 {
            inv += (p[a] > p[b]) as usize;
        }
    }
    inv % 2 == 0
}

/// Cap the vertex count at what u32 triangle indices can address.
fn check_count(n: usize) -> Result<u32> {
    u32::try_from(n).map_err(|_| {
        Error::Invalid(format!(
            "isosurface would have {n} vertices, more than a mesh can index; use a coarser grid"
        ))
    })
}

fn extract<S: Source>(spec: &GridSpec, src: &S) -> Result<TriMesh> {
    if spec.is_planar() {
        extract_planar(spec, src)
    } else {
        extract_3d(spec, src)
    }
}

fn extract_3d<S: Source>(spec: &GridSpec, src: &S) -> Result<TriMesh> {
    let lat = Lattice::new(spec, true);
    let [nx, ny, nz] = lat.n;
    let plane = nx * ny;
    let inside = lat.inside(src, false);

    // Pass 1: per lattice point, a mask of its crossing edges (to p + d for d in DIRS).
    let mut mask = vec![0u8; lat.len()];
    let counts: Vec<usize> = mask
        .par_chunks_mut(plane)
        .enumerate()
        .map(|(k, m)| {
            let mut count = 0;
            for j in 0..ny {
                for i in 0..nx {
                    let here = inside[lat.index([i, j, k])];
                    let mut bits = 0u8;
                    for (b, d) in DIRS.iter().enumerate() {
                        let q = [i + d[0], j + d[1], k + d[2]];
                        if q[0] < nx && q[1] < ny && q[2] < nz && inside[lat.index(q)] != here {
                            bits |= 1 << b;
                        }
                    }
                    m[i + nx * j] = bits;
                    count += bits.count_ones() as usize;
                }
            }
            count
        })
        .collect();
    let mut offsets = Vec::with_capacity(nz + 1);
    offsets.push(0usize);
    for c in &counts {
        offsets.push(offsets.last().copied().unwrap_or(0) + c);
    }
    let total = offsets[nz];
    check_count(total)?;

    // Vertex ids (first crossing edge of each point) and positions, plane by plane.
    let mut base = vec![0u32; lat.len()];
    let mut vertices = vec![DVec3::ZERO; total];
    {
        let mut slices: Vec<&mut [DVec3]> = Vec::with_capacity(nz);
        let mut rest = vertices.as_mut_slice();
        for c in &counts {
            let (a, b) = rest.split_at_mut(*c);
            slices.push(a);
            rest = b;
        }
        base.par_chunks_mut(plane)
            .zip(slices.into_par_iter())
            .enumerate()
            .for_each(|(k, (b, verts))| {
                let mut next = offsets[k];
                let mut local = 0;
                for j in 0..ny {
                    for i in 0..nx {
                        let bits = mask[lat.index([i, j, k])];
                        b[i + nx * j] = next as u32;
                        for (bit, d) in DIRS.iter().enumerate() {
                            if bits & (1 << bit) != 0 {
                                verts[local] = lat.crossing(src, [i, j, k], *d, false);
                                local += 1;
                            }
                        }
                        next += bits.count_ones() as usize;
                    }
                }
            });
    }
    let vid = |p: [usize; 3], d: [usize; 3]| -> u32 {
        let idx = lat.index(p);
        let code = dir_code(d);
        base[idx] + (mask[idx] & ((1u8 << code) - 1)).count_ones()
    };

    // Pass 2: triangles, cube slab by cube slab.
    let corners: [[usize; 3]; 8] = std::array::from_fn(|c| [c & 1, (c >> 1) & 1, c >> 2]);
    let slabs: Vec<Vec<[u32; 3]>> = (0..nz - 1)
        .into_par_iter()
        .map(|k| {
            let mut tris = Vec::new();
            for j in 0..ny - 1 {
                for i in 0..nx - 1 {
                    let c0 = [i, j, k];
                    let ins: [bool; 8] = std::array::from_fn(|c| {
                        let o = corners[c];
                        inside[lat.index([i + o[0], j + o[1], k + o[2]])]
                    });
                    if ins.iter().all(|&b| b == ins[0]) {
                        continue;
                    }
                    for (perm, positive) in TETS {
                        let mut off = [[0usize; 3]; 4];
                        for s in 0..3 {
                            off[s + 1] = off[s];
                            off[s + 1][perm[s]] = 1;
                        }
                        let tin: [bool; 4] =
                            std::array::from_fn(|v| ins[off[v][0] + 2 * off[v][1] + 4 * off[v][2]]);
                        let edge = |u: usize, w: usize| -> u32 {
                            let (lo, hi) = if u < w { (u, w) } else { (w, u) };
                            let d = [0, 1, 2].map(|a| off[hi][a] - off[lo][a]);
                            let p = [0, 1, 2].map(|a| c0[a] + off[lo][a]);
                            vid(p, d)
                        };
                        emit_tet(tin, positive, &edge, &vertices, &mut tris);
                    }
                }
            }
            tris
        })
        .collect();
    let triangles = slabs.concat();
    Ok(TriMesh {
        vertices,
        triangles,
    })
}

/// Append the surface triangles of one tetrahedron with inside flags `tin` (vertices in Kuhn
/// path order; `positive` is its orientation). `edge(u, w)` is the vertex id on edge `u`–`w`.
fn emit_tet(
    tin: [bool; 4],
    positive: bool,
    edge: &impl Fn(usize, usize) -> u32,
    vertices: &[DVec3],
    tris: &mut Vec<[u32; 3]>,
) {
    let n_in = tin.iter().filter(|&&b| b).count();
    match n_in {
        1 | 3 => {
            // The vertex alone on its side, then the others, ordered to be positively oriented.
            let lone = (0..4).find(|&v| tin[v] == (n_in == 1)).unwrap_or_default();
            let mut o = [lone, 0, 0, 0];
            for (s, v) in (1..).zip((0..4).filter(|&v| v != lone)) {
                o[s] = v;
            }
            if even(o) != positive {
                o.swap(2, 3);
            }
            // (e1, e2, e3) faces away from `lone`: outward if `lone` is inside.
            let (e1, e2, e3) = (edge(o[0], o[1]), edge(o[0], o[2]), edge(o[0], o[3]));
            if n_in == 1 {
                tris.push([e1, e2, e3]);
            } else {
                tris.push([e1, e3, e2]);
            }
        }
        2 => {
            let mut o = [0usize; 4];
            let (mut a, mut c) = (0, 2);
            for (v, &is_in) in tin.iter().enumerate() {
                if is_in {
                    o[a] = v;
                    a += 1;
                } else {
                    o[c] = v;
                    c += 1;
                }
            }
            if even(o) != positive {
                o.swap(2, 3);
            }
            // With (a, b, c, d) positive, a and b inside, the quad (ac, ad, bd, bc) faces outward.
            let [a, b, c, d] = o;
            let q = [edge(a, c), edge(a, d), edge(b, d), edge(b, c)];
            let p = |i: usize| vertices[q[i] as usize];
            if p(0).distance_squared(p(2)) <= p(1).distance_squared(p(3)) {
                tris.push([q[0], q[1], q[2]]);
                tris.push([q[0], q[2], q[3]]);
            } else {
                tris.push([q[0], q[1], q[3]]);
                tris.push([q[1], q[2], q[3]]);
            }
        }
        _ => {}
    }
}
#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::geom::validate::check_closed_manifold;

    pub(super) fn spec(dims: [usize; 3], h: f64) -> GridSpec {
        GridSpec::new(DVec3::new(-0.3, 0.2, -0.1), h, dims).unwrap()
    }

    /// Closed, manifold, oriented, no tiny triangles, positive volume; returns the volume.
    pub(super) fn check_solid(mesh: &TriMesh, h: f64) -> f64 {
        check_closed_manifold(mesh).unwrap();
        mesh.check().unwrap();
        let min_area = (0..mesh.triangles.len())
            .map(|t| {
                let [a, b, c] = mesh.corners(t);
                0.5 * (b - a).cross(c - a).length()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(
            min_area > 0.1 * CLAMP * CLAMP * h * h,
            "degenerate triangle: area {min_area:e}"
        );
        let v = mesh.signed_volume();
        assert!(v > 0.0, "volume {v} not positive");
        v
    }

    fn sphere_field(r: f64, h: f64) -> ScalarField {
        // A sphere off the lattice's symmetry, with a margin of two cells.
        let c = DVec3::new(0.013, -0.021, 0.007);
        let n = (2.0 * r / h).ceil() as usize + 4;
        let origin = c - DVec3::splat(0.5 * n as f64 * h) + DVec3::new(0.17, 0.31, 0.23) * h;
        let spec = GridSpec::new(origin, h, [n, n, n]).unwrap();
        let values = (0..spec.len())
            .map(|i| r - spec.center_of(i).distance(c))
            .collect();
        ScalarField { spec, values }
    }

    #[test]
    fn sphere_volume_converges_second_order() {
        let r = 1.0;
        let exact = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        let mut errs = Vec::new();
        for n in [4.0, 8.0, 16.0, 32.0] {
            let h = r / n;
            let f = sphere_field(r, h);
            let mesh = isosurface(&f, 0.0).unwrap();
            let v = check_solid(&mesh, h);
            errs.push((v - exact).abs() / exact);
        }
        let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        eprintln!("sphere relative volume errors {errs:?}, observed orders {orders:?}");
        for o in &orders {
            assert!(*o > 1.7, "convergence order {o} below 2nd order: {errs:?}");
        }
        assert!(errs[3] < 2e-3);
    }

    #[test]
    fn single_voxel_has_marching_tet_volume() {
        // The centre sample's Kuhn star (24 tets of volume h^3/6) scaled by 1/2: h^3 / 2.
        let h = 0.5;
        let mut occ = Occupancy::filled(spec([3, 3, 3], h), false);
        occ.cells[13] = true;
        let mesh = occupancy_surface(&occ).unwrap();
        let v = check_solid(&mesh, h);
        assert!((v - 0.5 * h * h * h).abs() < 1e-12, "volume {v}");
        assert_eq!(mesh.vertices.len(), 14);
        assert_eq!(mesh.triangles.len(), 24);
        // Alone in a 1x2x2 grid (no padding of our own inside the grid): the same.
        let mut occ = Occupancy::filled(spec([1, 2, 2], h), false);
        occ.cells[3] = true;
        let v = check_solid(&occupancy_surface(&occ).unwrap(), h);
        assert!((v - 0.5 * h * h * h).abs() < 1e-12, "volume {v}");
        // A 1x1x1 grid is planar: the extruded pixel, 3/4 h^3 (see planar_grids_extrude_one_layer).
        let occ = Occupancy::filled(spec([1, 1, 1], h), true);
        let v = check_solid(&occupancy_surface(&occ).unwrap(), h);
        assert!((v - 0.75 * h * h * h).abs() < 1e-12, "volume {v}");
    }

    #[test]
    fn full_box_is_cut_by_the_grid_boundary() {
        // All cells inside: the surface is the grid box, volume of the box minus nothing at
        // the faces (crossings to padding are at midpoints, on the box) — except along the
        // box's edges and corners, which are bevelled by the triangulation.
        let h = 1.0;
        let occ = Occupancy::filled(spec([4, 5, 6], h), true);
        let mesh = occupancy_surface(&occ).unwrap();
        let v = check_solid(&mesh, h);
        assert!(v < 120.0 && v > 100.0, "volume {v}");
        let b = mesh.bounds();
        assert!((b.size() - DVec3::new(4.0, 5.0, 6.0)).abs().max_element() < 1e-12);
    }

    #[test]
    fn hard_occupancies_are_closed_manifolds() {
        let h = 0.25;
        let cases: Vec<(&str, [usize; 3], Vec<usize>)> = vec![
            ("edge-touching", [2, 2, 1], vec![0, 3]),
            ("edge-touching other diagonal", [2, 2, 1], vec![1, 2]),
            ("3D edge-touching xy", [2, 2, 2], vec![0, 3]),
            ("3D edge-touching xy other", [2, 2, 2], vec![1, 2]),
            ("3D edge-touching xz", [2, 2, 2], vec![0, 5]),
            ("3D edge-touching yz", [2, 2, 2], vec![0, 6]),
            ("3D edge-touching yz other", [2, 2, 2], vec![2, 4]),
            ("corner-touching", [2, 2, 2], vec![0, 7]),
            ("corner-touching 2", [2, 2, 2], vec![1, 6]),
            ("corner-touching 3", [2, 2, 2], vec![2, 5]),
            ("corner-touching 4", [2, 2, 2], vec![3, 4]),
            ("complement of corners", [2, 2, 2], vec![1, 2, 3, 4, 5, 6]),
        ];
        for (name, dims, on) in cases {
            let mut occ = Occupancy::filled(spec(dims, h), false);
            for &c in &on {
                occ.cells[c] = true;
            }
            let mesh = occupancy_surface(&occ).unwrap();
            let v = check_solid(&mesh, h);
            eprintln!("{name}: volume {v}");
            // Two 3D voxels: apart they are two single-voxel solids (h^3 / 2 each); along a
            // Kuhn direction ((1,1,0)-type or (1,1,1)) the split bridges them, adding volume.
            if dims == [2, 2, 2] && on.len() == 2 {
                let apart = h * h * h;
                let d = [0, 1, 2].map(|b| ((on[1] >> b) & 1) as i64 - ((on[0] >> b) & 1) as i64);
                let kuhn = d.iter().all(|&x| x >= 0) || d.iter().all(|&x| x <= 0);
                if kuhn {
                    assert!(v > apart + 1e-9, "{name}: {v}");
                } else {
                    assert!((v - apart).abs() < 1e-12, "{name}: {v}");
                }
            }
        }
        // Checkerboards, 2D-thick and 3D.
        for dims in [[5, 4, 3], [6, 6, 6], [3, 3, 2]] {
            let s = spec(dims, h);
            let cells = (0..s.len())
                .map(|i| {
                    let [a, b, c] = s.coords(i);
                    (a + b + c) % 2 == 0
                })
                .collect();
            check_solid(
                &occupancy_surface(&Occupancy { spec: s, cells }).unwrap(),
                h,
            );
        }
        // Random occupancies of several densities.
        let mut seed = 0x2545_F491_4F6C_DD1Du64;
        for (n, density) in [(5usize, 0.5), (8, 0.3), (8, 0.7), (12, 0.5), (6, 0.9)] {
            let s = spec([n, n + 1, n - 1], h);
            let cells = (0..s.len())
                .map(|_| {
                    seed ^= seed << 13;
                    seed ^= seed >> 7;
                    seed ^= seed << 17;
                    ((seed >> 11) as f64 / (1u64 << 53) as f64) < density
                })
                .collect();
            let occ = Occupancy { spec: s, cells };
            if occ.count() > 0 {
                check_solid(&occupancy_surface(&occ).unwrap(), h);
            }
        }
    }

    #[test]
    fn random_and_saddle_fields_are_closed_manifolds() {
        // Quantised noise: many samples exactly at the level, every sign pattern of a tet.
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        for (dims, planar_ok) in [([9, 8, 7], false), ([13, 11, 1], true)] {
            let s = spec(dims, 0.2);
            assert_eq!(s.is_planar(), planar_ok);
            let values: Vec<f64> = (0..s.len())
                .map(|_| {
                    seed ^= seed << 13;
                    seed ^= seed >> 7;
                    seed ^= seed << 17;
                    ((seed >> 11) % 9) as f64 * 0.25 - 1.0
                })
                .collect();
            for level in [0.0, 0.1, -0.5] {
                let mesh = isosurface(
                    &ScalarField {
                        spec: s,
                        values: values.clone(),
                    },
                    level,
                )
                .unwrap();
                check_solid(&mesh, 0.2);
            }
        }
        // A gyroid sheet: saddles everywhere, genus far above zero.
        let h = 1.0 / 24.0;
        let s = GridSpec::new(DVec3::ZERO, h, [24, 24, 24]).unwrap();
        let values = (0..s.len())
            .map(|i| {
                let q = s.center_of(i) * 4.0 * std::f64::consts::PI;
                0.4 - (q.x.sin() * q.y.cos() + q.y.sin() * q.z.cos() + q.z.sin() * q.x.cos()).abs()
            })
            .collect();
        let mesh = isosurface(&ScalarField { spec: s, values }, 0.0).unwrap();
        check_solid(&mesh, h);
        // Euler characteristic V - E + F = 2 - 2g summed over components: here far below 2.
        let chi = mesh.vertices.len() as i64 - (3 * mesh.triangles.len() / 2) as i64
            + mesh.triangles.len() as i64;
        assert!(chi < 0, "gyroid sheet should have high genus, chi = {chi}");
    }

    #[test]
    fn values_at_the_level_and_odd_values_are_handled() {
        // Many samples exactly at the level (inside), some NaN and infinite (outside / inside).
        let s = spec([6, 5, 4], 0.1);
        let values: Vec<f64> = (0..s.len())
            .map(|i| match i % 7 {
                0 | 3 => 0.5,
                1 => f64::NAN,
                2 => f64::INFINITY,
                4 => f64::NEG_INFINITY,
                5 => 0.2,
                _ => 0.9,
            })
            .collect();
        let mesh = isosurface(&ScalarField { spec: s, values }, 0.5).unwrap();
        check_solid(&mesh, 0.1);
    }

    #[test]
    fn empty_and_bad_input() {
        let occ = Occupancy::filled(spec([3, 3, 3], 1.0), false);
        let m = occupancy_surface(&occ).unwrap();
        assert!(m.vertices.is_empty() && m.triangles.is_empty());
        let f = ScalarField {
            spec: spec([2, 2, 2], 1.0),
            values: vec![0.0; 7],
        };
        assert!(isosurface(&f, 0.0).is_err());
        let f = ScalarField::filled(spec([2, 2, 2], 1.0), 1.0);
        assert!(isosurface(&f, f64::NAN).is_err());
    }
}

//! Grid-based pointwise constraints computed by FFT convolution: 2.5D fixture accessibility
//! (paper §4.4) and Minkowski containment Ω ⊕ B ⊆ E; and the direct mesh–mesh check of
//! accessibility used to verify the convolution.

use glam::{DAffine3, DVec3};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geom::fft::{convolve, correlate_layers, flip};
use crate::geom::{Aabb, GridSpec, MeshSolid, Occupancy, PmcMethod, Solid, TriMesh};
use crate::prune::check::{Check, check_points_of};
use crate::prune::constraints::closed_solid;
use crate::prune::{Mode, PointwiseConstraint};

/// How a solid is voxelized on a lattice of cells of half-diagonal `R`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cover {
    /// Every cell that meets the solid (centre inside, or the surface within `R` of the centre):
    /// the marked cells cover the solid.
    Grown,
    /// Only cells wholly inside the solid (centre inside, the surface at least `R` away): the
    /// solid covers the marked cells.
    Shrunk,
}

/// Occupancy (0/1 as f64) of `solid` on a lattice `origin + (i + ½) h`, marked as `cover` says.
fn indicator(solid: &MeshSolid, origin: DVec3, h: f64, dims: [usize; 3], cover: Cover) -> Vec<f64> {
    let n = dims[0] * dims[1] * dims[2];
    let r = 0.5 * h * 3f64.sqrt();
    (0..n)
        .into_par_iter()
        .map(|idx| {
            let i = idx % dims[0];
            let j = (idx / dims[0]) % dims[1];
            let k = idx / (dims[0] * dims[1]);
            let c = origin + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * h;
            let inside = match cover {
                Cover::Grown => solid.contains(c) || solid.bvh().distance(c) <= r,
                Cover::Shrunk => solid.contains(c) && solid.bvh().distance(c) >= r,
            };
            inside as u8 as f64
        })
        .collect()
}

/// [`indicator`] of the union of closed `parts` (each with its bounds; `union` is their union
/// as one solid, for distances) on the layers `k` with `layers[k]` only, the others zero.
///
/// The same values as [`indicator`] on `union`, cheaper:
/// - a cell centre farther than the half-diagonal `R` from the bounds of every part is outside
///   them all and more than `R` from the surface: neither cover marks it, it is not tested;
/// - membership is tested part by part by ray parity (inside the union = inside some part)
///   instead of by the union's winding number. Both covers need membership only where the
///   surface is at least `R` away (Grown: `inside || d <= R`; Shrunk: `inside && d >= R`),
///   where every correct membership test gives the same answer; the distance `d` is the same
///   minimum over the same tree as [`indicator`]'s, searched only up to just past `R`.
fn indicator_in(
    parts: &[(Aabb, MeshSolid)],
    union: &MeshSolid,
    origin: DVec3,
    h: f64,
    dims: [usize; 3],
    cover: Cover,
    layers: &[bool],
) -> Vec<f64> {
    let r = 0.5 * h * 3f64.sqrt();
    // A distance search pruned at `reach` finds the distance exactly (the same minimum over
    // the same triangles as `distance`) whenever it is below `reach`, and proves it above `R`
    // (with a margin far beyond round-off) otherwise.
    let reach = r * (1.0 + 1e-9);
    // The skip must never drop a marked cell: grow the boxes a little more than `R`.
    let grow = DVec3::splat(r * (1.0 + 1e-6) + 1e-9 * h);
    let grown: Vec<(Aabb, &Aabb, &MeshSolid)> = parts
        .iter()
        .map(|(b, solid)| {
            let g = Aabb {
                min: b.min - grow,
                max: b.max + grow,
            };
            (g, b, solid)
        })
        .collect();
    let mut out = vec![0.0; dims[0] * dims[1] * dims[2]];
    out.par_chunks_mut(dims[0])
        .enumerate()
        .for_each(|(line, row)| {
            let (j, k) = (line % dims[1], line / dims[1]);
            if !layers[k] {
                return;
            }
            // The centre as `indicator` computes it, to the last bit.
            let centre = |i: usize| origin + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * h;
            let (y, z) = (centre(0).y, centre(0).z);
            let near: Vec<&(Aabb, &Aabb, &MeshSolid)> = grown
                .iter()
                .filter(|(g, _, _)| {
                    (g.min.y..=g.max.y).contains(&y) && (g.min.z..=g.max.z).contains(&z)
                })
                .collect();
            if near.is_empty() {
                return;
            }
            for (i, v) in row.iter_mut().enumerate() {
                let c = centre(i);
                if !near
                    .iter()
                    .any(|(g, _, _)| (g.min.x..=g.max.x).contains(&c.x))
                {
                    continue;
                }
                let inside = || near.iter().any(|(_, b, s)| b.contains(c) && s.contains(c));
                // The distance when it is below `reach`, found with the search pruned there.
                let d = || union.bvh().closest(c, reach).map(|(d, _)| d);
                let marked = match cover {
                    Cover::Grown => inside() || d().is_some_and(|d| d <= r),
                    Cover::Shrunk => inside() && d().is_none_or(|d| d >= r),
                };
                *v = marked as u8 as f64;
            }
        });
    out
}

/// Lattice index range `[lo, hi]` of cells whose centres `origin + (i + ½) h` cover `[a, b]`.
fn cover(a: f64, b: f64, origin: f64, h: f64) -> (i64, i64) {
    (
        ((a - origin) / h - 0.5).floor() as i64 - 1,
        ((b - origin) / h - 0.5).ceil() as i64 + 1,
    )
}

/// A head H moved over the plane above the stock must not hit the fixtures F:
/// Ω* = {(x, y, z) ∈ Ω0 : ∃θ, (R_θ H + (x, y, 0)) ∩ F = ∅}.
///
/// The head is given in the frame of the tool point (the wire or beam at x = y = 0), at its real
/// height. Computed as the correlation of voxelized F with voxelized H (one FFT convolution per
/// head rotation), taken on the slice of zero vertical offset, thresholded at 0.5.
pub struct FixtureAccessibility {
    name: String,
    head: TriMesh,
    /// The head as a solid, built once, for the "fixture inside the head" test.
    head_solid: MeshSolid,
    fixtures: TriMesh,
    /// Each fixture mesh with its bounds, as a solid (ray parity) of its own.
    fixture_parts: Vec<(Aabb, MeshSolid)>,
    fixture_solid: MeshSolid,
    rotations_deg: Vec<f64>,
}

/// The lattices of one head rotation: the head's grid relative to the tool point and the
/// fixtures' grid over the extended domain lattice plus the head's reach, on a common z lattice.
struct Lattices {
    /// The rotated head, as a solid.
    head: MeshSolid,
    hdims: [usize; 3],
    head_origin: DVec3,
    fdims: [usize; 3],
    f_origin: DVec3,
    /// Head lattice x/y start `(a0, b0)` and fixture lattice start `(fx0, fy0)` in cells.
    a0: i64,
    b0: i64,
    fx0: i64,
    fy0: i64,
}

impl FixtureAccessibility {
    /// The constraint for a closed head mesh and closed fixture meshes, with head rotations about z.
    pub fn new(
        name: &str,
        head: &TriMesh,
        fixtures: &[TriMesh],
        rotations_deg: &[f64],
    ) -> Result<Self> {
        let head_solid = closed_solid(head, &format!("the head of `{name}`"))?;
        let mut all = TriMesh::default();
        let mut fixture_parts = Vec::with_capacity(fixtures.len());
        for (i, f) in fixtures.iter().enumerate() {
            let part = closed_solid(f, &format!("fixtures[{i}] of `{name}`"))?;
            all.append(f);
            fixture_parts.push((f.bounds(), part));
        }
        if rotations_deg.is_empty() {
            return Err(Error::Invalid(
                "head_rotations_deg is empty: list at least one angle (leave the key out for the default [0])".into(),
            ));
        }
        if let Some(i) = rotations_deg.iter().position(|r| !r.is_finite()) {
            return Err(Error::Invalid(format!(
                "head_rotations_deg[{i}] = {} is not a finite angle",
                rotations_deg[i]
            )));
        }
        // Several fixtures may touch or overlap: winding number handles their union robustly.
        let fixture_solid = MeshSolid::new(&all, PmcMethod::Winding)?;
        Ok(Self {
            name: name.into(),
            head: head.clone(),
            head_solid,
            fixtures: all,
            fixture_parts,
            fixture_solid,
            rotations_deg: rotations_deg.to_vec(),
        })
    }

    /// The accessible tool positions on the xy lattice of `spec`: one flag per (i, j).
    ///
    /// `conservative = false` (`center`): the tool point at the cell centre clears the fixtures
    /// at some rotation, exactly: a centre that the grown voxelization clears at some rotation
    /// is clear (sufficient), one that the shrunk voxelization blocks at every rotation is
    /// blocked (necessary), and the centres in between are decided by the direct head–fixture
    /// test. `conservative = true` (`inner`): every point of the cell's footprint clears them:
    /// see [`FixtureAccessibility::clear_lattices`] for the covering argument; a footprint
    /// quadrant is certified by a rotation that clears its four lattice corners, and a cell is
    /// kept when each of its four quadrants is certified by some rotation (different quadrants
    /// may use different rotations: every point has its own).
    pub fn accessible_xy(&self, spec: &GridSpec, conservative: bool) -> Result<Vec<bool>> {
        self.accessible_xy_with(spec, conservative, |s, c| self.clear_lattices(s, c))
    }

    /// [`FixtureAccessibility::accessible_xy`] on the previous path
    /// ([`FixtureAccessibility::clear_lattices_reference`]): the reference that tests and
    /// benches compare the layered correlation with. Not for other use.
    #[doc(hidden)]
    pub fn accessible_xy_reference(
        &self,
        spec: &GridSpec,
        conservative: bool,
    ) -> Result<Vec<bool>> {
        self.accessible_xy_with(spec, conservative, |s, c| {
            self.clear_lattices_reference(s, c)
        })
    }

    fn accessible_xy_with(
        &self,
        spec: &GridSpec,
        conservative: bool,
        lattices: impl Fn(&GridSpec, Cover) -> Result<Vec<Vec<bool>>>,
    ) -> Result<Vec<bool>> {
        let [nx, ny, _] = spec.dims;
        let ex = nx + 2;
        let at = |i: i64, j: i64| (i + 1) as usize + ex * (j + 1) as usize;
        let grown = lattices(spec, Cover::Grown)?;
        if conservative {
            let mut ok = vec![false; nx * ny];
            for j in 0..ny as i64 {
                for i in 0..nx as i64 {
                    ok[i as usize + nx * j as usize] = [(-1, -1), (1, -1), (-1, 1), (1, 1)]
                        .iter()
                        .all(|&(sx, sy)| {
                            grown.iter().any(|clear| {
                                clear[at(i, j)]
                                    && clear[at(i + sx, j)]
                                    && clear[at(i, j + sy)]
                                    && clear[at(i + sx, j + sy)]
                            })
                        });
                }
            }
            return Ok(ok);
        }
        let shrunk = lattices(spec, Cover::Shrunk)?;
        Ok((0..nx * ny)
            .into_par_iter()
            .map(|c| {
                let (i, j) = ((c % nx) as i64, (c / nx) as i64);
                if grown.iter().any(|clear| clear[at(i, j)]) {
                    true
                } else if shrunk.iter().all(|clear| !clear[at(i, j)]) {
                    false
                } else {
                    let x = spec.center(i as usize, j as usize, 0);
                    !self.collides_at(x.x, x.y)
                }
            })
            .collect())
    }

    /// Per head rotation, whether the tool point at each lattice position clears the fixtures,
    /// on the domain's xy lattice of cell centres extended by one cell on every side (index
    /// `(i + 1) + (nx + 2)(j + 1)` for `i ∈ [−1, nx]`, `j ∈ [−1, ny]`): fixtures just outside
    /// the stock are seen by the border cells.
    ///
    /// [`Cover::Shrunk`]: a blocked position q has a cell inside both H + q and F, so the tool
    /// point at q collides. [`Cover::Grown`]: head and fixtures are voxelized by every cell that
    /// meets them (centre inside, or the surface within a half-diagonal of the centre), so the
    /// marked cells cover each solid. A clear lattice position q then means cover(H) + q and cover(F) share no
    /// cell. For a tool point p = q + δ in the quadrant of q's footprint toward (sx, sy)
    /// (|δx|, |δy| ≤ h/2, δz = 0), every cell of cover(H) shifted by δ lies in the union of its
    /// shifts by 0, sx·h, sy·h and (sx, sy)·h, so H + p ⊆ ∪ cover(H) + q + s; when q and its
    /// three quadrant neighbours are all clear for one rotation, H + p misses F (a contact on a
    /// cell face also marks the shared cell on both sides, so touching counts as a collision).
    ///
    /// Computed per rotation as the slice at zero vertical offset of the correlation of the
    /// fixtures with the head, `Σ_z (F_z ⋆ H_z)(x, y)`: a sum over layers of 2D correlations
    /// ([`correlate_layers`]), thresholded at 0.5. Only the layers where the head has cells are
    /// voxelized on the fixture side, only near the fixtures, membership by ray parity per fixture.
    pub fn clear_lattices(&self, spec: &GridSpec, voxels: Cover) -> Result<Vec<Vec<bool>>> {
        let h = spec.spacing;
        let [nx, ny, _] = spec.dims;
        let (ex, ey) = (nx + 2, ny + 2);
        let mut out = Vec::with_capacity(self.rotations_deg.len());
        for &deg in &self.rotations_deg {
            let l = self.lattices(spec, deg)?;
            let hv = indicator(&l.head, l.head_origin, h, l.hdims, voxels);
            // Layers where the head has a cell: only these can meet the fixtures.
            let layer = l.hdims[0] * l.hdims[1];
            let layers: Vec<bool> = hv
                .chunks(layer)
                .map(|c| c.iter().any(|&v| v > 0.0))
                .collect();
            let fv = indicator_in(
                &self.fixture_parts,
                &self.fixture_solid,
                l.f_origin,
                h,
                l.fdims,
                voxels,
                &layers,
            );
            // C[i, j] = Σ H[m] F[(i, j, 0) − (fx0, fy0, 0) + (a0, b0, 0) + m] with
            // fx0 = a0 − 1, fy0 = b0 − 1: the valid correlation at (i + 1, j + 1), which
            // covers i ∈ [−1, nx], j ∈ [−1, ny] exactly.
            let (corr, cd) = correlate_layers(&fv, l.fdims, &hv, l.hdims)?;
            debug_assert_eq!(cd, [ex, ey]);
            debug_assert_eq!((l.a0 - l.fx0, l.b0 - l.fy0), (1, 1));
            out.push(corr.iter().map(|&v| v < 0.5).collect());
        }
        Ok(out)
    }

    /// The head and fixture lattices of rotation `deg` (see [`Lattices`]).
    fn lattices(&self, spec: &GridSpec, deg: f64) -> Result<Lattices> {
        let h = spec.spacing;
        let [nx, ny, _] = spec.dims;
        let head = self
            .head
            .transformed(&DAffine3::from_rotation_z(deg.to_radians()));
        let hb = head.bounds();
        let fb = self.fixtures.bounds();
        let hs = MeshSolid::new(&head, PmcMethod::Parity)?;
        // Common z lattice over both; head x/y lattice relative to the tool point.
        let z0 = hb.min.z.min(fb.min.z) - h;
        let nz = (((hb.max.z.max(fb.max.z) + h - z0) / h).ceil() as usize).max(1);
        let (a0, a1) = cover(hb.min.x, hb.max.x, -0.5 * h, h);
        let (b0, b1) = cover(hb.min.y, hb.max.y, -0.5 * h, h);
        let hdims = [(a1 - a0 + 1) as usize, (b1 - b0 + 1) as usize, nz];
        // Head cell (m) sits at offset (a0 + m) h from the tool point.
        let head_origin = DVec3::new((a0 as f64 - 0.5) * h, (b0 as f64 - 0.5) * h, z0);
        // Fixture grid: the extended lattice i ∈ [−1, nx] plus the head's reach; its cell 0
        // is the domain lattice cell (fx0, fy0).
        let (fx0, fy0) = (a0 - 1, b0 - 1);
        let fdims = [
            (nx as i64 + a1 - fx0 + 1) as usize,
            (ny as i64 + b1 - fy0 + 1) as usize,
            nz,
        ];
        let f_origin = DVec3::new(
            spec.origin.x + fx0 as f64 * h,
            spec.origin.y + fy0 as f64 * h,
            z0,
        );
        Ok(Lattices {
            head: hs,
            hdims,
            head_origin,
            fdims,
            f_origin,
            a0,
            b0,
            fx0,
            fy0,
        })
    }

    /// [`FixtureAccessibility::clear_lattices`] by the previous path: the whole fixture grid
    /// voxelized, the full 3D convolution with the flipped head, one slice of it read. The
    /// reference that tests and benches compare the layered correlation with; not for other use.
    #[doc(hidden)]
    pub fn clear_lattices_reference(
        &self,
        spec: &GridSpec,
        voxels: Cover,
    ) -> Result<Vec<Vec<bool>>> {
        let h = spec.spacing;
        let [nx, ny, _] = spec.dims;
        let (ex, ey) = (nx + 2, ny + 2);
        let mut out = Vec::with_capacity(self.rotations_deg.len());
        for &deg in &self.rotations_deg {
            let l = self.lattices(spec, deg)?;
            let (hdims, fdims) = (l.hdims, l.fdims);
            let (a0, b0, fx0, fy0) = (l.a0, l.b0, l.fx0, l.fy0);
            let hv = indicator(&l.head, l.head_origin, h, hdims, voxels);
            let fv = indicator(&self.fixture_solid, l.f_origin, h, fdims, voxels);
            // Correlation C[i, j] = Σ H[m] F[(i, j, 0) − (fx0, fy0, 0) + (a0, b0, 0) + m]; with the
            // flipped head as kernel it is full[(i − fx0 + a0 + Mx − 1, …, Mz − 1)].
            let kernel = flip(&hv, hdims)?;
            let (full, fd) = convolve(&fv, fdims, &kernel, hdims)?;
            let mut clear = vec![false; ex * ey];
            for j in -1..=ny as i64 {
                for i in -1..=nx as i64 {
                    let p = [
                        (i - fx0 + a0 + hdims[0] as i64 - 1) as usize,
                        (j - fy0 + b0 + hdims[1] as i64 - 1) as usize,
                        hdims[2] - 1,
                    ];
                    let v = full[p[0] + fd[0] * (p[1] + fd[1] * p[2])];
                    clear[(i + 1) as usize + ex * (j + 1) as usize] = v < 0.5;
                }
            }
            out.push(clear);
        }
        Ok(out)
    }

    /// The direct head–fixture test at the footprint of each point.
    fn footprint_check(&self, points: &[DVec3], method: &str) -> Check {
        let bad: Vec<DVec3> = points
            .par_iter()
            .filter(|p| self.collides_at(p.x, p.y))
            .copied()
            .collect();
        Check::new(self, method, points.len(), &bad)
    }

    /// Direct check at one tool position: does the head (rotated by each angle, translated by
    /// (x, y, 0)) meet the fixtures? Triangle pairs by parry3d (GJK), plus containment either way.
    pub fn collides_at(&self, x: f64, y: f64) -> bool {
        self.rotations_deg.iter().all(|&deg| {
            let t = DAffine3::from_translation(DVec3::new(x, y, 0.0))
                * DAffine3::from_rotation_z(deg.to_radians());
            let head = self.head.transformed(&t);
            let head_in_fixtures = head
                .vertices
                .first()
                .is_some_and(|&p| self.fixture_solid.contains(p));
            let fixtures_in_head = self
                .fixtures
                .vertices
                .first()
                .is_some_and(|&p| self.head_solid.contains(t.inverse().transform_point3(p)));
            head_in_fixtures || fixtures_in_head || surfaces_meet(&head, &self.fixture_solid)
        })
    }
}

/// Whether the surfaces of mesh `a` and solid `b` meet: candidate triangle pairs from `b`'s BVH,
/// each tested by parry3d (GJK on two triangles). Containment of one in the other is not a
/// surface contact; callers test it on a vertex.
pub fn surfaces_meet(a: &TriMesh, b: &MeshSolid) -> bool {
    use parry3d::math::{Pose, Vector};
    use parry3d::shape::Triangle;
    let v = |p: DVec3| Vector::new(p.x as f32, p.y as f32, p.z as f32);
    let bvh = b.bvh();
    (0..a.triangles.len()).into_par_iter().any(|t| {
        let c = a.corners(t);
        let tb = crate::geom::Aabb::of_points(&c);
        let ta = Triangle::new(v(c[0]), v(c[1]), v(c[2]));
        bvh.any_in_box(&tb, |slot| {
            let d = bvh.tris[slot];
            crate::geom::Aabb::of_points(&d).overlaps(&tb)
                && parry3d::query::intersection_test(
                    &Pose::identity(),
                    &ta,
                    &Pose::identity(),
                    &Triangle::new(v(d[0]), v(d[1]), v(d[2])),
                )
                .map(|r| r.intersecting)
                .unwrap_or(true)
        })
    })
}

impl PointwiseConstraint for FixtureAccessibility {
    fn check(&self, design: &Occupancy, mode: Mode) -> Option<Check> {
        // 2.5D: test the design's footprint (columns with material) by direct head–fixture
        // intersection tests (parry3d), at cell centres or, for inner, the footprint corners.
        let spec = design.spec;
        let [nx, ny, nz] = spec.dims;
        let h = spec.spacing;
        let columns: Vec<usize> = (0..nx * ny)
            .filter(|&c| (0..nz).any(|k| design.cells[c + nx * ny * k]))
            .collect();
        let stride = columns
            .len()
            .div_ceil(if mode == Mode::Inner { 1000 } else { 4000 })
            .max(1);
        // Inner: a 3 × 3 lattice over the closed footprint (corners, edge midpoints, centre).
        let offsets: &[(f64, f64)] = if mode == Mode::Inner {
            &[
                (-0.5, -0.5),
                (0.0, -0.5),
                (0.5, -0.5),
                (-0.5, 0.0),
                (0.0, 0.0),
                (0.5, 0.0),
                (-0.5, 0.5),
                (0.0, 0.5),
                (0.5, 0.5),
            ]
        } else {
            &[(0.0, 0.0)]
        };
        let pts: Vec<DVec3> = columns
            .iter()
            .step_by(stride)
            .flat_map(|&c| {
                let x = spec.center_of(c);
                offsets
                    .iter()
                    .map(move |&(a, b)| DVec3::new(x.x + a * h, x.y + b * h, x.z))
            })
            .collect();
        Some(self.footprint_check(
            &pts,
            "design footprint (3 x 3 points per cell for inner) by direct head-fixture intersection tests (parry3d)",
        ))
    }
    fn check_points(&self, points: &[DVec3]) -> Option<Check> {
        Some(self.footprint_check(
            points,
            "the footprint (x, y) of each point by direct head-fixture intersection tests (parry3d)",
        ))
    }
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> &'static str {
        "fixture_accessibility"
    }
    fn description(&self) -> String {
        format!(
            "the head clears the fixtures at some rotation of {:?} degrees",
            self.rotations_deg
        )
    }
    /// The direct test at `x` (`r = 0`). There is no pointwise certificate of a ball here (inner
    /// cells are certified by [`FixtureAccessibility::accessible_xy`]), so `r > 0` is refused
    /// (false) rather than answered for the centre alone.
    fn admits(&self, x: DVec3, r: f64) -> bool {
        r == 0.0 && !self.collides_at(x.x, x.y)
    }
    fn classify(&self, spec: &GridSpec, mode: Mode, mask: &[bool]) -> Result<Vec<bool>> {
        let conservative = mode == Mode::Inner;
        let [nx, ny, _] = spec.dims;
        let ok = match self.accessible_xy(spec, conservative) {
            Ok(v) => v,
            // Centre mode keeps its guarantee with the direct test at every centre; inner mode
            // has no direct certificate, so it stops rather than silently test centres.
            Err(e) if conservative => {
                return Err(Error::Invalid(format!(
                    "constraint `{}`: the accessibility convolution failed ({e}), and `mode = \"inner\"` cannot be certified without it; use a larger voxel or `mode = \"center\"`",
                    self.name
                )));
            }
            Err(_) => {
                return Ok(mask
                    .par_iter()
                    .enumerate()
                    .map(|(i, &m)| m && self.admits(spec.center_of(i), 0.0))
                    .collect());
            }
        };
        Ok(mask
            .iter()
            .enumerate()
            .map(|(idx, &m)| m && ok[idx % (nx * ny)])
            .collect())
    }
}

/// The body B of a Minkowski containment.
pub enum Body {
    /// A closed mesh, in its own frame (B is added at every point of the design).
    Mesh(TriMesh),
    /// A ball of this radius about the origin.
    Ball(f64),
}

/// Ω ⊕ B ⊆ E: x qualifies iff x + B ⊆ E, i.e. Ω* = E ⊖ (−B), computed as the zero set of the
/// convolution of E's complement with the reflected body.
pub struct MinkowskiContainment {
    name: String,
    envelope: MeshSolid,
    /// One vertex of every connected component of ∂E (a component inside the moved body is a
    /// cavity of E that the body would swallow).
    envelope_reps: Vec<DVec3>,
    body: Body,
    body_solid: Option<MeshSolid>,
    /// E by winding numbers: the forward check's membership, independent of the ray parity
    /// and the convolutions that prune (built with the constraint, so a check always runs).
    envelope_winding: MeshSolid,
}

/// One vertex of each connected component (by shared vertices) of `m`'s triangles.
fn component_representatives(m: &TriMesh) -> Vec<DVec3> {
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    let mut parent: Vec<u32> = (0..m.vertices.len() as u32).collect();
    for t in &m.triangles {
        let r0 = find(&mut parent, t[0]);
        for &i in &t[1..] {
            let r = find(&mut parent, i);
            if r != r0 {
                parent[r as usize] = r0;
            }
        }
    }
    let mut used = vec![false; m.vertices.len()];
    for t in &m.triangles {
        for &i in t {
            used[i as usize] = true;
        }
    }
    (0..m.vertices.len() as u32)
        .filter(|&v| used[v as usize] && find(&mut parent, v) == v)
        .map(|v| m.vertices[v as usize])
        .collect()
}

impl MinkowskiContainment {
    /// The points of the body tested at each design point: a ball by 26 points on its sphere
    /// and its centre, a mesh body by its vertices and triangle centroids.
    fn probes(&self) -> Vec<DVec3> {
        match &self.body {
            Body::Ball(rho) => {
                let mut v = vec![DVec3::ZERO];
                for a in -1i32..=1 {
                    for b in -1i32..=1 {
                        for c in -1i32..=1 {
                            if (a, b, c) != (0, 0, 0) {
                                v.push(DVec3::new(a as f64, b as f64, c as f64).normalize() * *rho);
                            }
                        }
                    }
                }
                v
            }
            Body::Mesh(m) => {
                let mut v = m.vertices.clone();
                v.extend((0..m.triangles.len()).map(|t| {
                    let [a, b, c] = m.corners(t);
                    (a + b + c) / 3.0
                }));
                v
            }
        }
    }

    /// x + B ⊆ E at `points`, tested with winding numbers of E (independent of the ray parity
    /// and the convolution that pruned) at the body's [`MinkowskiContainment::probes`].
    fn probe_check(&self, points: &[DVec3], method: &str) -> Check {
        let winding = &self.envelope_winding;
        let eps = crate::prune::check::tie_tolerance(winding);
        let probes = self.probes();
        let bad: Vec<DVec3> = points
            .par_iter()
            .filter(|&&x| {
                probes
                    .iter()
                    .any(|&p| crate::prune::check::wrong_side(winding, x + p, true, eps))
            })
            .copied()
            .collect();
        Check::new(self, method, points.len(), &bad)
    }

    /// The constraint for a closed envelope and a body.
    pub fn new(name: &str, envelope_mesh: &TriMesh, body: Body) -> Result<Self> {
        let envelope = closed_solid(envelope_mesh, &format!("the envelope of `{name}`"))?;
        let body_solid = match &body {
            Body::Mesh(m) => Some(closed_solid(m, &format!("the body of `{name}`"))?),
            Body::Ball(_) => None,
        };
        Ok(Self {
            name: name.into(),
            envelope,
            envelope_reps: component_representatives(envelope_mesh),
            body,
            body_solid,
            envelope_winding: MeshSolid::new(envelope_mesh, PmcMethod::Winding)?,
        })
    }
}

impl PointwiseConstraint for MinkowskiContainment {
    fn check(&self, design: &Occupancy, mode: Mode) -> Option<Check> {
        let probes = self.probes().len();
        let pts = check_points_of(design, mode);
        let stride = (pts.len() * probes).div_ceil(2_000_000).max(1);
        let pts: Vec<DVec3> = pts.into_iter().step_by(stride).collect();
        Some(self.probe_check(
            &pts,
            "boundary and interior cells (corners for inner): points of the moved body inside the envelope by winding numbers",
        ))
    }
    fn check_points(&self, points: &[DVec3]) -> Option<Check> {
        // At most about 4M winding queries: the points evenly strided beyond that.
        let stride = (points.len() * self.probes().len())
            .div_ceil(4_000_000)
            .max(1);
        let pts: Vec<DVec3> = points.iter().step_by(stride).copied().collect();
        Some(self.probe_check(
            &pts,
            "each point: points of the moved body inside the envelope by winding numbers",
        ))
    }
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> &'static str {
        "minkowski_containment"
    }
    fn description(&self) -> String {
        match self.body {
            Body::Ball(r) => {
                format!("the design grown by a ball of radius {r} stays inside the envelope")
            }
            Body::Mesh(_) => "the design grown by the body stays inside the envelope".into(),
        }
    }
    fn admits(&self, x: DVec3, r: f64) -> bool {
        match &self.body {
            // Exact for a ball: x + B(ρ) ⊆ E iff x ∈ E and dist(x, ∂E) ≥ ρ.
            Body::Ball(rho) => {
                self.envelope.contains(x) && self.envelope.bvh().distance(x) >= rho + r
            }
            // Mesh body: its vertices and the surface in between, checked by the translated mesh.
            Body::Mesh(m) => {
                let t = m.transformed(&DAffine3::from_translation(x));
                let body = self.body_solid.as_ref();
                t.vertices.iter().all(|&p| self.envelope.contains(p))
                    && !surfaces_meet(&t, &self.envelope)
                    // A component of ∂E (a cavity of E) wholly inside the moved body.
                    && !self
                        .envelope_reps
                        .iter()
                        .any(|&v| body.is_some_and(|b| b.contains(v - x)))
                    && (r == 0.0
                        || t.vertices
                            .iter()
                            .all(|&p| self.envelope.bvh().distance(p) >= r))
            }
        }
    }
    fn margin(&self, x: DVec3) -> Option<f64> {
        match self.body {
            Body::Ball(rho) => {
                let d = self.envelope.bvh().distance(x);
                Some(if self.envelope.contains(x) {
                    rho - d
                } else {
                    rho + d
                })
            }
            Body::Mesh(_) => None,
        }
    }
    fn margin_bounds(&self, x: DVec3, rho: f64, _ceiling: f64, _floor: f64) -> Option<(f64, f64)> {
        // The ball body's margin is a signed distance shifted: 1-Lipschitz.
        self.margin(x).map(|m| (m - rho, m + rho))
    }
    /// A ball body is tested cell by cell; a mesh body by convolutions over the whole grid.
    fn cellwise(&self, _mode: Mode) -> bool {
        self.body_solid.is_none()
    }
    fn classify(&self, spec: &GridSpec, mode: Mode, mask: &[bool]) -> Result<Vec<bool>> {
        let Some(body) = &self.body_solid else {
            let r = mode.radius(spec);
            return Ok(mask
                .par_iter()
                .enumerate()
                .map(|(i, &m)| m && self.admits(spec.center_of(i), r))
                .collect());
        };
        // Translations x by domain cell centres map the lattice of offsets o = (a, b, c) h onto
        // the cell centres of the domain's lattice, so every test below is a convolution of a
        // body indicator over offsets with an envelope indicator over (extended) domain cells.
        //
        // Sufficient: every lattice cell o + C (C = [−h/2, h/2]^d) that meets B (centre) or
        // meets C ⊕ B (inner: the L∞ distance of o to B is at most h, i.e. o + 2C meets B) lies
        // wholly inside E. Then x + B (or x + C + B) is covered by cells inside E.
        // Necessary (centre): every offset o ∈ B has x + o ∈ E.
        // Centre cells where the two disagree are decided by the exact test `admits(x, 0)`.
        let h = spec.spacing;
        let planar = spec.is_planar();
        let half = if planar {
            DVec3::new(0.5 * h, 0.5 * h, 0.0)
        } else {
            DVec3::splat(0.5 * h)
        };
        let inner = mode == Mode::Inner;
        let reach = if inner { 2.0 * half } else { half };
        // A cell whose face lies on a surface (cells aligned with a box envelope) is inside.
        let shrink = if planar {
            DVec3::new(1e-9 * h, 1e-9 * h, 0.0)
        } else {
            DVec3::splat(1e-9 * h)
        };
        let bb = body.bounds();
        let (a0, a1) = cover(bb.min.x - reach.x, bb.max.x + reach.x, -0.5 * h, h);
        let (b0, b1) = cover(bb.min.y - reach.y, bb.max.y + reach.y, -0.5 * h, h);
        let (c0, c1) = if planar {
            (0, 0)
        } else {
            cover(bb.min.z - reach.z, bb.max.z + reach.z, -0.5 * h, h)
        };
        let bdims = [
            (a1 - a0 + 1) as usize,
            (b1 - b0 + 1) as usize,
            (c1 - c0 + 1) as usize,
        ];
        let offset = |idx: usize| {
            let i = idx % bdims[0];
            let j = (idx / bdims[0]) % bdims[1];
            let k = idx / (bdims[0] * bdims[1]);
            DVec3::new(
                (a0 + i as i64) as f64 * h,
                (b0 + j as i64) as f64 * h,
                (c0 + k as i64) as f64 * h,
            )
        };
        let nb = bdims[0] * bdims[1] * bdims[2];
        let body_cover: Vec<f64> = (0..nb)
            .into_par_iter()
            .map(|idx| {
                let o = offset(idx);
                // Open cells: boundary contact alone does not make a cell meet B (the closed
                // cells that meet B's interior still cover it).
                let cell = crate::geom::Aabb {
                    min: o - reach + shrink,
                    max: o + reach - shrink,
                };
                (body.contains(o) || body.bvh().meets_box(&cell)) as u8 as f64
            })
            .collect();
        // The envelope on the domain grid extended by the body's reach.
        let (ex0, ey0, ez0) = (a0.min(0), b0.min(0), c0.min(0));
        let [nx, ny, nz] = spec.dims;
        let edims = [
            (nx as i64 + a1.max(0) - ex0 + 1) as usize,
            (ny as i64 + b1.max(0) - ey0 + 1) as usize,
            (nz as i64 + c1.max(0) - ez0 + 1) as usize,
        ];
        let e_origin = spec.origin + DVec3::new(ex0 as f64, ey0 as f64, ez0 as f64) * h;
        let ne = edims[0] * edims[1] * edims[2];
        let e_centre = |idx: usize| {
            let ii = idx % edims[0];
            let jj = (idx / edims[0]) % edims[1];
            let kk = idx / (edims[0] * edims[1]);
            let mut c = e_origin + (DVec3::new(ii as f64, jj as f64, kk as f64) + 0.5) * h;
            if planar {
                c.z = spec.center_of(0).z;
            }
            c
        };
        // 1 where the centre is inside E (necessary test) / where the whole cell is (sufficient).
        let e_in: Vec<bool> = (0..ne)
            .into_par_iter()
            .map(|idx| self.envelope.contains(e_centre(idx)))
            .collect();
        let e_cell_out: Vec<f64> = (0..ne)
            .into_par_iter()
            .map(|idx| {
                let c = e_centre(idx);
                let cell = crate::geom::Aabb {
                    min: c - half + shrink,
                    max: c + half - shrink,
                };
                (!e_in[idx] || self.envelope.bvh().meets_box(&cell)) as u8 as f64
            })
            .collect();
        let fft_err = |e: Error| {
            Error::Invalid(format!(
                "constraint `{}`: the Minkowski convolution failed ({e}); use a larger voxel",
                self.name
            ))
        };
        let at = |full: &[f64], fd: [usize; 3], idx: usize| {
            let [i, j, k] = spec.coords(idx);
            let p = [
                (i as i64 - ex0 + a0 + bdims[0] as i64 - 1) as usize,
                (j as i64 - ey0 + b0 + bdims[1] as i64 - 1) as usize,
                (k as i64 - ez0 + c0 + bdims[2] as i64 - 1) as usize,
            ];
            full[p[0] + fd[0] * (p[1] + fd[1] * p[2])]
        };
        let kernel = flip(&body_cover, bdims).map_err(fft_err)?;
        let (sure, sd) = convolve(&e_cell_out, edims, &kernel, bdims).map_err(fft_err)?;
        if inner {
            return Ok((0..spec.len())
                .into_par_iter()
                .map(|idx| mask[idx] && at(&sure, sd, idx) < 0.5)
                .collect());
        }
        let body_pts: Vec<f64> = (0..nb)
            .into_par_iter()
            .map(|idx| body.contains(offset(idx)) as u8 as f64)
            .collect();
        let e_out: Vec<f64> = e_in.iter().map(|&i| (!i) as u8 as f64).collect();
        let kernel = flip(&body_pts, bdims).map_err(fft_err)?;
        let (maybe, md) = convolve(&e_out, edims, &kernel, bdims).map_err(fft_err)?;
        Ok((0..spec.len())
            .into_par_iter()
            .with_min_len(64)
            .map(|idx| {
                mask[idx]
                    && (at(&sure, sd, idx) < 0.5
                        || (at(&maybe, md, idx) < 0.5 && self.admits(spec.center_of(idx), 0.0)))
            })
            .collect())
    }
}

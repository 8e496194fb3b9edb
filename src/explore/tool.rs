//! Tool inaccessibility as a penalty field (paper eqs. 73 and 77, section 5.7).
//!
//! **Measure.** For a tool T (holder and cutter) given in its own frame with the origin at the
//! cutter tip, and the current design Ω,
//!
//! ```text
//! μ(x) = min over orientations R of (1_Ω ∗ 1_−RT)(x) / vol(T)  ∈ [0, 1]
//! ```
//!
//! the volume of collision between the design and the tool placed with its tip at x, normalised
//! by the tool's volume (the convolution's upper bound), minimised over the approach
//! orientations (paper: "the algorithm picks the minimum collision measure"). It is large deep
//! inside the material, small outside, and not zero everywhere outside: the rest of the tool may
//! still hit the part (Figs. 20, 24). Only the tool and the design collide: fixtures are not
//! obstacles here (as in the paper's examples), and reaching a pose is not path planning.
//!
//! **Discretisation.** Everything lives on the design's voxel grid. A tool orientation is
//! voxelised on a grid of the same spacing whose cell centres sit at integer multiples of the
//! spacing from the tip: a tool cell is in when its centre is inside the rotated polygon (2D) or
//! closed mesh (3D; cell-centre classification by [`crate::geom::grid::voxelize`]), and the tip
//! cell is always in (the cutter cuts there). In 2D a mesh tool is cut by its frame's z = 0 plane.
//! The design is the thresholded density (≥ `density_threshold`, 0.5). Then per orientation
//! `count(x) = Σ_m T[m] · Ω[x + m − tip]` (cells outside the grid are empty), computed as a
//! linear (zero-padded) FFT convolution of Ω with the flipped tool by a
//! [`crate::geom::fft::Convolver`] planned once per orientation at construction and reused at
//! every evaluation. Counts of 0/1 grids are integers: the FFT result is rounded to the nearest
//! integer (round-off is ~1e-12 · |Ω| · |T|, far below 0.5), so μ is exact.
//!
//! **Term.** Role [`TermRole::Penalty`]; `field = μ` per element (the violation g(x) ∈ [0, 1] of
//! eq. 77: high where removing material is impossible, so the element is kept). `value` = the
//! *inaccessible removed volume*: the volume of active (start set minus frozen) elements that
//! the design has removed (void) although μ > `threshold` there, i.e. material the tool cannot
//! actually remove; `limit` from the settings (default none). Mean μ over removed and over solid
//! cells is kept in [`ToolTerm::last_report`]. Weight: the paper's ramp 0.01 at vf 1 to 0.2,
//! reached at vf 0.3 by default.

use std::path::{Path, PathBuf};

use glam::{DAffine3, DMat3, DQuat, DVec2, DVec3};
use rayon::prelude::*;
use serde::Deserialize;

use crate::error::{Error, Result};
use crate::explore::term::{DesignState, Term, TermEval, TermRole};
use crate::explore::terms::WeightSettings;
use crate::geom::fft::{Convolver, flip};
use crate::geom::grid::voxelize;
use crate::geom::polygon::Polygon;
use crate::geom::{GridSpec, MeshSolid, PmcMethod, TriMesh, load_mesh};

/// A rotation of the tool in 3D: `deg` degrees about `axis` (right-hand rule).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RotationSettings {
    /// Rotation axis (any non-zero length).
    pub axis: [f64; 3],
    /// Angle in degrees.
    pub deg: f64,
}

/// `[[explore.term]] kind = "tool"`: the inaccessibility of the design to a cutting tool.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolSettings {
    /// Name in reports and CSV columns; default "tool".
    #[serde(default)]
    pub name: Option<String>,
    /// 2D tool outline `[[x, y], …]` in model length units, in the tool frame (tip at the origin).
    #[serde(default)]
    pub polygon: Option<Vec<[f64; 2]>>,
    /// Closed tool mesh (OBJ/glTF/STL) in the tool frame (tip at the origin); relative to the
    /// problem file's folder.
    #[serde(default)]
    pub mesh: Option<PathBuf>,
    /// Orientations as rotations about the out-of-plane (z) axis, degrees; default `[0]`.
    #[serde(default)]
    pub angles_deg: Option<Vec<f64>>,
    /// 3D orientations as axis–angle rotations (instead of `angles_deg`).
    #[serde(default)]
    pub rotations: Option<Vec<RotationSettings>>,
    /// The tool point (the tip that cuts) in the mesh's coordinates; the mesh is moved so that
    /// it sits at the origin. Default the origin. Only with `mesh`.
    #[serde(default)]
    pub tip: Option<[f64; 3]>,
    /// μ above which a removed cell counts as inaccessible, in [0, 1); default 0 (any collision).
    #[serde(default)]
    pub threshold: f64,
    /// Bound on the inaccessible removed volume (length units cubed; 2D: area × thickness).
    #[serde(default)]
    pub limit: Option<f64>,
    /// Density at or above which a cell is solid, in (0, 1]; default 0.5.
    #[serde(default = "default_threshold")]
    pub density_threshold: f64,
    /// Weight schedule; default start 0.01, end 0.2, end_fraction 0.3, gain 0 (paper 5.7).
    #[serde(default)]
    pub weight: Option<WeightSettings>,
}

fn default_threshold() -> f64 {
    0.5
}

/// The shape of a tool, in its frame with the tip at the origin.
#[derive(Clone, Debug)]
pub enum ToolShape {
    /// A 2D outline (2D problems).
    Polygon(Polygon),
    /// A closed mesh (3D problems, or its z = 0 section in 2D).
    Mesh(TriMesh),
}

/// One voxelised tool orientation.
#[derive(Clone, Debug)]
pub struct ToolVoxels {
    /// 0/1 per cell, grid order, dims `dims`.
    pub values: Vec<f64>,
    /// Cell counts of the tool grid.
    pub dims: [usize; 3],
    /// Index of the tip cell.
    pub tip: [usize; 3],
    /// Number of tool cells (vol(T) / cell volume).
    pub count: usize,
}

/// What the last evaluation found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ToolReport {
    /// Inaccessible removed volume (the term's value).
    pub inaccessible_volume: f64,
    /// Number of inaccessible removed cells.
    pub inaccessible_cells: usize,
    /// Mean μ over the removed active cells (0 when none).
    pub mean_mu_removed: f64,
    /// Mean μ over the solid cells.
    pub mean_mu_solid: f64,
}

/// The tool-inaccessibility term.
pub struct ToolTerm {
    name: String,
    dims: [usize; 3],
    tools: Vec<ToolVoxels>,
    convolvers: Vec<Convolver>,
    threshold: f64,
    density_threshold: f64,
    limit: Option<f64>,
    weight: WeightSettings,
    last: Option<ToolReport>,
}

/// Cell-offset range `[lo, hi]` (centres at `o · h`) that covers `[a, b]`, with a margin.
fn cover(a: f64, b: f64, h: f64) -> (i64, i64) {
    ((a / h).floor() as i64 - 1, (b / h).ceil() as i64 + 1)
}

/// Voxelise `shape` rotated by `rot` on cells of size `h` centred at integer offsets from the
/// tip; `planar` keeps one layer (z offset 0).
pub fn voxelize_tool(shape: &ToolShape, rot: DMat3, h: f64, planar: bool) -> Result<ToolVoxels> {
    let (lo, hi, cells): ([i64; 3], [i64; 3], Vec<bool>) = match shape {
        ToolShape::Polygon(poly) => {
            if !planar {
                return Err(Error::Invalid(
                    "a tool polygon is for 2D problems; give a closed mesh (tool.mesh) in 3D"
                        .into(),
                ));
            }
            let pts: Vec<DVec3> = poly
                .points()
                .iter()
                .map(|p| rot * DVec3::new(p.x, p.y, 0.0))
                .collect();
            let (mn, mx) = pts.iter().fold(
                (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                |(a, b), &p| (a.min(p), b.max(p)),
            );
            let (x0, x1) = cover(mn.x, mx.x, h);
            let (y0, y1) = cover(mn.y, mx.y, h);
            let inv = rot.transpose();
            let (nx, ny) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
            let cells: Vec<bool> = (0..nx * ny)
                .into_par_iter()
                .map(|idx| {
                    let o = DVec3::new(
                        (x0 + (idx % nx) as i64) as f64 * h,
                        (y0 + (idx / nx) as i64) as f64 * h,
                        0.0,
                    );
                    let q = inv * o;
                    poly.contains(DVec2::new(q.x, q.y))
                })
                .collect();
            ([x0, y0, 0], [x1, y1, 0], cells)
        }
        ToolShape::Mesh(mesh) => {
            let m = mesh.transformed(&DAffine3::from_mat3(rot));
            let solid = MeshSolid::new(&m, PmcMethod::Parity)?;
            if !solid.report().parity_ok() {
                return Err(Error::Invalid(format!(
                    "the tool mesh is not closed ({} boundary edges, {} non-manifold edges): \
                     repair it (fill holes) first",
                    solid.report().boundary_edges,
                    solid.report().non_manifold_edges
                )));
            }
            let b = m.bounds();
            let (x0, x1) = cover(b.min.x, b.max.x, h);
            let (y0, y1) = cover(b.min.y, b.max.y, h);
            let (z0, z1) = if planar {
                (0, 0)
            } else {
                cover(b.min.z, b.max.z, h)
            };
            let dims = [
                (x1 - x0 + 1) as usize,
                (y1 - y0 + 1) as usize,
                (z1 - z0 + 1) as usize,
            ];
            let origin = DVec3::new(
                (x0 as f64 - 0.5) * h,
                (y0 as f64 - 0.5) * h,
                (z0 as f64 - 0.5) * h,
            );
            let spec = GridSpec::new(origin, h, dims)?;
            ([x0, y0, z0], [x1, y1, z1], voxelize(&solid, spec).cells)
        }
    };
    let full = [0, 1, 2].map(|a| (hi[a] - lo[a] + 1) as usize);
    let mut cells = cells;
    let tip_full = [0, 1, 2].map(|a| (-lo[a]) as usize);
    let idx = |c: [usize; 3]| c[0] + full[0] * (c[1] + full[1] * c[2]);
    cells[idx(tip_full)] = true;
    // Trim to the bounding box of the tool cells.
    let mut bmin = [usize::MAX; 3];
    let mut bmax = [0usize; 3];
    for (i, &c) in cells.iter().enumerate() {
        if c {
            let p = [
                i % full[0],
                (i / full[0]) % full[1],
                i / (full[0] * full[1]),
            ];
            for a in 0..3 {
                bmin[a] = bmin[a].min(p[a]);
                bmax[a] = bmax[a].max(p[a]);
            }
        }
    }
    let dims = [0, 1, 2].map(|a| bmax[a] - bmin[a] + 1);
    let mut values = vec![0.0; dims[0] * dims[1] * dims[2]];
    let mut count = 0;
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                if cells[idx([i + bmin[0], j + bmin[1], k + bmin[2]])] {
                    values[i + dims[0] * (j + dims[1] * k)] = 1.0;
                    count += 1;
                }
            }
        }
    }
    let tip = [0, 1, 2].map(|a| tip_full[a] - bmin[a]);
    Ok(ToolVoxels {
        values,
        dims,
        tip,
        count,
    })
}

impl ToolTerm {
    /// Build from settings for the design grid `grid`; mesh paths resolve against `base_dir`.
    pub fn new(settings: &ToolSettings, grid: &GridSpec, base_dir: &Path) -> Result<Self> {
        let shape = match (&settings.polygon, &settings.mesh) {
            (Some(_), None) if settings.tip.is_some() => {
                return Err(Error::Invalid(
                    "tool.tip is for a tool mesh; a polygon is given with its tip at the origin"
                        .into(),
                ));
            }
            (Some(p), None) => ToolShape::Polygon(
                Polygon::new(p.iter().map(|&[x, y]| DVec2::new(x, y)).collect())
                    .map_err(|e| Error::Invalid(format!("tool.polygon: {e}")))?,
            ),
            (None, Some(path)) => {
                let path = if path.is_absolute() {
                    path.clone()
                } else {
                    base_dir.join(path)
                };
                let mut mesh = load_mesh(&path)?;
                if let Some(t) = settings.tip {
                    let t = DVec3::from(t);
                    if !t.is_finite() {
                        return Err(Error::Invalid(format!("tool.tip = {t} must be finite")));
                    }
                    mesh.vertices.iter_mut().for_each(|v| *v -= t);
                }
                ToolShape::Mesh(mesh)
            }
            _ => {
                return Err(Error::Invalid(
                    "a tool term needs exactly one of tool.polygon (2D) and tool.mesh".into(),
                ));
            }
        };
        let rotations: Vec<DMat3> = match (&settings.angles_deg, &settings.rotations) {
            (Some(_), Some(_)) => {
                return Err(Error::Invalid(
                    "give either tool.angles_deg or tool.rotations, not both".into(),
                ));
            }
            (None, Some(r)) => {
                if grid.is_planar() {
                    return Err(Error::Invalid(
                        "tool.rotations is for 3D problems; use tool.angles_deg in 2D".into(),
                    ));
                }
                r.iter()
                    .map(|r| {
                        let a = DVec3::from(r.axis);
                        if !(a.is_finite() && a.length() > 0.0 && r.deg.is_finite()) {
                            return Err(Error::Invalid(format!(
                                "tool.rotations entry {{ axis = {:?}, deg = {} }} needs a finite \
                                 non-zero axis and a finite angle",
                                r.axis, r.deg
                            )));
                        }
                        Ok(DMat3::from_quat(DQuat::from_axis_angle(
                            a.normalize(),
                            r.deg.to_radians(),
                        )))
                    })
                    .collect::<Result<_>>()?
            }
            (a, None) => {
                let a = a.clone().unwrap_or_else(|| vec![0.0]);
                if a.is_empty() || a.iter().any(|d| !d.is_finite()) {
                    return Err(Error::Invalid(
                        "tool.angles_deg must list at least one finite angle".into(),
                    ));
                }
                a.iter()
                    .map(|d| DMat3::from_rotation_z(d.to_radians()))
                    .collect()
            }
        };
        let weight = settings.weight.unwrap_or(WeightSettings {
            start: 0.01,
            end: 0.2,
            end_fraction: 0.3,
            gain: 0.0,
        });
        weight.validate("tool.weight")?;
        let mut t = Self::with_shape(
            settings.name.as_deref().unwrap_or("tool"),
            &shape,
            &rotations,
            grid,
        )?;
        if !(settings.threshold.is_finite() && (0.0..1.0).contains(&settings.threshold)) {
            return Err(Error::Invalid(format!(
                "tool.threshold = {} is invalid: it must be in [0, 1)",
                settings.threshold
            )));
        }
        let d = settings.density_threshold;
        if !(d.is_finite() && d > 0.0 && d <= 1.0) {
            return Err(Error::Invalid(format!(
                "tool.density_threshold = {d} is invalid: it must be in (0, 1]"
            )));
        }
        if let Some(l) = settings.limit
            && !(l.is_finite() && l >= 0.0)
        {
            return Err(Error::Invalid(format!(
                "tool.limit = {l} is invalid: it must be a finite volume >= 0"
            )));
        }
        t.threshold = settings.threshold;
        t.density_threshold = d;
        t.limit = settings.limit;
        t.weight = weight;
        Ok(t)
    }

    /// A term for `shape` in the orientations `rotations` on the design grid `grid`, with the
    /// default threshold (0), density threshold (0.5), no limit and the default weight.
    pub fn with_shape(
        name: &str,
        shape: &ToolShape,
        rotations: &[DMat3],
        grid: &GridSpec,
    ) -> Result<Self> {
        if rotations.is_empty() {
            return Err(Error::Invalid(
                "a tool needs at least one orientation".into(),
            ));
        }
        let planar = grid.is_planar();
        let mut tools = Vec::with_capacity(rotations.len());
        let mut convolvers = Vec::with_capacity(rotations.len());
        for &r in rotations {
            let t = voxelize_tool(shape, r, grid.spacing, planar)?;
            let kernel = flip(&t.values, t.dims)?;
            convolvers.push(Convolver::new(&kernel, t.dims, grid.dims)?);
            tools.push(t);
        }
        Ok(Self {
            name: name.into(),
            dims: grid.dims,
            tools,
            convolvers,
            threshold: 0.0,
            density_threshold: 0.5,
            limit: None,
            weight: WeightSettings {
                start: 0.01,
                end: 0.2,
                end_fraction: 0.3,
                gain: 0.0,
            },
            last: None,
        })
    }

    /// The voxelised tool of each orientation.
    pub fn tools(&self) -> &[ToolVoxels] {
        &self.tools
    }

    /// What the last evaluation found.
    pub fn last_report(&self) -> Option<ToolReport> {
        self.last
    }

    /// Per orientation, the collision count of each cell (tool cells overlapping the design
    /// with the tip at the cell), exact integers.
    pub fn counts(&self, solid: &[bool]) -> Result<Vec<Vec<f64>>> {
        let n = self.dims.iter().product::<usize>();
        if solid.len() != n {
            return Err(Error::Invalid(format!(
                "tool: the design has {} cells but the grid {:?} has {n}",
                solid.len(),
                self.dims
            )));
        }
        let input: Vec<f64> = solid.iter().map(|&s| s as u8 as f64).collect();
        self.tools
            .iter()
            .zip(&self.convolvers)
            .map(|(t, c)| {
                let center = [0, 1, 2].map(|a| t.dims[a] - 1 - t.tip[a]);
                let mut v = c.convolve_centered(&input, center)?;
                v.par_iter_mut().for_each(|x| *x = x.round().max(0.0));
                Ok(v)
            })
            .collect()
    }

    /// μ per cell: the smallest normalised collision volume over the orientations.
    pub fn mu(&self, solid: &[bool]) -> Result<Vec<f64>> {
        let counts = self.counts(solid)?;
        let n = solid.len();
        Ok((0..n)
            .into_par_iter()
            .map(|e| {
                counts
                    .iter()
                    .zip(&self.tools)
                    .map(|(c, t)| (c[e] / t.count as f64).min(1.0))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect())
    }
}

impl Term for ToolTerm {
    fn name(&self) -> &str {
        &self.name
    }

    fn role(&self) -> TermRole {
        TermRole::Penalty
    }

    fn evaluate(&mut self, state: &DesignState) -> Result<TermEval> {
        let solid: Vec<bool> = state
            .density
            .iter()
            .map(|&d| d >= self.density_threshold)
            .collect();
        if state.active.len() != solid.len() {
            return Err(Error::Invalid(format!(
                "tool: {} active flags for {} elements",
                state.active.len(),
                solid.len()
            )));
        }
        let mu = self.mu(&solid)?;
        let (mut removed, mut sum_removed, mut bad) = (0usize, 0.0, 0usize);
        let (mut nsolid, mut sum_solid) = (0usize, 0.0);
        for e in 0..solid.len() {
            if solid[e] {
                nsolid += 1;
                sum_solid += mu[e];
            } else if state.active[e] {
                removed += 1;
                sum_removed += mu[e];
                if mu[e] > self.threshold + 1e-12 {
                    bad += 1;
                }
            }
        }
        let value = bad as f64 * state.model.element.volume;
        self.last = Some(ToolReport {
            inaccessible_volume: value,
            inaccessible_cells: bad,
            mean_mu_removed: if removed > 0 {
                sum_removed / removed as f64
            } else {
                0.0
            },
            mean_mu_solid: if nsolid > 0 {
                sum_solid / nsolid as f64
            } else {
                0.0
            },
        });
        Ok(TermEval {
            value,
            field: mu,
            limit: self.limit,
        })
    }

    fn weight(&self, volume_fraction: f64) -> f64 {
        self.weight.at(
            volume_fraction,
            self.last.map(|r| r.inaccessible_volume),
            self.limit,
        )
    }
}

//! Voxel grids: a regular lattice of cubic cells (origin, spacing, dims) carrying occupancy or scalar values.
//!
//! Cells are indexed `i + nx * (j + ny * k)` (x fastest). A planar (2D) grid has `dims[2] == 1`
//! and says so ([`GridSpec::planar`]): the dimension is the problem's, so a 3D box one voxel
//! thick is a 3D grid of one layer.

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geom::solid::Solid;

/// The lattice: where cell (0,0,0) starts, the edge length of every cell, and the cell counts.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GridSpec {
    /// Minimum corner of cell (0, 0, 0).
    pub origin: DVec3,
    /// Edge length of a (cubic) cell.
    pub spacing: f64,
    /// Number of cells along x, y, z.
    pub dims: [usize; 3],
    /// A 2D problem (one layer of cells, `dims[2] == 1`, areas instead of volumes); a 3D grid
    /// may also have one layer.
    pub planar: bool,
}

/// The most cells a grid may hold (2^32): far beyond what any command can work on in memory,
/// and refused before anything is allocated.
pub const MAX_CELLS: usize = 1 << 32;

impl GridSpec {
    /// A grid with the given origin, spacing and cell counts; rejects non-finite or non-positive values.
    pub fn new(origin: DVec3, spacing: f64, dims: [usize; 3]) -> Result<Self> {
        if !origin.is_finite() {
            return Err(Error::Invalid(format!(
                "grid origin {origin} is not finite"
            )));
        }
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(Error::Invalid(format!(
                "grid spacing {spacing} must be a positive finite number"
            )));
        }
        if dims.contains(&0) {
            return Err(Error::Invalid(format!(
                "grid dims {dims:?} must all be at least 1"
            )));
        }
        let n = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        match n {
            Some(n) if n <= MAX_CELLS => Ok(Self {
                origin,
                spacing,
                dims,
                planar: dims[2] == 1,
            }),
            _ => Err(Error::Invalid(format!(
                "grid dims {dims:?} give {} cells, more than the {MAX_CELLS} a grid may hold; use a larger voxel size",
                dims.iter().map(|&d| d as f64).product::<f64>()
            ))),
        }
    }

    /// The same grid as a 3D one (`planar = false`) or, when it has one layer, a 2D one.
    pub fn with_planar(mut self, planar: bool) -> Result<Self> {
        if planar && self.dims[2] != 1 {
            return Err(Error::Invalid(format!(
                "a planar grid has one layer of cells; dims {:?}",
                self.dims
            )));
        }
        self.planar = planar;
        Ok(self)
    }

    /// The smallest grid of cell size `spacing` starting at `min` that covers the box `[min, max]`.
    /// An axis of zero extent gets one cell centred on that plane; the grid is planar (2D) when
    /// z has zero extent, and 3D otherwise, even with one layer of cells.
    pub fn covering(min: DVec3, max: DVec3, spacing: f64) -> Result<Self> {
        if !(min.is_finite() && max.is_finite()) || max.cmplt(min).any() {
            return Err(Error::Invalid(format!(
                "box min {min} max {max} is not a finite box with min <= max"
            )));
        }
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(Error::Invalid(format!(
                "voxel size {spacing} must be a positive finite number"
            )));
        }
        let ext = (max - min) / spacing;
        // Round up, but forgive round-off: 10.0000000001 cells is 10 cells.
        let cells = |e: f64| ((e - 1e-9).ceil().max(1.0)) as usize;
        // An axis of zero extent gets one cell centred on the plane (a 2D problem lives at z = min.z).
        let mut origin = min;
        for a in 0..3 {
            if max[a] == min[a] {
                origin[a] -= 0.5 * spacing;
            }
        }
        Self::new(origin, spacing, [cells(ext.x), cells(ext.y), cells(ext.z)])?
            .with_planar(max.z == min.z)
    }

    /// The number of cells [`GridSpec::covering`] would make for the box at `spacing`, counted
    /// in floating point (so that an absurd count is a number, not an overflow); `None` for a
    /// box or spacing it would refuse.
    pub fn covering_cells(min: DVec3, max: DVec3, spacing: f64) -> Option<f64> {
        if !(min.is_finite() && max.is_finite() && spacing.is_finite() && spacing > 0.0)
            || max.cmplt(min).any()
        {
            return None;
        }
        let ext = (max - min) / spacing;
        let cells = |e: f64| (e - 1e-9).ceil().max(1.0);
        Some(cells(ext.x) * cells(ext.y) * cells(ext.z))
    }

    /// Total number of cells.
    pub fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Whether the grid has no cells (never true for a grid made by [`GridSpec::new`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the grid is planar: a 2D problem (one layer of cells along z).
    pub fn is_planar(&self) -> bool {
        self.planar
    }

    /// Linear index of cell `(i, j, k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Cell coordinates `(i, j, k)` of linear index `idx`.
    #[inline]
    pub fn coords(&self, idx: usize) -> [usize; 3] {
        let i = idx % self.dims[0];
        let r = idx / self.dims[0];
        [i, r % self.dims[1], r / self.dims[1]]
    }

    /// Centre of cell `(i, j, k)`.
    #[inline]
    pub fn center(&self, i: usize, j: usize, k: usize) -> DVec3 {
        self.origin + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * self.spacing
    }

    /// Centre of the cell with linear index `idx`.
    #[inline]
    pub fn center_of(&self, idx: usize) -> DVec3 {
        let [i, j, k] = self.coords(idx);
        self.center(i, j, k)
    }

    /// Volume of one cell (area for a planar grid, i.e. per unit thickness).
    pub fn cell_volume(&self) -> f64 {
        if self.is_planar() {
            self.spacing * self.spacing
        } else {
            self.spacing.powi(3)
        }
    }

    /// Maximum corner of the grid.
    pub fn max(&self) -> DVec3 {
        self.origin
            + DVec3::new(
                self.dims[0] as f64,
                self.dims[1] as f64,
                self.dims[2] as f64,
            ) * self.spacing
    }

    /// Half the cell diagonal: every point of a cell lies within this distance of its centre.
    pub fn half_diagonal(&self) -> f64 {
        0.5 * self.spacing
            * if self.is_planar() {
                2f64.sqrt()
            } else {
                3f64.sqrt()
            }
    }

    /// The cell containing point `p`, if inside the grid.
    pub fn cell_of(&self, p: DVec3) -> Option<[usize; 3]> {
        let q = (p - self.origin) / self.spacing;
        let mut c = [0usize; 3];
        for a in 0..3 {
            if q[a].is_nan() || q[a] < 0.0 || q[a] >= self.dims[a] as f64 {
                return None;
            }
            c[a] = q[a] as usize;
        }
        Some(c)
    }
}

/// A boolean field on a grid: which cells are material.
#[derive(Clone, Debug, PartialEq)]
pub struct Occupancy {
    /// The lattice.
    pub spec: GridSpec,
    /// One flag per cell, in [`GridSpec::index`] order.
    pub cells: Vec<bool>,
}

impl Occupancy {
    /// All cells set to `value`.
    pub fn filled(spec: GridSpec, value: bool) -> Self {
        Self {
            spec,
            cells: vec![value; spec.len()],
        }
    }

    /// Number of occupied cells.
    pub fn count(&self) -> usize {
        self.cells.iter().filter(|&&c| c).count()
    }

    /// Occupied volume: count times cell volume.
    pub fn volume(&self) -> f64 {
        self.count() as f64 * self.spec.cell_volume()
    }

    /// Whether cell `(i, j, k)` is occupied.
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> bool {
        self.cells[self.spec.index(i, j, k)]
    }

    /// The occupancy as a 0/1 scalar field (for isosurfaces at 0.5 and convolution).
    pub fn to_scalar(&self) -> ScalarField {
        ScalarField {
            spec: self.spec,
            values: self.cells.iter().map(|&c| c as u8 as f64).collect(),
        }
    }

    /// Cell-wise intersection with another occupancy on the same lattice.
    pub fn intersect(&self, other: &Occupancy) -> Result<Occupancy> {
        if self.spec != other.spec {
            return Err(Error::Invalid(
                "cannot intersect occupancies on different grids".into(),
            ));
        }
        Ok(Occupancy {
            spec: self.spec,
            cells: self
                .cells
                .iter()
                .zip(&other.cells)
                .map(|(&a, &b)| a && b)
                .collect(),
        })
    }
}

/// A real value per cell.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarField {
    /// The lattice.
    pub spec: GridSpec,
    /// One value per cell, in [`GridSpec::index`] order.
    pub values: Vec<f64>,
}

impl ScalarField {
    /// All cells set to `value`.
    pub fn filled(spec: GridSpec, value: f64) -> Self {
        Self {
            spec,
            values: vec![value; spec.len()],
        }
    }

    /// Cells whose value is at least `level`.
    pub fn threshold(&self, level: f64) -> Occupancy {
        Occupancy {
            spec: self.spec,
            cells: self.values.iter().map(|&v| v >= level).collect(),
        }
    }
}

/// Classify every cell centre of `spec` against `solid`, in parallel (the solid's fastest way:
/// a mesh with ray parity casts one ray per row).
pub fn voxelize<S: Solid + ?Sized>(solid: &S, spec: GridSpec) -> Occupancy {
    solid.voxelize(spec)
}

/// Classify cell centres a block of z-layers at a time with [`Solid::classify`] (bounded memory).
pub fn voxelize_by_slabs<S: Solid + ?Sized>(solid: &S, spec: GridSpec) -> Occupancy {
    // Several layers at a time (about 2^20 centres), so that batch classifiers see 3D blocks.
    let slab = spec.dims[0] * spec.dims[1];
    let layers = ((1usize << 20) / slab.max(1)).max(1);
    let mut cells = Vec::with_capacity(spec.len());
    let mut centers = Vec::with_capacity(slab * layers.min(spec.dims[2]));
    for k0 in (0..spec.dims[2]).step_by(layers) {
        let k1 = (k0 + layers).min(spec.dims[2]);
        centers.clear();
        centers.par_extend(
            (k0 * slab..k1 * slab)
                .into_par_iter()
                .map(|i| spec.center_of(i)),
        );
        cells.extend(solid.classify(&centers));
    }
    Occupancy { spec, cells }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_and_coords_are_inverse() {
        let g = GridSpec::new(DVec3::ZERO, 0.5, [3, 4, 5]).unwrap();
        for idx in 0..g.len() {
            let [i, j, k] = g.coords(idx);
            assert_eq!(g.index(i, j, k), idx);
        }
        assert_eq!(g.cell_of(g.center(2, 3, 4)), Some([2, 3, 4]));
        assert_eq!(g.cell_of(DVec3::new(-0.1, 0.0, 0.0)), None);
    }

    #[test]
    fn covering_rounds_up_and_forgives_roundoff() {
        let g = GridSpec::covering(DVec3::ZERO, DVec3::new(1.0, 0.3, 0.0), 0.1).unwrap();
        assert_eq!(g.dims, [10, 3, 1]);
        assert!(g.is_planar());
        assert!(GridSpec::covering(DVec3::ZERO, DVec3::ONE, f64::NAN).is_err());
        assert!(GridSpec::covering(DVec3::ONE, DVec3::ZERO, 0.1).is_err());
    }
}

/// Run lengths of alternating `false` / `true` runs, starting with `false` (a first 0 if it starts true).
pub fn run_lengths(cells: &[bool]) -> Vec<u64> {
    let mut out = Vec::new();
    let mut cur = false;
    let mut n = 0u64;
    for &c in cells {
        if c == cur {
            n += 1;
        } else {
            out.push(n);
            cur = c;
            n = 1;
        }
    }
    out.push(n);
    out
}

/// Cells from [`run_lengths`]; `None` if the runs do not add up to `len`.
pub fn from_run_lengths(runs: &[u64], len: usize) -> Option<Vec<bool>> {
    let total: u64 = runs.iter().try_fold(0u64, |a, &r| a.checked_add(r))?;
    if total != len as u64 {
        return None;
    }
    let mut out = Vec::with_capacity(len);
    for (i, &r) in runs.iter().enumerate() {
        out.extend(std::iter::repeat_n(i % 2 == 1, r as usize));
    }
    Some(out)
}

/// The `.grid` file: a JSON object, documented in the README.
///
/// `{"format": "feasible-grid", "version": 1, "origin": [x, y, z], "spacing": h,
///   "dims": [nx, ny, nz], "occupied": [runs…], "preserved": [runs…] | null}` where runs are the
/// lengths of alternating empty/occupied runs over cells in `i + nx (j + ny k)` order,
/// starting with an empty run.
#[derive(serde::Serialize, serde::Deserialize)]
struct GridFile {
    format: String,
    version: u32,
    origin: [f64; 3],
    spacing: f64,
    dims: [usize; 3],
    /// 3 for a 3D grid of one layer (absent otherwise: one layer means 2D, more means 3D).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    dim: Option<u8>,
    occupied: Vec<u64>,
    #[serde(default)]
    preserved: Option<Vec<u64>>,
}

impl Occupancy {
    /// Write the occupancy (and optionally preserved cells) as a `.grid` file.
    pub fn write_grid(&self, preserved: Option<&[bool]>, path: &std::path::Path) -> Result<()> {
        let f = GridFile {
            format: "feasible-grid".into(),
            version: 1,
            origin: self.spec.origin.to_array(),
            spacing: self.spec.spacing,
            dims: self.spec.dims,
            dim: (!self.spec.planar && self.spec.dims[2] == 1).then_some(3),
            occupied: run_lengths(&self.cells),
            preserved: preserved.map(run_lengths),
        };
        let text = serde_json::to_string(&f).map_err(|e| Error::Invalid(e.to_string()))?;
        std::fs::write(path, text).map_err(|e| Error::io(path, e))
    }

    /// Read a `.grid` file: the occupancy and the preserved cells (if recorded).
    pub fn read_grid(path: &std::path::Path) -> Result<(Occupancy, Option<Vec<bool>>)> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse_grid(&text, path)
    }

    /// Parse the text of a `.grid` file (`path` names it in errors).
    pub fn parse_grid(
        text: &str,
        path: &std::path::Path,
    ) -> Result<(Occupancy, Option<Vec<bool>>)> {
        let f: GridFile = serde_json::from_str(text)
            .map_err(|e| Error::format(path, format!("not a feasible grid file: {e}")))?;
        if f.format != "feasible-grid" || f.version != 1 {
            return Err(Error::format(
                path,
                format!(
                    "format `{}` version {} is not feasible-grid 1",
                    f.format, f.version
                ),
            ));
        }
        let spec = GridSpec::new(DVec3::from_array(f.origin), f.spacing, f.dims)
            .and_then(|s| match f.dim {
                None => Ok(s),
                Some(3) => s.with_planar(false),
                Some(2) => s.with_planar(true),
                Some(d) => Err(Error::Invalid(format!("`dim` = {d} must be 2 or 3"))),
            })
            .map_err(|e| Error::format(path, e.to_string()))?;
        crate::memory::check_bytes(
            &format!("its grid of {} cells", spec.len()),
            2 * spec.len() as u64,
        )
        .map_err(|e| Error::format(path, e.to_string()))?;
        let cells = from_run_lengths(&f.occupied, spec.len()).ok_or_else(|| {
            Error::format(
                path,
                format!("`occupied` runs do not add up to {} cells", spec.len()),
            )
        })?;
        let preserved = match f.preserved {
            Some(r) => Some(from_run_lengths(&r, spec.len()).ok_or_else(|| {
                Error::format(
                    path,
                    format!("`preserved` runs do not add up to {} cells", spec.len()),
                )
            })?),
            None => None,
        };
        Ok((Occupancy { spec, cells }, preserved))
    }
}

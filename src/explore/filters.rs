//! Design filters on element fields: extrusion, mirror symmetry, minimum feature size.
//!
//! All three decide the *active* elements from active elements only (those the tracer may
//! change; see [`Filter::apply`]): inactive values never enter an active element's filtered
//! value, so the filtered design stays inside the start set and frozen or outside elements do
//! not steer it.
//!
//! * [`Extrusion`] (through-cut, paper Fig. 5 (c), section 5.6): every active element gets the
//!   mean of the field over the active elements of its column along the axis, and every inactive
//!   one the mean over the column's inactive elements (they never become active values, but they
//!   feed the nodal field that thresholds their neighbours, which must be constant along the
//!   axis too). The superlevel set is then constant along each column's active part: a 2.5D
//!   extrusion wherever the start set and the frozen set are one. Where a column is only partly
//!   active, the inactive cells keep their own status (frozen or outside the start set), so the
//!   design is an extrusion restricted to the start set, never material added outside it.
//! * [`Mirror`]: every active element whose mirror image (through the plane normal to the axis)
//!   is active too gets the mean of the two values, and so does every inactive element whose
//!   mirror is inactive (as for the extrusion, they feed the nodal field that thresholds their
//!   active neighbours), so the field, and the design thresholded from it, are mirror-equal
//!   wherever the start and frozen sets are. The plane must map the grid onto itself (the grid's
//!   mid-plane along the axis, to 1e-6 cells), else construction fails naming the plane.
//!   Elements whose mirror has the other status keep their value (symmetry there is impossible
//!   inside the start set).
//! * [`FeatureSize`]: the linear cone ("hat") filter of radius r of Bruns & Tortorelli (2001) as
//!   in top88 (Andreassen et al. 2011): `f̃_e = Σ_j w_ej f_j / Σ_j w_ej`, `w_ej = max(0, r − |x_e − x_j|)`
//!   over active j, in parallel over e. It preserves constants and smooths out features thinner
//!   than about r. A radius below one cell leaves the field unchanged.

use rayon::prelude::*;
use serde::Deserialize;

use crate::error::{Error, Result};
use crate::explore::filter::Filter;
use crate::explore::terms::{check_axis_dim, parse_axis};
use crate::fea::Lattice;
use crate::geom::GridSpec;

/// One `[[explore.filter]]` entry, tagged by `kind`.
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FilterSettings {
    /// `kind = "extrusion"`: designs constant along `axis`.
    Extrusion {
        /// "x", "y" or "z" (the extrusion direction; no sign).
        axis: String,
    },
    /// `kind = "mirror"`: designs symmetric about the plane `axis = at`.
    Mirror {
        /// The plane's normal axis: "x", "y" or "z".
        axis: String,
        /// The plane's coordinate along `axis` (model length units); must be the grid's mid-plane.
        at: f64,
    },
    /// `kind = "feature_size"`: a cone filter of radius `radius`.
    FeatureSize {
        /// Filter radius in model length units (> 0; about the smallest feature size).
        radius: f64,
    },
}

/// Build the filter of `settings` for the design grid `grid`.
pub fn build_filter(settings: &FilterSettings, grid: &GridSpec) -> Result<Box<dyn Filter>> {
    let dim = if grid.is_planar() { 2 } else { 3 };
    Ok(match settings {
        FilterSettings::Extrusion { axis } => {
            let a = parse_axis("filter.axis", axis)?.axis;
            check_axis_dim("filter.axis", a, dim)?;
            Box::new(Extrusion { axis: a })
        }
        FilterSettings::Mirror { axis, at } => {
            let a = parse_axis("filter.axis", axis)?.axis;
            check_axis_dim("filter.axis", a, dim)?;
            Box::new(Mirror::new(a, *at, grid)?)
        }
        FilterSettings::FeatureSize { radius } => {
            Box::new(FeatureSize::new(*radius, grid.spacing)?)
        }
    })
}

const AXES: [&str; 3] = ["x", "y", "z"];

/// The field replaced by its mean along `axis` over each column's active elements.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Extrusion {
    /// 0 = x, 1 = y, 2 = z.
    pub axis: usize,
}

impl Filter for Extrusion {
    fn name(&self) -> String {
        format!("extrusion {}", AXES[self.axis.min(2)])
    }

    fn apply(&self, lattice: &Lattice, active: &[bool], field: &mut [f64]) {
        let dims = lattice.elems;
        let a = self.axis;
        if a >= 3 || field.len() != lattice.num_elems() || active.len() != field.len() {
            return;
        }
        let n = dims[a];
        let stride = [1, dims[0], dims[0] * dims[1]][a];
        // Column bases: the cells with coordinate 0 along the axis.
        let bases: Vec<usize> = (0..lattice.num_elems())
            .filter(|&e| lattice.elem_coords(e)[a] == 0)
            .collect();
        // Per column, the mean over its active and over its inactive elements: the active
        // ones decide the design, the inactive ones (frozen, outside the start set) feed the
        // nodal field that thresholds their neighbours, so both must be constant along the axis.
        let means: Vec<[Option<f64>; 2]> = bases
            .par_iter()
            .map(|&b| {
                let (mut s, mut c) = ([0.0; 2], [0usize; 2]);
                for l in 0..n {
                    let e = b + l * stride;
                    let g = active[e] as usize;
                    s[g] += field[e];
                    c[g] += 1;
                }
                [0, 1].map(|g| (c[g] > 0).then(|| s[g] / c[g] as f64))
            })
            .collect();
        for (&b, m) in bases.iter().zip(means) {
            for l in 0..n {
                let e = b + l * stride;
                if let Some(v) = m[active[e] as usize] {
                    field[e] = v;
                }
            }
        }
    }
}

/// The field averaged with its mirror image through the plane `axis = at`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mirror {
    axis: usize,
    at: f64,
    cells: usize,
}

impl Mirror {
    /// The mirror through the plane normal to `axis` at coordinate `at`; the plane must be the
    /// mid-plane of `grid` along `axis` (so that the mirror maps cells onto cells).
    pub fn new(axis: usize, at: f64, grid: &GridSpec) -> Result<Self> {
        if axis >= 3 {
            return Err(Error::Invalid(format!(
                "mirror axis {axis} must be 0, 1 or 2"
            )));
        }
        let n = grid.dims[axis];
        let lo = grid.origin[axis];
        let mid = lo + 0.5 * n as f64 * grid.spacing;
        if !(at.is_finite() && (at - mid).abs() <= 1e-6 * grid.spacing) {
            return Err(Error::Invalid(format!(
                "mirror plane {} = {at} does not map the grid onto itself: the grid spans {} in \
                 [{lo}, {}], so the plane must be its mid-plane {} = {mid}",
                AXES[axis],
                AXES[axis],
                lo + n as f64 * grid.spacing,
                AXES[axis]
            )));
        }
        Ok(Self { axis, at, cells: n })
    }
}

impl Filter for Mirror {
    fn name(&self) -> String {
        format!("mirror {} = {}", AXES[self.axis], self.at)
    }

    fn apply(&self, lattice: &Lattice, active: &[bool], field: &mut [f64]) {
        let a = self.axis;
        if lattice.elems[a] != self.cells
            || field.len() != lattice.num_elems()
            || active.len() != field.len()
        {
            debug_assert!(false, "mirror filter applied to another grid");
            return;
        }
        let n = self.cells;
        let out: Vec<f64> = (0..field.len())
            .into_par_iter()
            .map(|e| {
                let mut c = lattice.elem_coords(e);
                c[a] = n - 1 - c[a];
                let m = lattice.elem(c[0], c[1], c[2]);
                if active[e] == active[m] {
                    0.5 * (field[e] + field[m])
                } else {
                    field[e]
                }
            })
            .collect();
        field.copy_from_slice(&out);
    }
}

/// The cone (hat) filter of radius `radius` over active elements.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureSize {
    radius: f64,
    /// Offsets (cells) and weights `r/h − |δ|` of the stencil.
    stencil: Vec<([isize; 3], f64)>,
}

impl FeatureSize {
    /// The filter of radius `radius` (length units) on a grid of spacing `spacing`.
    pub fn new(radius: f64, spacing: f64) -> Result<Self> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::Invalid(format!(
                "filter.radius = {radius} is invalid: it must be a positive length"
            )));
        }
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(Error::Invalid(format!(
                "feature-size filter: grid spacing {spacing} must be positive"
            )));
        }
        let rc = radius / spacing;
        let k = rc.ceil() as isize;
        let mut stencil = Vec::new();
        for dz in -k..=k {
            for dy in -k..=k {
                for dx in -k..=k {
                    let d = ((dx * dx + dy * dy + dz * dz) as f64).sqrt();
                    if d < rc {
                        stencil.push(([dx, dy, dz], rc - d));
                    }
                }
            }
        }
        Ok(Self { radius, stencil })
    }

    /// The radius, length units.
    pub fn radius(&self) -> f64 {
        self.radius
    }
}

impl Filter for FeatureSize {
    fn name(&self) -> String {
        format!("feature {}", self.radius)
    }

    fn apply(&self, lattice: &Lattice, active: &[bool], field: &mut [f64]) {
        if field.len() != lattice.num_elems() || active.len() != field.len() {
            return;
        }
        let dims = lattice.elems;
        let src: &[f64] = field;
        let out: Vec<f64> = (0..src.len())
            .into_par_iter()
            .map(|e| {
                if !active[e] {
                    return src[e];
                }
                let c = lattice.elem_coords(e);
                let (mut s, mut w) = (0.0, 0.0);
                'next: for &(o, wt) in &self.stencil {
                    let mut q = [0usize; 3];
                    for a in 0..3 {
                        let v = c[a] as isize + o[a];
                        if v < 0 || v as usize >= dims[a] {
                            continue 'next;
                        }
                        q[a] = v as usize;
                    }
                    let j = lattice.elem(q[0], q[1], q[2]);
                    if active[j] {
                        s += wt * src[j];
                        w += wt;
                    }
                }
                if w > 0.0 { s / w } else { src[e] }
            })
            .collect();
        field.copy_from_slice(&out);
    }
}

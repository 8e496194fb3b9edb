//! Additive-manufacturing support volume and its exact discrete topological sensitivity
//! (Mirzendehdel & Suresh 2016, "Support structure constrained topology optimization for
//! additive manufacturing", paper ref. \[18\]; paper section 5.2, eqs. 68–69).
//!
//! **Definition (on the voxel grid).** The build direction is a signed grid axis (`+z` in 3D,
//! `+y` in 2D by default); *layers* are the grid slices normal to it, layer 0 lies on the build
//! plate (the grid's face opposite the build direction), and "below" means one layer towards the
//! plate. With the overhang angle θ (degrees from the build plate, default 45°):
//!
//! * a solid cell in layer 0 rests on the plate;
//! * a solid cell in layer L > 0 is **self-supporting** when some solid cell of layer L − 1 lies
//!   in the cone of half-angle 90° − θ below it: lateral offset δ (in cells, between cell
//!   centres) with |δ| ≤ cot θ (+1e-9). At 45° these are the cell straight below and its
//!   edge neighbours (in 3D the 4 face-adjacent columns, not the diagonals); above 45° only the
//!   cell straight below;
//! * a solid cell that is not self-supporting **overhangs**; the void cells straight below it, down
//!   to the next solid cell of its column or the plate, are its **support**. Support runs of
//!   different overhanging cells are disjoint (a run ends at the first solid cell).
//!
//! The support volume is the number of support cells times the element volume (area × thickness
//! in 2D). Design cells are solid where the density is at least `density_threshold` (0.5): the
//! thresholded design, since a support rule on fractional cells has no meaning; cut cells of the
//! tracer's level set count as solid when more than half full.
//!
//! **Sensitivity.** `field[e]` is the exact discrete change of support *count* when solid cell e
//! alone is removed, i.e. `(S(Ω∖e) − S(Ω)) / V_e` with S the support volume, so
//! `S(Ω∖e) = value + field[e] · V_e` holds exactly (tested against brute force). A void cell
//! gets the same difference seen from the other side, `(S(Ω) − S(Ω ∪ e)) / V_e` (minus the change
//! when it alone is added back), so a level-set tracer that may re-admit cells sees what
//! re-admitting would save; for every cell, `field[e] = (S(Ω ∖ e) − S(Ω ∪ e)) / V_e`. Removing e
//! changes only (i) the run below e (no longer needed), (ii) the run below the nearest solid
//! cell a above e (it merges with e's cell and the run below e, and a may lose its support if it
//! sat directly on e), and (iii) cells of layer L + 1 in e's cone that had e as their only
//! support (they start to overhang, adding their run); adding a cell is the mirror image. With
//! per-cell counts of cone support and the void gaps above and below precomputed, this is
//! O(cone) per cell, in parallel. Positive field = removing e adds support = keep e (the crate's
//! sign convention); overhang tips have negative field and go first.
//!
//! **Weight.** [`crate::explore::terms::WeightSettings`], default a ramp 0.5 → 1 from vf 1 to
//! 0.3, with violation gain 1 when a limit is set.

use rayon::prelude::*;
use serde::Deserialize;

use crate::error::{Error, Result};
use crate::explore::term::{DesignState, Term, TermEval, TermRole};
use crate::explore::terms::{SignedAxis, WeightSettings, check_axis_dim, parse_axis};
use crate::fea::Model;

/// `[[explore.term]] kind = "support"`: the support volume of additive manufacturing.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportSettings {
    /// Name in reports and CSV columns; default "support".
    #[serde(default)]
    pub name: Option<String>,
    /// Build direction, a signed axis: "+z", "-x", … ; default "+z" in 3D, "+y" in 2D.
    #[serde(default)]
    pub build_direction: Option<String>,
    /// Overhang angle θ in degrees from the build plate, in (0, 90); default 45. Surfaces
    /// facing down at less than θ from the plate need support.
    #[serde(default = "default_overhang")]
    pub overhang_deg: f64,
    /// Bound on the support volume (model length units cubed; in 2D area × thickness); none by default.
    #[serde(default)]
    pub limit: Option<f64>,
    /// Density at or above which a cell counts as solid, in (0, 1]; default 0.5.
    #[serde(default = "default_threshold")]
    pub density_threshold: f64,
    /// The weight schedule; default start 0.5, end 1.0, end_fraction 0.3, gain 1.0.
    #[serde(default)]
    pub weight: Option<WeightSettings>,
}

fn default_overhang() -> f64 {
    45.0
}

fn default_threshold() -> f64 {
    0.5
}

impl Default for SupportSettings {
    fn default() -> Self {
        Self {
            name: None,
            build_direction: None,
            overhang_deg: default_overhang(),
            limit: None,
            density_threshold: default_threshold(),
            weight: None,
        }
    }
}

/// The support rule on one grid: build axis, its sign and the cone offsets.
#[derive(Clone, Debug)]
pub struct SupportRule {
    dims: [usize; 3],
    build: SignedAxis,
    /// The two lateral axes.
    lateral: [usize; 2],
    /// Lateral offsets (along `lateral[0]`, `lateral[1]`) of the cone, (0, 0) included.
    cone: Vec<[isize; 2]>,
}

/// Per-cell quantities of one design under a [`SupportRule`].
struct Analysis {
    /// Solid cells of the cone one layer below (layer-0 cells: unused).
    cone_count: Vec<u32>,
    /// Solid, above layer 0, and no solid cell in its cone below.
    overhang: Vec<bool>,
    /// Void cells straight below, to the next solid cell or the plate.
    gap_below: Vec<u32>,
    /// Void cells straight above, to the next solid cell (`u32::MAX`: none above).
    gap_above: Vec<u32>,
}

impl SupportRule {
    /// The rule for a grid of `dims` cells, build direction `build`, overhang angle `overhang_deg`.
    pub fn new(dims: [usize; 3], build: SignedAxis, overhang_deg: f64) -> Result<Self> {
        if !(overhang_deg.is_finite() && overhang_deg > 0.0 && overhang_deg < 90.0) {
            return Err(Error::Invalid(format!(
                "support overhang_deg = {overhang_deg} is invalid: it must be in (0, 90) degrees"
            )));
        }
        let lateral = match build.axis {
            0 => [1, 2],
            1 => [0, 2],
            _ => [0, 1],
        };
        let reach = 1.0 / overhang_deg.to_radians().tan() + 1e-9;
        let r = reach.floor() as isize;
        let mut cone = Vec::new();
        for a in -r..=r {
            for b in -r..=r {
                if ((a * a + b * b) as f64) <= reach * reach {
                    cone.push([a, b]);
                }
            }
        }
        Ok(Self {
            dims,
            build,
            lateral,
            cone,
        })
    }

    /// The lateral cone offsets, in cells (the cell straight below is `[0, 0]`).
    pub fn cone(&self) -> &[[isize; 2]] {
        &self.cone
    }

    /// Layer of cell coordinates `c` (0 on the plate).
    #[inline]
    fn layer(&self, c: [usize; 3]) -> usize {
        let a = self.build.axis;
        if self.build.positive {
            c[a]
        } else {
            self.dims[a] - 1 - c[a]
        }
    }

    /// The cell `dl` layers up (negative: down) and lateral offset `d` from `c`, if inside.
    #[inline]
    fn shifted(&self, c: [usize; 3], dl: isize, d: [isize; 2]) -> Option<[usize; 3]> {
        let mut o = [0isize; 3];
        o[self.build.axis] = if self.build.positive { dl } else { -dl };
        o[self.lateral[0]] = d[0];
        o[self.lateral[1]] = d[1];
        let mut out = [0usize; 3];
        for a in 0..3 {
            let v = c[a] as isize + o[a];
            if v < 0 || v as usize >= self.dims[a] {
                return None;
            }
            out[a] = v as usize;
        }
        Some(out)
    }

    #[inline]
    fn index(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    #[inline]
    fn coords(&self, e: usize) -> [usize; 3] {
        let [nx, ny, _] = self.dims;
        [e % nx, (e / nx) % ny, e / (nx * ny)]
    }

    fn check(&self, solid: &[bool]) -> Result<()> {
        let n = self.dims.iter().product::<usize>();
        if solid.len() != n {
            return Err(Error::Invalid(format!(
                "support: the design has {} cells but the grid {:?} has {n}",
                solid.len(),
                self.dims
            )));
        }
        Ok(())
    }

    fn analyse(&self, solid: &[bool]) -> Analysis {
        let n = solid.len();
        let cone_count: Vec<u32> = (0..n)
            .into_par_iter()
            .map(|e| {
                let c = self.coords(e);
                if self.layer(c) == 0 {
                    return 0;
                }
                self.cone
                    .iter()
                    .filter(|&&d| self.shifted(c, -1, d).is_some_and(|b| solid[self.index(b)]))
                    .count() as u32
            })
            .collect();
        let overhang: Vec<bool> = (0..n)
            .into_par_iter()
            .map(|e| solid[e] && self.layer(self.coords(e)) > 0 && cone_count[e] == 0)
            .collect();
        // Gaps along each column: walk up from the plate, then down from the top.
        let a = self.build.axis;
        let len = self.dims[a];
        let mut gap_below = vec![0u32; n];
        let mut gap_above = vec![u32::MAX; n];
        let columns: Vec<usize> = (0..n)
            .filter(|&e| self.layer(self.coords(e)) == 0)
            .collect();
        let column_cells = |base: usize| -> Vec<usize> {
            let c = self.coords(base);
            (0..len)
                .filter_map(|l| self.shifted(c, l as isize, [0, 0]).map(|x| self.index(x)))
                .collect()
        };
        let per_column: Vec<(Vec<usize>, Vec<u32>, Vec<u32>)> = columns
            .par_iter()
            .map(|&base| {
                let cells = column_cells(base);
                let mut below = vec![0u32; cells.len()];
                let mut run = 0u32;
                for (l, &x) in cells.iter().enumerate() {
                    below[l] = run;
                    run = if solid[x] { 0 } else { run + 1 };
                }
                let mut above = vec![u32::MAX; cells.len()];
                let mut run: Option<u32> = None;
                for (l, &x) in cells.iter().enumerate().rev() {
                    above[l] = run.unwrap_or(u32::MAX);
                    run = if solid[x] {
                        Some(0)
                    } else {
                        run.map(|r| r + 1)
                    };
                }
                (cells, below, above)
            })
            .collect();
        for (cells, below, above) in per_column {
            for (l, &x) in cells.iter().enumerate() {
                gap_below[x] = below[l];
                gap_above[x] = above[l];
            }
        }
        Analysis {
            cone_count,
            overhang,
            gap_below,
            gap_above,
        }
    }

    /// The support cells of a design (`solid` per cell, grid order).
    pub fn support_cells(&self, solid: &[bool]) -> Result<Vec<bool>> {
        self.check(solid)?;
        let an = self.analyse(solid);
        let mut out = vec![false; solid.len()];
        for e in 0..solid.len() {
            if an.overhang[e] {
                let c = self.coords(e);
                for g in 1..=an.gap_below[e] as isize {
                    if let Some(b) = self.shifted(c, -g, [0, 0]) {
                        out[self.index(b)] = true;
                    }
                }
            }
        }
        Ok(out)
    }

    /// The number of support cells of a design.
    pub fn support_count(&self, solid: &[bool]) -> Result<u64> {
        self.check(solid)?;
        let an = self.analyse(solid);
        Ok(count(&an))
    }

    /// The support count and, per cell e, the exact two-sided difference
    /// `count(Ω ∖ {e}) − count(Ω ∪ {e})`: for a solid cell the change when it alone is removed,
    /// for a void cell minus the change when it alone is added back.
    pub fn count_and_removal_change(&self, solid: &[bool]) -> Result<(u64, Vec<i64>)> {
        self.check(solid)?;
        let an = self.analyse(solid);
        let total = count(&an);
        let delta: Vec<i64> = (0..solid.len())
            .into_par_iter()
            .map(|e| {
                if !solid[e] {
                    return -self.addition_change(&an, solid, e);
                }
                let c = self.coords(e);
                let below = an.gap_below[e] as i64;
                let mut d = 0i64;
                if an.overhang[e] {
                    d -= below;
                }
                // The nearest solid cell above, and the run between it and e.
                if an.gap_above[e] != u32::MAX {
                    let above = an.gap_above[e] as i64;
                    if let Some(a) = self.shifted(c, above as isize + 1, [0, 0]) {
                        let a = self.index(a);
                        let before = an.overhang[a];
                        let after = if above == 0 {
                            an.cone_count[a] == 1
                        } else {
                            before
                        };
                        if before {
                            d -= above;
                        }
                        if after {
                            d += above + 1 + below;
                        }
                    }
                }
                // Cells of the next layer that e alone supported (the one straight above is
                // handled with the column).
                for &o in &self.cone {
                    if o == [0, 0] {
                        continue;
                    }
                    if let Some(x) = self.shifted(c, 1, o) {
                        let x = self.index(x);
                        if solid[x] && an.cone_count[x] == 1 {
                            d += an.gap_below[x] as i64;
                        }
                    }
                }
                d
            })
            .collect();
        Ok((total, delta))
    }
}

impl SupportRule {
    /// The exact change of the support count when void cell `e` alone is made solid.
    fn addition_change(&self, an: &Analysis, solid: &[bool], e: usize) -> i64 {
        let c = self.coords(e);
        let below = an.gap_below[e] as i64;
        let mut d = 0i64;
        // e itself overhangs unless on the plate or resting on its cone.
        if self.layer(c) > 0 && an.cone_count[e] == 0 {
            d += below;
        }
        // The run through e below the nearest solid cell above is cut at e.
        if an.gap_above[e] != u32::MAX {
            let above = an.gap_above[e] as i64;
            if let Some(a) = self.shifted(c, above as isize + 1, [0, 0]) {
                let a = self.index(a);
                let before = an.overhang[a];
                let after = before && above > 0;
                if before {
                    d -= above + 1 + below;
                }
                if after {
                    d += above;
                }
            }
        }
        // Overhanging cells of the next layer in e's cone now rest on e.
        for &o in &self.cone {
            if o == [0, 0] {
                continue;
            }
            if let Some(x) = self.shifted(c, 1, o) {
                let x = self.index(x);
                if solid[x] && an.cone_count[x] == 0 {
                    d -= an.gap_below[x] as i64;
                }
            }
        }
        d
    }
}

fn count(an: &Analysis) -> u64 {
    an.overhang
        .par_iter()
        .zip(&an.gap_below)
        .map(|(&o, &g)| if o { g as u64 } else { 0 })
        .sum()
}

/// The support-volume term (role [`TermRole::Augment`]).
pub struct SupportTerm {
    name: String,
    rule: SupportRule,
    limit: Option<f64>,
    threshold: f64,
    weight: WeightSettings,
    last_value: Option<f64>,
}

impl SupportTerm {
    /// Build the term for `model`'s grid; errors name the offending settings key.
    pub fn new(settings: &SupportSettings, model: &Model) -> Result<Self> {
        let dim = model.dim();
        let build = match &settings.build_direction {
            Some(s) => parse_axis("support.build_direction", s)?,
            None => SignedAxis {
                axis: dim - 1,
                positive: true,
            },
        };
        check_axis_dim("support.build_direction", build.axis, dim)?;
        let rule = SupportRule::new(model.grid.dims, build, settings.overhang_deg)?;
        if let Some(l) = settings.limit
            && !(l.is_finite() && l >= 0.0)
        {
            return Err(Error::Invalid(format!(
                "support.limit = {l} is invalid: it must be a finite volume >= 0"
            )));
        }
        let t = settings.density_threshold;
        if !(t.is_finite() && t > 0.0 && t <= 1.0) {
            return Err(Error::Invalid(format!(
                "support.density_threshold = {t} is invalid: it must be in (0, 1]"
            )));
        }
        let weight = settings.weight.unwrap_or(WeightSettings {
            start: 0.5,
            end: 1.0,
            end_fraction: 0.3,
            gain: 1.0,
        });
        weight.validate("support.weight")?;
        Ok(Self {
            name: settings.name.clone().unwrap_or_else(|| "support".into()),
            rule,
            limit: settings.limit,
            threshold: t,
            weight,
            last_value: None,
        })
    }

    /// The support rule (grid, build direction, cone).
    pub fn rule(&self) -> &SupportRule {
        &self.rule
    }
}

impl Term for SupportTerm {
    fn name(&self) -> &str {
        &self.name
    }

    fn role(&self) -> TermRole {
        TermRole::Augment
    }

    fn evaluate(&mut self, state: &DesignState) -> Result<TermEval> {
        let solid: Vec<bool> = state.density.iter().map(|&d| d >= self.threshold).collect();
        let (count, delta) = self.rule.count_and_removal_change(&solid)?;
        let value = count as f64 * state.model.element.volume;
        self.last_value = Some(value);
        Ok(TermEval {
            value,
            field: delta.into_iter().map(|d| d as f64).collect(),
            limit: self.limit,
        })
    }

    fn weight(&self, volume_fraction: f64) -> f64 {
        self.weight.at(volume_fraction, self.last_value, self.limit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn up(axis: usize) -> SignedAxis {
        SignedAxis {
            axis,
            positive: true,
        }
    }

    #[test]
    fn cone_at_45_degrees_is_the_cross() {
        let r = SupportRule::new([4, 4, 4], up(2), 45.0).unwrap();
        assert_eq!(r.cone().len(), 5);
        let r = SupportRule::new([4, 4, 4], up(2), 60.0).unwrap();
        assert_eq!(r.cone(), &[[0, 0]]);
        let r = SupportRule::new([4, 4, 4], up(2), 30.0).unwrap();
        assert_eq!(r.cone().len(), 9);
        assert!(SupportRule::new([4, 4, 4], up(2), 90.0).is_err());
    }

    #[test]
    fn a_floating_cell_needs_support_to_the_plate() {
        // 1 × 5 column (2D, build +y), solid at layer 3 only.
        let r = SupportRule::new([1, 5, 1], up(1), 45.0).unwrap();
        let solid = [false, false, false, true, false];
        assert_eq!(r.support_count(&solid).unwrap(), 3);
        let (n, d) = r.count_and_removal_change(&solid).unwrap();
        assert_eq!(n, 3);
        assert_eq!(d[3], -3);
    }
}

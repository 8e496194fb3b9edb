//! The augmented and penalised sensitivity T̂ of a design (paper eqs. 76–77): compliance TSF, terms, filters.
//!
//! T̂ = 𝒯_J / max|𝒯_J| + Σ_augment w_i(v) F_i / max|F_i| + Σ_penalty w_j(v) g_j, the maxima over
//! the start set, then every filter in order. 𝒯_J is the per-element compliance sensitivity
//! (weighted over load cases, [`crate::explore::tsf::element_tsf`]); larger means "keep".
//!
//! On several ranks ([`sensitivity_on`]) without terms and filters, each rank computes T̂ on its
//! share of the elements only ([`Local`]: its owned elements and three layers of neighbours),
//! element by element with the whole-box arithmetic, the maximum reduced over the ranks (exact):
//! the bits of one process there. Terms (their values and fields are sums over every element)
//! and filters (extrusion columns, mirror pairs and the feature-size halo reach across the
//! ranks' pieces) need the whole field: with any of them every rank computes the whole field
//! from the whole displacement it holds (the solver all-gathers it), as one process does, and
//! the tracer then reads its share of it; the result is the same field, at one process's cost.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::explore::filter::Filter;
use crate::explore::front::TermPoint;
use crate::explore::local::Local;
use crate::explore::start::Roles;
use crate::explore::term::{DesignState, Term, TermRole};
use crate::explore::tsf;
use crate::fea::{Model, Solution, element_stresses};

/// The sensitivity of one design, with the terms' values there.
#[derive(Clone, Debug)]
pub struct Sensitivity {
    /// T̂ per element.
    pub field: Vec<f64>,
    /// Per term: value, limit, feasibility, weight.
    pub terms: Vec<TermPoint>,
}

/// Largest |v| over the start set (1 when all are zero, so that dividing keeps zeros).
fn max_abs(v: &[f64], roles: &Roles) -> f64 {
    let m = v
        .iter()
        .zip(&roles.start)
        .filter(|(_, s)| **s)
        .map(|(x, _)| x.abs())
        .fold(0.0, f64::max);
    if m > 0.0 { m } else { 1.0 }
}

/// Everything the combination needs about the design being analysed.
pub struct Analysed<'a> {
    /// The model.
    pub model: &'a Model,
    /// Element roles (start, frozen, active).
    pub roles: &'a Roles,
    /// Per-element material fraction.
    pub density: &'a [f64],
    /// Per-element stiffness scale the solve used.
    pub scale: &'a [f64],
    /// The solve.
    pub solution: &'a Solution,
    /// Load-case weights.
    pub weights: &'a [f64],
    /// The step's target volume fraction.
    pub volume_fraction: f64,
    /// The ranks analysing the design together (the terms' own solves go through them).
    pub comm: &'a dyn crate::dist::Communicator,
}

/// [`sensitivity`] on this rank's share `local` of the elements (see the module doc): the
/// field is exact on [`Local::sensitivity_elems`] (zero elsewhere) when there are no terms and
/// no filters, and whole otherwise; the term values are the whole design's either way.
pub fn sensitivity_on(
    a: &Analysed,
    local: &Local,
    terms: &mut [Box<dyn Term>],
    filters: &[Box<dyn Filter>],
) -> Result<Sensitivity> {
    if local.is_whole() || !terms.is_empty() || !filters.is_empty() {
        return sensitivity(a, terms, filters);
    }
    let model = a.model;
    let elems = local.sensitivity_elems();
    let cases: Vec<&[f64]> = a
        .solution
        .cases
        .iter()
        .map(|c| c.displacement.to_box())
        .collect();
    let vals: Vec<f64> = elems
        .par_iter()
        .map(|&e| tsf::element_tsf_at(model, a.scale, &cases, a.weights, e))
        .collect();
    let mut field = vec![0.0; model.lattice.num_elems()];
    elems.iter().zip(vals).for_each(|(&e, v)| field[e] = v);
    let m = local.max_abs_start(a.comm, &field, a.roles);
    elems.iter().for_each(|&e| field[e] /= m);
    // The first element (in box order) that is not finite, over every rank's owned ones.
    let bad = local
        .owned()
        .iter()
        .copied()
        .find(|&e| !field[e].is_finite())
        .map_or(u64::MAX, |e| e as u64);
    let mut first = [bad];
    a.comm.allreduce_u64(&mut first, crate::dist::Reduce::Min);
    if first[0] != u64::MAX {
        let e = first[0] as usize;
        return Err(Error::Numerical(format!(
            "the sensitivity of element {e} (cell {:?}) is not finite",
            model.lattice.elem_coords(e)
        )));
    }
    Ok(Sensitivity {
        field,
        terms: Vec::new(),
    })
}

/// Compute T̂ for a design.
pub fn sensitivity(
    a: &Analysed,
    terms: &mut [Box<dyn Term>],
    filters: &[Box<dyn Filter>],
) -> Result<Sensitivity> {
    let model = a.model;
    let ne = model.lattice.num_elems();
    let stresses: Vec<Vec<f64>> = a
        .solution
        .cases
        .iter()
        .map(|c| element_stresses(model, a.scale, c.displacement.to_box()))
        .collect();
    let mut field = vec![0.0; ne];
    tsf::element_tsf(model, a.scale, &stresses, a.weights, &mut field);
    let m = max_abs(&field, a.roles);
    field.iter_mut().for_each(|v| *v /= m);
    let mut points = Vec::with_capacity(terms.len());
    if !terms.is_empty() {
        let state = DesignState {
            model,
            density: a.density,
            solution: a.solution,
            stress: &stresses,
            active: &a.roles.active,
            volume_fraction: a.volume_fraction,
            comm: a.comm,
        };
        for t in terms.iter_mut() {
            let ev = t.evaluate(&state)?;
            if ev.field.len() != ne {
                return Err(Error::Invalid(format!(
                    "term '{}' returned {} field values for {ne} elements",
                    t.name(),
                    ev.field.len()
                )));
            }
            let w = t.weight(a.volume_fraction);
            let norm = match t.role() {
                TermRole::Augment => max_abs(&ev.field, a.roles),
                TermRole::Penalty => 1.0,
            };
            let k = w / norm;
            field
                .iter_mut()
                .zip(&ev.field)
                .for_each(|(f, g)| *f += k * g);
            points.push(TermPoint {
                name: t.name().to_string(),
                value: ev.value,
                limit: ev.limit,
                feasible: ev.limit.is_none_or(|l| ev.value <= l),
                weight: w,
            });
        }
    }
    for f in filters {
        f.apply(&model.lattice, &a.roles.active, &mut field);
    }
    if let Some(e) = field.iter().position(|v| !v.is_finite()) {
        return Err(Error::Numerical(format!(
            "the sensitivity of element {e} (cell {:?}) is not finite",
            model.lattice.elem_coords(e)
        )));
    }
    Ok(Sensitivity {
        field,
        terms: points,
    })
}

//! The tracer's settings, the `[explore]` table of the problem file: steps, inner-loop tolerance, stop criteria.
//!
//! Volume fractions are of the start set's volume. Every key has a default; unknown keys are
//! errors. [`Settings::validate`] names the offending key.

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::fea::Model;

/// PareTO tracing settings.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// Stop at this volume fraction (the lightest design traced), in (0, 1).
    pub min_volume_fraction: f64,
    /// The initial volume step Δv (fraction of the start volume removed per step).
    pub step: f64,
    /// The largest Δv the step may grow to where the front is flat.
    pub max_step: f64,
    /// The smallest Δv: when a step fails even at this size the trace stops and says why.
    pub min_step: f64,
    /// Grow Δv by 1.5 (up to `max_step`) after a step whose compliance rose by less than this
    /// ratio (e.g. 1.02: less than 2%) and whose inner loop converged.
    pub flat_ratio: f64,
    /// Halve Δv and retry when a step's compliance ratio exceeds the volume ratio to this power:
    /// C_new/C_old > (v_old/v_new)^jump_exponent. A traced front rises like v^−p with p about
    /// 1–2, so a step of local exponent above 3 is a jump (a member cut, a collapse).
    pub jump_exponent: f64,
    /// At the smallest step `min_step`, a jump whose compliance ratio C_new/C_old is at most
    /// this is accepted as a topology change (a member cut that no smaller step avoids) and
    /// flagged in the front (`jump`); a larger one, or a second jump right after an accepted
    /// one, stops the trace (`cannot_recover`).
    pub max_jump_ratio: f64,
    /// Cap on fixed-point (inner) iterations per step; a step that reaches it has not converged.
    pub max_inner_iterations: usize,
    /// After this many inner iterations, the share of the new sensitivity in the running
    /// average decays (×0.8 per iteration from ½), so that oscillating loops settle.
    pub relax_after: usize,
    /// The inner loop has converged when the compliance changes by less than this, relative,
    /// between two inner iterations.
    pub tolerance: f64,
    /// Volume fractions at which to keep the design (the trace lands on each exactly); the
    /// first and the last design are always kept.
    pub designs_at: Vec<f64>,
    /// Bound on the largest nodal displacement of a delivered design (the FEA of its cells of
    /// fraction ≥ ½, over their nodes, all load cases): the trace stops at the first step that
    /// takes the displacement from within the bound to above it, and a traced design above it
    /// (e.g. a start set with a floppy island) is not delivered.
    pub max_displacement: Option<f64>,
    /// Mass limit, a requirement mass ≤ M on every delivered design (material density × the
    /// volume of its cells of fraction ≥ ½; needs a material density). The trace lands a
    /// design at the limit and goes on to `min_volume_fraction`; the heavier designs it passed
    /// through are intermediate iterates, not delivered ([`crate::explore::ParetoFront::undelivered`]).
    pub mass_limit: Option<f64>,
    /// Weights of the load cases' compliances by case name (missing cases weigh 1).
    pub case_weights: BTreeMap<String, f64>,
    /// Sub-samples per element edge for the fraction of an element above the level set.
    pub subsamples: usize,
    /// Reject steps that disconnect a load from the supports.
    pub check_connectivity: bool,
    /// Clear material one cell thick and cut cells beside no material from every thresholded
    /// design ([`crate::explore::thin`]): the minimum member thickness of two cells that keeps
    /// the solver's iteration counts bounded on real parts. Off by default: on coarse grids it
    /// costs front quality (see the module).
    pub clear_thin: bool,
    /// CG tolerance of the tracer's solves (relative residual); `None`: the model's.
    pub solver_tolerance: Option<f64>,
    /// Constraint terms, `[[explore.term]]` (support volume, stress, tool access); the caller
    /// builds them with [`crate::explore::build_term`] and passes them to the tracer.
    pub term: Vec<crate::explore::TermSettings>,
    /// Design filters, `[[explore.filter]]` (extrusion, mirror, feature size); built with
    /// [`crate::explore::build_filter`].
    pub filter: Vec<crate::explore::FilterSettings>,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            min_volume_fraction: 0.3,
            step: 0.025,
            max_step: 0.05,
            min_step: 0.025 / 16.0,
            flat_ratio: 1.02,
            jump_exponent: 3.0,
            max_jump_ratio: 1.25,
            max_inner_iterations: 25,
            relax_after: 5,
            tolerance: 1e-3,
            designs_at: Vec::new(),
            max_displacement: None,
            mass_limit: None,
            case_weights: BTreeMap::new(),
            subsamples: 4,
            check_connectivity: true,
            clear_thin: false,
            solver_tolerance: None,
            term: Vec::new(),
            filter: Vec::new(),
        }
    }
}

impl Settings {
    /// Check every value against `model`; errors name the key.
    pub fn validate(&self, model: &Model) -> Result<()> {
        let bad = |key: &str, v: &dyn std::fmt::Display, what: &str| {
            Err(Error::Invalid(format!(
                "explore.{key} = {v} is invalid: it must be {what}"
            )))
        };
        let s = self;
        let frac = |v: f64| v.is_finite() && v > 0.0 && v < 1.0;
        if !frac(s.min_volume_fraction) {
            return bad("min_volume_fraction", &s.min_volume_fraction, "in (0, 1)");
        }
        if !frac(s.step) {
            return bad("step", &s.step, "in (0, 1)");
        }
        if !(s.max_step.is_finite() && s.max_step >= s.step && s.max_step < 1.0) {
            return bad("max_step", &s.max_step, "at least step and below 1");
        }
        if !(s.min_step.is_finite() && s.min_step > 0.0 && s.min_step <= s.step) {
            return bad("min_step", &s.min_step, "positive and at most step");
        }
        if !(s.flat_ratio.is_finite() && s.flat_ratio >= 1.0) {
            return bad("flat_ratio", &s.flat_ratio, "a number >= 1");
        }
        if !(s.jump_exponent.is_finite() && s.jump_exponent > 0.0) {
            return bad("jump_exponent", &s.jump_exponent, "a positive number");
        }
        if !(s.max_jump_ratio.is_finite() && s.max_jump_ratio >= 1.0) {
            return bad("max_jump_ratio", &s.max_jump_ratio, "a number >= 1");
        }
        if s.max_inner_iterations < 2 {
            return bad(
                "max_inner_iterations",
                &s.max_inner_iterations,
                "at least 2",
            );
        }
        if !(s.tolerance.is_finite() && s.tolerance > 0.0) {
            return bad("tolerance", &s.tolerance, "a positive number");
        }
        if let Some(v) = s
            .designs_at
            .iter()
            .find(|v| !(v.is_finite() && **v > 0.0 && **v <= 1.0))
        {
            return bad("designs_at", v, "a list of volume fractions in (0, 1]");
        }
        if let Some(d) = s.max_displacement
            && !(d.is_finite() && d > 0.0)
        {
            return bad("max_displacement", &d, "a positive number");
        }
        if let Some(m) = s.mass_limit {
            if !(m.is_finite() && m > 0.0) {
                return bad("mass_limit", &m, "a positive number");
            }
            if model.material.density <= 0.0 {
                return Err(Error::Invalid(
                    "explore.mass_limit needs the material density: set material.density".into(),
                ));
            }
        }
        for (name, w) in &s.case_weights {
            if !model.cases.iter().any(|c| &c.name == name) {
                let known: Vec<&str> = model.cases.iter().map(|c| c.name.as_str()).collect();
                return Err(Error::Invalid(format!(
                    "explore.case_weights names load case '{name}', which does not exist \
                     (cases: {known:?})"
                )));
            }
            if !(w.is_finite() && *w >= 0.0) {
                return bad(&format!("case_weights.{name}"), w, "a number >= 0");
            }
        }
        if let Some(t) = s.solver_tolerance
            && !(t.is_finite() && t > 0.0 && t < 1.0)
        {
            return bad("solver_tolerance", &t, "in (0, 1)");
        }
        if !(1..=16).contains(&s.subsamples) {
            return bad("subsamples", &s.subsamples, "between 1 and 16");
        }
        Ok(())
    }

    /// The weight of each of `model`'s load cases, in the model's order.
    pub fn weights(&self, model: &Model) -> Vec<f64> {
        model
            .cases
            .iter()
            .map(|c| self.case_weights.get(&c.name).copied().unwrap_or(1.0))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_are_errors_and_defaults_fill_the_rest() {
        let s: Settings = toml::from_str("step = 0.05\nmax_step = 0.1").unwrap();
        assert_eq!(s.step, 0.05);
        assert_eq!(s.min_volume_fraction, 0.3);
        let e = toml::from_str::<Settings>("stpe = 0.05").unwrap_err();
        assert!(e.to_string().contains("stpe"), "{e}");
    }
}

//! Settings shared by the constraint terms: the adaptive weight schedule, axis names, and the
//! `[[explore.term]]` entry that builds any term.
//!
//! **Weight schedule.** Every term's weight is
//!
//! ```text
//! w(vf) = (start + (end − start) · t) · (1 + gain · max(0, value / limit − 1)),
//! t     = clamp((1 − vf) / (1 − end_fraction), 0, 1)
//! ```
//!
//! a linear ramp from `start` at volume fraction 1 to `end` at `end_fraction` (constant below),
//! multiplied, for a term with a limit, by a violation factor driven by the latest evaluated
//! value: 1 while the constraint holds, growing linearly with the relative excess. The ramp is
//! the paper's schedule for the accessibility penalty (section 5.7: λ₃ = 0.01 rising to 0.2 at
//! low volume fractions); the violation factor is a simple adaptive weighting in the sense of
//! section 5.3.2 (weights "selected using adaptive weighting schemes", refs. [82, 83]): a
//! constraint that is violated pushes harder the more it is violated. It is not a reproduction
//! of any one published update rule.

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::explore::stress::{StressSettings, StressTerm};
use crate::explore::support::{SupportSettings, SupportTerm};
use crate::explore::term::Term;
use crate::explore::tool::{ToolSettings, ToolTerm};
use crate::fea::Model;

/// The adaptive weight of a term, see the module docs for the formula.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightSettings {
    /// Weight at volume fraction 1 (dimensionless, ≥ 0).
    pub start: f64,
    /// Weight at and below `end_fraction` (dimensionless, ≥ 0).
    pub end: f64,
    /// Volume fraction at which the ramp reaches `end`, in [0, 1).
    pub end_fraction: f64,
    /// Growth of the weight per unit relative violation `value / limit − 1` (dimensionless,
    /// ≥ 0; only for terms with a limit; 0 turns the violation factor off).
    #[serde(default)]
    pub gain: f64,
}

impl WeightSettings {
    /// A constant weight `w`.
    pub fn constant(w: f64) -> Self {
        Self {
            start: w,
            end: w,
            end_fraction: 0.0,
            gain: 0.0,
        }
    }

    /// Check every field; `key` names the settings entry in messages (e.g. "support.weight").
    pub fn validate(&self, key: &str) -> Result<()> {
        let bad = |field: &str, v: f64, what: &str| {
            Err(Error::Invalid(format!(
                "{key}.{field} = {v} is invalid: it must be {what}"
            )))
        };
        if !(self.start.is_finite() && self.start >= 0.0) {
            return bad("start", self.start, "a finite number >= 0");
        }
        if !(self.end.is_finite() && self.end >= 0.0) {
            return bad("end", self.end, "a finite number >= 0");
        }
        if !(self.end_fraction.is_finite() && (0.0..1.0).contains(&self.end_fraction)) {
            return bad("end_fraction", self.end_fraction, "in [0, 1)");
        }
        if !(self.gain.is_finite() && self.gain >= 0.0) {
            return bad("gain", self.gain, "a finite number >= 0");
        }
        Ok(())
    }

    /// The weight at volume fraction `vf`, given the latest value and limit of the term.
    pub fn at(&self, vf: f64, value: Option<f64>, limit: Option<f64>) -> f64 {
        let t = ((1.0 - vf) / (1.0 - self.end_fraction)).clamp(0.0, 1.0);
        let t = if t.is_nan() { 0.0 } else { t };
        let base = self.start + (self.end - self.start) * t;
        let factor = match (value, limit) {
            (Some(v), Some(l)) if l > 0.0 && v.is_finite() => {
                1.0 + self.gain * (v / l - 1.0).max(0.0)
            }
            (Some(v), Some(l)) if l <= 0.0 && v > l => 1.0 + self.gain,
            _ => 1.0,
        };
        base * factor
    }
}

/// A signed grid axis, e.g. `+z` (build direction) or `x` (an axis without sign).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SignedAxis {
    /// 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// True for the positive direction.
    pub positive: bool,
}

/// Parse `"x"`, `"+y"`, `"-z"` (case-insensitive) for settings key `key`; a missing sign is `+`.
pub fn parse_axis(key: &str, s: &str) -> Result<SignedAxis> {
    let t = s.trim().to_ascii_lowercase();
    let (positive, name) = match t.strip_prefix('-') {
        Some(rest) => (false, rest),
        None => (true, t.strip_prefix('+').unwrap_or(&t)),
    };
    let axis = match name {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        _ => {
            return Err(Error::Invalid(format!(
                "{key} = \"{s}\" is not an axis: use x, y or z, optionally signed (\"+z\", \"-y\")"
            )));
        }
    };
    Ok(SignedAxis { axis, positive })
}

/// Check that `axis` exists in a problem of dimension `dim` (z does not in 2D).
pub fn check_axis_dim(key: &str, axis: usize, dim: usize) -> Result<()> {
    if axis >= dim {
        return Err(Error::Invalid(format!(
            "{key}: axis {} does not exist in a {dim}D problem (use x or y)",
            ["x", "y", "z"][axis.min(2)]
        )));
    }
    Ok(())
}

/// One `[[explore.term]]` entry: `kind = "support" | "stress" | "tool"` and that term's settings.
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TermSettings {
    /// Additive-manufacturing support volume, see [`SupportSettings`].
    Support(SupportSettings),
    /// Von Mises stress p-norm bound, see [`StressSettings`].
    Stress(StressSettings),
    /// Tool inaccessibility penalty, see [`ToolSettings`].
    Tool(ToolSettings),
}

/// Build the term of `settings` for `model`; relative tool mesh paths resolve against `base_dir`
/// (the problem file's folder).
pub fn build_term(
    settings: &TermSettings,
    model: &Model,
    base_dir: &Path,
) -> Result<Box<dyn Term>> {
    Ok(match settings {
        TermSettings::Support(s) => Box::new(SupportTerm::new(s, model)?),
        TermSettings::Stress(s) => Box::new(StressTerm::new(s, model)?),
        TermSettings::Tool(s) => Box::new(ToolTerm::new(s, &model.grid, base_dir)?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weight_ramps_linearly_and_grows_with_violation() {
        let w = WeightSettings {
            start: 0.01,
            end: 0.2,
            end_fraction: 0.3,
            gain: 2.0,
        };
        assert!((w.at(1.0, None, None) - 0.01).abs() < 1e-15);
        assert!((w.at(0.3, None, None) - 0.2).abs() < 1e-15);
        assert!((w.at(0.1, None, None) - 0.2).abs() < 1e-15);
        assert!((w.at(0.65, None, None) - 0.105).abs() < 1e-12);
        assert!((w.at(1.0, Some(0.5), Some(1.0)) - 0.01).abs() < 1e-15);
        assert!((w.at(1.0, Some(1.5), Some(1.0)) - 0.02).abs() < 1e-15);
        assert!(
            WeightSettings {
                end_fraction: 1.0,
                ..w
            }
            .validate("t.weight")
            .is_err()
        );
        assert!(
            WeightSettings { gain: -1.0, ..w }
                .validate("t.weight")
                .is_err()
        );
    }

    #[test]
    fn axes_parse_with_and_without_sign() {
        assert_eq!(
            parse_axis("a", "+z").unwrap(),
            SignedAxis {
                axis: 2,
                positive: true
            }
        );
        assert_eq!(
            parse_axis("a", "-Y").unwrap(),
            SignedAxis {
                axis: 1,
                positive: false
            }
        );
        assert_eq!(parse_axis("a", "x").unwrap().axis, 0);
        let e = parse_axis("support.build_direction", "w").unwrap_err();
        assert!(e.to_string().contains("support.build_direction"));
    }

    #[test]
    fn term_entries_are_tagged_by_kind_and_reject_unknown_keys() {
        let t: TermSettings =
            toml::from_str("kind = \"support\"\nbuild_direction = \"+y\"").unwrap();
        assert!(matches!(t, TermSettings::Support(_)));
        let e = toml::from_str::<TermSettings>("kind = \"support\"\nbuild_dir = \"+y\"");
        assert!(e.unwrap_err().to_string().contains("build_dir"));
        let e = toml::from_str::<TermSettings>("kind = \"glue\"");
        assert!(e.is_err());
    }
}

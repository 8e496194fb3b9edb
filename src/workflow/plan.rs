//! The plan of a problem: its classified requirements and the ordered phases prune → explore → check.
//!
//! [`Plan::new`] decides, from the classes of [`crate::workflow::classify`], which
//! requirements are pruned up front (every pointwise constraint; the order does not matter,
//! Proposition 3), which become TSF terms (augmented: global; penalised: local), which filters
//! apply, where the trace stops, and what `check` will evaluate on every design. `Display`
//! prints the table a person reads; `Serialize` is the `--json` form.

use std::fmt;

use serde::Serialize;

use crate::error::Result;
use crate::problem::Problem;
use crate::workflow::classify::{Class, Requirement, Source, classify};

/// What one phase does with one requirement.
#[derive(Clone, Debug, Serialize)]
pub struct Step {
    /// The requirement's name.
    pub requirement: String,
    /// Its kind.
    pub kind: String,
    /// Its class.
    pub class: Class,
    /// What this phase does with it.
    pub action: String,
}

/// One phase of the workflow.
#[derive(Clone, Debug, Serialize)]
pub struct Phase {
    /// `prune`, `explore` or `check`.
    pub name: &'static str,
    /// Whether the phase runs for this problem (explore needs supports and loads).
    pub runs: bool,
    /// One line saying what the phase does.
    pub summary: String,
    /// Per requirement it handles, in order.
    pub steps: Vec<Step>,
}

/// The plan: every requirement with its class and reason, then the phases in order.
#[derive(Clone, Debug, Serialize)]
pub struct Plan {
    /// The problem's name.
    pub problem: String,
    /// Every requirement, classified ([`classify`]).
    pub requirements: Vec<Requirement>,
    /// prune, explore, check.
    pub phases: Vec<Phase>,
    /// Things a person should know before running (e.g. a constraint that is written as
    /// pointwise but depends on the design).
    pub warnings: Vec<String>,
}

fn step(r: &Requirement, action: impl Into<String>) -> Step {
    Step {
        requirement: r.name.clone(),
        kind: r.kind.clone(),
        class: r.class,
        action: action.into(),
    }
}

impl Plan {
    /// Classify `problem`'s requirements and lay out the phases.
    pub fn new(problem: &Problem) -> Result<Plan> {
        let requirements = classify(problem)?;
        let f = &problem.file;
        let default_mode = problem.default_mode();
        let mut warnings = Vec::new();

        // Prune.
        let mut prune = Vec::new();
        for r in &requirements {
            match (&r.source, r.class) {
                (Source::Domain, _) => {
                    prune.push(step(
                        r,
                        "the domain's cells on the voxel grid: the start of the intersection",
                    ));
                }
                (Source::Constraint { index }, Class::Pointwise) => {
                    let c = &f.constraints[*index];
                    let mode = c.mode.unwrap_or(default_mode);
                    let how = match c.kind.as_str() {
                        "containment_under_motion" => match c.test.as_deref() {
                            Some("sampled") => format!(
                                "unsweep by a sampled test at {} poses (naive, for comparison)",
                                c.poses.unwrap_or(64)
                            ),
                            _ => "unsweep by exact trajectory tests (certified sphere tracing for inner cells)".into(),
                        },
                        "keep_in" | "keep_out" => "point membership in the region".into(),
                        "fixture_accessibility" => {
                            "FFT correlation of the head with the fixtures, per head rotation".into()
                        }
                        "minkowski_containment" => "erosion E ⊖ (−B) by FFT convolution".into(),
                        _ => "point membership".into(),
                    };
                    prune.push(step(
                        r,
                        format!(
                            "maximal element: {how}; {} cells",
                            serde_json::to_value(mode)
                                .ok()
                                .and_then(|v| v.as_str().map(str::to_string))
                                .unwrap_or_default()
                        ),
                    ));
                }
                (Source::Constraint { .. }, _) => {
                    prune.push(step(
                        r,
                        format!(
                            "{}: only its design-independent part is pruned (the head against the fixtures); the part itself is routed to exploration as the tool-access term `{} (part access)`",
                            r.class, r.name
                        ),
                    ));
                }
                (Source::Preserve { .. }, _) => {
                    prune.push(step(r, "its cells are checked against every pruned set (infeasible if one is removed)"));
                }
                _ => {}
            }
        }
        let n_pointwise = f.constraints.len();
        let prune_summary = if n_pointwise == 0 {
            "no pointwise constraints: the start set is the domain".to_string()
        } else {
            format!(
                "intersect the domain with the maximal elements of {n_pointwise} pointwise constraint(s); the order is irrelevant (Proposition 3): any order gives the same set"
            )
        };

        // Explore.
        let has_loads = !f.supports.is_empty() && !f.loads.is_empty();
        let e = &f.explore;
        let mut explore = Vec::new();
        for r in &requirements {
            let action = match (r.class, r.kind.as_str()) {
                (Class::Objective, "compliance") => {
                    "FEA of every design; its topological sensitivity drives the trace".into()
                }
                (Class::Objective, _) => {
                    "removed step by step from the start set (volume fraction 1 → the stop)".into()
                }
                (Class::Global, "mass_limit") => format!(
                    "a design lands at mass {}; only designs with mass ≤ {} are delivered (the heavier ones are intermediate iterates)",
                    r.limit.unwrap_or(0.0),
                    r.limit.unwrap_or(0.0)
                ),
                (Class::Global, _) => format!(
                    "augments the TSF (eq. 76){}",
                    r.limit
                        .map(|l| format!("; weight grows while above its limit {l}"))
                        .unwrap_or_default()
                ),
                (Class::Local, "tool") => format!(
                    "penalises the TSF by μ (eq. 77){}",
                    r.limit
                        .map(|l| format!("; limit {l} on the inaccessible removed volume"))
                        .unwrap_or_default()
                ),
                (Class::Filter, _) => "filters the TSF before thresholding".into(),
                (Class::Stop, "max_displacement") => format!(
                    "stop at the first step whose design exceeds displacement {}; no delivered design exceeds it",
                    r.limit.unwrap_or(0.0)
                ),
                (Class::Stop, _) => format!("stop at volume fraction {}", e.min_volume_fraction),
                _ => continue,
            };
            explore.push(step(r, action));
        }
        let n = |c: Class| requirements.iter().filter(|r| r.class == c).count();
        let explore_summary = if has_loads {
            format!(
                "PareTO from the start set: the compliance TSF augmented by {} global term(s), penalised by {} local term(s), {} filter(s); stops at the first of {} criteria",
                requirements
                    .iter()
                    .filter(|r| r.class == Class::Global && matches!(r.source, Source::Term { .. }))
                    .count(),
                requirements
                    .iter()
                    .filter(|r| r.class == Class::Local && matches!(r.source, Source::Term { .. }))
                    .count(),
                n(Class::Filter),
                n(Class::Stop)
            )
        } else {
            "no [[support]] and [[load]]: nothing to explore; the maximal element is the result"
                .to_string()
        };
        let has_terms = !e.term.is_empty() || !e.filter.is_empty();
        if !has_loads && has_terms {
            warnings.push(
                "[[explore.term]] / [[explore.filter]] are given but there are no [[support]] and [[load]]: they are not used".into(),
            );
        }

        // Check.
        let check: Vec<Step> = requirements
            .iter()
            .map(|r| step(r, check_method(r)))
            .collect();

        Ok(Plan {
            problem: problem.name(),
            requirements,
            phases: vec![
                Phase {
                    name: "prune",
                    runs: true,
                    summary: prune_summary,
                    steps: prune,
                },
                Phase {
                    name: "explore",
                    runs: has_loads,
                    summary: explore_summary,
                    steps: explore,
                },
                Phase {
                    name: "check",
                    runs: true,
                    summary: "every requirement on every design, by forward solvers independent of the ones that pruned".into(),
                    steps: check,
                },
            ],
            warnings,
        })
    }
}

/// How `check` evaluates a requirement (one line, for the plan).
pub fn check_method(r: &Requirement) -> String {
    match r.kind.as_str() {
        "domain" => "the design lies inside the domain".into(),
        "containment_under_motion" => "boundary points at 720 evenly spaced poses inside the envelope; margin = least distance to the envelope along the motion".into(),
        "keep_in" | "keep_out" => "boundary points against the region by winding numbers; margin = distance to the region's surface".into(),
        "fixture_accessibility" => "direct head–fixture intersection tests (parry3d) over the design's footprint".into(),
        "minkowski_containment" => "points of the moved body inside the envelope by winding numbers".into(),
        "preserve" => "every preserved cell is solid in the design".into(),
        "compliance" => "FEA of the design: fᵀu (a value, not a pass/fail)".into(),
        "volume" => "the design's volume (a value)".into(),
        "support" => "support volume of the design by the overhang rule".into(),
        "stress" => "von Mises p-norm from the FEA of the design".into(),
        "tool" => "inaccessible removed volume: cells the design leaves void where μ > threshold".into(),
        "extrusion" | "mirror" | "feature_size" => "the volume that breaks the filter's shape (a value)".into(),
        "mass_limit" => "density × volume of the design".into(),
        "max_displacement" => "largest nodal displacement of the design's nodes (FEA)".into(),
        "min_volume_fraction" => "the design's volume fraction of the start set (a value)".into(),
        _ => "not checked".into(),
    }
}

impl fmt::Display for Plan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "plan for `{}`", self.problem)?;
        writeln!(f)?;
        writeln!(f, "requirements:")?;
        let w = self
            .requirements
            .iter()
            .map(|r| r.name.chars().count())
            .max()
            .unwrap_or(4)
            .max(4);
        for r in &self.requirements {
            let limit = r
                .limit
                .map(|l| format!(" (limit {l} {})", r.unit))
                .unwrap_or_default();
            writeln!(
                f,
                "  {:<w$}  {:<9}  {}{limit}",
                r.name,
                r.class.as_str(),
                r.reason,
            )?;
        }
        for (i, p) in self.phases.iter().enumerate() {
            writeln!(f)?;
            writeln!(
                f,
                "{}. {}{}: {}",
                i + 1,
                p.name,
                if p.runs { "" } else { " (skipped)" },
                p.summary
            )?;
            for s in &p.steps {
                writeln!(
                    f,
                    "  {:<w$}  {:<9}  {}",
                    s.requirement,
                    s.class.as_str(),
                    s.action
                )?;
            }
        }
        for m in &self.warnings {
            writeln!(f)?;
            writeln!(f, "warning: {m}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_plan_prunes_pointwise_constraints_and_explores_the_rest_in_order() {
        let p = Problem::parse(
            r#"
[domain]
box = { min = [0, 0], max = [10, 5] }
voxel = 1
[[constraint]]
name = "corner"
kind = "keep_out"
region = { box = { min = [0, 0], max = [1, 1] } }
[[support]]
region = { face = "x-" }
[[load]]
region = { point = [10, 2.5] }
force = [0, -1]
[[explore.term]]
kind = "support"
"#,
            Path::new("p.toml"),
        )
        .unwrap();
        let plan = Plan::new(&p).unwrap();
        let names: Vec<&str> = plan.phases.iter().map(|p| p.name).collect();
        assert_eq!(names, ["prune", "explore", "check"]);
        assert!(plan.phases[0].summary.contains("order is irrelevant"));
        assert!(
            plan.phases[0]
                .steps
                .iter()
                .any(|s| s.requirement == "corner")
        );
        assert!(
            plan.phases[1]
                .steps
                .iter()
                .any(|s| s.kind == "support" && s.action.contains("augments"))
        );
        assert!(
            !plan.phases[1]
                .steps
                .iter()
                .any(|s| s.requirement == "corner")
        );
        let text = plan.to_string();
        assert!(
            text.contains("pointwise") && text.contains("global"),
            "{text}"
        );
        assert!(plan.warnings.is_empty(), "{:?}", plan.warnings);
    }
}

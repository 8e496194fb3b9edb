//! The classification of every requirement of a problem file into the class that decides its solver (paper §3.4).
//!
//! A requirement is **pointwise** when it can be decided from the query point alone (a fixed
//! envelope, motion, region, body or fixtures): its maximal element is pruned up front, in any
//! order (paper §3.2.3, §4, Proposition 3). A **global** requirement depends on the whole design
//! (support volume, stress p-norm): its topological sensitivity augments the compliance TSF
//! (§5.2, §5.3.2, eq. 76). A **local** one depends on the design near the point (a tool that can
//! hit the part itself, §4.5, §5.7): its violation field penalises the TSF (§5.3.3, eq. 77).
//! **Filters** shape the sensitivity (2.5D, symmetry, feature size; Fig. 5). **Stop** criteria
//! end the trace (minimum volume fraction, displacement bound). A mass limit is global too, but
//! mass falls monotonically along the front: it bounds which traced designs are delivered
//! instead of adding a term. The **objective** is compliance against volume (§5.1).
//!
//! The rule that decides "pointwise" is the paper's: a constraint whose parameters make it
//! depend on the design is not pointwise, whatever section of the file it is written in. A
//! fixture-accessibility head that reaches below the top of the domain can hit the part itself,
//! so it is local (§4.5), not pointwise.

use serde::Serialize;

use crate::error::Result;
use crate::explore::{FilterSettings, TermSettings};
use crate::problem::Problem;

/// The class of a requirement: which solver handles it, and when.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// Decidable from the query point alone: pruned up front, order irrelevant.
    Pointwise,
    /// Depends on the whole design: its TSF augments the compliance TSF.
    Global,
    /// Depends on the design near the point: its violation field penalises the TSF.
    Local,
    /// Shapes the sensitivity field (and so the designs) rather than bounding a value.
    Filter,
    /// Ends the Pareto trace.
    Stop,
    /// What the trace optimises: compliance against volume.
    Objective,
}

impl Class {
    /// The lower-case name, as in JSON.
    pub fn as_str(&self) -> &'static str {
        match self {
            Class::Pointwise => "pointwise",
            Class::Global => "global",
            Class::Local => "local",
            Class::Filter => "filter",
            Class::Stop => "stop",
            Class::Objective => "objective",
        }
    }
}

impl std::fmt::Display for Class {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Where a requirement comes from in the problem file.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "section", rename_all = "snake_case")]
pub enum Source {
    /// `[domain]`: the design domain Ω0.
    Domain,
    /// `[[constraint]]` number `index` (0-based).
    Constraint {
        /// Index in the file's `[[constraint]]` list.
        index: usize,
    },
    /// `[[preserve]]` number `index` (0-based).
    Preserve {
        /// Index in the file's `[[preserve]]` list.
        index: usize,
    },
    /// `[[support]]` and `[[load]]`: the analysis that gives compliance and displacements.
    Loads,
    /// `[[explore.term]]` number `index` (0-based).
    Term {
        /// Index in the file's `[[explore.term]]` list.
        index: usize,
    },
    /// `[[explore.filter]]` number `index` (0-based).
    Filter {
        /// Index in the file's `[[explore.filter]]` list.
        index: usize,
    },
    /// A key of `[explore]` (`mass_limit`, `max_displacement`, `min_volume_fraction`).
    Explore {
        /// The key.
        key: String,
    },
}

/// One requirement of a problem, with its class and why.
#[derive(Clone, Debug, Serialize)]
pub struct Requirement {
    /// The user's name (or a default naming the kind).
    pub name: String,
    /// What it is: the constraint kind (`containment_under_motion`, …), `domain`, `preserve`,
    /// `compliance`, `volume`, `support`, `stress`, `tool`, `extrusion`, `mirror`,
    /// `feature_size`, `mass_limit`, `max_displacement`, `min_volume_fraction`.
    pub kind: String,
    /// Where it is in the problem file.
    pub source: Source,
    /// Its class.
    pub class: Class,
    /// Why it has that class, citing the paper's section.
    pub reason: String,
    /// The bound on its value, where it has one (units of the problem file).
    pub limit: Option<f64>,
    /// The unit of its value and margin (e.g. "mm" for lengths, "length^3" for volumes).
    pub unit: String,
}

/// Every requirement of `problem`, classified, in the order: domain, pointwise constraints,
/// preserved regions, objective (with loads), explore terms, filters, stop criteria.
pub fn classify(problem: &Problem) -> Result<Vec<Requirement>> {
    let f = &problem.file;
    let mut out = vec![Requirement {
        name: "domain".into(),
        kind: "domain".into(),
        source: Source::Domain,
        class: Class::Pointwise,
        reason: "Ω ⊆ Ω0: the design domain is the first set of the intersection (§3.4, eq. 35)"
            .into(),
        limit: None,
        unit: "length".into(),
    }];
    let top = domain_top(problem)?;
    for (i, c) in f.constraints.iter().enumerate() {
        let name = c
            .name
            .clone()
            .unwrap_or_else(|| format!("{} #{}", c.kind, i + 1));
        let (class, reason) = match c.kind.as_str() {
            "containment_under_motion" => (
                Class::Pointwise,
                "a point stays inside a fixed envelope along a prescribed motion whatever the rest of the design is: decidable at x alone (§3.3.2, §4.3, unsweep); pruned up front, order irrelevant (Proposition 3)".to_string(),
            ),
            "keep_in" | "keep_out" => (
                Class::Pointwise,
                "membership of x in a fixed region: decidable at x alone (§3.2.3, §4.2); pruned up front, order irrelevant (Proposition 3)".to_string(),
            ),
            "minkowski_containment" => (
                Class::Pointwise,
                "Ω ⊕ B ⊆ E with a fixed body B is a pointwise transformation x ↦ x + B (§3.3.2, eq. 29): decidable at x alone; pruned up front, order irrelevant (Proposition 3)".to_string(),
            ),
            "fixture_accessibility" => fixture_class(problem, c, top)?,
            other => (
                Class::Pointwise,
                format!("unknown kind `{other}` (the problem file is rejected when built)"),
            ),
        };
        out.push(Requirement {
            name,
            kind: c.kind.clone(),
            source: Source::Constraint { index: i },
            class,
            reason,
            limit: None,
            unit: "length".into(),
        });
    }
    for (i, p) in f.preserve.iter().enumerate() {
        out.push(Requirement {
            name: p.name.clone().unwrap_or_else(|| format!("preserve #{}", i + 1)),
            kind: "preserve".into(),
            source: Source::Preserve { index: i },
            class: Class::Pointwise,
            reason: "a fixed region that must stay material (x ∈ P ⇒ x ∈ Ω, decidable at x alone): checked against the pruned set up front (a constraint that removes a preserved cell makes the problem infeasible) and frozen during exploration (§4.3, §5.5)".into(),
            limit: Some(0.0),
            unit: "length^3".into(),
        });
    }
    let has_loads = !f.supports.is_empty() && !f.loads.is_empty();
    if has_loads {
        out.push(Requirement {
            name: "compliance".into(),
            kind: "compliance".into(),
            source: Source::Loads,
            class: Class::Objective,
            reason: "fᵀu from the FEA of the whole design under the loads and supports: the objective whose topological sensitivity drives PareTO (§5.1, §5.4)".into(),
            limit: None,
            unit: "force·length".into(),
        });
        out.push(Requirement {
            name: "volume".into(),
            kind: "volume".into(),
            source: Source::Loads,
            class: Class::Objective,
            reason: "the second objective: the trace removes volume step by step from the start set (§5.1, eq. 58)".into(),
            limit: None,
            unit: "length^3".into(),
        });
    }
    let n_file_terms = f.explore.term.len();
    for (i, t) in explore_terms(problem)?.iter().enumerate() {
        let (kind, name, class, reason, limit, unit) = match t {
            TermSettings::Tool(s) if i >= n_file_terms => (
                "tool",
                s.name.clone(),
                Class::Local,
                "routed from a fixture-accessibility [[constraint]] whose head reaches below the top of the domain: the head can hit the part itself, so reachability depends on the design near x (§4.5); the head, its tip at its lowest point, becomes a tool-access term whose violation field μ penalises the TSF (§5.3.3, eq. 77; §5.7), while its clearance of the fixtures stays pruned",
                s.limit,
                "length^3",
            ),
            TermSettings::Support(s) => (
                "support",
                s.name.clone(),
                Class::Global,
                "the support volume is an integral over the whole design (overhang rule, §5.2, eqs. 68–69): its exact discrete TSF augments the compliance TSF (§5.3.2, eq. 76)",
                s.limit,
                "length^3",
            ),
            TermSettings::Stress(s) => (
                "stress",
                s.name.clone(),
                Class::Global,
                "the von Mises p-norm depends on the FEA of the whole design; the maximum has no well-behaved TSF, the p-norm does (§5.8): its adjoint TSF augments the compliance TSF (§5.3.2, eq. 76)",
                s.limit,
                "stress",
            ),
            TermSettings::Tool(s) => (
                "tool",
                s.name.clone(),
                Class::Local,
                "μ(x) = (1_Ω ∗ 1_−T)(x)/vol T depends on the design near x: the tool can hit the part itself, so it is not pointwise (§4.5); its violation field penalises the TSF (§5.3.3, eq. 77; §5.7)",
                s.limit,
                "length^3",
            ),
        };
        out.push(Requirement {
            name: name.unwrap_or_else(|| kind.to_string()),
            kind: kind.into(),
            source: Source::Term { index: i },
            class,
            reason: reason.into(),
            limit,
            unit: unit.into(),
        });
    }
    for (i, flt) in f.explore.filter.iter().enumerate() {
        let (kind, reason) = match flt {
            FilterSettings::Extrusion { axis } => (
                "extrusion",
                format!(
                    "2.5D / through-cut along {axis}: the sensitivity is averaged along the axis so that designs are extrusions (Fig. 5 (c), §5.3, §5.6)"
                ),
            ),
            FilterSettings::Mirror { axis, at } => (
                "mirror",
                format!(
                    "mirror symmetry about {axis} = {at}: the sensitivity is averaged with its mirror image (Fig. 5, §5.3)"
                ),
            ),
            FilterSettings::FeatureSize { radius } => (
                "feature_size",
                format!(
                    "minimum feature size {radius}: a cone filter of the sensitivity (Fig. 5, §5.3)"
                ),
            ),
        };
        out.push(Requirement {
            name: kind.into(),
            kind: kind.into(),
            source: Source::Filter { index: i },
            class: Class::Filter,
            reason,
            limit: None,
            unit: "length^3".into(),
        });
    }
    let e = &f.explore;
    if let Some(m) = e.mass_limit {
        out.push(Requirement {
            name: "mass limit".into(),
            kind: "mass_limit".into(),
            source: Source::Explore {
                key: "mass_limit".into(),
            },
            class: Class::Global,
            reason: "mass = density × vol[Ω] depends on the whole design (global) and falls monotonically along the front, so it needs no TSF term: it is a requirement mass ≤ M on the delivered designs; the trace lands a design at the limit, and the heavier designs it passes are intermediate iterates (§5.1, §5.5)".into(),
            limit: Some(m),
            unit: "mass".into(),
        });
    }
    if let Some(d) = e.max_displacement {
        out.push(Requirement {
            name: "max displacement".into(),
            kind: "max_displacement".into(),
            source: Source::Explore {
                key: "max_displacement".into(),
            },
            class: Class::Stop,
            reason: "the largest displacement depends on the FEA of the whole design (global) and grows as material is removed: used as a stop, the trace ends at the first step that exceeds it, and no delivered design exceeds it (§5.5)".into(),
            limit: Some(d),
            unit: "length".into(),
        });
    }
    if has_loads {
        out.push(Requirement {
            name: "min volume fraction".into(),
            kind: "min_volume_fraction".into(),
            source: Source::Explore {
                key: "min_volume_fraction".into(),
            },
            class: Class::Stop,
            reason: format!(
                "where the trace ends: volume fraction {} of the start set (§5.4); a stop, not a bound on designs",
                e.min_volume_fraction
            ),
            limit: None,
            unit: "fraction".into(),
        });
    }
    Ok(out)
}

/// The `[[explore.term]]` list that exploration and `check` use: the file's terms, then one
/// tool-access term per fixture-accessibility constraint whose head reaches below the top of
/// the domain (§4.5: the head can hit the part itself, which no pruning can decide). That
/// term is the head mesh with its tip (the tool point) at its lowest point, the constraint's
/// head rotations about z, and the name `NAME (part access)`; the constraint itself stays
/// pruned for its design-independent part, the head against the fixtures.
pub fn explore_terms(problem: &Problem) -> Result<Vec<TermSettings>> {
    let mut out = problem.file.explore.term.clone();
    let top = domain_top(problem)?;
    for (i, c) in problem.file.constraints.iter().enumerate() {
        if c.kind != "fixture_accessibility" {
            continue;
        }
        let (Some(head), Some((low, _))) = (&c.head, head_into_domain(problem, c, top)?) else {
            continue;
        };
        let name = c
            .name
            .clone()
            .unwrap_or_else(|| format!("{} #{}", c.kind, i + 1));
        out.push(TermSettings::Tool(crate::explore::ToolSettings {
            name: Some(format!("{name} (part access)")),
            polygon: None,
            mesh: Some(head.clone()),
            angles_deg: Some(c.head_rotations_deg.clone().unwrap_or_else(|| vec![0.0])),
            rotations: None,
            tip: Some([0.0, 0.0, low]),
            threshold: 0.0,
            limit: None,
            density_threshold: 0.5,
            weight: None,
        }));
    }
    Ok(out)
}

/// For a fixture-accessibility constraint: `Some((lowest z of the head, top of the domain))`
/// when the head reaches below the top, so it can hit the part itself.
fn head_into_domain(
    problem: &Problem,
    c: &crate::problem::spec::ConstraintSpec,
    top: Option<f64>,
) -> Result<Option<(f64, f64)>> {
    let (Some(head), Some(top)) = (&c.head, top) else {
        return Ok(None);
    };
    let mesh = problem.mesh(head, "[[constraint]] head")?;
    let low = mesh.bounds().min.z;
    let tol = 1e-9 * (1.0 + top.abs());
    Ok((low < top - tol).then_some((low, top)))
}

/// The top of the domain (largest z), where a 2.5D head must stay above to be pointwise.
fn domain_top(problem: &Problem) -> Result<Option<f64>> {
    if problem.file.constraints.is_empty() {
        return Ok(None);
    }
    let (domain, _) = problem.domain()?;
    Ok(Some(domain.bounds().max.z))
}

/// Fixture accessibility is pointwise when the head (at its real height) stays above the
/// domain, so it can only hit the fixtures (§4.4); a head that reaches into the domain can hit
/// the part itself, which makes the constraint depend on the design (§4.5): local.
fn fixture_class(
    problem: &Problem,
    c: &crate::problem::spec::ConstraintSpec,
    top: Option<f64>,
) -> Result<(Class, String)> {
    let pointwise = || {
        (
            Class::Pointwise,
            "the head moves in a plane above the stock and can only hit the fixtures, which are fixed: decidable at (x, y) alone (§4.4, 2.5D); pruned up front, order irrelevant (Proposition 3)".to_string(),
        )
    };
    match head_into_domain(problem, c, top)? {
        Some((low, top)) => Ok((
            Class::Local,
            format!(
                "the head reaches down to z = {low} below the top of the domain (z = {top}), so it can hit the part itself: whether x is reachable depends on the design, not on x alone (§4.5); not pointwise: its clearance of the fixtures (design-independent) is pruned, and the part itself is routed to exploration as a tool-access term (penalised TSF, §5.7)"
            ),
        )),
        None => Ok(pointwise()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn parse(text: &str) -> Problem {
        Problem::parse(text, Path::new("test.toml")).unwrap()
    }

    #[test]
    fn a_keep_out_is_pointwise_and_a_tool_term_is_local() {
        let p = parse(
            r#"
[domain]
box = { min = [0, 0], max = [10, 5] }
voxel = 1
[[constraint]]
kind = "keep_out"
region = { box = { min = [0, 0], max = [1, 1] } }
[[support]]
region = { face = "x-" }
[[load]]
region = { point = [10, 2.5] }
force = [0, -1]
[[explore.term]]
kind = "tool"
polygon = [[0, 0], [1, 0], [1, 3], [0, 3]]
[[explore.term]]
kind = "support"
limit = 2.0
[[explore.filter]]
kind = "mirror"
axis = "y"
at = 2.5
[explore]
mass_limit = 10.0
"#,
        );
        let r = classify(&p).unwrap();
        let class = |k: &str| r.iter().find(|q| q.kind == k).unwrap().class;
        assert_eq!(class("domain"), Class::Pointwise);
        assert_eq!(class("keep_out"), Class::Pointwise);
        assert_eq!(class("tool"), Class::Local);
        assert_eq!(class("support"), Class::Global);
        assert_eq!(class("mirror"), Class::Filter);
        assert_eq!(class("mass_limit"), Class::Global);
        assert_eq!(class("compliance"), Class::Objective);
        let support = r.iter().find(|q| q.kind == "support").unwrap();
        assert_eq!(support.limit, Some(2.0));
        assert!(r.iter().all(|q| q.reason.contains('§')), "{r:?}");
    }

    #[test]
    fn a_head_that_reaches_into_the_domain_is_local_and_one_above_it_is_pointwise() {
        let dir = tempfile::tempdir().unwrap();
        let head = |name: &str, z0: f64| {
            let m = crate::geom::Cuboid::new(
                glam::DVec3::new(-1.0, -1.0, z0),
                glam::DVec3::new(1.0, 1.0, z0 + 3.0),
            )
            .unwrap()
            .mesh();
            let p = dir.path().join(name);
            crate::geom::save_mesh(&m, &p).unwrap();
            p
        };
        let (above, into) = (head("above.stl", 5.0), head("into.stl", 3.0));
        let fixture = head("fixture.stl", 0.0);
        let text = |h: &Path| {
            format!(
                "[domain]\nbox = {{ min = [0, 0, 0], max = [10, 10, 5] }}\nvoxel = 1\n[[constraint]]\nkind = \"fixture_accessibility\"\nhead = {:?}\nfixtures = [{:?}]\n",
                h.to_str().unwrap(),
                fixture.to_str().unwrap()
            )
        };
        let c = |h: &Path| classify(&parse(&text(h))).unwrap()[1].clone();
        assert_eq!(c(&above).class, Class::Pointwise);
        let local = c(&into);
        assert_eq!(local.class, Class::Local);
        assert!(local.reason.contains("§4.5"), "{}", local.reason);
    }

    #[test]
    fn a_head_that_reaches_into_the_part_is_routed_to_exploration_as_a_tool_term() {
        let dir = tempfile::tempdir().unwrap();
        let cuboid = |name: &str, z0: f64, z1: f64| {
            let m = crate::geom::Cuboid::new(
                glam::DVec3::new(-1.0, -1.0, z0),
                glam::DVec3::new(1.0, 1.0, z1),
            )
            .unwrap()
            .mesh();
            let p = dir.path().join(name);
            crate::geom::save_mesh(&m, &p).unwrap();
            p
        };
        let (above, into) = (cuboid("above.stl", 5.0, 8.0), cuboid("into.stl", 3.0, 6.0));
        let fixture = cuboid("fixture.stl", 0.0, 1.0);
        let text = |h: &Path| {
            format!(
                "material = \"unit\"\n[domain]\nbox = {{ min = [0, 0, 0], max = [10, 10, 5] }}\nvoxel = 1\n\
                 [[constraint]]\nname = \"reach\"\nkind = \"fixture_accessibility\"\nhead = {:?}\nfixtures = [{:?}]\nhead_rotations_deg = [0, 90]\n\
                 [[support]]\nregion = {{ face = \"x-\" }}\n[[load]]\nregion = {{ point = [10, 5, 2.5] }}\nforce = [0, 0, -1]\n",
                h.to_str().unwrap(),
                fixture.to_str().unwrap()
            )
        };
        // Into the part: local, its fixture clearance pruned, the part itself a tool term.
        let p = parse(&text(&into));
        let terms = explore_terms(&p).unwrap();
        assert_eq!(terms.len(), 1);
        let TermSettings::Tool(t) = &terms[0] else {
            panic!("{terms:?}")
        };
        assert_eq!(t.name.as_deref(), Some("reach (part access)"));
        assert_eq!(t.mesh.as_deref(), Some(into.as_path()));
        assert_eq!(t.tip, Some([0.0, 0.0, 3.0]));
        assert_eq!(t.angles_deg, Some(vec![0.0, 90.0]));
        let plan = crate::workflow::Plan::new(&p).unwrap();
        assert!(plan.warnings.is_empty(), "{:?}", plan.warnings);
        let constraint = plan
            .requirements
            .iter()
            .find(|r| r.name == "reach")
            .unwrap();
        assert_eq!(constraint.class, Class::Local);
        let prune = &plan.phases[0].steps;
        let reach = prune.iter().find(|s| s.requirement == "reach").unwrap();
        assert!(
            reach.action.contains("routed to exploration"),
            "{}",
            reach.action
        );
        let explore = &plan.phases[1].steps;
        let routed = explore
            .iter()
            .find(|s| s.requirement == "reach (part access)")
            .unwrap_or_else(|| panic!("{explore:?}"));
        assert_eq!(routed.class, Class::Local);
        assert!(routed.action.contains("penalises"), "{}", routed.action);
        // The routed term builds on the problem's model (the head moved to its tip).
        let model = p.model().unwrap();
        crate::explore::build_term(&terms[0], &model, p.base()).unwrap();
        // Above the part: pointwise, nothing routed.
        let p = parse(&text(&above));
        assert!(explore_terms(&p).unwrap().is_empty());
        let plan = crate::workflow::Plan::new(&p).unwrap();
        assert!(
            plan.phases[1]
                .steps
                .iter()
                .all(|s| s.requirement != "reach (part access)")
        );
    }
}

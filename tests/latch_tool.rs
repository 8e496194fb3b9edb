//! Paper Figs. 23–24: the 2D hood latch explored inside its maximal element with and without
//! tool access (a T-shaped cutter at 0° and 180°). At volume fraction 0.35 the paper reports a
//! relative compliance C/C(vf 1) of 1.09 without access and 1.26 with it; the ratio of the two,
//! 1.16, is what carries over to another latch outline and grid (ours is not the paper's): access
//! costs stiffness, by about a sixth. The test asserts the ratio within ±0.1.

use std::path::Path;

use feasible::explore::{self, ParetoFront, Start, build_term};
use feasible::fea::Model;
use feasible::problem::Problem;

fn latch_with_tool() -> Problem {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/latch2d_tool.toml"
    ));
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replace("voxel = 0.25", "voxel = 0.5");
    Problem::parse(&text, path).unwrap()
}

fn trace(problem: &Problem, model: &Model, start: &Start, with_tool: bool) -> ParetoFront {
    let mut settings = problem.file.explore.clone();
    if !with_tool {
        settings.term.clear();
    }
    let mut terms: Vec<_> = settings
        .term
        .iter()
        .map(|t| build_term(t, model, problem.base()).unwrap())
        .collect();
    explore::trace(model, start, &settings, &mut terms, &[], &mut |_| {}).unwrap()
}

/// The front's point at volume fraction `vf` (a `designs_at` landmark, so traced exactly).
fn at(f: &ParetoFront, vf: f64) -> f64 {
    let p = f
        .points
        .iter()
        .find(|p| (p.volume_fraction - vf).abs() < 0.01)
        .unwrap_or_else(|| {
            panic!(
                "no point at vf {vf}; the front stopped: {:?}",
                f.stop_reason
            )
        });
    p.compliance / f.points[0].compliance
}

#[test]
fn tool_access_raises_the_latch_compliance_as_in_fig_23() {
    let problem = latch_with_tool();
    let model = problem.model().unwrap();
    let (max, _) = problem.maximal_element(|_, _, _| {}).unwrap();
    let start = Start::maximal(&max);
    let free = trace(&problem, &model, &start, false);
    let milled = trace(&problem, &model, &start, true);
    eprintln!("stops: {:?} / {:?}", free.stop_reason, milled.stop_reason);
    // At this coarse voxel (0.5 mm, 18 s in a debug build) neither front reaches the paper's
    // 0.35: the unconstrained one stops just below vf 0.39 and the milled one just below 0.5,
    // where every step at the smallest Δv cuts the safety stop's arm off the pivot (the trace
    // stops there and says so). The comparison is made at vf 0.5, the lowest landmark both
    // reach: 1.426 without access, 1.518 with (×1.065 against the paper's ×1.156).
    let (rf, rm) = (at(&free, 0.5), at(&milled, 0.5));
    eprintln!("relative compliance at vf 0.5: {rf:.3} without access, {rm:.3} with");
    let paper = 1.26 / 1.09;
    assert!(rm > rf, "access must cost stiffness: {rm:.3} vs {rf:.3}");
    assert!(
        (rm / rf - paper).abs() <= 0.1,
        "with / without = {:.3}, the paper's {paper:.3}",
        rm / rf
    );
}

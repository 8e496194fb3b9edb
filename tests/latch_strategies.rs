//! The three strategies of paper Fig. 16 on the 2D hood latch, each design checked against the
//! whole problem: (1) prune, then explore inside the maximal element; (2) explore the whole
//! domain, ignoring the swing; (3) explore the whole domain, then intersect every design with the
//! unswept set. Only strategy 1 gives designs that are both feasible and Pareto-efficient.

use std::path::Path;

use feasible::explore::{self, ParetoFront, Settings, Start};
use feasible::fea::{Model, solve};
use feasible::geom::Occupancy;
use feasible::problem::Problem;
use feasible::workflow::{Checker, DesignInput};

fn latch() -> Problem {
    let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch2d.toml"));
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replace("voxel = 0.25", "voxel = 0.5");
    Problem::parse(&text, path).unwrap()
}

/// Trace to `low`, keeping the designs at `at` (volume fractions of `start`), within the
/// mass limit and the displacement bound of `limits` (if any).
fn trace(
    model: &Model,
    start: &Start,
    at: &[f64],
    low: f64,
    limits: Option<&Settings>,
) -> ParetoFront {
    let settings = Settings {
        min_volume_fraction: low,
        designs_at: at.to_vec(),
        mass_limit: limits.and_then(|l| l.mass_limit),
        max_displacement: limits.and_then(|l| l.max_displacement),
        ..Settings::default()
    };
    explore::trace(model, start, &settings, &mut [], &[], &mut |_| {}).unwrap()
}

fn cells(model: &Model, density: &[f64]) -> Occupancy {
    Occupancy {
        spec: model.grid,
        cells: density.iter().map(|&d| d >= 0.5).collect(),
    }
}

/// Compliance of a design by a fresh solve.
fn compliance(model: &Model, occ: &Occupancy) -> f64 {
    let scale = model.element_scales(Some(occ)).unwrap();
    solve(model, &scale, None).unwrap().compliance()
}

/// Strategy 1's compliance at volume `v`, interpolated along its front (by volume).
fn front_at(front: &ParetoFront, v: f64) -> f64 {
    let p = &front.points;
    for w in p.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if (b.volume..=a.volume).contains(&v) {
            let t = (a.volume - v) / (a.volume - b.volume).max(1e-300);
            return a.compliance + t * (b.compliance - a.compliance);
        }
    }
    p.last().unwrap().compliance
}

#[test]
fn only_pruning_first_gives_designs_that_are_feasible_and_efficient_as_in_fig_16() {
    let problem = latch();
    let model = problem.model().unwrap();
    let (max, _) = problem.maximal_element(|_, _, _| {}).unwrap();
    let mut checker = Checker::new(&problem)
        .unwrap()
        .with_start(max.occupancy.clone())
        .unwrap();
    let swing_ok = |checker: &mut Checker, name: &str, occ: Occupancy| {
        let r = checker.check(&DesignInput::new(name, occ)).unwrap();
        let swing = r.row("swing clearance").and_then(|r| r.ok).unwrap();
        (swing, r.all_ok)
    };

    // 1: prune, then explore, within the latch's mass and deflection limits. Every delivered
    // design passes every check.
    let limits = &problem.file.explore;
    assert!(limits.mass_limit.is_some() && limits.max_displacement.is_some());
    let one = trace(&model, &Start::maximal(&max), &[0.6], 0.5, Some(limits));
    assert!(one.designs.len() >= 2 && !one.undelivered.is_empty());
    for d in &one.designs {
        let (swing, all) = swing_ok(&mut checker, "s1", cells(&model, &d.density));
        assert!(swing && all, "strategy 1 at vf {}", d.volume_fraction);
    }

    // 2: explore the whole latch outline (the envelope at rest), ignoring the swing, down to the
    // same volumes. Stiffer per volume, but its designs leave the envelope while swinging.
    let envelope = feasible::workflow::read_design(
        Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch2d.obj")),
        model.grid,
    )
    .unwrap()
    .occupancy;
    let r = max.occupancy.count() as f64 / envelope.count() as f64;
    assert!(r < 0.5, "the swing removes most of the outline: {r}");
    let two = trace(
        &model,
        &Start {
            occupancy: envelope,
            preserved: max.preserved.clone(),
        },
        &[0.8 * r, 0.6 * r],
        0.6 * r,
        None,
    );
    let mut infeasible = 0;
    for d in two.designs.iter().skip(1) {
        let (swing, _) = swing_ok(&mut checker, "s2", cells(&model, &d.density));
        infeasible += !swing as usize;
    }
    assert_eq!(
        infeasible,
        two.designs.len() - 1,
        "strategy 2 should break the swing"
    );

    // 3: explore the whole domain, then cut each design down to the unswept set: feasible for
    // the swing, but worse than strategy 1 at the same volume (or cut apart).
    let mut worse = 0;
    for d in two.designs.iter().skip(1) {
        let mut occ = cells(&model, &d.density);
        for (c, m) in occ.cells.iter_mut().zip(&max.occupancy.cells) {
            *c &= *m;
        }
        let v = occ.volume();
        let (swing, _) = swing_ok(&mut checker, "s3", occ.clone());
        assert!(swing, "an intersected design must clear the swing");
        let c3 = compliance(&model, &occ);
        let c1 = front_at(&one, v);
        println!(
            "strategy 3 from vf {:.2}: volume {v:.1}, compliance {c3:.4}; strategy 1 at that volume {c1:.4}",
            d.volume_fraction
        );
        worse += (c3 > 1.05 * c1) as usize;
    }
    assert_eq!(
        worse,
        two.designs.len() - 1,
        "strategy 3 should lose stiffness"
    );
}

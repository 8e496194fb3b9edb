//! Paper Fig. 16 on the 2D hood latch (`data/latch2d.toml`): the three strategies on one plot.
//! (1) prune, then explore inside the maximal element; (2) explore the latch outline, ignoring
//! the swing; (3) explore the outline, then intersect each design with the unswept set. Every
//! design is checked against the whole problem (`feasible check`'s checker), and the plot marks
//! which pass.
//!
//! `cargo run --release --example fig16 -- [VOXEL] [OUT.png]` (defaults 0.5 and
//! `docs/latch-strategies.png`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use feasible::explore::{self, ParetoFront, Settings, Start};
use feasible::fea::{Model, solve};
use feasible::geom::Occupancy;
use feasible::problem::Problem;
use feasible::workflow::{Checker, DesignInput, read_design};
use plotters::prelude::*;

/// One plotted design: volume, compliance, and whether it passes every check.
type Mark = (f64, f64, bool);

/// Trace to `low`, keeping the designs at `at`, within the mass limit and the deflection
/// limit of `limits` (strategy 1 delivers only designs within them).
fn trace(
    model: &Model,
    start: &Start,
    at: &[f64],
    low: f64,
    limits: Option<&Settings>,
) -> Result<ParetoFront> {
    let settings = Settings {
        min_volume_fraction: low,
        designs_at: at.to_vec(),
        mass_limit: limits.and_then(|l| l.mass_limit),
        max_displacement: limits.and_then(|l| l.max_displacement),
        ..Settings::default()
    };
    Ok(explore::trace(
        model,
        start,
        &settings,
        &mut [],
        &[],
        &mut |_| {},
    )?)
}

fn cells(model: &Model, density: &[f64]) -> Occupancy {
    Occupancy {
        spec: model.grid,
        cells: density.iter().map(|&d| d >= 0.5).collect(),
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let voxel: f64 = args
        .first()
        .map_or(Ok(0.5), |v| v.parse())
        .context("VOXEL")?;
    let out = PathBuf::from(
        args.get(1)
            .map_or("docs/latch-strategies.png", |s| s.as_str()),
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("data/latch2d.toml");
    let text = std::fs::read_to_string(&path)?.replace("voxel = 0.25", &format!("voxel = {voxel}"));
    let problem = Problem::parse(&text, &path)?;
    let model = problem.model()?;
    let (max, _) = problem.maximal_element(|_, _, _| {})?;
    let mut checker = Checker::new(&problem)?.with_start(max.occupancy.clone())?;
    let mut check = |name: &str, occ: Occupancy| -> Result<bool> {
        Ok(checker.check(&DesignInput::new(name, occ))?.all_ok)
    };
    let designs_at: Vec<f64> = (1..=10).map(|i| 1.0 - 0.05 * i as f64).collect();

    // 1: prune, then explore; the designs within the latch's mass and deflection limits.
    let one = trace(
        &model,
        &Start::maximal(&max),
        &designs_at,
        0.45,
        Some(&problem.file.explore),
    )?;
    let mut s1: Vec<Mark> = Vec::new();
    for d in &one.designs {
        let occ = cells(&model, &d.density);
        s1.push((
            occ.volume(),
            compliance(&model, &occ)?,
            check("s1", occ.clone())?,
        ));
    }
    // 2: explore the latch outline (the envelope at rest) to the same volumes.
    let outline = read_design(&root.join("data/latch2d.obj"), model.grid)?.occupancy;
    let r = max.occupancy.count() as f64 / outline.count() as f64;
    let at2: Vec<f64> = designs_at.iter().map(|v| v * r).collect();
    let start2 = Start {
        occupancy: outline,
        preserved: max.preserved.clone(),
    };
    let two = trace(&model, &start2, &at2, 0.5 * r, None)?;
    let (mut s2, mut s3): (Vec<Mark>, Vec<Mark>) = (Vec::new(), Vec::new());
    for d in two.designs.iter().skip(1) {
        let occ = cells(&model, &d.density);
        s2.push((
            occ.volume(),
            compliance(&model, &occ)?,
            check("s2", occ.clone())?,
        ));
        // 3: the same design, cut down to the unswept set.
        let mut cut = occ;
        for (c, m) in cut.cells.iter_mut().zip(&max.occupancy.cells) {
            *c &= *m;
        }
        s3.push((
            cut.volume(),
            compliance(&model, &cut)?,
            check("s3", cut.clone())?,
        ));
    }
    for (name, s) in [
        ("1 prune, explore", &s1),
        ("2 explore outline", &s2),
        ("3 explore, cut", &s3),
    ] {
        let pass = s.iter().filter(|m| m.2).count();
        println!(
            "strategy {name}: {} designs, {pass} pass every check",
            s.len()
        );
        for m in s {
            println!(
                "  volume {:8.2}  compliance {:10.4}  {}",
                m.0,
                m.1,
                if m.2 { "pass" } else { "FAIL" }
            );
        }
    }
    plot(&out, voxel, [&s1, &s2, &s3])?;
    println!("wrote {}", out.display());
    Ok(())
}

/// Compliance of a design by a fresh solve.
fn compliance(model: &Model, occ: &Occupancy) -> Result<f64> {
    let scale = model.element_scales(Some(occ))?;
    Ok(solve(model, &scale, None)?.compliance())
}

fn plot(out: &Path, voxel: f64, s: [&Vec<Mark>; 3]) -> Result<()> {
    const SIZE: (u32, u32) = (760, 500);
    feasible::report::register_font();
    let mut rgb = vec![0u8; 3 * (SIZE.0 * SIZE.1) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        draw(root, voxel, s).map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", out.display()))?;
    }
    feasible::report::write_png(out, SIZE.0 as usize, SIZE.1 as usize, &rgb)?;
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    voxel: f64,
    s: [&Vec<Mark>; 3],
) -> std::result::Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let all = s.iter().flat_map(|v| v.iter());
    let (vmin, vmax, cmin, cmax) = all
        .fold((f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64), |a, m| {
            (a.0.min(m.0), a.1.max(m.0), a.2.min(m.1), a.3.max(m.1))
        });
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("2D hood latch, voxel {voxel} mm: three strategies (paper Fig. 16)"),
            ("sans-serif", 19),
        )
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(80)
        .build_cartesian_2d(
            (0.95 * vmin)..(1.02 * vmax),
            ((0.8 * cmin)..(1.25 * cmax)).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc("area of the design (mm², unit thickness)")
        .y_desc("compliance (N·mm, log scale)")
        .draw()?;
    let colours = [BLUE, RGBColor(230, 120, 0), RGBColor(0, 150, 60)];
    let names = [
        "1: prune, then explore",
        "2: explore the outline (ignores the swing)",
        "3: explore the outline, then cut to the unswept set",
    ];
    for ((marks, colour), name) in s.iter().zip(colours).zip(names) {
        let mut line: Vec<(f64, f64)> = marks.iter().map(|m| (m.0, m.1)).collect();
        line.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(line, colour.stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
        // Filled: passes every check; a cross: fails one.
        chart.draw_series(marks.iter().map(move |m| -> DynElement<DB, (f64, f64)> {
            if m.2 {
                Circle::new((m.0, m.1), 4, colour.filled()).into_dyn()
            } else {
                Cross::new((m.0, m.1), 5, colour.stroke_width(2)).into_dyn()
            }
        }))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

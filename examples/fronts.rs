//! Several Pareto fronts of one example problem on one plot: the variants the paper compares.
//!
//! * `ttool` — `data/explore/cantilever_ttool.toml` (paper §5.7, Fig. 22): no tool, the T tool
//!   from the left only (the paper's 0°; our 180°: its body points to −x), from both sides.
//! * `latch-tool` — `data/latch2d_tool.toml` (Figs. 23–24): the latch without and with tool
//!   access (the T cutter from both sides).
//! * `support` — `data/explore/cantilever_support.toml` (§5.2, Fig. 12): the support term at
//!   weight 0 (measured, not steering) and as given; a second panel plots the support volume.
//!
//! Each front is traced by the library exactly as `feasible run` traces the file (its
//! `[explore]` settings, its start set: the maximal element, or the domain without pointwise
//! constraints), relative compliance C/C(vf 1) against volume fraction.
//!
//! `cargo run --release --example fronts -- ttool|latch-tool|support [OUT.png] [VOXEL]`
//! (default `docs/<name>-fronts.png` and the file's voxel).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use feasible::explore::{self, ParetoFront, Start, build_filter, build_term};
use feasible::problem::Problem;
use plotters::prelude::*;

/// One variant: its label and the problem text it is traced from.
struct Variant {
    label: &'static str,
    text: String,
}

/// One traced variant: (volume fraction, C/C(1), first term's value) per point.
struct Traced {
    label: &'static str,
    points: Vec<(f64, f64, f64)>,
}

/// The T tool's `angles_deg` line as the problem files write it.
const BOTH_SIDES: &str = "angles_deg = [180, 0]";

fn variants(which: &str, root: &Path) -> Result<(PathBuf, String, Vec<Variant>)> {
    let read = |p: &str| -> Result<(PathBuf, String)> {
        let path = root.join(p);
        let text =
            std::fs::read_to_string(&path).with_context(|| format!("read {}", path.display()))?;
        Ok((path, text))
    };
    // The problem text without its [[explore.term]] tables (they come last in these files).
    let without_terms = |t: &str| -> String {
        t.find("\n[[explore.term]]")
            .map_or(t.to_string(), |i| t[..i].to_string())
    };
    Ok(match which {
        "ttool" => {
            let (path, text) = read("data/explore/cantilever_ttool.toml")?;
            if !text.contains(BOTH_SIDES) {
                bail!("{}: expected `{BOTH_SIDES}`", path.display());
            }
            let v = vec![
                Variant {
                    label: "no tool",
                    text: without_terms(&text),
                },
                Variant {
                    label: "T tool from both sides (0° and 180°)",
                    text: text.clone(),
                },
                Variant {
                    label: "T tool from the left only (the paper's 0°)",
                    text: text.replace(BOTH_SIDES, "angles_deg = [180]"),
                },
            ];
            (path, "cantilever with a T tool (paper Fig. 22)".into(), v)
        }
        "latch-tool" => {
            let (path, text) = read("data/latch2d_tool.toml")?;
            let v = vec![
                Variant {
                    label: "without tool access",
                    text: without_terms(&text),
                },
                Variant {
                    label: "with tool access (T cutter, 0° and 180°)",
                    text,
                },
            ];
            (
                path,
                "2D hood latch with tool access (paper Figs. 23–24)".into(),
                v,
            )
        }
        "support" => {
            let (path, text) = read("data/explore/cantilever_support.toml")?;
            let kind = "kind = \"support\"";
            if !text.contains(kind) {
                bail!("{}: expected `{kind}`", path.display());
            }
            let v = vec![
                Variant {
                    label: "support term at weight 0 (measured only)",
                    text: text.replace(
                        kind,
                        &format!(
                            "{kind}\nweight = {{ start = 0.0, end = 0.0, end_fraction = 0.0 }}"
                        ),
                    ),
                },
                Variant {
                    label: "with the support term",
                    text,
                },
            ];
            (
                path,
                "support-constrained cantilever (paper Fig. 12)".into(),
                v,
            )
        }
        w => bail!("unknown example `{w}`: give ttool, latch-tool or support"),
    })
}

fn trace(path: &Path, text: &str) -> Result<ParetoFront> {
    let problem = Problem::parse(text, path)?;
    let model = problem.model()?;
    let start = if problem.file.constraints.is_empty() {
        Start::domain(&model)
    } else {
        let (max, _) = problem.maximal_element(|_, _, _| {})?;
        Start::maximal(&max)
    };
    let settings = &problem.file.explore;
    let mut terms = settings
        .term
        .iter()
        .map(|t| build_term(t, &model, problem.base()))
        .collect::<feasible::Result<Vec<_>>>()?;
    let filters = settings
        .filter
        .iter()
        .map(|f| build_filter(f, &model.grid))
        .collect::<feasible::Result<Vec<_>>>()?;
    Ok(explore::trace(
        &model,
        &start,
        settings,
        &mut terms,
        &filters,
        &mut |_| {},
    )?)
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let which = args.first().map_or("ttool", |s| s.as_str());
    let out = PathBuf::from(
        args.get(1)
            .cloned()
            .unwrap_or_else(|| format!("docs/{which}-fronts.png")),
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (path, title, mut variants) = variants(which, root)?;
    if let Some(v) = args.get(2) {
        // A coarser or finer voxel than the file's: replace its `voxel = ` line.
        let v: f64 = v.parse().context("VOXEL")?;
        for x in &mut variants {
            x.text = x
                .text
                .lines()
                .map(|l| {
                    if l.starts_with("voxel = ") {
                        format!("voxel = {v}")
                    } else {
                        l.to_string()
                    }
                })
                .collect::<Vec<_>>()
                .join("\n");
        }
    }
    let mut traced = Vec::new();
    for v in &variants {
        let t0 = Instant::now();
        let front = trace(&path, &v.text)?;
        let c1 = front.points[0].compliance;
        println!(
            "{}: {} points to vf {:.3} in {:.1} s; stop: {:?}",
            v.label,
            front.points.len(),
            front.points.last().map_or(1.0, |p| p.volume_fraction),
            t0.elapsed().as_secs_f64(),
            front.stop_reason
        );
        let points: Vec<(f64, f64, f64)> = front
            .points
            .iter()
            .map(|p| {
                (
                    p.volume_fraction,
                    p.compliance / c1,
                    p.terms.first().map_or(0.0, |t| t.value),
                )
            })
            .collect();
        for d in &front.designs {
            let p = front
                .point_at(d.volume_fraction)
                .context("a kept design has its point")?;
            println!(
                "  vf {:.3}: C/C(1) {:.4}{}",
                p.volume_fraction,
                p.compliance / c1,
                p.terms
                    .first()
                    .map_or(String::new(), |t| format!(", {} {:.4}", t.name, t.value))
            );
        }
        traced.push(Traced {
            label: v.label,
            points,
        });
    }
    let voxel = Problem::parse(&variants[0].text, &path)?.file.domain.voxel;
    plot(
        &out,
        &format!("{title}, voxel {voxel}"),
        &traced,
        which == "support",
    )?;
    println!("wrote {}", out.display());
    Ok(())
}

fn plot(out: &Path, title: &str, t: &[Traced], second: bool) -> Result<()> {
    let size: (u32, u32) = if second { (1200, 480) } else { (760, 500) };
    feasible::report::register_font();
    let mut rgb = vec![0u8; 3 * (size.0 * size.1) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", out.display()))?;
        let (a, b) = if second {
            let (a, b) = root.split_horizontally(size.0 / 2);
            (a, Some(b))
        } else {
            (root.clone(), None)
        };
        draw(&a, title, t, false)
            .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", out.display()))?;
        if let Some(b) = b {
            draw(&b, "support volume (overhang 45°, build +y)", t, true)
                .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", out.display()))?;
        }
        root.present()
            .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", out.display()))?;
    }
    feasible::report::write_png(out, size.0 as usize, size.1 as usize, &rgb)?;
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    t: &[Traced],
    term: bool,
) -> std::result::Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let y = |p: &(f64, f64, f64)| if term { p.2 } else { p.1 };
    let all = t.iter().flat_map(|v| v.points.iter());
    let (vmin, ymin, ymax) = all.fold((1.0f64, f64::INFINITY, 0.0f64), |a, p| {
        (a.0.min(p.0), a.1.min(y(p)), a.2.max(y(p)))
    });
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 18))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(
            (vmin - 0.02)..1.01,
            (if term { 0.0 } else { 0.98 * ymin })..(1.04 * ymax),
        )?;
    chart
        .configure_mesh()
        .x_desc("volume fraction of the start set")
        .y_desc(if term {
            "support volume"
        } else {
            "relative compliance C / C(vf 1)"
        })
        .draw()?;
    let colours = [BLUE, RGBColor(230, 120, 0), RGBColor(0, 150, 60)];
    for (v, colour) in t.iter().zip(colours) {
        let line: Vec<(f64, f64)> = v.points.iter().map(|p| (p.0, y(p))).collect();
        chart
            .draw_series(LineSeries::new(line.clone(), colour.stroke_width(2)))?
            .label(v.label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
        chart.draw_series(line.iter().map(|&p| Circle::new(p, 3, colour.filled())))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

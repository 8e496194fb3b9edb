//! `feasible check PROBLEM.toml DESIGN [--json] [--out report.json]`: every requirement on one design, pass/fail with margins; exit status 1 unless all pass.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use crate::problem::Problem;
use crate::report::write_json;
use crate::workflow::Checker;

/// Arguments of `feasible check`.
#[derive(Args, Debug)]
pub struct CheckArgs {
    /// The problem file (TOML; see docs/problem-file.md).
    pub problem: PathBuf,
    /// The design: a closed mesh (.stl, .obj, .gltf, .glb, .3mf; cells whose centre is inside
    /// are solid, and the mesh itself is checked against every pointwise constraint), a `.grid`
    /// file (e.g. from `feasible prune` or `explore`) or a `.vti`.
    pub design: PathBuf,
    /// Print the report as JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write the report as JSON to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print only warnings, errors and the failing requirements.
    /// Set from the global `-q/--quiet`.
    #[arg(skip)]
    pub quiet: bool,
}

/// Run `feasible check`: `Ok(true)` when every requirement with a bound passes.
pub fn run(args: &CheckArgs) -> Result<bool> {
    let problem = Problem::read(&args.problem)?;
    let work = if problem.file.loads.is_empty() {
        crate::memory::Work::Prune
    } else {
        crate::memory::Work::Analyze
    };
    problem.check_memory("check", work)?;
    let bar = super::progress(args.quiet || args.json, 3, "check");
    bar.set_message("building the constraints and the analysis model");
    let mut checker = Checker::new(&problem)?;
    bar.set_position(1);
    bar.set_message("reading the design");
    let design = checker.read_design(&args.design)?;
    bar.set_position(2);
    bar.set_message("evaluating every requirement");
    let report = checker
        .check(&design)
        .with_context(|| format!("checking {}", args.design.display()))?;
    bar.finish_and_clear();
    if let Some(out) = &args.out {
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        write_json(out, &report)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else if !args.quiet {
        println!("{report}");
    } else if !report.all_ok {
        let last = report.to_string();
        if let Some(line) = last.lines().last() {
            eprintln!("{line}");
        }
    }
    Ok(report.all_ok)
}

//! `feasible plan PROBLEM.toml [--json]`: every requirement's class with the reason, and the ordered phases.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::problem::Problem;
use crate::workflow::Plan;

/// Arguments of `feasible plan`.
#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The problem file (TOML; see docs/problem-file.md).
    pub problem: PathBuf,
    /// Print the plan as JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Print only warnings and errors (with `--json`, the JSON still goes to stdout).
    /// Set from the global `-q/--quiet`.
    #[arg(skip)]
    pub quiet: bool,
}

/// Run `feasible plan`.
pub fn run(args: &PlanArgs) -> Result<()> {
    let problem = Problem::read(&args.problem)?;
    let plan = Plan::new(&problem)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&plan)?);
    } else if !args.quiet {
        print!("{plan}");
    }
    if args.json || args.quiet {
        for w in &plan.warnings {
            eprintln!("warning: {w}");
        }
    }
    Ok(())
}

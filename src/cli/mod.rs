//! Command-line front end: one file per verb, argument types and the glue that calls the library; no domain logic.

pub mod analyze;
pub mod check;
pub mod explore;
pub mod mesh;
pub mod plan;
pub mod prune;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

/// feasible: explore the feasible design space of a part under heterogeneous constraints.
#[derive(Parser, Debug)]
#[command(name = "feasible", version, about, long_about = None)]
pub struct Cli {
    /// Print solver and set-up timings (debug log) on stderr.
    #[arg(long, short, global = true)]
    pub verbose: bool,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Top-level subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Mesh tools: validate, classify points, voxelize, convert.
    #[command(subcommand)]
    Mesh(mesh::MeshCommand),
    /// Phase 1: intersect the maximal elements of all pointwise constraints of a problem.
    Prune(prune::PruneArgs),
    /// Linear elastic analysis of a problem (optionally of a design inside its domain).
    Analyze(analyze::AnalyzeArgs),
    /// Phase 2: trace the Pareto front of compliance against volume inside the maximal element.
    Explore(explore::ExploreArgs),
    /// Classify every requirement (pointwise, global, local, filter, stop) and print the plan.
    Plan(plan::PlanArgs),
    /// Check a design against every requirement; exit status 0 only when all pass.
    Check(check::CheckArgs),
}

/// Run a parsed command line: `Ok(true)` on success, `Ok(false)` when the command ran but its
/// verdict is negative (`check` with a failing requirement: exit status 1), `Err` on bad input.
pub fn run(cli: Cli) -> anyhow::Result<bool> {
    if cli.verbose {
        init_logging(log::LevelFilter::Debug);
    }
    match cli.command {
        Command::Mesh(c) => mesh::run(c).map(|_| true),
        Command::Prune(a) => prune::run(&a).map(|_| true),
        Command::Analyze(a) => analyze::run(&a).map(|_| true),
        Command::Explore(a) => explore::run(&a).map(|_| true),
        Command::Plan(a) => plan::run(&a).map(|_| true),
        Command::Check(a) => check::run(&a),
    }
}

/// A progress bar on stderr for `len` steps, hidden when `quiet` (every command's `--quiet`
/// means: only warnings and errors).
pub fn progress(quiet: bool, len: u64, label: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} {label} [{{bar:30}}] {{pos}}/{{len}} {{msg}} ({{elapsed}})"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

/// A minimal `log` backend: records at or above the level go to stderr, prefixed by the level.
struct StderrLog;

impl log::Log for StderrLog {
    fn enabled(&self, m: &log::Metadata) -> bool {
        m.level() <= log::max_level()
    }
    fn log(&self, r: &log::Record) {
        if self.enabled(r.metadata()) {
            eprintln!("{}: {}", r.level().as_str().to_lowercase(), r.args());
        }
    }
    fn flush(&self) {}
}

/// Send the library's `log` records up to `level` to stderr (once per process).
pub fn init_logging(level: log::LevelFilter) {
    if log::set_logger(&StderrLog).is_ok() {
        log::set_max_level(level);
    }
}

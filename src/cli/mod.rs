//! Command-line front end: one file per verb, argument types and the glue that calls the library; no domain logic.

pub mod analyze;
pub mod check;
pub mod explore;
pub mod mesh;
pub mod plan;
pub mod prune;
pub mod run;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

/// feasible: explore the feasible design space of a part under heterogeneous constraints.
#[derive(Parser, Debug)]
#[command(name = "feasible", version, about, long_about = None)]
pub struct Cli {
    /// Print solver and set-up timings (debug log) on stderr.
    #[arg(long, short, global = true)]
    pub verbose: bool,
    /// Print only warnings and errors (no progress bars, no summaries); every command.
    #[arg(long, short, global = true)]
    pub quiet: bool,
    /// Memory the command may use, e.g. `8GiB`, `512MiB` (default: the machine's available
    /// memory). A grid whose estimated peak memory exceeds it is refused before anything is
    /// allocated, with the voxel size that would fit.
    #[arg(long, global = true, value_parser = parse_max_memory)]
    pub max_memory: Option<u64>,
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
    /// The whole workflow: plan, prune, explore, check every design, report (HTML and JSON).
    /// Without a problem, the built-in 2D hood latch.
    Run(run::RunArgs),
}

/// A front end's step callback: `step(phase, fraction)` between the steps of a long command
/// (`"prune"`, `"explore"`, `"check"`); `Break` stops it ([`crate::cancel`]).
pub type Step<'a> = dyn FnMut(&str, f64) -> std::ops::ControlFlow<()> + 'a;

/// Run a parsed command line: `Ok(true)` on success, `Ok(false)` when the command ran but its
/// verdict is negative (`check` with a failing requirement: exit status 1), `Err` on bad input.
pub fn run(cli: Cli) -> anyhow::Result<bool> {
    run_on(cli, &crate::dist::Serial)
}

/// [`run`] as one of the ranks of `comm` (`mpirun -np N feasible …`; see [`crate::dist`]): only
/// rank 0 prints progress, summaries and warnings, and writes files. `prune` splits its cells
/// over the ranks; `analyze` distributes its solve when the problem uses the sparse layout
/// ([`crate::fea::solve::distributes`]); `explore` and `run` prune together and distribute
/// every solve of the trace (and of `run`'s checks) when the start set's model does
/// ([`tracing_ranks`]), the rest of their work replicated. Every other command (and an
/// `analyze` that cannot be distributed) is not distributed yet: rank 0 runs it alone, exactly
/// as one process, while the other ranks wait, and it says so in a warning. Each rank's default
/// memory budget is the available memory shared by the ranks on its machine.
pub fn run_on(cli: Cli, comm: &dyn crate::dist::Communicator) -> anyhow::Result<bool> {
    // Warnings of the library (e.g. a skipped glTF primitive) always show; -v adds timings.
    init_logging(if !comm.is_root() {
        log::LevelFilter::Error
    } else if cli.verbose {
        log::LevelFilter::Debug
    } else {
        log::LevelFilter::Warn
    });
    let shared = crate::dist::world::local_ranks().filter(|&k| k > 1 && comm.size() > 1);
    let default_budget = shared.and_then(|k| crate::memory::available().map(|a| a / k as u64));
    crate::memory::set_limit(cli.max_memory.or(default_budget));
    let quiet = cli.quiet || !comm.is_root();
    if let Command::Prune(mut a) = cli.command {
        a.quiet = quiet;
        return prune::run_on(&a, comm).map(|_| true);
    }
    if comm.size() == 1 {
        return dispatch(cli.command, quiet);
    }
    let command = match cli.command {
        Command::Analyze(mut a) => {
            a.quiet = quiet;
            match analyze::run_on(&a, comm)? {
                true => return Ok(true),
                false => Command::Analyze(a),
            }
        }
        Command::Explore(mut a) => {
            a.quiet = quiet;
            return explore::run_on(&a, comm).map(|_| true);
        }
        Command::Run(mut a) if a.problem.is_some() => {
            a.quiet = quiet;
            return run::run_on(&a, comm);
        }
        c => c,
    };
    rank_0_alone(command, comm, quiet)
}

/// The ranks that trace `model` for `verb` (`explore`, `run`): all of `comm` when its solve
/// distributes ([`crate::fea::solve::distributes`]); otherwise rank 0 alone, as one process
/// (a warning says so), and `None` on the other ranks, which then only wait for it.
pub(crate) fn tracing_ranks<'c>(
    comm: &'c dyn crate::dist::Communicator,
    model: &crate::fea::Model,
    verb: &str,
) -> Option<&'c dyn crate::dist::Communicator> {
    if comm.size() == 1 || crate::fea::solve::distributes(comm, model, &model.options) {
        return Some(comm);
    }
    if !comm.is_root() {
        return None;
    }
    log::warn!(
        "the solves of `{verb}` are not distributed for this problem (they are for the sparse layout with an iterative method): rank 0 traces the front alone, as one process would, while the other {} rank(s) wait",
        comm.size() - 1
    );
    Some(&crate::dist::Serial)
}

/// Rank 0 runs `command` alone, as one process would, while the other ranks wait.
fn rank_0_alone(
    command: Command,
    comm: &dyn crate::dist::Communicator,
    quiet: bool,
) -> anyhow::Result<bool> {
    let verdict = if comm.is_root() {
        log::warn!(
            "`{}` is not distributed yet: rank 0 computes it alone, as one process would, while {} (only `prune`, and `analyze`, `explore` and `run PROBLEM` of a problem on the sparse layout, split their work over the ranks)",
            command_name(&command),
            match comm.size() - 1 {
                1 => "rank 1 waits".to_string(),
                n => format!("the other {n} ranks wait"),
            }
        );
        dispatch(command, quiet)?
    } else {
        true
    };
    comm.barrier();
    Ok(verdict)
}

/// The verb of a command, as typed.
fn command_name(c: &Command) -> &'static str {
    match c {
        Command::Mesh(_) => "mesh",
        Command::Prune(_) => "prune",
        Command::Analyze(_) => "analyze",
        Command::Explore(_) => "explore",
        Command::Plan(_) => "plan",
        Command::Check(_) => "check",
        Command::Run(_) => "run",
    }
}

/// Run one command in this process alone.
fn dispatch(command: Command, quiet: bool) -> anyhow::Result<bool> {
    match command {
        Command::Mesh(c) => mesh::run(c, quiet).map(|_| true),
        Command::Prune(mut a) => {
            a.quiet = quiet;
            prune::run(&a).map(|_| true)
        }
        Command::Analyze(mut a) => {
            a.quiet = quiet;
            analyze::run(&a).map(|_| true)
        }
        Command::Explore(mut a) => {
            a.quiet = quiet;
            explore::run(&a).map(|_| true)
        }
        Command::Plan(mut a) => {
            a.quiet = quiet;
            plan::run(&a).map(|_| true)
        }
        Command::Check(mut a) => {
            a.quiet = quiet;
            check::run(&a)
        }
        Command::Run(mut a) => {
            a.quiet = quiet;
            run::run(&a)
        }
    }
}

/// `--max-memory SIZE` ([`crate::memory::parse_size`]).
fn parse_max_memory(s: &str) -> Result<u64, String> {
    crate::memory::parse_size(s)
}

/// The message of an error and its causes, each said once: a cause whose text the message
/// already contains (an I/O error that names its file and repeats the system's words) is
/// left out.
pub fn error_chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        // A context that only names the file, and a cause that starts with the same words.
        if !out.is_empty() && text.starts_with(&out) {
            out = text;
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

/// Parse the command line: help and version print and exit 0; an argument error prints clap's
/// message and exits with status 1, like every other error.
pub fn parse_args() -> Cli {
    match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 1 } else { 0 };
            let _ = e.print();
            std::process::exit(code);
        }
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
            let level = match r.level() {
                log::Level::Warn => "warning".to_string(),
                l => l.as_str().to_lowercase(),
            };
            eprintln!("{level}: {}", r.args());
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

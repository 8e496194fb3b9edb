//! Command-line front end: argument types and the implementation of each subcommand.

pub mod mesh;
pub mod prune;

use clap::{Parser, Subcommand};

/// feasible: explore the feasible design space of a part under heterogeneous constraints.
#[derive(Parser, Debug)]
#[command(name = "feasible", version, about, long_about = None)]
pub struct Cli {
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
    Analyze(crate::fea::command::AnalyzeArgs),
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Mesh(c) => mesh::run(c),
        Command::Prune(a) => prune::run(&a),
        Command::Analyze(a) => crate::fea::command::run(&a),
    }
}

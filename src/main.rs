//! The `feasible` command line.

use clap::Parser;

fn main() {
    let cli = feasible::cli::Cli::parse();
    if let Err(e) = feasible::cli::run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

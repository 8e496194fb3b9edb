//! The `feasible` command line.

use clap::Parser;

fn main() {
    let cli = feasible::cli::Cli::parse();
    match feasible::cli::run(cli) {
        Ok(true) => {}
        // The command ran and its verdict is negative (e.g. `check` found a failing requirement).
        Ok(false) => std::process::exit(1),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(1);
        }
    }
}

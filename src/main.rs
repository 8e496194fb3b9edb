//! The `feasible` command line.

fn main() {
    let cli = feasible::cli::parse_args();
    match feasible::cli::run(cli) {
        Ok(true) => {}
        // The command ran and its verdict is negative (e.g. `check` found a failing requirement).
        Ok(false) => std::process::exit(1),
        Err(e) => {
            eprintln!("error: {}", feasible::cli::error_chain(&e));
            std::process::exit(1);
        }
    }
}

//! The `feasible` command line (one process, or one rank of `mpirun -np N feasible …`).

fn main() {
    let cli = feasible::cli::parse_args();
    let comm = match feasible::dist::world() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let code = match feasible::cli::run_on(cli, comm.as_ref()) {
        Ok(true) => 0,
        // The command ran and its verdict is negative (e.g. `check` found a failing requirement).
        Ok(false) => 1,
        Err(e) => {
            let message = feasible::cli::error_chain(&e);
            if comm.size() > 1 {
                // Every rank is ended, so none waits for this one in a collective.
                eprintln!("error (rank {} of {}): {message}", comm.rank(), comm.size());
                comm.abort(1);
            }
            eprintln!("error: {message}");
            1
        }
    };
    // Finalise MPI (if any) before leaving: `exit` runs no destructors.
    drop(comm);
    std::process::exit(code);
}

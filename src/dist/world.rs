//! The communicator of this process: MPI's world under `mpirun` (feature `mpi`), else one rank.
//!
//! A process is an `mpirun` rank when its launcher set `OMPI_COMM_WORLD_SIZE` (Open MPI) or
//! `PMI_SIZE` (MPICH's Hydra). Only then is MPI initialised, so the `mpi` build still runs on
//! its own without an MPI runtime (and `cargo test` does not start one per test). A build
//! without the feature that finds itself one of N > 1 ranks stops: N copies of one serial run
//! would each compute everything and write the same files.

use super::communicator::Communicator;
use super::serial::Serial;
use crate::error::{Error, Result};

/// The ranks of the `mpirun` launch this process belongs to, from its launcher's environment
/// (`None`: not launched by `mpirun`).
pub fn launched_ranks() -> Option<usize> {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"]
        .iter()
        .find_map(|k| std::env::var(k).ok())
        .and_then(|v| v.trim().parse().ok())
}

/// The ranks of this launch on this machine (`OMPI_COMM_WORLD_LOCAL_SIZE`, Open MPI), if known.
pub fn local_ranks() -> Option<usize> {
    std::env::var("OMPI_COMM_WORLD_LOCAL_SIZE")
        .ok()
        .and_then(|v| v.trim().parse().ok())
}

/// This process's communicator: [`crate::dist::Mpi`] when launched by `mpirun` and built with
/// the `mpi` feature, [`Serial`] otherwise; an error for N > 1 ranks without the feature.
pub fn world() -> Result<Box<dyn Communicator>> {
    let ranks = launched_ranks();
    #[cfg(feature = "mpi")]
    if ranks.is_some() {
        return match super::mpi::Mpi::init() {
            Some(m) => Ok(Box::new(m)),
            None => Err(Error::Invalid(
                "MPI was initialised twice in one process; call feasible::dist::world() once"
                    .into(),
            )),
        };
    }
    match ranks {
        Some(n) if n > 1 && cfg!(not(feature = "mpi")) => Err(Error::Invalid(format!(
            "this feasible was built without MPI but runs as one of {n} mpirun ranks; build it with `cargo build --release --features mpi` (needs Open MPI), or run it without mpirun"
        ))),
        _ => Ok(Box::new(Serial)),
    }
}

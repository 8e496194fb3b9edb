//! Distributed runs: the communicator the engine's parallel phases take, one process (no MPI)
//! or `mpirun -np N` ranks over MPI (the `mpi` cargo feature: rsmpi over Open MPI).
//!
//! The engine never calls MPI itself: a phase that distributes its work takes a
//! [`Communicator`] and uses its collectives. [`Serial`] is one rank and does no communication;
//! [`Mpi`] (feature `mpi`) is `MPI_COMM_WORLD`. [`world`] picks one when the program starts.
//! [`Threads`] runs N ranks as threads of one process, so distributed code is tested with
//! several ranks in an ordinary `cargo test`.
//!
//! Invariants:
//! - every reduction ([`Communicator::allreduce_f64`], [`Communicator::allreduce_u64`]) combines
//!   the ranks' values in rank order 0, 1, …, N−1 on rank 0 and broadcasts the result, so a sum
//!   of floating-point numbers is the same bits on every rank and in every run with N ranks (an
//!   MPI library's own `MPI_Allreduce` may change its order with the algorithm it picks);
//! - rank 0 is the root of every gather and broadcast, and the only rank that prints progress and
//!   writes files in the commands;
//! - an error on any rank ends every rank ([`Communicator::abort`]: `MPI_Abort`), so no rank waits
//!   for a message that will never come.
//!
//! [`partition`] splits work into contiguous ranges of equal weight; [`bits`] packs cell masks
//! for the wire. Halos between neighbour ranks go point to point
//! ([`Communicator::exchange_f64`], non-blocking, with the caller's work overlapped).

pub mod bits;
pub mod communicator;
#[cfg(feature = "mpi")]
pub mod mpi;
pub mod partition;
pub mod reduce;
pub mod serial;
pub mod threads;
pub mod world;

pub use communicator::Communicator;
#[cfg(feature = "mpi")]
pub use mpi::Mpi;
pub use partition::{equal_ranges, equal_split, part_of};
pub use reduce::Reduce;
pub use serial::Serial;
pub use threads::Threads;
pub use world::world;

/// CPU time (user + system) of this process so far, in seconds (`/proc/self/stat`, in clock
/// ticks of 10 ms); 0 where it cannot be read. For the per-rank CPU figures of a distributed
/// solve (wall time says little when ranks share cores).
pub fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // The fields after the command name (which is in parentheses and may hold spaces).
    let Some(rest) = stat.rsplit_once(')').map(|p| p.1) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the line, 12 and 13 after the name.
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

//! Distributed runs: the communicator the engine's parallel phases take, one process (no MPI)
//! or `mpirun -np N` ranks over MPI (the `mpi` cargo feature: rsmpi over Open MPI).
//!
//! The engine never calls MPI itself: a phase that distributes its work takes a
//! [`Communicator`] and uses its collectives. [`Serial`] is one rank and does no communication;
//! [`Mpi`] (feature `mpi`) is `MPI_COMM_WORLD`. [`world`] picks one when the program starts.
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
//! for the wire.

pub mod bits;
pub mod communicator;
#[cfg(feature = "mpi")]
pub mod mpi;
pub mod partition;
pub mod reduce;
pub mod serial;
pub mod world;

pub use communicator::Communicator;
#[cfg(feature = "mpi")]
pub use mpi::Mpi;
pub use partition::equal_ranges;
pub use reduce::Reduce;
pub use serial::Serial;
pub use world::world;

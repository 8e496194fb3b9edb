//! `MPI_COMM_WORLD` as a [`Communicator`] (feature `mpi`: rsmpi over the system's Open MPI).
//!
//! Gathers are `MPI_Gather` of the lengths then `MPI_Gatherv` of the bytes; broadcasts are
//! `MPI_Bcast` of the length then of the bytes in chunks of at most 2^30 (MPI counts are `int`).
//! The barrier is `MPI_Ibarrier` polled with sleeps that grow to 10 ms: Open MPI's blocking
//! collectives spin, and a spinning rank that has finished takes a core from one still working
//! when ranks share cores (2 cores here). MPI is initialised with `MPI_THREAD_FUNNELED`: rayon's
//! threads compute, only the main thread calls MPI. Dropping the value finalises MPI.

use std::time::Duration;

use mpi::datatype::PartitionMut;
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::{Communicator as _, CommunicatorCollectives, Root};
use mpi::{Count, Threading};

use super::communicator::Communicator;

/// The largest piece one MPI call moves (its count is a C `int`).
const CHUNK: usize = 1 << 30;

/// `MPI_COMM_WORLD` of an `mpirun` launch.
pub struct Mpi {
    // Declared before `_universe`: dropped first, then the universe finalises MPI.
    world: SimpleCommunicator,
    _universe: Universe,
}

impl Mpi {
    /// Initialise MPI (`MPI_Init_thread`, funneled); `None` where this process already did.
    pub fn init() -> Option<Mpi> {
        let (universe, _) = mpi::initialize_with_threading(Threading::Funneled)?;
        Some(Mpi {
            world: universe.world(),
            _universe: universe,
        })
    }
}

/// `n` as an MPI count, or a panic that says which buffer was too long (a programming limit:
/// no engine buffer gets near 2 GiB per rank).
fn count(n: usize, what: &str) -> Count {
    Count::try_from(n).unwrap_or_else(|_| {
        panic!("{what}: {n} bytes exceed the 2^31 − 1 an MPI gather moves; send it in parts")
    })
}

impl Communicator for Mpi {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    fn size(&self) -> usize {
        self.world.size() as usize
    }

    fn gather_bytes(&self, bytes: &[u8]) -> Option<Vec<Vec<u8>>> {
        let root = self.world.process_at_rank(0);
        let n = count(bytes.len(), "gather_bytes");
        if self.rank() != 0 {
            root.gather_into(&n);
            root.gather_varcount_into(bytes);
            return None;
        }
        let mut counts = vec![0 as Count; self.size()];
        root.gather_into_root(&n, &mut counts[..]);
        let mut displs = Vec::with_capacity(counts.len());
        let mut total = 0usize;
        for &c in &counts {
            displs.push(count(total, "gather_bytes (all ranks together)"));
            total += c as usize;
        }
        let mut buf = vec![0u8; total];
        {
            let mut part = PartitionMut::new(&mut buf[..], &counts[..], &displs[..]);
            root.gather_varcount_into_root(bytes, &mut part);
        }
        Some(
            counts
                .iter()
                .zip(&displs)
                .map(|(&c, &d)| buf[d as usize..d as usize + c as usize].to_vec())
                .collect(),
        )
    }

    fn broadcast_bytes(&self, bytes: &mut Vec<u8>) {
        let root = self.world.process_at_rank(0);
        let mut len = bytes.len() as u64;
        root.broadcast_into(&mut len);
        bytes.resize(len as usize, 0);
        for piece in bytes.chunks_mut(CHUNK) {
            root.broadcast_into(piece);
        }
    }

    fn barrier(&self) {
        let mut request = self.world.immediate_barrier();
        let mut nap = Duration::from_micros(20);
        loop {
            match request.test() {
                Ok(_) => return,
                Err(r) => {
                    request = r;
                    std::thread::sleep(nap);
                    nap = (nap * 2).min(Duration::from_millis(10));
                }
            }
        }
    }

    fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }
}

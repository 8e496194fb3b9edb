//! `MPI_COMM_WORLD` as a [`Communicator`] (feature `mpi`: rsmpi over the system's Open MPI).
//!
//! Gathers are `MPI_Gather` of the lengths then `MPI_Gatherv` of the bytes; broadcasts are
//! `MPI_Bcast` of the length then of the bytes in chunks of at most 2^30 (MPI counts are `int`).
//! The barrier is `MPI_Ibarrier` polled with sleeps that grow to 10 ms: Open MPI's blocking
//! collectives spin, and a spinning rank that has finished takes a core from one still working
//! when ranks share cores (2 cores here). MPI is initialised with `MPI_THREAD_FUNNELED`: rayon's
//! threads compute, only the main thread calls MPI. Dropping the value finalises MPI.
//!
//! Halo exchanges are `MPI_Irecv` / `MPI_Isend` (one tag, so messages between two ranks match in
//! the order they were posted) inside an rsmpi request scope; the caller's overlap work runs,
//! then the requests are tested in turn, yielding and then sleeping (up to 1 ms: a halo is
//! short, a coarse solve on rank 0 is not) between rounds, for the same reason as the barrier.

use std::time::Duration;

use mpi::datatype::{Equivalence, PartitionMut};
use mpi::environment::Universe;
use mpi::request::Request;
use mpi::topology::SimpleCommunicator;
use mpi::traits::{Communicator as _, CommunicatorCollectives, Destination, Root, Source};
use mpi::{Count, Threading};

use super::communicator::Communicator;

/// The largest piece one MPI call moves (its count is a C `int`).
const CHUNK: usize = 1 << 30;

/// The tag of halo messages.
const HALO_TAG: i32 = 24;

/// Call `done` until it says so: a few rounds back to back (yielding the core), then with sleeps
/// that double from 20 µs up to `cap`.
fn politely(cap: Duration, mut done: impl FnMut() -> bool) {
    for _ in 0..64 {
        if done() {
            return;
        }
        std::thread::yield_now();
    }
    let mut nap = Duration::from_micros(20);
    while !done() {
        std::thread::sleep(nap);
        nap = (nap * 2).min(cap);
    }
}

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
        let mut request = Some(self.world.immediate_barrier());
        politely(Duration::from_millis(10), || match request.take() {
            None => true,
            Some(r) => match r.test() {
                Ok(_) => true,
                Err(r) => {
                    request = Some(r);
                    false
                }
            },
        });
    }

    fn exchange_f64(
        &self,
        sends: &[(usize, &[f64])],
        recvs: &mut [(usize, &mut [f64])],
        overlap: &mut dyn FnMut(),
    ) {
        let me = self.rank();
        mpi::request::scope(|scope| {
            // Per request: it (until it completes) and, for a receive, its peer and length.
            type Pending<'a, 's> = (
                Option<Request<'a, [f64], &'s mpi::request::LocalScope<'a>>>,
                Option<(usize, usize)>,
            );
            let mut pending: Vec<Pending> = Vec::with_capacity(sends.len() + recvs.len());
            for (rank, buf) in recvs.iter_mut() {
                assert_ne!(*rank, me, "exchange_f64: rank {me} receives from itself");
                let n = buf.len();
                let p = self.world.process_at_rank(*rank as i32);
                let r = p.immediate_receive_into_with_tag(scope, &mut **buf, HALO_TAG);
                pending.push((Some(r), Some((*rank, n))));
            }
            for (rank, values) in sends {
                assert_ne!(*rank, me, "exchange_f64: rank {me} sends to itself");
                let p = self.world.process_at_rank(*rank as i32);
                pending.push((
                    Some(p.immediate_send_with_tag(scope, *values, HALO_TAG)),
                    None,
                ));
            }
            overlap();
            politely(Duration::from_millis(1), || {
                let mut all = true;
                for (slot, recv) in pending.iter_mut() {
                    let Some(r) = slot.take() else { continue };
                    match r.test() {
                        Ok(status) => {
                            if let Some((rank, n)) = *recv {
                                let got = status.count(f64::equivalent_datatype()) as usize;
                                assert_eq!(
                                    got, n,
                                    "exchange_f64: rank {me} expected {n} values from rank \
                                     {rank} and got {got} (both sides must agree on the halo)"
                                );
                            }
                        }
                        Err(r) => {
                            *slot = Some(r);
                            all = false;
                        }
                    }
                }
                all
            });
        });
    }

    fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }
}

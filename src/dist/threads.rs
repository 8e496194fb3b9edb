//! Ranks as threads of one process: a [`Communicator`] to run and test distributed code with
//! N ranks in an ordinary build, without MPI.
//!
//! Every ordered pair of ranks has two mailboxes (collectives and halos), first in, first out:
//! a send appends a message, a receive waits for the oldest one. That gives MPI's guarantees
//! for programs that call the collectives in the same order on every rank: a gather is every
//! rank sending to rank 0, a broadcast rank 0 sending to every rank, the barrier a gather and a
//! broadcast of nothing, and messages between two ranks arrive in the order they were sent. A
//! rank that panics (or calls [`Communicator::abort`]) marks the group failed, and every rank
//! waiting for a message then panics too, so a test fails instead of hanging.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use super::communicator::Communicator;

/// Which mailbox of a pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Kind {
    Collective,
    Halo,
}

/// The queues of messages, by (sender, receiver, mailbox).
type Mail = HashMap<(usize, usize, Kind), VecDeque<Vec<u8>>>;

/// What the ranks of one group share.
#[derive(Default)]
struct Shared {
    mail: Mutex<Mail>,
    arrived: Condvar,
    failed: AtomicBool,
}

/// One rank of a group of threads (see [`Threads::run`]).
pub struct Threads {
    rank: usize,
    size: usize,
    shared: Arc<Shared>,
}

/// Marks the group failed when its rank's thread unwinds.
struct FailOnPanic<'a>(&'a Shared);

impl Drop for FailOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.failed.store(true, Ordering::SeqCst);
            self.0.arrived.notify_all();
        }
    }
}

impl Threads {
    /// Run `f` on `n` ranks, one thread each, and return their results in rank order. A panic
    /// on any rank is re-raised here after every thread has ended.
    pub fn run<R: Send>(n: usize, f: impl Fn(&Threads) -> R + Sync) -> Vec<R> {
        assert!(n > 0, "Threads::run: at least one rank");
        let shared = Arc::new(Shared::default());
        let results: Vec<std::thread::Result<R>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..n)
                .map(|rank| {
                    let comm = Threads {
                        rank,
                        size: n,
                        shared: Arc::clone(&shared),
                    };
                    let f = &f;
                    s.spawn(move || {
                        let _guard = FailOnPanic(&comm.shared);
                        f(&comm)
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join()).collect()
        });
        results
            .into_iter()
            .map(|r| r.unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    }

    fn post(&self, to: usize, kind: Kind, bytes: Vec<u8>) {
        let mut mail = self.shared.mail.lock().unwrap_or_else(|p| p.into_inner());
        mail.entry((self.rank, to, kind))
            .or_default()
            .push_back(bytes);
        self.shared.arrived.notify_all();
    }

    fn take(&self, from: usize, kind: Kind) -> Vec<u8> {
        let mut mail = self.shared.mail.lock().unwrap_or_else(|p| p.into_inner());
        loop {
            if let Some(m) = mail
                .get_mut(&(from, self.rank, kind))
                .and_then(VecDeque::pop_front)
            {
                return m;
            }
            assert!(
                !self.shared.failed.load(Ordering::SeqCst),
                "rank {} waited for rank {from}, but another rank of the group failed",
                self.rank
            );
            mail = self
                .shared
                .arrived
                .wait_timeout(mail, Duration::from_millis(50))
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }
}

impl Communicator for Threads {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn gather_bytes(&self, bytes: &[u8]) -> Option<Vec<Vec<u8>>> {
        if self.rank != 0 {
            self.post(0, Kind::Collective, bytes.to_vec());
            return None;
        }
        let mut parts = vec![bytes.to_vec()];
        parts.extend((1..self.size).map(|r| self.take(r, Kind::Collective)));
        Some(parts)
    }

    fn broadcast_bytes(&self, bytes: &mut Vec<u8>) {
        if self.rank == 0 {
            for r in 1..self.size {
                self.post(r, Kind::Collective, bytes.clone());
            }
        } else {
            *bytes = self.take(0, Kind::Collective);
        }
    }

    fn barrier(&self) {
        let _ = self.gather_bytes(&[]);
        self.broadcast_bytes(&mut Vec::new());
    }

    fn abort(&self, code: i32) -> ! {
        panic!("rank {} aborted the group with status {code}", self.rank)
    }

    fn exchange_f64(
        &self,
        sends: &[(usize, &[f64])],
        recvs: &mut [(usize, &mut [f64])],
        overlap: &mut dyn FnMut(),
    ) {
        for (to, values) in sends {
            assert_ne!(*to, self.rank, "exchange_f64: a rank sends to itself");
            let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            self.post(*to, Kind::Halo, bytes);
        }
        overlap();
        for (from, buf) in recvs.iter_mut() {
            assert_ne!(
                *from, self.rank,
                "exchange_f64: a rank receives from itself"
            );
            let m = self.take(*from, Kind::Halo);
            assert_eq!(
                m.len(),
                8 * buf.len(),
                "exchange_f64: rank {} expected {} values from rank {from} and got {}",
                self.rank,
                buf.len(),
                m.len() / 8
            );
            for (v, c) in buf.iter_mut().zip(m.chunks_exact(8)) {
                let mut a = [0u8; 8];
                a.copy_from_slice(c);
                *v = f64::from_le_bytes(a);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dist::Reduce;

    /// Each rank sends its neighbours on a ring `rank + k / 8` for k = 0..len(to); receives
    /// are checked against that definition, with the ring's two directions of different lengths.
    fn ring(comm: &dyn Communicator) {
        let (r, n) = (comm.rank(), comm.size());
        if n == 1 {
            return;
        }
        let (next, prev) = ((r + 1) % n, (r + n - 1) % n);
        let make = |from: usize, to: usize| -> Vec<f64> {
            (0..from + 2 * to + 1)
                .map(|k| from as f64 + k as f64 / 8.0)
                .collect()
        };
        let to_next = make(r, next);
        let to_prev = make(r, prev);
        let mut from_prev = vec![f64::NAN; make(prev, r).len()];
        let mut from_next = vec![f64::NAN; make(next, r).len()];
        let mut overlapped = 0;
        {
            let mut sends = vec![(next, &to_next[..])];
            let mut recvs = vec![(prev, &mut from_prev[..])];
            if n > 2 {
                sends.push((prev, &to_prev[..]));
                recvs.push((next, &mut from_next[..]));
            }
            comm.exchange_f64(&sends, &mut recvs, &mut || overlapped += 1);
        }
        assert_eq!(overlapped, 1);
        assert_eq!(from_prev, make(prev, r));
        if n > 2 {
            assert_eq!(from_next, make(next, r));
        }
        // Two messages to the same rank arrive in the order they were sent.
        let (a, b) = ([1.0, 2.0], [3.0]);
        let (mut x, mut y) = ([0.0; 2], [0.0; 1]);
        comm.exchange_f64(
            &[(next, &a[..]), (next, &b[..])],
            &mut [(prev, &mut x[..]), (prev, &mut y[..])],
            &mut || (),
        );
        assert_eq!((x, y), ([1.0, 2.0], [3.0]));
    }

    #[test]
    fn thread_ranks_exchange_halos_on_a_ring_in_order_and_reduce_in_rank_order() {
        for n in 1..=4 {
            let sums = Threads::run(n, |c| {
                ring(c);
                let mut v = [if c.rank() == 0 { 1e16 } else { 1.0 }];
                c.allreduce_f64(&mut v, Reduce::Sum);
                c.barrier();
                v[0]
            });
            let expect = (1..n).fold(1e16f64, |a, _| a + 1.0);
            assert!(sums.iter().all(|s| s.to_bits() == expect.to_bits()), "{n}");
        }
    }

    #[test]
    fn a_failing_rank_makes_the_waiting_ones_fail_instead_of_hanging() {
        let r = std::panic::catch_unwind(|| {
            Threads::run(3, |c| {
                if c.rank() == 1 {
                    panic!("rank 1 fails");
                }
                c.barrier();
            })
        });
        assert!(r.is_err());
    }

    #[test]
    #[should_panic(expected = "expected 2 values from rank 0 and got 1")]
    fn a_halo_of_the_wrong_length_is_refused() {
        Threads::run(2, |c| {
            if c.rank() == 0 {
                c.exchange_f64(&[(1, &[1.0][..])], &mut [], &mut || ());
            } else {
                let mut b = [0.0; 2];
                c.exchange_f64(&[], &mut [(0, &mut b[..])], &mut || ());
            }
        });
    }
}

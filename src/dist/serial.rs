//! One rank and no communication: the communicator of an ordinary (non-`mpirun`) run.

use super::communicator::Communicator;

/// The communicator of a single process: rank 0 of 1; every collective returns its input.
#[derive(Clone, Copy, Debug, Default)]
pub struct Serial;

impl Communicator for Serial {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn gather_bytes(&self, bytes: &[u8]) -> Option<Vec<Vec<u8>>> {
        Some(vec![bytes.to_vec()])
    }
    fn broadcast_bytes(&self, _bytes: &mut Vec<u8>) {}
    fn barrier(&self) {}
    fn abort(&self, code: i32) -> ! {
        std::process::exit(code)
    }
    /// One rank has no neighbours: both lists must be empty; `overlap` runs.
    fn exchange_f64(
        &self,
        sends: &[(usize, &[f64])],
        recvs: &mut [(usize, &mut [f64])],
        overlap: &mut dyn FnMut(),
    ) {
        assert!(
            sends.is_empty() && recvs.is_empty(),
            "Serial::exchange_f64: one rank has no neighbour to exchange with"
        );
        overlap();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dist::Reduce;

    #[test]
    fn one_rank_gathers_broadcasts_and_reduces_its_own_values() {
        let c = Serial;
        assert_eq!((c.rank(), c.size(), c.is_root()), (0, 1, true));
        assert_eq!(c.gather_bytes(&[4, 5]), Some(vec![vec![4, 5]]));
        assert_eq!(c.allgather_bytes(&[6]), vec![vec![6]]);
        let mut b = vec![1, 2, 3];
        c.broadcast_bytes(&mut b);
        assert_eq!(b, [1, 2, 3]);
        let mut v = [0.1, -2.5];
        c.allreduce_f64(&mut v, Reduce::Sum);
        assert_eq!(v, [0.1, -2.5]);
        let mut u = [3u64, 8];
        c.allreduce_u64(&mut u, Reduce::Max);
        assert_eq!(u, [3, 8]);
        c.barrier();
        let mut ran = false;
        c.exchange_f64(&[], &mut [], &mut || ran = true);
        assert!(ran, "the overlap work runs");
    }

    #[test]
    #[should_panic(expected = "no neighbour")]
    fn one_rank_refuses_a_message_to_itself() {
        Serial.exchange_f64(&[(0, &[1.0][..])], &mut [], &mut || ());
    }
}

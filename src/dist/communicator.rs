//! The communicator trait: ranks, the collectives the engine uses, and ending every rank.
//!
//! An implementation provides the primitives (rank, size, gather and broadcast of byte buffers
//! rooted at rank 0, barrier, abort); the reductions and the all-gather are built on them here
//! once, so every implementation reduces in the same order ([`crate::dist::reduce`]): the
//! ranks' buffers are gathered on rank 0, folded in rank order, and the result broadcast. Every
//! rank must call a collective, with buffers of the lengths the method states, in the same order.
//!
//! Point to point, [`Communicator::exchange_f64`] sends f64 halos to a list of neighbour ranks
//! and receives theirs, without blocking while the caller's `overlap` work runs: it is not a
//! collective (only the ranks that exchange call it), but each send must be matched by the
//! peer's receive of the same length in the same exchange, and messages between two ranks are
//! received in the order they were sent (MPI's non-overtaking rule).

use super::reduce::{Reduce, Reducible};

/// A group of ranks that run the same command together (see [`crate::dist`]).
pub trait Communicator {
    /// This process's rank, `0..size()`.
    fn rank(&self) -> usize;
    /// The number of ranks.
    fn size(&self) -> usize;
    /// Gather every rank's `bytes` (any length, one per rank) on rank 0: `Some` of them in rank
    /// order there, `None` on every other rank.
    fn gather_bytes(&self, bytes: &[u8]) -> Option<Vec<Vec<u8>>>;
    /// Broadcast rank 0's `bytes` (any length) to every rank: on return, `bytes` holds rank 0's
    /// buffer everywhere (what other ranks passed in is dropped).
    fn broadcast_bytes(&self, bytes: &mut Vec<u8>);
    /// Wait until every rank has called it. A waiting rank does not keep a core busy (it polls
    /// and sleeps), so ranks that are done leave the CPU to the ones still working.
    fn barrier(&self);
    /// End every rank now with exit status `code` (`MPI_Abort`); one rank: exit the process.
    fn abort(&self, code: i32) -> !;
    /// Send each `(rank, values)` of `sends` to that rank and receive, for each
    /// `(rank, buffer)` of `recvs`, a message of exactly `buffer.len()` values from that rank;
    /// `overlap` runs while the messages are in flight (it must not need the received values),
    /// then the call waits, without keeping a core busy, until every message has arrived and
    /// every send buffer may be reused. Messages to or from this rank itself are not allowed.
    fn exchange_f64(
        &self,
        sends: &[(usize, &[f64])],
        recvs: &mut [(usize, &mut [f64])],
        overlap: &mut dyn FnMut(),
    );

    /// Whether this is rank 0, the one that prints and writes.
    fn is_root(&self) -> bool {
        self.rank() == 0
    }

    /// Every rank's `bytes`, in rank order, on every rank (a gather on rank 0, then a broadcast).
    fn allgather_bytes(&self, bytes: &[u8]) -> Vec<Vec<u8>> {
        if self.size() == 1 {
            return vec![bytes.to_vec()];
        }
        let mut wire = match self.gather_bytes(bytes) {
            Some(parts) => encode_parts(&parts),
            None => Vec::new(),
        };
        self.broadcast_bytes(&mut wire);
        decode_parts(&wire)
    }

    /// Rank 0's `values` on every rank (the same length everywhere): a broadcast. The replicated
    /// parts of a distributed loop take rank 0's result of a step whose rounding may depend on
    /// the thread schedule (a parallel sum), so that every rank goes on from the same bits.
    fn broadcast_f64(&self, values: &mut [f64]) {
        if self.size() == 1 {
            return;
        }
        let mut wire: Vec<u8> = if self.is_root() {
            values.iter().flat_map(|v| v.to_le_bytes()).collect()
        } else {
            Vec::new()
        };
        self.broadcast_bytes(&mut wire);
        assert_eq!(
            wire.len(),
            8 * values.len(),
            "broadcast_f64: rank 0 sent {} values, rank {} expects {} (every rank must pass as many)",
            wire.len() / 8,
            self.rank(),
            values.len()
        );
        for (v, b) in values
            .iter_mut()
            .zip(decode_values(&wire, f64::from_le_bytes))
        {
            *v = b;
        }
    }

    /// Reduce `values` (the same length on every rank) element by element over the ranks, in
    /// rank order; every rank gets the result in `values`. Bit for bit reproducible for a given
    /// number of ranks.
    fn allreduce_f64(&self, values: &mut [f64], op: Reduce) {
        allreduce(self, values, op, f64::to_le_bytes, f64::from_le_bytes);
    }

    /// [`Communicator::allreduce_f64`] for `u64` (order does not change an integer result).
    fn allreduce_u64(&self, values: &mut [u64], op: Reduce) {
        allreduce(self, values, op, u64::to_le_bytes, u64::from_le_bytes);
    }
}

/// The reductions of [`Communicator`], for any 8-byte value.
fn allreduce<C: Communicator + ?Sized, T: Reducible>(
    comm: &C,
    values: &mut [T],
    op: Reduce,
    to: fn(T) -> [u8; 8],
    from: fn([u8; 8]) -> T,
) {
    if comm.size() == 1 {
        return;
    }
    let bytes: Vec<u8> = values.iter().flat_map(|&v| to(v)).collect();
    let mut wire = match comm.gather_bytes(&bytes) {
        Some(parts) => {
            let parts: Vec<Vec<T>> = parts.iter().map(|p| decode_values(p, from)).collect();
            for (r, p) in parts.iter().enumerate() {
                assert_eq!(
                    p.len(),
                    values.len(),
                    "allreduce: rank {r} passed {} values, rank 0 {} (every rank must pass as many)",
                    p.len(),
                    values.len()
                );
            }
            op.fold(&parts, values);
            values.iter().flat_map(|&v| to(v)).collect()
        }
        None => Vec::new(),
    };
    comm.broadcast_bytes(&mut wire);
    for (v, b) in values.iter_mut().zip(decode_values(&wire, from)) {
        *v = b;
    }
}

fn decode_values<T>(bytes: &[u8], from: fn([u8; 8]) -> T) -> Vec<T> {
    bytes
        .chunks_exact(8)
        .map(|c| {
            let mut a = [0u8; 8];
            a.copy_from_slice(c);
            from(a)
        })
        .collect()
}

/// `parts` as one buffer: their count, their lengths, then their bytes (all `u64` little-endian).
fn encode_parts(parts: &[Vec<u8>]) -> Vec<u8> {
    let mut out =
        Vec::with_capacity(8 * (parts.len() + 1) + parts.iter().map(Vec::len).sum::<usize>());
    out.extend((parts.len() as u64).to_le_bytes());
    for p in parts {
        out.extend((p.len() as u64).to_le_bytes());
    }
    for p in parts {
        out.extend_from_slice(p);
    }
    out
}

/// The inverse of [`encode_parts`] (the buffer comes from it, on rank 0).
fn decode_parts(wire: &[u8]) -> Vec<Vec<u8>> {
    let word = |i: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&wire[8 * i..8 * i + 8]);
        u64::from_le_bytes(a) as usize
    };
    let n = word(0);
    let mut at = 8 * (n + 1);
    (0..n)
        .map(|i| {
            let len = word(i + 1);
            let p = wire[at..at + len].to_vec();
            at += len;
            p
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_survive_their_encoding_with_empty_ones_and_their_order() {
        let parts = vec![vec![1u8, 2, 3], vec![], vec![9u8; 17]];
        assert_eq!(decode_parts(&encode_parts(&parts)), parts);
        assert_eq!(decode_parts(&encode_parts(&[])), Vec::<Vec<u8>>::new());
    }
}

//! One constraint's classification across the ranks of a [`Communicator`]: the cells split into
//! contiguous ranges of equal work, or computed on rank 0, and the same answer on every rank.
//!
//! A constraint that is [`PointwiseConstraint::cellwise`] in a mode decides each selected cell
//! from that cell alone, so the cells of the mask can be split: rank p classifies the range
//! [`crate::dist::equal_ranges`] gives it (an equal number of the mask's cells, ⌊n/N⌋ or ⌈n/N⌉;
//! cost per cell varies with the geometry, and the imbalance, the slowest rank's time over the
//! mean, is logged at debug level), the ranges' bits are gathered on rank 0 and broadcast, and
//! every rank holds the union, which is the single-process answer cell for cell. Meshes, BVHs and
//! the grid are replicated: every rank built them from the same problem file.
//!
//! Any other constraint (a convolution over the whole grid, the certified octree whose
//! refinement budget is global) is classified on rank 0 exactly as by one process, while the
//! other ranks wait; rank 0 broadcasts the cells and the volumes (as their bits). Either way the
//! result is bit for bit that of one process. An error on rank 0 returns before the broadcast
//! and ends every rank through the command's abort ([`Communicator::abort`]).

use std::time::Instant;

use super::{Classified, Mode, PointwiseConstraint, certify::Refinement};
use crate::dist::{Communicator, Reduce, bits, equal_ranges};
use crate::error::{Error, Result};
use crate::geom::GridSpec;

/// [`PointwiseConstraint::classify_volumes`] of `c` on the cells of `spec` selected by `mask`,
/// worked out by the ranks of `comm` together; every rank gets the whole result.
pub fn classify_on(
    comm: &dyn Communicator,
    c: &dyn PointwiseConstraint,
    spec: &GridSpec,
    mode: Mode,
    mask: &[bool],
) -> Result<Classified> {
    if comm.size() == 1 {
        c.classify_volumes(spec, mode, mask)
    } else if c.cellwise(mode) {
        split(comm, c, spec, mode, mask)
    } else {
        on_root(comm, c, spec, mode, mask)
    }
}

/// Each rank classifies its range of the mask; the ranges are gathered and broadcast.
fn split(
    comm: &dyn Communicator,
    c: &dyn PointwiseConstraint,
    spec: &GridSpec,
    mode: Mode,
    mask: &[bool],
) -> Result<Classified> {
    let ranges = equal_ranges(mask, comm.size());
    let mine = ranges[comm.rank()].clone();
    let mut part = vec![false; mask.len()];
    part[mine.clone()].copy_from_slice(&mask[mine.clone()]);
    let t = Instant::now();
    let local = c.classify_volumes(spec, mode, &part)?;
    let seconds = t.elapsed().as_secs_f64();
    if local.certified_volume.is_some() || local.undecided_volume.is_some() {
        return Err(Error::Invalid(format!(
            "constraint `{}` ({}) reports certified volumes, which do not add up over ranges of cells; it must not say it is cellwise",
            c.name(),
            c.kind()
        )));
    }
    let local_bits = bits::pack(&local.cells[mine]);
    drop(part);
    drop(local);
    // The ranks that finish first wait here without spinning.
    comm.barrier();
    let parts = comm.allgather_bytes(&local_bits);
    let mut cells = vec![false; mask.len()];
    for (range, p) in ranges.iter().zip(&parts) {
        bits::unpack_into(p, &mut cells[range.clone()]);
    }
    let mut max = [seconds];
    comm.allreduce_f64(&mut max, Reduce::Max);
    let mut sum = [seconds];
    comm.allreduce_f64(&mut sum, Reduce::Sum);
    let mean = sum[0] / comm.size() as f64;
    log::debug!(
        "prune: `{}` classified by {} ranks in equal ranges: slowest {:.3} s, mean {:.3} s, imbalance {:.3}",
        c.name(),
        comm.size(),
        max[0],
        mean,
        if mean > 0.0 { max[0] / mean } else { 1.0 }
    );
    Ok(Classified {
        cells,
        certified_volume: None,
        undecided_volume: None,
        refinement: None,
    })
}

/// Rank 0 classifies every cell and broadcasts the result.
fn on_root(
    comm: &dyn Communicator,
    c: &dyn PointwiseConstraint,
    spec: &GridSpec,
    mode: Mode,
    mask: &[bool],
) -> Result<Classified> {
    let mut wire = if comm.is_root() {
        encode(&c.classify_volumes(spec, mode, mask)?)
    } else {
        Vec::new()
    };
    comm.barrier();
    comm.broadcast_bytes(&mut wire);
    if comm.is_root() {
        log::debug!(
            "prune: `{}` is not cellwise in {mode:?} mode: classified on rank 0 alone",
            c.name()
        );
    }
    Ok(decode(&wire, mask.len()))
}

/// A classification as bytes: the volumes and refinement (a presence byte each, then their
/// fields as little-endian words), then the cells packed ([`bits::pack`]).
fn encode(c: &Classified) -> Vec<u8> {
    let mut out = Vec::new();
    for v in [c.certified_volume, c.undecided_volume] {
        out.push(u8::from(v.is_some()));
        out.extend(v.unwrap_or(0.0).to_bits().to_le_bytes());
    }
    out.push(u8::from(c.refinement.is_some()));
    let r = c.refinement.unwrap_or_default();
    for w in [
        u64::from(r.base_levels),
        u64::from(r.depth_reached),
        r.first_pass_tests,
        r.budget_tests,
        r.spent_tests,
        r.cells_refined as u64,
        u64::from(r.polar_split),
    ] {
        out.extend(w.to_le_bytes());
    }
    out.extend(bits::pack(&c.cells));
    out
}

/// The inverse of [`encode`] for a mask of `len` cells (the buffer comes from it, on rank 0).
fn decode(wire: &[u8], len: usize) -> Classified {
    let word = |at: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&wire[at..at + 8]);
        u64::from_le_bytes(a)
    };
    let volume = |at: usize| (wire[at] == 1).then(|| f64::from_bits(word(at + 1)));
    let w = |i: usize| word(19 + 8 * i);
    let refinement = (wire[18] == 1).then(|| Refinement {
        base_levels: w(0) as u32,
        depth_reached: w(1) as u32,
        first_pass_tests: w(2),
        budget_tests: w(3),
        spent_tests: w(4),
        cells_refined: w(5) as usize,
        polar_split: w(6) as u32,
    });
    let mut cells = vec![false; len];
    bits::unpack_into(&wire[19 + 56..], &mut cells);
    Classified {
        cells,
        certified_volume: volume(0),
        undecided_volume: volume(9),
        refinement,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_classification_survives_its_encoding_with_and_without_volumes() {
        let cells: Vec<bool> = (0..29).map(|i| i % 3 == 1).collect();
        let full = Classified {
            cells: cells.clone(),
            certified_volume: Some(0.1 + 0.2),
            undecided_volume: Some(-0.0),
            refinement: Some(Refinement {
                base_levels: 3,
                depth_reached: 6,
                first_pass_tests: 1 << 40,
                budget_tests: 17,
                spent_tests: 5,
                cells_refined: 123_456,
                polar_split: 8,
            }),
        };
        let back = decode(&encode(&full), cells.len());
        assert_eq!(back.cells, cells);
        assert_eq!(
            back.certified_volume.map(f64::to_bits),
            Some((0.1f64 + 0.2).to_bits())
        );
        assert_eq!(
            back.undecided_volume.map(f64::to_bits),
            Some((-0.0f64).to_bits())
        );
        assert_eq!(back.refinement, full.refinement);
        let bare = Classified {
            cells: cells.clone(),
            certified_volume: None,
            undecided_volume: None,
            refinement: None,
        };
        let back = decode(&encode(&bare), cells.len());
        assert_eq!(back.cells, cells);
        assert!(back.certified_volume.is_none() && back.undecided_volume.is_none());
        assert!(back.refinement.is_none());
    }
}

//! Z-order (Morton) sorting of points (queries, triangle centroids): 21 bits per axis over a box, interleaved into one
//! 63-bit code, so that points close in space are close in the order and neighbouring queries
//! share BVH nodes in cache (and, for the winding number, split into octree cells).
//!
//! Two key layouts: `(code, index)` pairs with the whole 63-bit code (the winding number's
//! octree splits it into 3-bit digits), and *packed* keys, one `u64` holding the code's top
//! `64 − b` bits above a `b`-bit index (`b` the fewest bits that hold every index), half the
//! size to sort and to search (the BVH build, the query order). Both sort by a radix sort.

use glam::DVec3;
use rayon::prelude::*;

use crate::geom::mesh::Aabb;

/// Indices of `points` sorted along a Z-order curve over `bounds` (points outside are clamped).
pub(crate) fn morton_order(points: &[DVec3], bounds: &Aabb) -> Vec<u32> {
    let (keys, bits) = packed_keys_by(points.len(), bounds, |i| points[i]);
    let mask = index_mask(bits);
    keys.into_par_iter().map(|k| (k & mask) as u32).collect()
}

/// (Morton code, index) of each point, 21 bits per axis over `bounds` (outside clamped), sorted by code (then index).
pub(crate) fn morton_keys(points: &[DVec3], bounds: &Aabb) -> Vec<(u64, u32)> {
    let coder = Coder::new(bounds);
    let mut keyed: Vec<(u64, u32)> = points
        .par_iter()
        .enumerate()
        .map(|(i, &p)| (coder.code(p), i as u32))
        .collect();
    sort_keys(&mut keyed);
    keyed
}

/// Packed keys of the points `point(0)`, …, `point(n - 1)` (computed as they are needed), sorted,
/// and the number of index bits `b`: key `i` is `code(point(i)) >> (63 − (64 − b))` above the
/// index `i` in the low `b` bits. Keys are distinct; the order is by code (to `64 − b` bits),
/// then index.
pub(crate) fn packed_keys_by<F>(n: usize, bounds: &Aabb, point: F) -> (Vec<u64>, u32)
where
    F: Fn(usize) -> DVec3 + Sync,
{
    assert!(n <= 1 << 32, "at most 2^32 points take a Z-order");
    let bits = index_bits(n);
    let coder = Coder::new(bounds);
    // The code's top 64 − b of 63 bits (all of them for b = 1).
    let (down, up) = (bits.saturating_sub(1), bits);
    let mut keys: Vec<u64> = (0..n)
        .into_par_iter()
        .map(|i| (coder.code(point(i)) >> down) << up | i as u64)
        .collect();
    sort_keys(&mut keys);
    (keys, bits)
}

/// The fewest bits that hold every index below `n` (at least 1).
fn index_bits(n: usize) -> u32 {
    (usize::BITS - n.saturating_sub(1).leading_zeros()).max(1)
}

/// The mask of the index bits of a packed key with `bits` index bits.
pub(crate) fn index_mask(bits: u32) -> u64 {
    (1u64 << bits) - 1
}

/// The 63-bit Z-order code of points over a box: 21 bits per axis, outside clamped.
struct Coder {
    min: DVec3,
    scale: DVec3,
}

impl Coder {
    const TOP: f64 = ((1u64 << 21) - 1) as f64;

    fn new(bounds: &Aabb) -> Coder {
        Coder {
            min: bounds.min,
            scale: DVec3::splat(Self::TOP) / bounds.size().max(DVec3::splat(1e-300)),
        }
    }

    #[inline]
    fn code(&self, p: DVec3) -> u64 {
        let spread = |v: u64| -> u64 {
            let mut x = v & 0x1f_ffff;
            x = (x | x << 32) & 0x1f_0000_0000_ffff;
            x = (x | x << 16) & 0x1f_0000_ff00_00ff;
            x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
            x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
            x = (x | x << 2) & 0x1249_2492_4924_9249;
            x
        };
        let q = ((p - self.min) * self.scale).clamp(DVec3::ZERO, DVec3::splat(Self::TOP));
        spread(q.x as u64) | spread(q.y as u64) << 1 | spread(q.z as u64) << 2
    }
}

/// What the radix sort sorts: a value ordered first by its `u64` radix key (ties, if any, by
/// the value's own order).
pub(crate) trait RadixKey: Copy + Ord + Send + Sync + Default {
    /// The key whose bits the sort reads, from the top.
    fn radix(&self) -> u64;
}

impl RadixKey for u64 {
    #[inline]
    fn radix(&self) -> u64 {
        *self
    }
}

impl RadixKey for (u64, u32) {
    #[inline]
    fn radix(&self) -> u64 {
        self.0
    }
}

/// Sort keys (packed, or `(code, index)` pairs), all distinct, ascending: one counting pass by
/// the top 12 bits of the radix key into buckets, then the buckets in parallel.
///
/// The counting pass is parallel over chunks of the input: each chunk counts its keys per
/// bucket, and scatters them into its own part of every bucket (the parts in chunk order), so
/// that no two chunks write to the same slot; the parts tile the output, which is written once
/// (never zeroed first).
pub(crate) fn sort_keys<K: RadixKey>(keys: &mut Vec<K>) {
    let n = keys.len();
    if n < 1 << 15 {
        keys.sort_unstable();
        return;
    }
    let max = keys.par_iter().map(K::radix).max().unwrap_or(0);
    let shift = (64 - max.leading_zeros()).saturating_sub(12);
    let buckets = (max >> shift) as usize + 1;
    let chunk = n.div_ceil(rayon::current_num_threads().clamp(1, 16));
    let counts: Vec<Vec<usize>> = keys
        .par_chunks(chunk)
        .map(|c| {
            let mut h = vec![0usize; buckets];
            for k in c {
                h[(k.radix() >> shift) as usize] += 1;
            }
            h
        })
        .collect();
    // Where each chunk's part of each bucket starts (bucket by bucket, chunks in order), and
    // where each bucket starts.
    let mut starts: Vec<Vec<usize>> = counts.iter().map(|_| vec![0; buckets]).collect();
    let mut edges = Vec::with_capacity(buckets + 1);
    let mut at = 0;
    for b in 0..buckets {
        edges.push(at);
        for (own, h) in starts.iter_mut().zip(&counts) {
            own[b] = at;
            at += h[b];
        }
    }
    edges.push(at);
    debug_assert_eq!(at, n);
    let mut out: Vec<K> = Vec::with_capacity(n);
    let dst = Slots(out.as_mut_ptr());
    keys.par_chunks(chunk)
        .zip(starts)
        .for_each(|(c, mut fill)| {
            let dst = &dst;
            for &k in c {
                let b = (k.radix() >> shift) as usize;
                debug_assert!(fill[b] < edges[b + 1]);
                // SAFETY: slot `fill[b]` lies in this chunk's part of bucket `b` (it counted `h[b]`
                // keys there, and writes that many), the parts are disjoint and tile 0..n, and `out`
                // has room for n.
                unsafe { dst.0.add(fill[b]).write(k) };
                fill[b] += 1;
            }
        });
    // SAFETY: every slot of 0..n was written exactly once above (the parts tile it).
    unsafe { out.set_len(n) };
    let mut runs = Vec::with_capacity(buckets);
    let mut rest = &mut out[..];
    for b in 0..buckets {
        let (head, tail) = rest.split_at_mut(edges[b + 1] - edges[b]);
        runs.push(head);
        rest = tail;
    }
    runs.into_par_iter()
        .for_each_init(Vec::new, |tmp, p| sort_run(p, tmp, shift));
    *keys = out;
}

/// The output of [`sort_keys`], written by all chunks at once (each in its own slots).
struct Slots<K>(*mut K);
// SAFETY: the chunks write disjoint slots (see `sort_keys`), and `K` is `Send`.
unsafe impl<K: Send> Sync for Slots<K> {}

/// Sort a run of keys that agree above bit `shift` (`tmp` is scratch): counting sorts on 8-bit
/// digits from the top, down to runs short enough for a plain sort.
fn sort_run<K: RadixKey>(run: &mut [K], tmp: &mut Vec<K>, shift: u32) {
    if run.len() > 64 {
        tmp.resize(run.len(), K::default());
        radix_run(run, &mut tmp[..run.len()], shift);
    } else {
        run.sort_unstable();
    }
}

/// [`sort_run`] with scratch `tmp` as long as `run`.
fn radix_run<K: RadixKey>(run: &mut [K], tmp: &mut [K], shift: u32) {
    if run.len() <= 64 || shift == 0 {
        run.sort_unstable();
        return;
    }
    let low = shift.saturating_sub(8);
    let digit = |k: &K| ((k.radix() >> low) & ((1 << (shift - low)) - 1)) as usize;
    let mut start = [0usize; 257];
    for k in run.iter() {
        start[digit(k) + 1] += 1;
    }
    if start.contains(&run.len()) {
        // All in one digit: on to the next.
        return radix_run(run, tmp, low);
    }
    for d in 0..256 {
        start[d + 1] += start[d];
    }
    let mut fill = start;
    for &k in run.iter() {
        let d = digit(&k);
        tmp[fill[d]] = k;
        fill[d] += 1;
    }
    run.copy_from_slice(tmp);
    for d in 0..256 {
        let (a, b) = (start[d], start[d + 1]);
        if b - a > 1 {
            radix_run(&mut run[a..b], &mut tmp[a..b], low);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bucket_sort_matches_a_plain_sort() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        // Narrow keys (many equal, told apart by the index), wide ones (many buckets), and keys
        // crowded into one bucket (sorted by digits below it, several levels deep).
        let cases = [
            (0, 5000, 0),
            (20, 5000, 0),
            (40, 5000, 0),
            (0, u64::MAX, 0),
            (24, u64::MAX, 0),
            (0, 1 << 20, 1 << 40),
            (0, 1 << 11, 1 << 50),
        ];
        for (shift, m, high) in cases {
            let mut keys: Vec<(u64, u32)> = (0..100_000u32)
                .map(|i| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    (((s >> shift) % m) | high, i)
                })
                .collect();
            let mut plain = keys.clone();
            plain.sort_unstable();
            let mut packed: Vec<u64> = keys.iter().map(|k| k.0 << 17 | k.1 as u64).collect();
            sort_keys(&mut keys);
            assert_eq!(keys, plain);
            // The same keys packed into one u64 (17 index bits), where the codes fit.
            if m <= 1 << 40 && high <= 1 << 40 {
                let mut plain: Vec<u64> = packed.clone();
                plain.sort_unstable();
                sort_keys(&mut packed);
                assert_eq!(packed, plain);
            }
        }
    }

    #[test]
    fn packed_keys_order_points_by_their_code_then_index() {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut r = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let bounds = Aabb {
            min: DVec3::new(-1.0, 0.0, 2.0),
            max: DVec3::new(3.0, 0.5, 2.25),
        };
        for n in [1usize, 2, 3, 1000, 70_000] {
            // Points on a coarse lattice (many equal codes) and anywhere, some outside the box.
            let points: Vec<DVec3> = (0..n)
                .map(|i| {
                    let p = DVec3::new(4.4 * r() - 1.2, 0.6 * r() - 0.05, 0.3 * r() + 1.98);
                    if i % 3 == 0 {
                        (p * 8.0).round() / 8.0
                    } else {
                        p
                    }
                })
                .collect();
            let (keys, bits) = packed_keys_by(n, &bounds, |i| points[i]);
            assert_eq!(bits, index_bits(n));
            assert!(n <= 1 << bits && (n == 1 || n > 1 << (bits - 1)));
            let coder = Coder::new(&bounds);
            let mut want: Vec<(u64, u32)> = points
                .iter()
                .enumerate()
                .map(|(i, &p)| (coder.code(p) >> bits.saturating_sub(1), i as u32))
                .collect();
            want.sort_unstable();
            let got: Vec<(u64, u32)> = keys
                .iter()
                .map(|&k| (k >> bits, (k & index_mask(bits)) as u32))
                .collect();
            assert_eq!(got, want);
            // The query order is the same permutation.
            let order = morton_order(&points, &bounds);
            assert!(order.iter().zip(&want).all(|(&o, w)| o == w.1));
        }
    }
}

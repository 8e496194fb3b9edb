//! Z-order (Morton) sorting of points (queries, triangle centroids): 21 bits per axis over a box, interleaved into one
//! 63-bit code, so that points close in space are close in the order and neighbouring queries
//! share BVH nodes in cache (and, for the winding number, split into octree cells).

use glam::DVec3;
use rayon::prelude::*;

use crate::geom::mesh::Aabb;

/// Indices of `points` sorted along a Z-order curve over `bounds` (points outside are clamped).
pub(crate) fn morton_order(points: &[DVec3], bounds: &Aabb) -> Vec<u32> {
    morton_keys(points, bounds)
        .into_iter()
        .map(|k| k.1)
        .collect()
}

/// (Morton code, index) of each point, 21 bits per axis over `bounds` (outside clamped), sorted by code (then index).
pub(crate) fn morton_keys(points: &[DVec3], bounds: &Aabb) -> Vec<(u64, u32)> {
    morton_keys_by(points.len(), bounds, |i| points[i])
}

/// As [`morton_keys`], for the points `point(0)`, …, `point(n - 1)`, computed as they are needed.
pub(crate) fn morton_keys_by<F>(n: usize, bounds: &Aabb, point: F) -> Vec<(u64, u32)>
where
    F: Fn(usize) -> DVec3 + Sync,
{
    let top = (1u64 << 21) as f64 - 1.0;
    let scale = DVec3::splat(top) / bounds.size().max(DVec3::splat(1e-300));
    let spread = |v: u64| -> u64 {
        let mut x = v & 0x1f_ffff;
        x = (x | x << 32) & 0x1f_0000_0000_ffff;
        x = (x | x << 16) & 0x1f_0000_ff00_00ff;
        x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
        x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
        x = (x | x << 2) & 0x1249_2492_4924_9249;
        x
    };
    let mut keyed: Vec<(u64, u32)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let q = ((point(i) - bounds.min) * scale).clamp(DVec3::ZERO, DVec3::splat(top));
            let code = spread(q.x as u64) | spread(q.y as u64) << 1 | spread(q.z as u64) << 2;
            (code, i as u32)
        })
        .collect();
    sort_keys(&mut keyed);
    keyed
}

/// Sort `(key, index)` pairs, all distinct, ascending: one counting pass by the top 12 bits of
/// the key into buckets, then the buckets in parallel.
///
/// The counting pass is parallel over chunks of the input: each chunk counts its keys per
/// bucket, and scatters them into its own part of every bucket (the parts in chunk order), so
/// that no two chunks write to the same slot.
pub(crate) fn sort_keys(keys: &mut Vec<(u64, u32)>) {
    let n = keys.len();
    if n < 1 << 15 {
        keys.sort_unstable();
        return;
    }
    let max = keys.par_iter().map(|k| k.0).max().unwrap_or(0);
    let shift = (64 - max.leading_zeros()).saturating_sub(12);
    let buckets = (max >> shift) as usize + 1;
    let chunk = n.div_ceil(rayon::current_num_threads().clamp(1, 16));
    let counts: Vec<Vec<usize>> = keys
        .par_chunks(chunk)
        .map(|c| {
            let mut h = vec![0usize; buckets];
            for k in c {
                h[(k.0 >> shift) as usize] += 1;
            }
            h
        })
        .collect();
    let mut out: Vec<(u64, u32)> = Vec::with_capacity(n);
    out.par_extend((0..n).into_par_iter().map(|_| (0, 0)));
    // Bucket by bucket, each chunk's part of it.
    let mut sizes = Vec::with_capacity(buckets);
    let mut parts: Vec<Vec<&mut [(u64, u32)]>> =
        counts.iter().map(|_| Vec::with_capacity(buckets)).collect();
    let mut rest = &mut out[..];
    for b in 0..buckets {
        sizes.push(counts.iter().map(|h| h[b]).sum::<usize>());
        for (h, own) in counts.iter().zip(parts.iter_mut()) {
            let (part, tail) = rest.split_at_mut(h[b]);
            own.push(part);
            rest = tail;
        }
    }
    keys.par_chunks(chunk).zip(parts).for_each(|(c, mut own)| {
        let mut fill = vec![0usize; buckets];
        for &k in c {
            let b = (k.0 >> shift) as usize;
            own[b][fill[b]] = k;
            fill[b] += 1;
        }
    });
    let mut whole = Vec::with_capacity(buckets);
    let mut rest = &mut out[..];
    for &len in &sizes {
        let (head, tail) = rest.split_at_mut(len);
        whole.push(head);
        rest = tail;
    }
    whole
        .into_par_iter()
        .for_each_init(Vec::new, |tmp, p| sort_run(p, tmp, shift));
    *keys = out;
}

/// Sort a run of keys that agree above bit `shift` (`tmp` is scratch): counting sorts on 8-bit
/// digits from the top, down to runs short enough for a plain sort.
fn sort_run(run: &mut [(u64, u32)], tmp: &mut Vec<(u64, u32)>, shift: u32) {
    if run.len() > 64 {
        tmp.resize(run.len(), (0, 0));
        radix_run(run, &mut tmp[..run.len()], shift);
    } else {
        run.sort_unstable();
    }
}

/// [`sort_run`] with scratch `tmp` as long as `run`.
fn radix_run(run: &mut [(u64, u32)], tmp: &mut [(u64, u32)], shift: u32) {
    if run.len() <= 64 || shift == 0 {
        run.sort_unstable();
        return;
    }
    let low = shift.saturating_sub(8);
    let digit = |k: &(u64, u32)| ((k.0 >> low) & ((1 << (shift - low)) - 1)) as usize;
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
            sort_keys(&mut keys);
            assert_eq!(keys, plain);
        }
    }
}

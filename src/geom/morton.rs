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
    let mut keyed: Vec<(u64, u32)> = points
        .par_iter()
        .enumerate()
        .map(|(i, &p)| {
            let q = ((p - bounds.min) * scale).clamp(DVec3::ZERO, DVec3::splat(top));
            let code = spread(q.x as u64) | spread(q.y as u64) << 1 | spread(q.z as u64) << 2;
            (code, i as u32)
        })
        .collect();
    sort_keys(&mut keyed);
    keyed
}

/// Sort `(key, index)` pairs, all distinct, ascending: one counting pass by the top 12 bits of
/// the key into buckets, then the buckets in parallel.
pub(crate) fn sort_keys(keys: &mut Vec<(u64, u32)>) {
    let n = keys.len();
    if n < 1 << 15 {
        keys.sort_unstable();
        return;
    }
    let max = keys.par_iter().map(|k| k.0).max().unwrap_or(0);
    let shift = (64 - max.leading_zeros()).saturating_sub(12);
    let buckets = (max >> shift) as usize + 1;
    let mut start = vec![0usize; buckets + 1];
    for k in keys.iter() {
        start[(k.0 >> shift) as usize + 1] += 1;
    }
    for b in 0..buckets {
        start[b + 1] += start[b];
    }
    let mut fill = start.clone();
    let mut out = vec![(0u64, 0u32); n];
    for &k in keys.iter() {
        let b = (k.0 >> shift) as usize;
        out[fill[b]] = k;
        fill[b] += 1;
    }
    let mut parts = Vec::with_capacity(buckets);
    let mut rest = &mut out[..];
    for b in 0..buckets {
        let (head, tail) = rest.split_at_mut(start[b + 1] - start[b]);
        parts.push(head);
        rest = tail;
    }
    parts.into_par_iter().for_each(|p| p.sort_unstable());
    *keys = out;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bucket_sort_matches_a_plain_sort() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        for shift in [0, 20, 40] {
            let mut keys: Vec<(u64, u32)> = (0..100_000u32)
                .map(|i| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    ((s >> shift) % 5000, i)
                })
                .collect();
            let mut plain = keys.clone();
            plain.sort_unstable();
            sort_keys(&mut keys);
            assert_eq!(keys, plain);
        }
    }
}

//! Z-order (Morton) sorting of query points: 21 bits per axis over a box, interleaved into one
//! 63-bit code, so that points close in space are close in the order and neighbouring queries
//! share BVH nodes in cache (and, for the winding number, split into octree cells).

use glam::DVec3;
use rayon::prelude::*;

use crate::geom::mesh::Aabb;

/// Indices of `points` sorted along a Z-order curve over `bounds` (points outside are clamped).
pub(super) fn morton_order(points: &[DVec3], bounds: &Aabb) -> Vec<u32> {
    morton_keys(points, bounds)
        .into_iter()
        .map(|k| k.1)
        .collect()
}

/// (Morton code, index) of each point, 21 bits per axis over `bounds` (outside clamped), sorted by code.
pub(super) fn morton_keys(points: &[DVec3], bounds: &Aabb) -> Vec<(u64, u32)> {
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
    keyed.par_sort_unstable_by_key(|k| k.0);
    keyed
}

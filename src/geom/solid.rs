//! Point membership: the `Solid` trait, implemented by meshes, primitives, CSG and transforms.

use glam::DVec3;
use rayon::prelude::*;

/// Anything that can say whether a point is inside it.
pub trait Solid: Sync {
    /// Whether `p` is inside (points on the boundary may go either way).
    fn contains(&self, p: DVec3) -> bool;

    /// Classify many points, in parallel.
    fn classify(&self, points: &[DVec3]) -> Vec<bool> {
        points
            .par_iter()
            .with_min_len(256)
            .map(|&p| self.contains(p))
            .collect()
    }
}

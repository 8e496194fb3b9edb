//! Unsigned distance from points to triangles and to a triangle BVH (closest-point queries).

use glam::DVec3;

use crate::geom::bvh::TriangleBvh;

/// Closest point of triangle `abc` to `p` (Ericson, *Real-Time Collision Detection*, 5.1.5).
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = va + vb + vc;
    if denom.abs() < f64::MIN_POSITIVE {
        // Degenerate (zero-area) triangle: nearest of its vertices.
        return [a, b, c]
            .into_iter()
            .min_by(|x, y| x.distance_squared(p).total_cmp(&y.distance_squared(p)))
            .unwrap_or(a);
    }
    a + ab * (vb / denom) + ac * (vc / denom)
}

/// Distance from `p` to triangle `abc`.
pub fn point_triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    closest_point_on_triangle(p, a, b, c).distance(p)
}

impl TriangleBvh {
    /// Distance from `p` to the nearest triangle, if it is below `max_dist` (then also its slot).
    pub fn closest(&self, p: DVec3, max_dist: f64) -> Option<(f64, usize)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best2 = max_dist * max_dist;
        let mut best = None;
        let mut stack = [0u32; 96];
        let mut sp = 1usize;
        let mut overflow: Vec<u32> = Vec::new();
        loop {
            let i = if sp > 0 {
                sp -= 1;
                stack[sp]
            } else if let Some(i) = overflow.pop() {
                i
            } else {
                break;
            };
            let node = &self.nodes[i as usize];
            if node.bounds.distance_squared(p) >= best2 {
                continue;
            }
            if node.is_leaf() {
                let s = node.first as usize;
                for slot in s..s + node.count as usize {
                    let [a, b, c] = self.tris[slot];
                    let d2 = closest_point_on_triangle(p, a, b, c).distance_squared(p);
                    if d2 < best2 {
                        best2 = d2;
                        best = Some(slot);
                    }
                }
            } else {
                // Push the farther child first so the nearer is visited next.
                let (l, r) = (node.first, node.first + 1);
                let dl = self.nodes[l as usize].bounds.distance_squared(p);
                let dr = self.nodes[r as usize].bounds.distance_squared(p);
                let (near, far) = if dl <= dr { (l, r) } else { (r, l) };
                for c in [far, near] {
                    if sp < stack.len() {
                        stack[sp] = c;
                        sp += 1;
                    } else {
                        overflow.push(c);
                    }
                }
            }
        }
        best.map(|s| (best2.sqrt(), s))
    }

    /// Whether some triangle comes within `dist` of `p`.
    pub fn any_within(&self, p: DVec3, dist: f64) -> bool {
        self.closest(p, dist.next_up()).is_some()
    }

    /// Distance from `p` to the nearest triangle (infinite for an empty tree).
    pub fn distance(&self, p: DVec3) -> f64 {
        self.closest(p, f64::INFINITY)
            .map_or(f64::INFINITY, |(d, _)| d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::mesh::TriMesh;

    #[test]
    fn bvh_distance_matches_brute_force() {
        // A bumpy sheet of triangles.
        let n = 12;
        let mut v = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                let (x, y) = (i as f64, j as f64);
                v.push(DVec3::new(x, y, (x * 0.7).sin() + (y * 0.3).cos()));
            }
        }
        let w = (n + 1) as u32;
        let mut t = Vec::new();
        for j in 0..n as u32 {
            for i in 0..n as u32 {
                let a = j * w + i;
                t.push([a, a + 1, a + w + 1]);
                t.push([a, a + w + 1, a + w]);
            }
        }
        let m = TriMesh::new(v, t).unwrap();
        let bvh = TriangleBvh::new(&m);
        let mut s = 1u64;
        for _ in 0..500 {
            let mut r = || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64
            };
            let p = DVec3::new(r() * 14.0 - 1.0, r() * 14.0 - 1.0, r() * 6.0 - 3.0);
            let brute = (0..m.triangles.len())
                .map(|k| {
                    let [a, b, c] = m.corners(k);
                    point_triangle_distance(p, a, b, c)
                })
                .fold(f64::INFINITY, f64::min);
            assert!((bvh.distance(p) - brute).abs() < 1e-12);
        }
    }
}

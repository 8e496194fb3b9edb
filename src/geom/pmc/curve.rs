//! The boundary curve of a triangle mesh, as the Biot–Savart source of the winding number's gradient.
//!
//! Away from the surface the gradient of the solid angle a surface subtends is the magnetic field
//! of a unit current along its boundary: ∇Ω(x) = ∮ (y − x) × dl / |y − x|³, so |∇Ω(x)| ≤ ∮ |dl| / |y − x|².
//! For a mesh the boundary is the 1-chain of its edges, each with the net number of times its
//! triangles traverse it (interior edges of a consistently oriented surface cancel). A closed
//! oriented mesh, self-intersecting or not, has no boundary: its winding number is constant on
//! every region free of the surface. An open one varies only as fast as its holes allow.

use glam::DVec3;
use rustc_hash::FxHashMap;

use crate::geom::mesh::TriMesh;

/// Boundary segments of at most this many per leaf.
const LEAF: usize = 4;
/// Curves of at most this many segments also get the field bound, which sums over all of them.
const EXACT_FIELD_SEGMENTS: usize = 2048;

/// A node of the segment hierarchy: a ball holding its segments, their weighted length, children.
#[derive(Clone, Copy, Debug)]
struct CurveNode {
    centre: DVec3,
    radius: f64,
    /// Σ |multiplicity| × length over the node's segments.
    weight: f64,
    /// Leaf: first segment; inner: index of the left child (the right one follows the subtree).
    first: u32,
    /// Leaf: number of segments; inner: 0.
    count: u32,
    /// Inner: index of the right child.
    right: u32,
}

/// The edges of `mesh` whose incident triangles do not cancel, as (x, y, multiplicity): oriented
/// x → y the way the triangles traverse them on net, sorted.
pub(super) fn boundary_edges(mesh: &TriMesh) -> Vec<(u32, u32, u32)> {
    let mut net: FxHashMap<(u32, u32), i32> = FxHashMap::default();
    net.reserve(mesh.triangles.len() * 3 / 2);
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if a == b {
                continue;
            }
            let (key, s) = if a < b { ((a, b), 1) } else { ((b, a), -1) };
            *net.entry(key).or_insert(0) += s;
        }
    }
    let mut edges: Vec<(u32, u32, u32)> = net
        .into_iter()
        .filter(|&(_, k)| k != 0)
        .map(|((a, b), k)| {
            if k > 0 {
                (a, b, k as u32)
            } else {
                (b, a, k.unsigned_abs())
            }
        })
        .collect();
    edges.sort_unstable();
    edges
}

/// The boundary 1-chain of a mesh with a ball hierarchy over its segments.
#[derive(Clone, Debug, Default)]
pub(super) struct BoundaryCurve {
    /// Segment end points and |net multiplicity|.
    segments: Vec<([DVec3; 2], f64)>,
    nodes: Vec<CurveNode>,
}

impl BoundaryCurve {
    /// The edges of `mesh` whose incident triangles do not cancel, with their multiplicity.
    pub(super) fn of(mesh: &TriMesh) -> Self {
        let mut segments: Vec<([DVec3; 2], f64)> = boundary_edges(mesh)
            .into_iter()
            .map(|(a, b, k)| {
                let seg = [mesh.vertices[a as usize], mesh.vertices[b as usize]];
                (seg, k as f64)
            })
            .collect();
        // Deterministic order (the hash map's is not).
        segments.sort_unstable_by(|x, y| {
            let (p, q) = (x.0[0] + x.0[1], y.0[0] + y.0[1]);
            p.to_array()
                .partial_cmp(&q.to_array())
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        let mut curve = BoundaryCurve {
            segments,
            nodes: Vec::new(),
        };
        if !curve.segments.is_empty() {
            let n = curve.segments.len();
            curve.build(0, n);
        }
        curve
    }

    /// Whether the curve has no segments (the mesh is closed).
    #[cfg(test)]
    pub(super) fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    /// Build the subtree over `segments[lo..hi]` (reordering them), returning its node index.
    fn build(&mut self, lo: usize, hi: usize) -> u32 {
        let segs = &mut self.segments[lo..hi];
        let (mut min, mut max) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        let mut weight = 0.0;
        for (s, k) in segs.iter() {
            min = min.min(s[0]).min(s[1]);
            max = max.max(s[0]).max(s[1]);
            weight += k * s[0].distance(s[1]);
        }
        let centre = 0.5 * (min + max);
        let radius = segs
            .iter()
            .flat_map(|(s, _)| [s[0].distance(centre), s[1].distance(centre)])
            .fold(0.0, f64::max);
        let index = self.nodes.len() as u32;
        self.nodes.push(CurveNode {
            centre,
            radius,
            weight,
            first: lo as u32,
            count: (hi - lo) as u32,
            right: 0,
        });
        if hi - lo > LEAF {
            let axis = (max - min).max_position();
            let mid = (hi - lo) / 2;
            segs.select_nth_unstable_by(mid, |x, y| {
                (x.0[0][axis] + x.0[1][axis]).total_cmp(&(y.0[0][axis] + y.0[1][axis]))
            });
            let left = self.build(lo, lo + mid);
            let right = self.build(lo + mid, hi);
            let node = &mut self.nodes[index as usize];
            node.first = left;
            node.count = 0;
            node.right = right;
        }
        index
    }

    /// An upper bound on |Ω(x) − Ω(c)| over the ball of radius `rho` about `c`, apart from the
    /// ±4π jumps where the path from `c` crosses the surface. Every segment must be farther than
    /// `rho` from `c` (else the bound is infinite); the traversal stops once it passes `limit`.
    ///
    /// Two bounds, the smaller is returned. Along a path of length ρ from `c`, a segment of
    /// weighted length L at distance d changes Ω by at most ∫₀^ρ L / (d − s)² ds =
    /// L (1/(d − ρ) − 1/d) (a node bounds d below by D − r). And, keeping the cancellation
    /// between segments, by at most ρ |B(c)| + ρ² Σ L / (d − ρ)³, where B is the exact field at
    /// `c` and 2L/(d − ρ)³ bounds the gradient of a segment's field over the ball (computed when
    /// the curve has at most [`EXACT_FIELD_SEGMENTS`] segments).
    pub(super) fn variation(&self, c: DVec3, rho: f64, limit: f64) -> f64 {
        if self.nodes.is_empty() {
            return 0.0;
        }
        let field = (self.segments.len() <= EXACT_FIELD_SEGMENTS).then(|| self.field(c).length());
        // [first bound, Σ L / (d − ρ)³]
        let mut sums = [0.0f64; 2];
        let add = |sums: &mut [f64; 2], l: f64, d: f64| {
            if d > rho {
                sums[0] += l * (1.0 / (d - rho) - 1.0 / d);
                sums[1] += l / (d - rho).powi(3);
            } else {
                *sums = [f64::INFINITY; 2];
            }
        };
        let bound = |sums: &[f64; 2]| match field {
            Some(b) => sums[0].min(rho * b + rho * rho * sums[1]),
            None => sums[0],
        };
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            let node = &self.nodes[i as usize];
            let near = node.centre.distance(c) - node.radius;
            if near > 2.0 * rho {
                add(&mut sums, node.weight, near);
            } else if node.count > 0 {
                let s = node.first as usize;
                for (seg, k) in &self.segments[s..s + node.count as usize] {
                    let d = point_segment_distance(c, seg[0], seg[1]);
                    add(&mut sums, k * seg[0].distance(seg[1]), d);
                }
            } else {
                stack.push(node.right);
                stack.push(node.first);
            }
            if bound(&sums) > limit {
                break;
            }
        }
        bound(&sums)
    }

    /// The Biot–Savart field of the curve at `p` (off the curve): the gradient of Ω, up to sign.
    fn field(&self, p: DVec3) -> DVec3 {
        self.segments
            .iter()
            .map(|(seg, k)| {
                let (a, b) = (seg[0] - p, seg[1] - p);
                let (la, lb) = (a.length(), b.length());
                let den = la * lb * (la * lb + a.dot(b));
                if den > 0.0 {
                    a.cross(b) * (k * (la + lb) / den)
                } else {
                    DVec3::ZERO
                }
            })
            .sum()
    }
}

/// Distance from `p` to the segment `ab`.
fn point_segment_distance(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + t * ab).distance(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(closed: bool) -> TriMesh {
        // A unit square in z = 0 (two triangles); `closed` adds the reversed copy.
        let mut m = TriMesh {
            vertices: vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(1.0, 1.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        };
        if closed {
            m.triangles.extend([[0, 2, 1], [0, 3, 2]]);
        }
        m
    }

    #[test]
    fn the_field_is_the_gradient_of_the_solid_angle() {
        let mesh = square(false);
        let curve = BoundaryCurve::of(&mesh);
        let omega = |q: DVec3| -> f64 {
            mesh.triangles
                .iter()
                .map(|t| super::super::solid_angle(&t.map(|i| mesh.vertices[i as usize]), q))
                .sum()
        };
        for p in [
            DVec3::new(0.3, 0.6, 0.4),
            DVec3::new(1.5, -0.5, -0.2),
            DVec3::new(0.5, 0.5, -3.0),
        ] {
            let e = 1e-5;
            let grad = DVec3::new(
                omega(p + e * DVec3::X) - omega(p - e * DVec3::X),
                omega(p + e * DVec3::Y) - omega(p - e * DVec3::Y),
                omega(p + e * DVec3::Z) - omega(p - e * DVec3::Z),
            ) / (2.0 * e);
            let b = curve.field(p);
            // Same line, either sign (the orientation convention is irrelevant to the bound).
            let err = (b - grad).length().min((b + grad).length());
            assert!(
                err < 1e-6 * grad.length().max(1.0),
                "at {p}: B {b}, ∇Ω {grad}"
            );
        }
    }

    #[test]
    fn interior_edges_cancel_and_the_boundary_remains() {
        let open = BoundaryCurve::of(&square(false));
        assert_eq!(open.segments.len(), 4);
        let total: f64 = open
            .segments
            .iter()
            .map(|(s, k)| k * s[0].distance(s[1]))
            .sum();
        assert!((total - 4.0).abs() < 1e-12);
        assert!(BoundaryCurve::of(&square(true)).segments.is_empty());
    }

    #[test]
    fn the_bound_holds_for_the_solid_angle_of_a_square() {
        // Ω of the unit square seen from points of small balls above it.
        let mesh = square(false);
        let curve = BoundaryCurve::of(&mesh);
        let omega = |q: DVec3| -> f64 {
            mesh.triangles
                .iter()
                .map(|t| {
                    let tri = t.map(|i| mesh.vertices[i as usize]);
                    super::super::solid_angle(&tri, q)
                })
                .sum()
        };
        for c in [
            DVec3::new(0.5, 0.5, 0.6),
            DVec3::new(1.4, 0.2, 0.3),
            DVec3::new(-2.0, 3.0, 1.0),
        ] {
            let rho = 0.2;
            let bound = curve.variation(c, rho, f64::INFINITY);
            let w0 = omega(c);
            let mut worst: f64 = 0.0;
            for i in 0..200 {
                let u = (i as f64 * 0.618_034).fract() * 2.0 - 1.0;
                let phi = i as f64 * 2.399_963;
                let s = (1.0 - u * u).sqrt();
                let x = c + rho * DVec3::new(s * phi.cos(), s * phi.sin(), u);
                worst = worst.max((omega(x) - w0).abs());
            }
            assert!(
                worst <= bound,
                "at {c}: change {worst} exceeds bound {bound}"
            );
            // The bound ignores cancellation along the loop, so far away it is looser.
            assert!(
                bound < 50.0 * worst,
                "bound {bound} is loose (change {worst})"
            );
        }
    }
}

//! Exact trajectory–surface tests: does the circular arc or segment that a point traces under a
//! rotation or translation meet a triangle mesh? Also certified sphere tracing for any motion.

use std::f64::consts::TAU;

use glam::{DVec2, DVec3};

use crate::geom::mesh::Aabb;
use crate::geom::motion::Motion;
use crate::geom::pmc::MeshSolid;

/// The arc traced by a point under a rotation: centre, in-plane frame, radius and sweep.
#[derive(Clone, Copy, Debug)]
pub struct Arc {
    /// Centre (on the axis, in the plane of the arc).
    pub c: DVec3,
    /// Unit vector from the centre to the start point.
    pub e1: DVec3,
    /// Unit vector so that the arc is c + ρ (cos φ e1 + sin φ e2), φ ∈ [0, sweep].
    pub e2: DVec3,
    /// Unit axis (normal of the arc's plane).
    pub a: DVec3,
    /// Radius.
    pub rho: f64,
    /// Swept angle, ≥ 0 (capped at 2π).
    pub sweep: f64,
}

impl Arc {
    /// The arc of `start` rotated by `delta` radians about the line through `pivot` along unit `axis`.
    pub fn new(start: DVec3, axis: DVec3, pivot: DVec3, delta: f64) -> Option<Arc> {
        let d = start - pivot;
        let c = pivot + axis * d.dot(axis);
        let r = start - c;
        let rho = r.length();
        if rho == 0.0 || delta == 0.0 {
            return None; // the point does not move
        }
        let e1 = r / rho;
        let mut e2 = axis.cross(e1);
        if delta < 0.0 {
            e2 = -e2;
        }
        Some(Arc {
            c,
            e1,
            e2,
            a: axis,
            rho,
            sweep: delta.abs().min(TAU),
        })
    }

    /// Point at angle φ.
    pub fn at(&self, phi: f64) -> DVec3 {
        self.c + self.rho * (phi.cos() * self.e1 + phi.sin() * self.e2)
    }

    /// Bounding box of the part φ ∈ [p0, p1].
    fn bounds(&self, p0: f64, p1: f64) -> Aabb {
        let mut b = Aabb::EMPTY.grow(self.at(p0)).grow(self.at(p1));
        for k in 0..3 {
            let phi = self.e2[k].atan2(self.e1[k]);
            for cand in [
                phi,
                phi + std::f64::consts::PI,
                phi - std::f64::consts::PI,
                phi + TAU,
            ] {
                let cand = cand.rem_euclid(TAU);
                if cand >= p0 && cand <= p1 {
                    b = b.grow(self.at(cand));
                }
            }
        }
        let eps = 1e-9 * (self.rho + self.c.abs().max_element());
        Aabb {
            min: b.min - eps,
            max: b.max + eps,
        }
    }

    /// Whether the arc meets triangle `t` (touching counts).
    pub fn meets_triangle(&self, t: &[DVec3; 3]) -> bool {
        let scale = self.rho + (t[0] - self.c).abs().max_element();
        let tol = 1e-12 * scale;
        let h = t.map(|v| self.a.dot(v - self.c));
        if h.iter().all(|&x| x > tol) || h.iter().all(|&x| x < -tol) {
            return false;
        }
        let to2 = |v: DVec3| {
            let d = v - self.c;
            DVec2::new(self.e1.dot(d), self.e2.dot(d))
        };
        if h.iter().all(|&x| x.abs() <= tol) {
            // Coplanar: the arc meets the triangle iff it meets an edge or starts inside.
            let p = t.map(to2);
            let start = DVec2::new(self.rho, 0.0);
            if point_in_triangle_2d(start, p) {
                return true;
            }
            return (0..3).any(|i| self.meets_segment_2d(p[i], p[(i + 1) % 3], tol));
        }
        // The triangle's section by the arc's plane: a segment.
        let mut pts: Vec<DVec3> = Vec::with_capacity(3);
        for i in 0..3 {
            let j = (i + 1) % 3;
            if h[i].abs() <= tol {
                pts.push(t[i]);
            }
            if (h[i] > tol && h[j] < -tol) || (h[i] < -tol && h[j] > tol) {
                pts.push(t[i] + (t[j] - t[i]) * (h[i] / (h[i] - h[j])));
            }
        }
        match pts.len() {
            0 => false,
            1 => self.meets_segment_2d(to2(pts[0]), to2(pts[0]), tol),
            _ => {
                // Farthest pair (at most 3 points, possibly duplicates at a vertex).
                let (mut a, mut b, mut best) = (pts[0], pts[1], -1.0);
                for i in 0..pts.len() {
                    for j in i + 1..pts.len() {
                        let d = pts[i].distance_squared(pts[j]);
                        if d > best {
                            (a, b, best) = (pts[i], pts[j], d);
                        }
                    }
                }
                self.meets_segment_2d(to2(a), to2(b), tol)
            }
        }
    }

    /// In-plane: does the arc meet segment p–q (2D coordinates in the (e1, e2) frame)?
    fn meets_segment_2d(&self, p: DVec2, q: DVec2, tol: f64) -> bool {
        let d = q - p;
        let aa = d.length_squared();
        let cc = p.length_squared() - self.rho * self.rho;
        let angle_ok = |y: DVec2| {
            let phi = y.y.atan2(y.x).rem_euclid(TAU);
            let tphi = tol / self.rho + 1e-12;
            phi <= self.sweep + tphi || phi >= TAU - tphi
        };
        if aa <= tol * tol {
            return cc.abs() <= 2.0 * self.rho * tol + tol * tol && angle_ok(p);
        }
        let bb = p.dot(d);
        let disc = bb * bb - aa * cc;
        let slack = 2.0 * self.rho * tol * aa.sqrt();
        if disc < -slack {
            return false;
        }
        let sq = disc.max(0.0).sqrt();
        let utol = tol / aa.sqrt();
        [(-bb - sq) / aa, (-bb + sq) / aa]
            .into_iter()
            .filter(|u| *u >= -utol && *u <= 1.0 + utol)
            .any(|u| angle_ok(p + d * u.clamp(0.0, 1.0)))
    }
}

fn point_in_triangle_2d(p: DVec2, t: [DVec2; 3]) -> bool {
    let s = |a: DVec2, b: DVec2| (b - a).perp_dot(p - a);
    let (d0, d1, d2) = (s(t[0], t[1]), s(t[1], t[2]), s(t[2], t[0]));
    (d0 >= 0.0 && d1 >= 0.0 && d2 >= 0.0) || (d0 <= 0.0 && d1 <= 0.0 && d2 <= 0.0)
}

/// Whether the arc meets the surface of `solid` (BVH-culled per piece of at most 15°).
pub fn arc_meets_surface(solid: &MeshSolid, arc: &Arc) -> bool {
    let pieces = (arc.sweep / 15f64.to_radians()).ceil().max(1.0) as usize;
    let bvh = solid.bvh();
    (0..pieces).any(|i| {
        let p0 = arc.sweep * i as f64 / pieces as f64;
        let p1 = arc.sweep * (i + 1) as f64 / pieces as f64;
        let b = arc.bounds(p0, p1);
        bvh.any_in_box(&b, |slot| {
            let t = &bvh.tris[slot];
            Aabb::of_points(t).overlaps(&b) && arc.meets_triangle(t)
        })
    })
}

/// Whether a motion has an exact trajectory test (rotations, translations and sequences of them).
pub fn has_exact_test(m: &Motion) -> bool {
    match m {
        Motion::Rotation { .. } | Motion::Translation { .. } => true,
        Motion::Sequence(parts) => parts.iter().all(has_exact_test),
        _ => false,
    }
}

/// Exact: whether the trajectory of `x` (which must already be inside) meets the surface.
/// Only for motions with [`has_exact_test`].
pub fn trajectory_meets_surface(solid: &MeshSolid, m: &Motion, x: DVec3) -> bool {
    match m {
        Motion::Rotation {
            axis,
            pivot,
            from,
            to,
        } => {
            let start = m.pose(0.0).transform_point3(x);
            match Arc::new(start, *axis, *pivot, to - from) {
                Some(arc) => arc_meets_surface(solid, &arc),
                None => false,
            }
        }
        Motion::Translation { path } => path
            .windows(2)
            .any(|w| solid.segment_meets_surface(x + w[0], x + w[1])),
        Motion::Sequence(parts) => parts
            .iter()
            .zip(crate::geom::motion::sequence_starts(parts, x))
            .any(|(p, y)| trajectory_meets_surface(solid, p, y)),
        _ => true,
    }
}

/// Certified sphere tracing: whether the ball of radius `r` about `x` stays strictly inside the
/// solid along the whole motion. Steps are bounded by (d − r) / speed, with d the distance to the
/// surface, so no point of the ball can cross the surface between steps.
pub fn ball_stays_inside(solid: &MeshSolid, m: &Motion, x: DVec3, r: f64) -> bool {
    let start = m.pose(0.0).transform_point3(x);
    crate::geom::solid::Solid::contains(solid, start) && ball_sweep_clear(solid, m, x, r)
}

/// Certified sphere tracing: whether the ball of radius `r` about `x`, moved rigidly with `x`,
/// never comes within 1e-9 of the solid's size of its surface along the whole motion (it then
/// stays on one side). Steps are bounded by (d − r) / speed, with d the distance from the moved
/// centre to the surface, so no point of the ball can reach the surface between steps.
pub fn ball_sweep_clear(solid: &MeshSolid, m: &Motion, x: DVec3, r: f64) -> bool {
    let v = m.speed_bound(x);
    let scale = solid.bounds().size().max_element();
    let floor = 1e-9 * scale;
    let mut s = 0.0;
    let mut steps = 0usize;
    loop {
        let y = m.pose(s).transform_point3(x);
        let d = solid.bvh().distance(y);
        if d - r <= floor {
            return false;
        }
        if s >= 1.0 || v == 0.0 {
            return true;
        }
        s = (s + (d - r) / v).min(1.0);
        steps += 1;
        if steps > 1_000_000 {
            return false;
        }
    }
}

/// The least distance to the surface along the trajectory, signed (positive inside), estimated by
/// sphere tracing with steps max(|d|, δ)/speed: exact at the sampled poses and within O(δ) between.
pub fn min_signed_distance(solid: &MeshSolid, m: &Motion, x: DVec3, delta: f64) -> f64 {
    let v = m.speed_bound(x);
    let mut s = 0.0;
    let mut min = f64::INFINITY;
    let mut inside = crate::geom::solid::Solid::contains(solid, m.pose(0.0).transform_point3(x));
    loop {
        let y = m.pose(s).transform_point3(x);
        let d = solid.bvh().distance(y);
        if d < 2.0 * delta {
            inside = crate::geom::solid::Solid::contains(solid, y);
        }
        min = min.min(if inside { d } else { -d });
        if s >= 1.0 || v == 0.0 {
            return min;
        }
        s = (s + d.max(delta) / v).min(1.0);
    }
}

//! The watertight ray–triangle test of Woop, Benthin and Wald (2013), "Watertight Ray/Triangle
//! Intersection", JCGT 2(1), and the segment queries against a mesh built on it.
//!
//! The ray is turned into a shear along its dominant axis, and every triangle is tested by the
//! signs of three edge functions of its sheared vertices. Shared edges are evaluated from the
//! same transformed vertices, so their edge functions are exact negatives of each other and a ray
//! through an edge is counted once; an edge function of exactly zero (a ray through an edge or a
//! vertex, or in a triangle's plane) is reported as [`Hit::Degenerate`], never guessed.

use glam::DVec3;

use super::MeshSolid;

/// A ray prepared for the watertight test: axis permutation and shear (Woop et al. 2013).
#[derive(Clone, Copy)]
pub(super) struct WatertightRay {
    o: DVec3,
    k: [usize; 3],
    s: [f64; 3],
}

/// Outcome of one ray–triangle test.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Hit {
    /// No crossing in the parameter range.
    Miss,
    /// A proper crossing.
    Cross,
    /// The ray meets an edge or vertex exactly, or lies in the triangle's plane: cast again.
    Degenerate,
    /// The origin lies on the triangle.
    OnSurface,
}

impl WatertightRay {
    /// Prepare the ray `o + t d`.
    pub(super) fn new(o: DVec3, d: DVec3) -> Self {
        let a = d.abs();
        let kz = if a.x > a.y {
            if a.x > a.z { 0 } else { 2 }
        } else if a.y > a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Self {
            o,
            k: [kx, ky, kz],
            s: [d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]],
        }
    }

    /// Test against a triangle; hits with parameter in `(0, t_max]` count.
    #[inline]
    pub(super) fn intersect(&self, tri: &[DVec3; 3], t_max: f64) -> Hit {
        self.intersect_t(tri, t_max).0
    }

    /// As [`WatertightRay::intersect`], also returning the ray parameter of a crossing.
    #[inline]
    pub(super) fn intersect_t(&self, tri: &[DVec3; 3], t_max: f64) -> (Hit, f64) {
        let (hit, t, _) = self.intersect_signed(tri, t_max);
        (hit, t)
    }

    /// As [`WatertightRay::intersect_t`], also telling whether the ray runs along the triangle's
    /// normal (true) or against it.
    #[inline]
    pub(super) fn intersect_signed(&self, tri: &[DVec3; 3], t_max: f64) -> (Hit, f64, bool) {
        let [kx, ky, kz] = self.k;
        let [sx, sy, sz] = self.s;
        let a = tri[0] - self.o;
        let b = tri[1] - self.o;
        let c = tri[2] - self.o;
        let ax = a[kx] - sx * a[kz];
        let ay = a[ky] - sy * a[kz];
        let bx = b[kx] - sx * b[kz];
        let by = b[ky] - sy * b[kz];
        let cx = c[kx] - sx * c[kz];
        let cy = c[ky] - sy * c[kz];
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return (Hit::Miss, 0.0, false);
        }
        let det = u + v + w;
        let az = sz * a[kz];
        let bz = sz * b[kz];
        let cz = sz * c[kz];
        let t = u * az + v * bz + w * cz;
        let (t, det_abs) = if det < 0.0 { (-t, -det) } else { (t, det) };
        if t < 0.0 || t > t_max * det_abs {
            return (Hit::Miss, 0.0, false);
        }
        if u == 0.0 || v == 0.0 || w == 0.0 || det == 0.0 {
            // On an edge or vertex of the projection: ambiguous for parity.
            if t == 0.0 {
                return (Hit::OnSurface, 0.0, false);
            }
            return (Hit::Degenerate, 0.0, false);
        }
        if t == 0.0 {
            return (Hit::OnSurface, 0.0, false);
        }
        (Hit::Cross, t / det_abs, det < 0.0)
    }
}

impl MeshSolid {
    /// Whether the closed segment `a`–`b` meets the surface (touching counts, conservatively).
    pub fn segment_meets_surface(&self, a: DVec3, b: DVec3) -> bool {
        let d = b - a;
        if d == DVec3::ZERO {
            return false;
        }
        let ray = WatertightRay::new(a, d);
        let mut hit = false;
        self.bvh.ray_leaves(a, d, 1.0, |slot| {
            hit = ray.intersect(&self.bvh.tris[slot], 1.0) != Hit::Miss;
            !hit
        });
        hit
    }

    /// The jump of the winding number from `a` to `b` across the surface: +1 for each crossing
    /// against a triangle's normal, −1 along it. `None` when the segment meets an edge, a vertex or
    /// a triangle's plane exactly, or starts or ends on the surface.
    pub(super) fn signed_crossings(&self, a: DVec3, b: DVec3) -> Option<i32> {
        let d = b - a;
        if d == DVec3::ZERO {
            return Some(0);
        }
        let ray = WatertightRay::new(a, d);
        let mut net = 0i32;
        let mut ok = true;
        // Look a little past `b`, so that a crossing at `b` itself is seen whichever way it rounds.
        let reach = 1.0 + 1e-9;
        self.bvh.ray_leaves(a, d, reach, |slot| {
            match ray.intersect_signed(&self.bvh.tris[slot], reach) {
                (Hit::Miss, _, _) => {}
                (Hit::Cross, t, along) if t < 1.0 - 1e-9 => net += if along { -1 } else { 1 },
                _ => ok = false,
            }
            ok
        });
        ok.then_some(net)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::mesh::TriMesh;
    use crate::geom::pmc::PmcMethod;

    #[test]
    fn crossings_are_signed_by_the_normal() {
        // The triangle's normal is +z; the winding number drops by one crossing it along +z.
        let m = TriMesh {
            vertices: vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
            ],
            triangles: vec![[0, 1, 2]],
        };
        let s = MeshSolid::new(&m, PmcMethod::Winding).unwrap();
        let (lo, hi) = (DVec3::new(0.2, 0.3, -1.0), DVec3::new(0.2, 0.3, 1.0));
        assert_eq!(s.signed_crossings(lo, hi), Some(-1));
        assert_eq!(s.signed_crossings(hi, lo), Some(1));
        assert_eq!(s.signed_crossings(lo, DVec3::new(0.2, 0.3, -0.5)), Some(0));
        // Ending on the surface, or through an edge, is left undecided.
        assert_eq!(s.signed_crossings(lo, DVec3::new(0.2, 0.3, 0.0)), None);
        assert_eq!(
            s.signed_crossings(DVec3::new(0.5, 0.0, -1.0), DVec3::new(0.5, 0.0, 1.0)),
            None
        );
        let (above, below) = (DVec3::new(0.2, 0.3, 1e-7), DVec3::new(0.2, 0.3, -1e-7));
        let jump = s.winding_number_exact(above) - s.winding_number_exact(below);
        assert!((jump - -1.0).abs() < 1e-6, "jump {jump}");
    }
}

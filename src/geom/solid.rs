//! Point membership: the `Solid` trait, implemented by meshes, primitives, CSG and rigid transforms.

use glam::{DAffine3, DVec3};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geom::grid::{GridSpec, Occupancy};

/// Anything that can say whether a point is inside it.
pub trait Solid: Sync + Send {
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

    /// Occupancy of every cell centre of `spec` (default: [`Solid::classify`] one z-slab at a time).
    fn voxelize(&self, spec: GridSpec) -> Occupancy {
        crate::geom::grid::voxelize_by_slabs(self, spec)
    }
}

impl<S: Solid + ?Sized> Solid for Box<S> {
    fn contains(&self, p: DVec3) -> bool {
        (**self).contains(p)
    }
    fn classify(&self, points: &[DVec3]) -> Vec<bool> {
        (**self).classify(points)
    }
    fn voxelize(&self, spec: GridSpec) -> Occupancy {
        (**self).voxelize(spec)
    }
}

impl<S: Solid + ?Sized> Solid for std::sync::Arc<S> {
    fn contains(&self, p: DVec3) -> bool {
        (**self).contains(p)
    }
    fn classify(&self, points: &[DVec3]) -> Vec<bool> {
        (**self).classify(points)
    }
    fn voxelize(&self, spec: GridSpec) -> Occupancy {
        (**self).voxelize(spec)
    }
}

fn finite(v: DVec3, what: &str) -> Result<DVec3> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::Invalid(format!("{what} {v} is not finite")))
    }
}

fn positive(x: f64, what: &str) -> Result<f64> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(Error::Invalid(format!(
            "{what} {x} must be positive and finite"
        )))
    }
}

/// An axis-aligned box (closed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cuboid {
    /// Minimum corner.
    pub min: DVec3,
    /// Maximum corner.
    pub max: DVec3,
}

impl Cuboid {
    /// A box from two corners; rejects non-finite or inverted corners.
    pub fn new(min: DVec3, max: DVec3) -> Result<Self> {
        finite(min, "box min")?;
        finite(max, "box max")?;
        if max.cmplt(min).any() {
            return Err(Error::Invalid(format!(
                "box max {max} is below min {min} on some axis; swap them"
            )));
        }
        Ok(Self { min, max })
    }

    /// A closed, outward-oriented triangle mesh of the box (12 triangles); a box flat on an axis
    /// is thickened by 1e-9 (relative) on that axis so the mesh stays closed and non-degenerate.
    pub fn mesh(&self) -> crate::geom::TriMesh {
        let (lo, mut hi) = (self.min, self.max);
        for a in 0..3 {
            if hi[a] == lo[a] {
                hi[a] = lo[a] + 1e-9 * (1.0 + lo[a].abs());
            }
        }
        let vertices: Vec<DVec3> = (0..8)
            .map(|i| {
                DVec3::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                )
            })
            .collect();
        let triangles = vec![
            [0, 2, 3],
            [0, 3, 1],
            [4, 5, 7],
            [4, 7, 6],
            [0, 1, 5],
            [0, 5, 4],
            [2, 6, 7],
            [2, 7, 3],
            [0, 4, 6],
            [0, 6, 2],
            [1, 3, 7],
            [1, 7, 5],
        ];
        crate::geom::TriMesh {
            vertices,
            triangles,
        }
    }
}

impl Solid for Cuboid {
    fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// A ball.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    /// Centre.
    pub center: DVec3,
    /// Radius.
    pub radius: f64,
}

impl Sphere {
    /// A ball; rejects non-finite centre or non-positive radius.
    pub fn new(center: DVec3, radius: f64) -> Result<Self> {
        Ok(Self {
            center: finite(center, "sphere centre")?,
            radius: positive(radius, "sphere radius")?,
        })
    }
}

impl Solid for Sphere {
    fn contains(&self, p: DVec3) -> bool {
        p.distance_squared(self.center) <= self.radius * self.radius
    }
}

/// A finite circular cylinder between two axis points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cylinder {
    /// Centre of one cap.
    pub a: DVec3,
    /// Centre of the other cap.
    pub b: DVec3,
    /// Radius.
    pub radius: f64,
}

impl Cylinder {
    /// A cylinder from cap centres and radius.
    pub fn new(a: DVec3, b: DVec3, radius: f64) -> Result<Self> {
        finite(a, "cylinder end")?;
        finite(b, "cylinder end")?;
        if a == b {
            return Err(Error::Invalid("cylinder ends coincide".into()));
        }
        Ok(Self {
            a,
            b,
            radius: positive(radius, "cylinder radius")?,
        })
    }
}

impl Solid for Cylinder {
    fn contains(&self, p: DVec3) -> bool {
        let ax = self.b - self.a;
        let t = (p - self.a).dot(ax) / ax.length_squared();
        if !(0.0..=1.0).contains(&t) {
            return false;
        }
        (p - (self.a + t * ax)).length_squared() <= self.radius * self.radius
    }
}

/// The closed half-space `{x : n · (x - p) <= 0}` (the normal points out).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HalfSpace {
    /// A point on the boundary plane.
    pub point: DVec3,
    /// Outward normal (need not be unit).
    pub normal: DVec3,
}

impl HalfSpace {
    /// A half-space from a boundary point and outward normal.
    pub fn new(point: DVec3, normal: DVec3) -> Result<Self> {
        finite(point, "half-space point")?;
        finite(normal, "half-space normal")?;
        if normal == DVec3::ZERO {
            return Err(Error::Invalid("half-space normal is zero".into()));
        }
        Ok(Self { point, normal })
    }
}

impl Solid for HalfSpace {
    fn contains(&self, p: DVec3) -> bool {
        self.normal.dot(p - self.point) <= 0.0
    }
}

/// A boolean combination of solids.
pub enum Csg {
    /// Inside any.
    Union(Vec<Box<dyn Solid>>),
    /// Inside all.
    Intersection(Vec<Box<dyn Solid>>),
    /// Inside the first and none of the rest.
    Difference(Box<dyn Solid>, Vec<Box<dyn Solid>>),
}

impl Solid for Csg {
    fn contains(&self, p: DVec3) -> bool {
        match self {
            Csg::Union(v) => v.iter().any(|s| s.contains(p)),
            Csg::Intersection(v) => v.iter().all(|s| s.contains(p)),
            Csg::Difference(a, v) => a.contains(p) && !v.iter().any(|s| s.contains(p)),
        }
    }
}

/// A solid moved by a rigid (or any invertible affine) transform: `contains(p)` tests `T⁻¹ p`.
pub struct Transformed<S> {
    inner: S,
    inverse: DAffine3,
    forward: DAffine3,
}

impl<S: Solid> Transformed<S> {
    /// `inner` placed by `transform`; rejects singular or non-finite transforms.
    pub fn new(inner: S, transform: DAffine3) -> Result<Self> {
        let det = transform.matrix3.determinant();
        if !det.is_finite() || det.abs() <= 1e-300 || !transform.translation.is_finite() {
            return Err(Error::Invalid("transform is singular or not finite".into()));
        }
        Ok(Self {
            inner,
            inverse: transform.inverse(),
            forward: transform,
        })
    }

    /// The transform applied to the inner solid.
    pub fn transform(&self) -> DAffine3 {
        self.forward
    }
}

impl<S: Solid> Solid for Transformed<S> {
    fn contains(&self, p: DVec3) -> bool {
        self.inner.contains(self.inverse.transform_point3(p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_and_csg() {
        let b = Cuboid::new(DVec3::ZERO, DVec3::ONE).unwrap();
        let s = Sphere::new(DVec3::ONE, 0.5).unwrap();
        let c = Cylinder::new(DVec3::ZERO, DVec3::Z * 2.0, 0.25).unwrap();
        let h = HalfSpace::new(DVec3::splat(0.5), DVec3::X).unwrap();
        assert!(b.contains(DVec3::splat(0.5)) && !b.contains(DVec3::splat(1.5)));
        assert!(s.contains(DVec3::splat(0.9)) && !s.contains(DVec3::ZERO));
        assert!(c.contains(DVec3::new(0.1, 0.1, 1.9)) && !c.contains(DVec3::new(0.3, 0.0, 1.0)));
        assert!(h.contains(DVec3::ZERO) && !h.contains(DVec3::ONE));
        let d = Csg::Difference(Box::new(b), vec![Box::new(s), Box::new(c)]);
        assert!(d.contains(DVec3::new(0.5, 0.5, 0.2)));
        assert!(!d.contains(DVec3::splat(0.95)));
        assert!(!d.contains(DVec3::new(0.05, 0.05, 0.5)));
        let u = Csg::Union(vec![Box::new(b), Box::new(s)]);
        assert!(u.contains(DVec3::splat(1.2)) && !u.contains(DVec3::splat(1.4)));
        let i = Csg::Intersection(vec![Box::new(b), Box::new(h)]);
        assert!(i.contains(DVec3::new(0.2, 0.5, 0.5)) && !i.contains(DVec3::new(0.7, 0.5, 0.5)));
        let t =
            Transformed::new(b, DAffine3::from_rotation_z(std::f64::consts::FRAC_PI_2)).unwrap();
        assert!(t.contains(DVec3::new(-0.5, 0.5, 0.5)) && !t.contains(DVec3::new(0.5, 0.5, 0.5)));
        assert!(Sphere::new(DVec3::ZERO, -1.0).is_err());
        assert!(Cuboid::new(DVec3::ONE, DVec3::ZERO).is_err());
        assert!(Transformed::new(b, DAffine3::from_scale(DVec3::ZERO)).is_err());
    }
}

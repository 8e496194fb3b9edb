//! Simple 2D polygons: validation, point containment, constrained triangulation (spade) and extrusion to solids and meshes.

use glam::{DVec2, DVec3};
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

use crate::error::{Error, Result};
use crate::geom::mesh::{Aabb, TriMesh};
use crate::geom::solid::Solid;

/// A simple polygon (no self-intersections), stored counter-clockwise.
#[derive(Clone, Debug, PartialEq)]
pub struct Polygon {
    points: Vec<DVec2>,
}

impl Polygon {
    /// A polygon from its corners in order (either orientation); rejects fewer than 3 distinct
    /// corners, non-finite values, zero area and self-intersections.
    pub fn new(points: Vec<DVec2>) -> Result<Self> {
        let mut pts = points;
        if pts.len() > 1 && pts.first() == pts.last() {
            pts.pop();
        }
        pts.dedup();
        if pts.len() < 3 {
            return Err(Error::Invalid(format!(
                "a polygon needs at least 3 distinct corners, got {}",
                pts.len()
            )));
        }
        // Corners and edges are counted from 1 in messages: edge k joins corner k to corner k + 1
        // (the last edge joins the last corner to the first).
        if let Some(i) = pts.iter().position(|p| !p.is_finite()) {
            return Err(Error::Invalid(format!(
                "polygon corner {} is not finite ({})",
                i + 1,
                pts[i]
            )));
        }
        let n = pts.len();
        // Crossings first, in the given order: a self-intersecting polygon is not simple, whatever
        // its signed area (a bow tie's is zero).
        for i in 0..n {
            for j in i + 1..n {
                // Skip adjacent edges (they share a corner).
                if j == i + 1 || (i == 0 && j == n - 1) {
                    continue;
                }
                if segments_intersect(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]) {
                    return Err(Error::Invalid(format!(
                        "polygon edges {} (corners {} to {}) and {} (corners {} to {}) cross: the polygon intersects itself; give the corners of a simple polygon in order",
                        i + 1,
                        i + 1,
                        (i + 1) % n + 1,
                        j + 1,
                        j + 1,
                        (j + 1) % n + 1
                    )));
                }
            }
        }
        let area = signed_area(&pts);
        if area == 0.0 {
            return Err(Error::Invalid(
                "the polygon has zero area: its corners lie on one line".into(),
            ));
        }
        if area < 0.0 {
            pts.reverse();
        }
        Ok(Self { points: pts })
    }

    /// Corners, counter-clockwise.
    pub fn points(&self) -> &[DVec2] {
        &self.points
    }

    /// Enclosed area.
    pub fn area(&self) -> f64 {
        signed_area(&self.points)
    }

    /// Whether `p` is inside (crossing number; boundary points may go either way).
    pub fn contains(&self, p: DVec2) -> bool {
        let mut inside = false;
        let n = self.points.len();
        let mut j = n - 1;
        for i in 0..n {
            let (a, b) = (self.points[i], self.points[j]);
            if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
                inside = !inside;
            }
            j = i;
        }
        inside
    }

    /// Constrained Delaunay triangulation of the interior: triangles as corner indices, CCW.
    pub fn triangulate(&self) -> Result<Vec<[u32; 3]>> {
        let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
            ConstrainedDelaunayTriangulation::new();
        let mut handles = Vec::with_capacity(self.points.len());
        for p in &self.points {
            let h = cdt
                .insert(Point2::new(p.x, p.y))
                .map_err(|e| Error::Invalid(format!("cannot triangulate polygon: {e:?}")))?;
            handles.push(h);
        }
        let n = handles.len();
        for i in 0..n {
            let (a, b) = (handles[i], handles[(i + 1) % n]);
            if !cdt.can_add_constraint(a, b) {
                return Err(Error::Invalid(format!(
                    "polygon edge {} crosses another edge; the polygon must be simple",
                    i + 1
                )));
            }
            cdt.add_constraint(a, b);
        }
        // Map spade vertices back to our corners.
        let mut index = vec![u32::MAX; cdt.num_vertices()];
        for (i, h) in handles.iter().enumerate() {
            index[h.index()] = i as u32;
        }
        let mut tris = Vec::new();
        for f in cdt.inner_faces() {
            let v = f.vertices();
            let c = v.map(|h| h.position());
            let centroid = DVec2::new(
                (c[0].x + c[1].x + c[2].x) / 3.0,
                (c[0].y + c[1].y + c[2].y) / 3.0,
            );
            if self.contains(centroid) {
                let t = v.map(|h| index[h.fix().index()]);
                if t.contains(&u32::MAX) {
                    return Err(Error::Invalid(
                        "triangulation produced a vertex not on the polygon".into(),
                    ));
                }
                tris.push(t);
            }
        }
        Ok(tris)
    }
}

fn signed_area(p: &[DVec2]) -> f64 {
    let n = p.len();
    (0..n).map(|i| p[i].perp_dot(p[(i + 1) % n])).sum::<f64>() * 0.5
}

fn orient(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    robust::orient2d(
        robust::Coord { x: a.x, y: a.y },
        robust::Coord { x: b.x, y: b.y },
        robust::Coord { x: c.x, y: c.y },
    )
}

fn segments_intersect(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    if o1 * o2 < 0.0 && o3 * o4 < 0.0 {
        return true;
    }
    let on = |p: DVec2, q: DVec2, r: DVec2| {
        r.x >= p.x.min(q.x) && r.x <= p.x.max(q.x) && r.y >= p.y.min(q.y) && r.y <= p.y.max(q.y)
    };
    (o1 == 0.0 && on(a, b, c))
        || (o2 == 0.0 && on(a, b, d))
        || (o3 == 0.0 && on(c, d, a))
        || (o4 == 0.0 && on(c, d, b))
}

/// A polygon in the plane of two axes, extruded along the third between two heights.
#[derive(Clone, Debug)]
pub struct Extrusion {
    /// The cross-section.
    pub polygon: Polygon,
    /// Extrusion axis: 0 = x, 1 = y, 2 = z. The polygon's (u, v) are the next two axes cyclically.
    pub axis: usize,
    /// Lower height along the axis.
    pub from: f64,
    /// Upper height along the axis.
    pub to: f64,
}

impl Extrusion {
    /// Extrude `polygon` along `axis` (0, 1, 2) over `[from, to]`.
    pub fn new(polygon: Polygon, axis: usize, from: f64, to: f64) -> Result<Self> {
        if axis > 2 {
            return Err(Error::Invalid(format!(
                "extrusion axis {axis} must be 0, 1 or 2"
            )));
        }
        if !(from.is_finite() && to.is_finite() && from < to) {
            return Err(Error::Invalid(format!(
                "extrusion heights {from}..{to} must be finite with from < to"
            )));
        }
        Ok(Self {
            polygon,
            axis,
            from,
            to,
        })
    }

    fn lift(&self, p: DVec2, h: f64) -> DVec3 {
        let mut v = [0.0; 3];
        v[self.axis] = h;
        v[(self.axis + 1) % 3] = p.x;
        v[(self.axis + 2) % 3] = p.y;
        DVec3::from_array(v)
    }

    /// Enclosed volume.
    pub fn volume(&self) -> f64 {
        self.polygon.area() * (self.to - self.from)
    }

    /// Bounding box.
    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for &p in self.polygon.points() {
            b = b.grow(self.lift(p, self.from)).grow(self.lift(p, self.to));
        }
        b
    }

    /// A closed, outward-oriented triangle mesh of the prism (caps by constrained triangulation).
    pub fn to_mesh(&self) -> Result<TriMesh> {
        let pts = self.polygon.points();
        let n = pts.len() as u32;
        let mut vertices: Vec<DVec3> = pts.iter().map(|&p| self.lift(p, self.from)).collect();
        vertices.extend(pts.iter().map(|&p| self.lift(p, self.to)));
        let cap = self.polygon.triangulate()?;
        let mut triangles = Vec::with_capacity(2 * cap.len() + 2 * n as usize);
        // (u, v, axis) is right-handed, so a CCW polygon faces +axis.
        for t in &cap {
            triangles.push([t[0] + n, t[1] + n, t[2] + n]);
            triangles.push([t[0], t[2], t[1]]);
        }
        for i in 0..n {
            let j = (i + 1) % n;
            triangles.push([i, j, j + n]);
            triangles.push([i, j + n, i + n]);
        }
        TriMesh::new(vertices, triangles)
    }
}

impl Solid for Extrusion {
    fn contains(&self, p: DVec3) -> bool {
        let h = p[self.axis];
        h >= self.from
            && h <= self.to
            && self
                .polygon
                .contains(DVec2::new(p[(self.axis + 1) % 3], p[(self.axis + 2) % 3]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::validate::MeshReport;

    fn latch() -> Polygon {
        let p = [
            (0., 0.),
            (60., 0.),
            (60., 20.),
            (50., 20.),
            (50., 10.),
            (12., 10.),
            (12., 40.),
            (0., 40.),
        ];
        Polygon::new(p.iter().map(|&(x, y)| DVec2::new(x, y)).collect()).unwrap()
    }

    #[test]
    fn triangulation_covers_the_area_and_extrusion_is_a_closed_solid() {
        let poly = latch();
        let area = 60.0 * 10.0 + 12.0 * 30.0 + 10.0 * 10.0;
        assert!((poly.area() - area).abs() < 1e-9);
        let tris = poly.triangulate().unwrap();
        assert_eq!(tris.len(), poly.points().len() - 2);
        let p = poly.points();
        let tri_area: f64 = tris
            .iter()
            .map(|t| {
                0.5 * (p[t[1] as usize] - p[t[0] as usize])
                    .perp_dot(p[t[2] as usize] - p[t[0] as usize])
            })
            .sum();
        assert!((tri_area - area).abs() < 1e-9, "{tri_area} vs {area}");
        let ext = Extrusion::new(poly, 2, 0.0, 5.0).unwrap();
        let m = ext.to_mesh().unwrap();
        let r = MeshReport::of(&m);
        assert!(r.is_watertight(), "{}", r.summary());
        assert!((r.signed_volume - 5.0 * area).abs() < 1e-9);
        assert!(ext.contains(DVec3::new(5.0, 30.0, 2.0)));
        assert!(!ext.contains(DVec3::new(30.0, 30.0, 2.0)));
        assert!(!ext.contains(DVec3::new(5.0, 30.0, 5.5)));
    }

    #[test]
    fn bad_polygons_are_rejected() {
        let bowtie = vec![
            DVec2::new(0., 0.),
            DVec2::new(1., 1.),
            DVec2::new(1., 0.),
            DVec2::new(0., 1.),
        ];
        assert!(Polygon::new(bowtie).is_err());
        assert!(Polygon::new(vec![DVec2::ZERO, DVec2::X]).is_err());
        assert!(Polygon::new(vec![DVec2::ZERO, DVec2::X, DVec2::new(2.0, 0.0)]).is_err());
        assert!(Polygon::new(vec![DVec2::ZERO, DVec2::X, DVec2::new(f64::NAN, 1.0)]).is_err());
    }
}

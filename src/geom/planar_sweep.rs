//! Planar motions and the swept-slab test: does a box moved by a rotation about a grid axis (or a
//! translation across it) ever meet a triangle mesh?
//!
//! A motion is *planar about grid axis k* when every part of it is a rotation about ±e_k or a
//! translation with no e_k component: every point keeps its k coordinate w and moves in the
//! (u, v) plane across it. A box Q = S × [w0, w1] (S a rectangle with half-diagonal r) then stays
//! inside the union, over the path of its centre, of the discs of radius r about the centre,
//! times the slab [w0, w1]: a rigid in-plane motion maps the disc about the centre onto the disc
//! about the moved centre and never changes w.
//!
//! That region meets a triangle T only if T crosses the open slab (w0, w1) and the projection onto
//! (u, v) of T clipped to the slab — a convex polygon — comes within r of the centre's path. The
//! path is a union of circular arcs (cut into pieces of at most 90°, so each lies in a convex
//! wedge about its centre) and segments, and the polygon–path distance is exact in closed form:
//! for a point p in the wedge of an arc the nearest arc point lies on the ray through p, at
//! distance ||p − o| − ρ|; outside it the nearest is an end point; along a segment |p(t) − o| is
//! convex in t, so its range over the part in the wedge is known from the foot of the
//! perpendicular and the two ends. Slab faces that only touch a triangle (within a tolerance of
//! 1e-9 of the mesh's size, the project's convention for contact) do not count as meeting, so a
//! box lying on a flat face of the mesh along the axis is clear.
//!
//! The test is conservative (it may report a meeting for a box that does not quite reach T: the
//! disc contains the rectangle), never the other way.

use std::f64::consts::{FRAC_PI_2, TAU};

use glam::{DVec2, DVec3};

use crate::geom::TriMesh;
use crate::geom::bvh::TriangleBvh;
use crate::geom::planar_motion::{Frame, PlanarMotion};

/// One piece of a point's path in the (u, v) plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Piece {
    /// The point does not move.
    Point(DVec2),
    /// A straight move from the first point to the second.
    Segment(DVec2, DVec2),
    /// A circular arc about `o` of radius `rho` from angle `lo` to `hi` (0 < hi − lo ≤ π/2).
    Arc {
        /// Centre.
        o: DVec2,
        /// Radius (> 0).
        rho: f64,
        /// Unit direction at the smaller angle.
        dlo: DVec2,
        /// Unit direction at the larger angle.
        dhi: DVec2,
    },
}

impl Piece {
    /// A point of the piece (its start).
    pub fn start(&self) -> DVec2 {
        match *self {
            Piece::Point(p) | Piece::Segment(p, _) => p,
            Piece::Arc { o, rho, dlo, .. } => o + rho * dlo,
        }
    }

    /// The pieces of the arc of `p` rotated by `delta` radians (counter-clockwise for delta > 0)
    /// about `o`, each of at most 90° (a full turn where |delta| ≥ 2π).
    pub fn arc(o: DVec2, p: DVec2, delta: f64) -> Vec<Piece> {
        let q = p - o;
        let rho = q.length();
        if rho == 0.0 || delta == 0.0 {
            return vec![Piece::Point(p)];
        }
        let sweep = delta.clamp(-TAU, TAU);
        let n = (sweep.abs() / FRAC_PI_2).ceil().max(1.0) as usize;
        let phi0 = q.y.atan2(q.x);
        (0..n)
            .map(|i| {
                let a = phi0 + sweep * i as f64 / n as f64;
                let b = phi0 + sweep * (i + 1) as f64 / n as f64;
                let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
                Piece::Arc {
                    o,
                    rho,
                    dlo: DVec2::new(lo.cos(), lo.sin()),
                    dhi: DVec2::new(hi.cos(), hi.sin()),
                }
            })
            .collect()
    }

    /// A box containing the piece.
    fn bounds(&self) -> (DVec2, DVec2) {
        match *self {
            Piece::Point(p) => (p, p),
            Piece::Segment(a, b) => (a.min(b), a.max(b)),
            Piece::Arc { o, rho, dlo, dhi } => {
                // The arc lies in the triangle of its ends and the meeting point of the tangents.
                let (a, b) = (o + rho * dlo, o + rho * dhi);
                let m = (dlo + dhi).normalize();
                let apex = o + m * (rho / m.dot(dlo));
                (a.min(b).min(apex), a.max(b).max(apex))
            }
        }
    }

    /// Distance from point `p` to the piece.
    pub fn distance_to_point(&self, p: DVec2) -> f64 {
        match *self {
            Piece::Point(q) => p.distance(q),
            Piece::Segment(a, b) => point_segment(p, a, b),
            Piece::Arc { o, rho, dlo, dhi } => {
                let q = p - o;
                if dlo.perp_dot(q) >= 0.0 && dhi.perp_dot(q) <= 0.0 {
                    (q.length() - rho).abs()
                } else {
                    p.distance(o + rho * dlo).min(p.distance(o + rho * dhi))
                }
            }
        }
    }

    /// Distance from segment `s0`–`s1` to the piece (0 where they meet).
    pub fn distance_to_segment(&self, s0: DVec2, s1: DVec2) -> f64 {
        let d = s1 - s0;
        if d.length_squared() == 0.0 {
            return self.distance_to_point(s0);
        }
        match *self {
            Piece::Point(q) => point_segment(q, s0, s1),
            Piece::Segment(a, b) => segment_segment(a, b, s0, s1),
            Piece::Arc { o, rho, dlo, dhi } => {
                let ends =
                    point_segment(o + rho * dlo, s0, s1).min(point_segment(o + rho * dhi, s0, s1));
                // The part of the segment inside the wedge: cross(dlo, p − o) ≥ 0, cross(dhi, p − o) ≤ 0.
                let (mut t0, mut t1) = (0.0f64, 1.0f64);
                for (dir, sign) in [(dlo, 1.0), (dhi, -1.0)] {
                    let f0 = sign * dir.perp_dot(s0 - o);
                    let f1 = sign * dir.perp_dot(s1 - o);
                    if f0 < 0.0 && f1 < 0.0 {
                        return ends;
                    }
                    if f0 < 0.0 {
                        t0 = t0.max(f0 / (f0 - f1));
                    } else if f1 < 0.0 {
                        t1 = t1.min(f0 / (f0 - f1));
                    }
                }
                if t0 > t1 {
                    return ends;
                }
                let at = |t: f64| (s0 + d * t - o).length();
                let foot = (-(s0 - o).dot(d) / d.length_squared()).clamp(t0, t1);
                let (m_lo, m_hi) = (at(foot), at(t0).max(at(t1)));
                let inner = if m_lo <= rho && rho <= m_hi {
                    0.0
                } else {
                    (m_lo - rho).abs().min((m_hi - rho).abs())
                };
                ends.min(inner)
            }
        }
    }

    /// Distance from the convex polygon `poly` (1 to n vertices, either orientation) to the piece.
    pub fn distance_to_polygon(&self, poly: &[DVec2]) -> f64 {
        match poly.len() {
            0 => f64::INFINITY,
            1 => self.distance_to_point(poly[0]),
            2 => self.distance_to_segment(poly[0], poly[1]),
            n => {
                if inside_convex(poly, self.start()) {
                    return 0.0;
                }
                (0..n)
                    .map(|i| self.distance_to_segment(poly[i], poly[(i + 1) % n]))
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }
}

fn point_segment(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let d = b - a;
    let l = d.length_squared();
    if l == 0.0 {
        return p.distance(a);
    }
    let t = ((p - a).dot(d) / l).clamp(0.0, 1.0);
    p.distance(a + d * t)
}

fn segment_segment(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> f64 {
    let o = |p: DVec2, q: DVec2, r: DVec2| (q - p).perp_dot(r - p);
    let (d1, d2, d3, d4) = (o(c, d, a), o(c, d, b), o(a, b, c), o(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return 0.0;
    }
    point_segment(a, c, d)
        .min(point_segment(b, c, d))
        .min(point_segment(c, a, b))
        .min(point_segment(d, a, b))
}

/// Whether `p` lies in the closed convex polygon (of positive area, either orientation).
fn inside_convex(poly: &[DVec2], p: DVec2) -> bool {
    let n = poly.len();
    let area: f64 = (0..n)
        .map(|i| poly[i].perp_dot(poly[(i + 1) % n]))
        .sum::<f64>();
    if area == 0.0 {
        return false; // degenerate: its edges decide
    }
    (0..n).all(|i| {
        let e = (poly[(i + 1) % n] - poly[i]).perp_dot(p - poly[i]);
        if area > 0.0 { e >= 0.0 } else { e <= 0.0 }
    })
}

/// A triangle seen along a frame's w axis: its range along it, its corners in the (u, v) plane,
/// and whether it is parallel to the axis (its projection is a segment whatever slab clips it).
#[derive(Clone, Copy, Debug)]
struct AxisTriangle {
    lo: f64,
    hi: f64,
    parallel: bool,
    /// The corners in the plane; for a face parallel to the axis, its projection's two ends
    /// (the projection of any slab's part of it lies on that segment).
    uv: [DVec2; 3],
}

/// What the swept-slab test found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sweep {
    /// The swept box never meets the surface.
    Clear,
    /// It comes within reach of a triangle; `slanted`: the triangle is not parallel to the
    /// axis, so a thinner slab could clear it.
    Meets {
        /// Whether the triangle met is not parallel to the axis.
        slanted: bool,
    },
}

/// The mesh in one frame: its triangles in frame coordinates (w is z), their BVH, and how each
/// lies along w.
#[derive(Clone, Debug)]
struct FrameMesh {
    bvh: TriangleBvh,
    tris: Vec<AxisTriangle>,
}

impl FrameMesh {
    fn new(frame: &Frame, bvh: &TriangleBvh) -> Self {
        let mut vertices = Vec::with_capacity(3 * bvh.tris.len());
        for t in &bvh.tris {
            vertices.extend(t.iter().map(|&p| frame.apply(p)));
        }
        let triangles = (0..bvh.tris.len() as u32)
            .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
            .collect();
        let bvh = match TriMesh::new(vertices, triangles) {
            Ok(m) => TriangleBvh::new(&m),
            // The mesh's own corners were finite; a rotation keeps them so.
            Err(_) => unreachable!("a rotated finite mesh is finite"),
        };
        let tris = bvh
            .tris
            .iter()
            .map(|t| {
                let n = (t[1] - t[0]).cross(t[2] - t[0]);
                let l = n.length();
                let parallel = l == 0.0 || n.z.abs() <= 1e-12 * l;
                let mut uv = t.map(|p| p.truncate());
                if parallel {
                    let (mut a, mut b, mut best) = (0, 1, -1.0);
                    for i in 0..3 {
                        for j in i + 1..3 {
                            let d = uv[i].distance_squared(uv[j]);
                            if d > best {
                                (a, b, best) = (i, j, d);
                            }
                        }
                    }
                    uv = [uv[a], uv[b], uv[b]];
                }
                AxisTriangle {
                    lo: t[0].z.min(t[1].z).min(t[2].z),
                    hi: t[0].z.max(t[1].z).max(t[2].z),
                    parallel,
                    uv,
                }
            })
            .collect();
        Self { bvh, tris }
    }
}

/// The triangles in reach of a box, per group of the motion's parts (slots of that group's
/// frame mesh): the candidates of the boxes inside it.
#[derive(Clone, Debug, Default)]
pub struct Near {
    slots: Vec<u32>,
    ends: Vec<usize>,
}

impl Near {
    /// Empty lists.
    pub fn clear(&mut self) {
        self.slots.clear();
        self.ends.clear();
    }

    /// Whether no group has a triangle in reach.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Every slot of every group: the whole mesh in each (for tests).
    pub fn all(sweep: &SlabSweep) -> Near {
        let mut n = Near::default();
        for (f, _) in sweep.motion.groups() {
            n.slots.extend(0..sweep.frames[*f].bvh.tris.len() as u32);
            n.ends.push(n.slots.len());
        }
        n
    }

    fn group(&self, g: usize) -> &[u32] {
        let start = if g == 0 { 0 } else { self.ends[g - 1] };
        &self.slots[start..self.ends[g]]
    }
}

/// The swept-slab test of boxes under a planar motion against one mesh's triangles.
#[derive(Clone, Debug)]
pub struct SlabSweep {
    motion: PlanarMotion,
    frames: Vec<FrameMesh>,
    tol: f64,
}

thread_local! {
    static PATH: std::cell::RefCell<Vec<Piece>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl SlabSweep {
    /// The test for `motion` against the triangles of `bvh` (copied into each frame of the
    /// motion); `tol`: contact tolerance.
    pub fn new(motion: PlanarMotion, bvh: &TriangleBvh, tol: f64) -> Self {
        let frames = motion
            .frames()
            .iter()
            .map(|f| FrameMesh::new(f, bvh))
            .collect();
        Self {
            motion,
            frames,
            tol,
        }
    }

    /// The planar motion.
    pub fn motion(&self) -> &PlanarMotion {
        &self.motion
    }

    /// The reach of the box (c, h) over group `g`: its centre's path into `path`, and the slab
    /// and in-plane radius.
    fn group_reach<'p>(&self, g: usize, c: DVec3, h: DVec3, path: &'p mut Vec<Piece>) -> Reach<'p> {
        let (f, parts) = &self.motion.groups()[g];
        let frame = &self.motion.frames()[*f];
        path.clear();
        let (mut w0, mut w1, mut r) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
        for p in &self.motion.parts()[parts.clone()] {
            let (a, b) = p.path_into(frame, c, path);
            let (rp, hw) = p.extents(frame, h);
            w0 = w0.min(a - hw);
            w1 = w1.max(b + hw);
            r = r.max(rp + p.drift);
        }
        Reach::new(path, w0, w1, r, self.tol)
    }

    /// Whether the box of centre `c` and half-extents `h` (world axes; h along the axis may be 0
    /// for a planar section) sweeps clear of every triangle, farther than `tol` beyond contact.
    /// Conservative: `Meets` may also mean "too close to tell".
    pub fn box_test(&self, c: DVec3, h: DVec3) -> Sweep {
        self.each_group(c, h, |g, reach| self.traverse(g, reach, None))
    }

    /// [`SlabSweep::box_test`] over the whole mesh, pushing every triangle in reach to `near`
    /// (the candidates of [`SlabSweep::box_test_among`] for the boxes inside this one).
    pub fn box_test_collect(&self, c: DVec3, h: DVec3, near: &mut Near) -> Sweep {
        near.clear();
        let mut out = Sweep::Clear;
        for g in 0..self.motion.groups().len() {
            let v = PATH.with(|p| {
                let mut path = p.borrow_mut();
                let reach = self.group_reach(g, c, h, &mut path);
                self.traverse(g, &reach, Some(&mut near.slots))
            });
            near.ends.push(near.slots.len());
            out = merge(out, v);
        }
        out
    }

    /// Whether the box of centre `c` and half-extents `h` sweeps clear of the triangles of
    /// `candidates`, as [`SlabSweep::box_test`] restricted to them; with `near`, every candidate
    /// in reach is pushed to it (no early exit), so the boxes inside this one need test only
    /// those.
    ///
    /// A box inside another (a sub-box halved along every axis, or along the in-plane axes of a
    /// grid frame) sweeps inside the other's region: its centre's path stays within the
    /// in-plane distance between the centres of the other's path (the motion is rigid and turns
    /// about w), and that distance plus its in-plane radius is at most the other's (the corner
    /// of the sub-box farthest from its centre is half the box's farthest, and the centre offset
    /// is one of the sub-box's own corner offsets), and its w-range lies in the other's. So the
    /// triangles in reach of a sub-box are among those in reach of the box.
    pub fn box_test_among(
        &self,
        c: DVec3,
        h: DVec3,
        candidates: &Near,
        near: Option<&mut Near>,
    ) -> Sweep {
        let mut near = near;
        if let Some(n) = near.as_deref_mut() {
            n.clear();
        }
        let mut out = Sweep::Clear;
        for g in 0..self.motion.groups().len() {
            let v = PATH.with(|p| {
                let mut path = p.borrow_mut();
                let reach = self.group_reach(g, c, h, &mut path);
                self.among(
                    g,
                    &reach,
                    candidates.group(g),
                    near.as_deref_mut().map(|n| &mut n.slots),
                )
            });
            match near.as_deref_mut() {
                Some(n) => n.ends.push(n.slots.len()),
                None if v != Sweep::Clear => return v,
                None => {}
            }
            out = merge(out, v);
        }
        out
    }

    /// Whether the box of centre `c` and half-extents `h`, at the motion's pose `s` and not
    /// moving, is clear of every triangle: the box as the part covering `s` moves it, tested in
    /// that part's frame (with `candidates`, among that group's only: the box at any pose lies in
    /// the region it sweeps, so where `candidates` are the triangles in reach of a box
    /// containing it, the answer is that of the whole mesh).
    pub fn box_test_at_pose(&self, s: f64, c: DVec3, h: DVec3, candidates: Option<&Near>) -> Sweep {
        let i = self.motion.part_at(s);
        let part = &self.motion.parts()[i];
        let frame = &self.motion.frames()[part.frame];
        let g = self
            .motion
            .groups()
            .iter()
            .position(|(_, r)| r.contains(&i))
            .unwrap_or(0);
        let y = frame.apply(self.motion.motion().pose(s).transform_point3(c));
        let (r, hw) = part.extents(frame, h);
        let path = [Piece::Point(y.truncate())];
        let reach = Reach::new(&path, y.z - hw, y.z + hw, r, self.tol);
        match candidates {
            Some(cands) => self.among(g, &reach, cands.group(g), None),
            None => self.traverse(g, &reach, None),
        }
    }

    fn each_group(&self, c: DVec3, h: DVec3, test: impl Fn(usize, &Reach) -> Sweep) -> Sweep {
        for g in 0..self.motion.groups().len() {
            let v = PATH.with(|p| {
                let mut path = p.borrow_mut();
                let reach = self.group_reach(g, c, h, &mut path);
                test(g, &reach)
            });
            if v != Sweep::Clear {
                return v;
            }
        }
        Sweep::Clear
    }

    fn among(
        &self,
        g: usize,
        reach: &Reach,
        candidates: &[u32],
        near: Option<&mut Vec<u32>>,
    ) -> Sweep {
        let mesh = &self.frames[self.motion.groups()[g].0];
        let mut near = near;
        let mut slanted = None;
        for &slot in candidates {
            if let Some(s) = reach.meets(mesh, slot as usize) {
                match near.as_deref_mut() {
                    Some(out) => {
                        out.push(slot);
                        slanted = Some(slanted.unwrap_or(false) | s);
                    }
                    None => return Sweep::Meets { slanted: s },
                }
            }
        }
        match slanted {
            Some(slanted) => Sweep::Meets { slanted },
            None => Sweep::Clear,
        }
    }

    /// The BVH walk of the swept-slab test in group `g`'s frame: stops at the first triangle in
    /// reach, or with `near` collects them all.
    fn traverse(&self, g: usize, reach: &Reach, near: Option<&mut Vec<u32>>) -> Sweep {
        let mesh = &self.frames[self.motion.groups()[g].0];
        if mesh.bvh.nodes.is_empty() {
            return Sweep::Clear;
        }
        let mut near = near;
        let mut slanted = None;
        let mut stack = [0u32; 128];
        let mut top = 1usize;
        while top > 0 {
            top -= 1;
            let node = &mesh.bvh.nodes[stack[top] as usize];
            let b = &node.bounds;
            if !reach.crosses(b.min.z, b.max.z) {
                continue;
            }
            let (bmin, bmax) = (b.min.truncate(), b.max.truncate());
            if reach.apart(bmin, bmax) {
                continue;
            }
            if node.is_leaf() {
                let s = node.first as usize;
                for slot in s..s + node.count as usize {
                    if let Some(s) = reach.meets(mesh, slot) {
                        match near.as_deref_mut() {
                            Some(out) => {
                                out.push(slot as u32);
                                slanted = Some(slanted.unwrap_or(false) | s);
                            }
                            None => return Sweep::Meets { slanted: s },
                        }
                    }
                }
            } else {
                let rect = [
                    bmin,
                    DVec2::new(bmax.x, bmin.y),
                    bmax,
                    DVec2::new(bmin.x, bmax.y),
                ];
                if reach.near(&rect) {
                    if top + 2 > stack.len() {
                        // Deeper than any BVH obvhs builds; decide conservatively.
                        return Sweep::Meets { slanted: true };
                    }
                    stack[top] = node.first;
                    stack[top + 1] = node.first + 1;
                    top += 2;
                }
            }
        }
        match slanted {
            Some(slanted) => Sweep::Meets { slanted },
            None => Sweep::Clear,
        }
    }
}

/// Two groups' answers as one: a meeting wins; slanted where either is.
fn merge(a: Sweep, b: Sweep) -> Sweep {
    match (a, b) {
        (Sweep::Clear, x) | (x, Sweep::Clear) => x,
        (Sweep::Meets { slanted: x }, Sweep::Meets { slanted: y }) => {
            Sweep::Meets { slanted: x | y }
        }
    }
}

/// The region one box sweeps over a group of parts, as the swept-slab test sees it, in the
/// group's frame: the slab [w0, w1] along w, and the discs of radius `r` about the centre's path
/// in the (u, v) plane.
struct Reach<'p> {
    path: &'p [Piece],
    tol: f64,
    w0: f64,
    flat: bool,
    cw0: f64,
    cw1: f64,
    r: f64,
    pmin: DVec2,
    pmax: DVec2,
    all_arcs: bool,
}

impl<'p> Reach<'p> {
    fn new(path: &'p [Piece], w0: f64, w1: f64, r: f64, tol: f64) -> Self {
        let flat = w1 <= w0;
        let (cw0, cw1) = if flat { (w0 - tol, w0 + tol) } else { (w0, w1) };
        let r = r + tol;
        let (mut pmin, mut pmax) = (DVec2::INFINITY, DVec2::NEG_INFINITY);
        for p in path {
            let (a, b) = p.bounds();
            pmin = pmin.min(a);
            pmax = pmax.max(b);
        }
        Self {
            path,
            tol,
            w0,
            flat,
            cw0,
            cw1,
            r,
            pmin: pmin - r,
            pmax: pmax + r,
            // Arcs lie on circles: a box whose distances from a circle's centre all miss
            // [ρ − r, ρ + r] is out of reach of that arc.
            all_arcs: path.iter().all(|p| matches!(p, Piece::Arc { .. })),
        }
    }

    /// Whether a w-range crosses the open slab (or, for a section, touches its plane).
    fn crosses(&self, lo: f64, hi: f64) -> bool {
        if self.flat {
            lo <= self.w0 + self.tol && hi >= self.w0 - self.tol
        } else {
            hi > self.cw0 + self.tol && lo < self.cw1 - self.tol
        }
    }

    /// Whether the plane box [bmin, bmax] is surely out of reach.
    fn apart(&self, bmin: DVec2, bmax: DVec2) -> bool {
        let (pmin, pmax) = (self.pmin, self.pmax);
        if bmax.x < pmin.x || bmax.y < pmin.y || bmin.x > pmax.x || bmin.y > pmax.y {
            return true;
        }
        self.all_arcs
            && self.path.iter().all(|p| match *p {
                Piece::Arc { o, rho, .. } => {
                    let near = o.clamp(bmin, bmax).distance(o);
                    let far = (o - bmin).abs().max((bmax - o).abs()).length();
                    near > rho + self.r || far < rho - self.r
                }
                _ => false,
            })
    }

    /// Whether the convex polygon comes within reach of the path.
    fn near(&self, poly: &[DVec2]) -> bool {
        self.path
            .iter()
            .any(|q| q.distance_to_polygon(poly) <= self.r)
    }

    /// Whether triangle `slot` of `mesh` is in reach: `Some(slanted)` if so.
    fn meets(&self, mesh: &FrameMesh, slot: usize) -> Option<bool> {
        let at = &mesh.tris[slot];
        if !self.crosses(at.lo, at.hi) {
            return None;
        }
        // The clipped part projects inside the whole triangle's projection.
        let (tmin, tmax) = (
            at.uv[0].min(at.uv[1]).min(at.uv[2]),
            at.uv[0].max(at.uv[1]).max(at.uv[2]),
        );
        if self.apart(tmin, tmax) {
            return None;
        }
        let mut poly = [DVec2::ZERO; 5];
        let n = if at.parallel {
            poly[..2].copy_from_slice(&at.uv[..2]);
            2
        } else if at.lo >= self.cw0 && at.hi <= self.cw1 {
            poly[..3].copy_from_slice(&at.uv);
            3
        } else {
            let t = &mesh.bvh.tris[slot];
            clip_to_slab(t, 2, self.cw0, self.cw1, |i, p| poly[i] = p.truncate())
        };
        let poly = &poly[..n];
        let (qmin, qmax) = poly
            .iter()
            .fold((DVec2::INFINITY, DVec2::NEG_INFINITY), |(a, b), &p| {
                (a.min(p), b.max(p))
            });
        if self.apart(qmin, qmax) {
            return None;
        }
        self.near(poly).then_some(!at.parallel)
    }
}

/// The triangle clipped to the slab lo ≤ p[k] ≤ hi (Sutherland–Hodgman): calls `put(i, p)` for
/// each corner of the result and returns how many there are (0 to 5).
fn clip_to_slab(
    t: &[DVec3; 3],
    k: usize,
    lo: f64,
    hi: f64,
    mut put: impl FnMut(usize, DVec3),
) -> usize {
    let mut a = [DVec3::ZERO; 5];
    a[..3].copy_from_slice(t);
    let mut na = 3;
    for (bound, keep_above) in [(lo, true), (hi, false)] {
        let inside = |p: &DVec3| {
            if keep_above {
                p[k] >= bound
            } else {
                p[k] <= bound
            }
        };
        let mut b = [DVec3::ZERO; 5];
        let mut nb = 0;
        for i in 0..na {
            let (p, q) = (a[i], a[(i + 1) % na]);
            let (ip, iq) = (inside(&p), inside(&q));
            if ip && nb < 5 {
                b[nb] = p;
                nb += 1;
            }
            if ip != iq && nb < 5 {
                let s = (bound - p[k]) / (q[k] - p[k]);
                let mut x = p + (q - p) * s;
                x[k] = bound;
                b[nb] = x;
                nb += 1;
            }
        }
        a = b;
        na = nb;
        if na == 0 {
            break;
        }
    }
    for (i, p) in a[..na].iter().enumerate() {
        put(i, *p);
    }
    na
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::motion::Motion;

    /// Brute force: the least distance between dense samples of the piece and of the segment.
    fn sampled(piece: &Piece, s0: DVec2, s1: DVec2) -> f64 {
        let n = 2000;
        let pts: Vec<DVec2> = match *piece {
            Piece::Point(p) => vec![p],
            Piece::Segment(a, b) => (0..=n)
                .map(|i| a + (b - a) * (i as f64 / n as f64))
                .collect(),
            Piece::Arc { o, rho, dlo, dhi } => {
                let (lo, mut hi) = (dlo.y.atan2(dlo.x), dhi.y.atan2(dhi.x));
                if hi < lo {
                    hi += TAU;
                }
                (0..=n)
                    .map(|i| {
                        let a = lo + (hi - lo) * i as f64 / n as f64;
                        o + rho * DVec2::new(a.cos(), a.sin())
                    })
                    .collect()
            }
        };
        pts.iter()
            .map(|&p| point_segment(p, s0, s1))
            .fold(f64::INFINITY, f64::min)
    }

    fn rng(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn segment_to_arc_distance_matches_dense_sampling() {
        let mut seed = 7u64;
        for _ in 0..3000 {
            let mut r = || 4.0 * rng(&mut seed) - 2.0;
            let o = DVec2::new(r(), r());
            let p = DVec2::new(r(), r());
            let delta = 2.0 * r();
            let (s0, s1) = (DVec2::new(r(), r()), DVec2::new(r(), r()));
            for piece in Piece::arc(o, p, delta) {
                let exact = piece.distance_to_segment(s0, s1);
                let brute = sampled(&piece, s0, s1);
                // Sampling overestimates by at most half a sample spacing (arc length ≤ 2π·2/4).
                assert!(
                    exact <= brute + 1e-12 && brute - exact <= 3e-3,
                    "{piece:?} vs {s0}–{s1}: exact {exact}, sampled {brute}"
                );
            }
        }
    }

    #[test]
    fn segment_to_segment_distance_matches_dense_sampling() {
        let mut seed = 11u64;
        for _ in 0..2000 {
            let mut r = || 4.0 * rng(&mut seed) - 2.0;
            let piece = Piece::Segment(DVec2::new(r(), r()), DVec2::new(r(), r()));
            let (s0, s1) = (DVec2::new(r(), r()), DVec2::new(r(), r()));
            let exact = piece.distance_to_segment(s0, s1);
            let brute = sampled(&piece, s0, s1);
            assert!(exact <= brute + 1e-12 && brute - exact <= 3e-3);
        }
    }

    #[test]
    fn an_arc_inside_a_polygon_is_at_distance_zero_and_one_beside_it_is_not() {
        let sq = [
            DVec2::new(-5.0, -5.0),
            DVec2::new(5.0, -5.0),
            DVec2::new(5.0, 5.0),
            DVec2::new(-5.0, 5.0),
        ];
        let arc = Piece::arc(DVec2::ZERO, DVec2::new(1.0, 0.0), 1.0)[0];
        assert_eq!(arc.distance_to_polygon(&sq), 0.0);
        let far = sq.map(|p| p + DVec2::new(20.0, 0.0));
        assert!((arc.distance_to_polygon(&far) - 14.0).abs() < 1e-12);
    }

    #[test]
    fn clipping_a_triangle_to_a_slab_keeps_the_part_inside() {
        let t = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 2.0),
            DVec3::new(0.0, 1.0, 2.0),
        ];
        let mut out = Vec::new();
        let n = clip_to_slab(&t, 2, 0.5, 1.0, |_, p| out.push(p));
        assert_eq!(n, 4);
        assert!(out.iter().all(|p| p.z >= 0.5 - 1e-15 && p.z <= 1.0 + 1e-15));
        assert_eq!(clip_to_slab(&t, 2, 3.0, 4.0, |_, _| ()), 0);
    }

    /// A soup of 400 small triangles in the unit cube, slanted and parallel to z.
    fn soup(r: &mut dyn FnMut() -> f64) -> TriangleBvh {
        let mut v = Vec::new();
        let mut t = Vec::new();
        for i in 0..400u32 {
            let a = DVec3::new(r(), r(), r());
            let mut d = || DVec3::new(r() - 0.5, r() - 0.5, r() - 0.5) * 0.3;
            let (b, mut c) = (a + d(), a + d());
            if i % 3 == 0 {
                c = DVec3::new(b.x, b.y, a.z + 0.2); // a face parallel to z
            }
            v.extend([a, b, c]);
            t.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        TriangleBvh::new(&TriMesh::new(v, t).unwrap())
    }

    /// Motions of every kind the swept-slab test takes: about a grid axis, an oblique axis, a
    /// screw, a sequence about two axes with a translation out of every grid plane.
    fn planar_motions() -> Vec<Motion> {
        let oblique = DVec3::new(0.4, -0.7, 0.6);
        vec![
            Motion::rotation_deg(DVec3::Z, DVec3::new(0.5, 0.5, 0.0), 0.0, 30.0).unwrap(),
            Motion::rotation_deg(oblique, DVec3::new(0.5, 0.4, 0.6), 0.0, 25.0).unwrap(),
            Motion::screw_deg(oblique, DVec3::new(0.6, 0.5, 0.4), 5.0, -35.0, 0.05).unwrap(),
            Motion::Sequence(vec![
                Motion::rotation_deg(oblique, DVec3::new(0.5, 0.4, 0.6), 0.0, 15.0).unwrap(),
                Motion::translation(vec![DVec3::ZERO, DVec3::new(0.05, 0.03, 0.04)]).unwrap(),
                Motion::rotation_deg(DVec3::X, DVec3::new(0.5, 0.5, 0.5), 0.0, -12.0).unwrap(),
            ]),
        ]
    }

    #[test]
    fn sub_boxes_tested_among_the_triangles_in_reach_of_their_box_answer_as_the_whole_mesh() {
        let mut seed = 5u64;
        let mut r = || rng(&mut seed);
        let bvh = soup(&mut r);
        for m in planar_motions() {
            let sweep = SlabSweep::new(PlanarMotion::new(&m, 1e-9).unwrap(), &bvh, 1e-9);
            let all = Near::all(&sweep);
            let (mut clear, mut meets) = (0, 0);
            for _ in 0..200 {
                let c = DVec3::new(r(), r(), r());
                let h = DVec3::new(r(), r(), r()) * 0.04 + DVec3::splat(0.002);
                let plain = sweep.box_test(c, h) == Sweep::Clear;
                let mut near = Near::default();
                assert_eq!(
                    sweep.box_test_collect(c, h, &mut near) == Sweep::Clear,
                    plain
                );
                assert_eq!(near.is_empty(), plain);
                assert_eq!(
                    sweep.box_test_among(c, h, &all, None) == Sweep::Clear,
                    plain
                );
                for s in 0..8usize {
                    let q = 0.5 * h;
                    let off = |a: usize| if s & (1 << a) == 0 { -q[a] } else { q[a] };
                    let cc = c + DVec3::new(off(0), off(1), off(2));
                    let full = sweep.box_test(cc, q) == Sweep::Clear;
                    assert_eq!(
                        sweep.box_test_among(cc, q, &near, None) == Sweep::Clear,
                        full,
                        "{m}"
                    );
                    if full {
                        clear += 1
                    } else {
                        meets += 1
                    }
                    // The sub-box at rest anywhere along its path, and its centre's own path.
                    let at = r();
                    assert_eq!(
                        sweep.box_test_at_pose(at, cc, q, Some(&near)) == Sweep::Clear,
                        sweep.box_test_at_pose(at, cc, q, None) == Sweep::Clear,
                        "{m}"
                    );
                    assert_eq!(
                        sweep.box_test_among(cc, DVec3::ZERO, &near, None) == Sweep::Clear,
                        sweep.box_test(cc, DVec3::ZERO) == Sweep::Clear,
                        "{m}"
                    );
                }
            }
            // Both answers occur, so the comparison means something.
            assert!(
                clear > 60 && meets > 60,
                "{m}: clear {clear}, meets {meets}"
            );
        }
    }

    /// Whether segment a–b crosses triangle t (Möller–Trumbore, closed).
    fn segment_crosses(a: DVec3, b: DVec3, t: &[DVec3; 3]) -> bool {
        let (e1, e2, d) = (t[1] - t[0], t[2] - t[0], b - a);
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-300 {
            return false;
        }
        let s = a - t[0];
        let u = s.dot(p) / det;
        let q = s.cross(e1);
        let v = d.dot(q) / det;
        let w = e2.dot(q) / det;
        u >= 0.0 && v >= 0.0 && u + v <= 1.0 && (0.0..=1.0).contains(&w)
    }

    #[test]
    fn a_box_swept_clear_has_no_sampled_point_on_a_triangle_at_any_sampled_pose() {
        // Dense samples of each box cleared (corners, edge midpoints, random interior points),
        // each moved through 200 poses: no step of any sample's path crosses a triangle. The
        // same boxes tested at rest only (a wrong method for a moving box) do cross, so the
        // sampling can tell.
        let mut seed = 17u64;
        let mut r = || rng(&mut seed);
        let bvh = soup(&mut r);
        for m in planar_motions() {
            let sweep = SlabSweep::new(PlanarMotion::new(&m, 1e-9).unwrap(), &bvh, 1e-9);
            let (mut cleared, mut wrong) = (0, 0);
            for _ in 0..150 {
                let c = DVec3::new(r(), r(), r());
                let h = DVec3::new(r(), r(), r()) * 0.03 + DVec3::splat(0.002);
                let swept = sweep.box_test(c, h) == Sweep::Clear;
                let rest = sweep.box_test_at_pose(0.0, c, h, None) == Sweep::Clear;
                if !swept && !rest {
                    continue;
                }
                let mut pts = Vec::new();
                for k in 0..27 {
                    let t = |a: usize| ((k / 3usize.pow(a as u32)) % 3) as f64 - 1.0;
                    pts.push(c + DVec3::new(t(0) * h.x, t(1) * h.y, t(2) * h.z));
                }
                for _ in 0..20 {
                    pts.push(c + (DVec3::new(r(), r(), r()) * 2.0 - 1.0) * h);
                }
                let poses = m.sample(200);
                let crosses = pts.iter().any(|&p| {
                    poses.windows(2).any(|w| {
                        let (a, b) = (w[0].transform_point3(p), w[1].transform_point3(p));
                        bvh.tris.iter().any(|t| segment_crosses(a, b, t))
                    })
                });
                if swept {
                    cleared += 1;
                    assert!(
                        !crosses,
                        "{m}: a swept-clear box {c} ± {h} crosses a triangle"
                    );
                } else if crosses {
                    wrong += 1;
                }
            }
            assert!(cleared >= 5, "{m}: {cleared} boxes cleared");
            assert!(wrong > 0, "{m}: the at-rest test is never wrong here");
        }
    }
}

//! Fast evaluation of the swept margin of containment under a rotation: the least signed distance
//! to a closed surface along the arc a point traces ([`min_signed_distance`](crate::geom::trajectory::min_signed_distance)), without sphere
//! tracing where its value is decided by the two ends of the arc.
//!
//! **Arc bounds.** Along the arc `c + ρ (cos φ e1 + sin φ e2)`, φ ∈ [0, Φ], every linear function
//! `w·p − k` is `a + b cos φ + c sin φ`, whose range over [0, Φ] is exact in closed form. A
//! triangle lies in its plane and in the three half-spaces bounded by the planes through its
//! edges normal to it, so its distance from a point is at least `sqrt(pd² + max(0, ed)²)` with
//! `pd` the distance from the plane and `ed` the largest distance outside an edge half-space
//! (the distance to the half-plane through that edge). The least of these over φ bounds the
//! distance from the whole arc to the triangle from below ([`arc_lower_bound`], BVH-culled). A
//! triangle whose plane alone is farther from the arc than the bound sought (by the range
//! `a ± sqrt(b² + c²)` of the plane's value, with a margin far above rounding) cannot lower it
//! and is skipped before its exact range is worked out.
//!
//! **Where the ends decide.** The sphere trace samples the arc at both ends (s = 0 and s = 1)
//! and in between, so its value lies between the continuous minimum and the least end value. When
//! the start is inside and the arc's lower bound reaches that end value (to `tol`, 1e-12 of the
//! envelope's size), the trace's value is the end value to within `tol`, and no trace runs. This
//! is the case wherever the closest approach is at an end of the swing, including along faces
//! that the motion slides on. Elsewhere ([`SweptMargin::margin_until`]) the trace runs as before,
//! with the same poses,
//! stopped early once the value is known to be past the threshold the caller asks about.
//!
//! **Bounds over a ball** ([`SweptMargin::bounds`]): the margin −msd at every point within ρ of
//! `x` lies between `max(−sd₀, −sd₁)(x) − ρ` (the ends, each 1-Lipschitz) and `−M(x) + ρ`, with
//! M the continuous minimum bounded from below as above (1-Lipschitz: a rigid motion moves
//! points within ρ of `x` to points within ρ of the moved `x`).

use glam::{DAffine3, DVec2, DVec3};

use crate::geom::bvh::TriangleBvh;
use crate::geom::distance::closest_point_on_triangle;
use crate::geom::mesh::Aabb;
use crate::geom::motion::Motion;
use crate::geom::pmc::MeshSolid;
use crate::geom::solid::Solid;
use crate::geom::trajectory::Arc;

/// Per triangle slot of a BVH: unit normal, in-plane outward edge normals (each with its offset)
/// and bounds. Degenerate triangles are marked `flat` and bound nothing.
#[derive(Clone, Copy, Debug)]
struct Face {
    n: DVec3,
    nk: f64,
    en: [DVec3; 3],
    ek: [f64; 3],
    lo: DVec3,
    hi: DVec3,
    flat: bool,
}

/// What the fast margin of one solid and motion reuses from point to point: the planes of the
/// solid's triangles in BVH slot order, the surface's orientation, and the motion's end poses.
#[derive(Clone, Debug)]
pub struct SweepTables {
    faces: Vec<Face>,
    /// The faces' planes as (n.x, n.y, n.z, n·a) columns, zero for flat faces (for scans).
    plane: [Vec<f64>; 4],
    /// +1 when the normals point out of the solid, -1 when in, 0 when not known (then inside and
    /// outside always come from the solid's point test).
    orient: f64,
    /// The poses at s = 0 and s = 1.
    ends: [DAffine3; 2],
    /// Sine and cosine of a rotation's sweep.
    sweep_sin_cos: (f64, f64),
}

impl SweepTables {
    /// The tables of `solid` under `motion`; the solid's orientation is used only for a single
    /// closed, manifold, consistently oriented shell.
    pub fn new(solid: &MeshSolid, motion: &Motion) -> Self {
        let bvh = solid.bvh();
        let faces: Vec<Face> = bvh
            .tris
            .iter()
            .map(|t| {
                let b = Aabb::of_points(t);
                let n = (t[1] - t[0]).cross(t[2] - t[0]);
                let len = n.length();
                let mut f = Face {
                    n: DVec3::ZERO,
                    nk: 0.0,
                    en: [DVec3::ZERO; 3],
                    ek: [0.0; 3],
                    lo: b.min,
                    hi: b.max,
                    flat: true,
                };
                if !(len > 0.0 && len.is_finite()) {
                    return f;
                }
                f.n = n / len;
                f.nk = f.n.dot(t[0]);
                f.flat = false;
                for i in 0..3 {
                    let (a, b, c) = (t[i], t[(i + 1) % 3], t[(i + 2) % 3]);
                    let mut e = (b - a).cross(f.n);
                    if e.dot(c - a) > 0.0 {
                        e = -e;
                    }
                    let l = e.length();
                    if l > 0.0 {
                        f.en[i] = e / l;
                        f.ek[i] = f.en[i].dot(a);
                    }
                }
                f
            })
            .collect();
        let r = solid.report();
        let orient = if r.closed
            && r.manifold
            && r.consistently_oriented
            && r.components == 1
            && r.signed_volume != 0.0
        {
            r.signed_volume.signum()
        } else {
            0.0
        };
        let sweep = match motion {
            Motion::Rotation { from, to, .. } => (to - from).abs().min(std::f64::consts::TAU),
            _ => 0.0,
        };
        let plane = [0, 1, 2, 3].map(|c| {
            faces
                .iter()
                .map(|f: &Face| if c < 3 { f.n[c] } else { f.nk })
                .collect()
        });
        SweepTables {
            faces,
            plane,
            orient,
            ends: [motion.pose(0.0), motion.pose(1.0)],
            sweep_sin_cos: sweep.sin_cos(),
        }
    }

    /// The least squared distance from `p` to the surface and its slot, if below `max2` (else
    /// `(max2, usize::MAX)`): the minimum over triangles of the same closest-point computation as
    /// [`TriangleBvh::distance`], skipping triangles whose plane is already farther. Meshes of at
    /// most 32 triangles are scanned nearest plane first, larger ones through the BVH.
    pub fn nearest(&self, bvh: &TriangleBvh, p: DVec3, max2: f64) -> (f64, usize) {
        let n = self.faces.len();
        let mut best2 = max2;
        let mut best = usize::MAX;
        let visit = |k: usize, best2: &mut f64, best: &mut usize| {
            let [a, b, c] = bvh.tris[k];
            let d2 = closest_point_on_triangle(p, a, b, c).distance_squared(p);
            if d2 < *best2 {
                *best2 = d2;
                *best = k;
            }
        };
        if n == 0 || bvh.nodes.is_empty() {
            return (best2, best);
        }
        if n <= 32 {
            let mut pd2 = [0.0f64; 32];
            let [px, py, pz, pk] = &self.plane;
            for k in 0..n {
                let pd = px[k] * p.x + py[k] * p.y + pz[k] * p.z - pk[k];
                pd2[k] = pd * pd;
            }
            let mut first = 0;
            for k in 1..n {
                if pd2[k] < pd2[first] {
                    first = k;
                }
            }
            visit(first, &mut best2, &mut best);
            for (k, &d2) in pd2[..n].iter().enumerate() {
                if k != first && d2 < best2 {
                    visit(k, &mut best2, &mut best);
                }
            }
            return (best2, best);
        }
        let mut stack = [0u32; 64];
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let node = &bvh.nodes[stack[sp] as usize];
            if node.bounds.distance_squared(p) >= best2 {
                continue;
            }
            if node.is_leaf() {
                let s = node.first as usize;
                for slot in s..s + node.count as usize {
                    let f = &self.faces[slot];
                    if !f.flat {
                        let pd = f.n.dot(p) - f.nk;
                        if pd * pd >= best2 {
                            continue;
                        }
                    }
                    visit(slot, &mut best2, &mut best);
                }
            } else {
                if sp + 2 > stack.len() {
                    // Deeper than the stack: the BVH's own query (same minimum).
                    return bvh
                        .closest(p, max2.sqrt())
                        .map_or((max2, usize::MAX), |(d, s)| (d * d, s));
                }
                let (l, r) = (node.first, node.first + 1);
                let dl = bvh.nodes[l as usize].bounds.distance_squared(p);
                let dr = bvh.nodes[r as usize].bounds.distance_squared(p);
                let (near, far) = if dl <= dr { (l, r) } else { (r, l) };
                stack[sp] = far;
                stack[sp + 1] = near;
                sp += 2;
            }
        }
        (best2, best)
    }

    /// Distance from `p` to the surface of `solid` and whether `p` is inside. Where `p` lies on
    /// the normal line of its nearest triangle, at least 1e-9 of the solid's size away, the side
    /// is that of the normal (a closed oriented shell); elsewhere the solid's point test decides.
    /// On the surface (distance 0) `p` counts as outside.
    pub fn signed(&self, solid: &MeshSolid, p: DVec3, scale: f64) -> (f64, bool) {
        let (d2, slot) = self.nearest(solid.bvh(), p, f64::INFINITY);
        let d = d2.sqrt();
        if d == 0.0 {
            return (0.0, false);
        }
        if self.orient != 0.0 && slot != usize::MAX {
            let f = &self.faces[slot];
            let pd = f.n.dot(p) - f.nk;
            if !f.flat && pd.abs() >= d * (1.0 - 1e-9) && d > 1e-9 * scale {
                return (d, pd * self.orient < 0.0);
            }
        }
        (d, solid.contains(p))
    }
}

/// The range of `a + b cos φ + c sin φ` over φ ∈ [0, sweep], with `(cs, sn)` = (cos, sin) of
/// the sweep (at most 2π). Interior extremes count when within 1e-12 of the range's ends.
fn sinusoid_range(a: f64, b: f64, c: f64, sweep: f64, cs: f64, sn: f64) -> (f64, f64) {
    let f0 = a + b;
    let f1 = a + b * cs + c * sn;
    let (mut lo, mut hi) = (f0.min(f1), f0.max(f1));
    let r = (b * b + c * c).sqrt();
    if r > 0.0 {
        let e = 1e-12 * r;
        // Whether the direction u lies at an angle in [0, sweep] (slightly generous).
        let within = |u: DVec2| {
            let left = u.y >= -e;
            let before_end = u.x * sn - u.y * cs >= -e;
            if sweep <= std::f64::consts::PI {
                left && before_end
            } else {
                left || before_end
            }
        };
        if within(DVec2::new(b, c)) {
            hi = a + r;
        }
        if within(DVec2::new(-b, -c)) {
            lo = a - r;
        }
    }
    (lo, hi)
}

/// An arc with its sweep's cosine and sine and its bounding box.
struct ArcSpan {
    arc: Arc,
    cs: f64,
    sn: f64,
    bounds: Aabb,
}

impl ArcSpan {
    /// The span of `arc`, with `(sn, cs)` the sine and cosine of its sweep.
    fn new(arc: Arc, (sn, cs): (f64, f64)) -> Self {
        let mut bounds = Aabb::EMPTY;
        for k in 0..3 {
            let (lo, hi) = sinusoid_range(
                arc.c[k],
                arc.rho * arc.e1[k],
                arc.rho * arc.e2[k],
                arc.sweep,
                cs,
                sn,
            );
            bounds.min[k] = lo;
            bounds.max[k] = hi;
        }
        ArcSpan {
            arc,
            cs,
            sn,
            bounds,
        }
    }

    /// The range of `w·p − k` along the arc.
    #[inline]
    fn linear(&self, w: DVec3, k: f64) -> (f64, f64) {
        let a = &self.arc;
        sinusoid_range(
            w.dot(a.c) - k,
            a.rho * w.dot(a.e1),
            a.rho * w.dot(a.e2),
            a.sweep,
            self.cs,
            self.sn,
        )
    }
}

/// A lower bound of the distance from the arc to face `f`, or `best` or more where it is not
/// below `best`.
#[inline]
fn face_lower_bound(f: &Face, span: &ArcSpan, best: f64) -> f64 {
    if f.flat {
        return 0.0;
    }
    // The plane first (it decides most faces), then the boxes' gap, then the edges. Along the
    // arc the plane's value is a + b cos φ + c sin φ, within a ± sqrt(b² + c²): where that
    // leaves the plane farther than `best` by a margin far above rounding, the face cannot
    // lower `best` and its range (a square root) is not worked out.
    let arc = &span.arc;
    let (a, b, c) = (
        f.n.dot(arc.c) - f.nk,
        arc.rho * f.n.dot(arc.e1),
        arc.rho * f.n.dot(arc.e2),
    );
    let m = a.abs() - best - 1e-9 * (a.abs() + best);
    if m > 0.0 && m * m > (b * b + c * c) * (1.0 + 1e-9) {
        return best;
    }
    let (plo, phi) = sinusoid_range(a, b, c, arc.sweep, span.cs, span.sn);
    let pd = if plo > 0.0 {
        plo
    } else if phi < 0.0 {
        -phi
    } else {
        0.0
    };
    if pd >= best {
        return pd;
    }
    let b = &span.bounds;
    let gap = (f.lo - b.max).max(b.min - f.hi).max(DVec3::ZERO).length();
    if gap >= best {
        return gap;
    }
    let mut ed: f64 = 0.0;
    for i in 0..3 {
        ed = ed.max(span.linear(f.en[i], f.ek[i]).0);
    }
    (pd * pd + ed * ed).sqrt().max(gap)
}

/// `min(cap, L)` with L a lower bound of the distance from every point of the arc to the surface
/// (see the module documentation); triangles farther than `cap` from the arc's box are skipped
/// (through the BVH for meshes of more than 32 triangles).
fn arc_lower_bound(bvh: &TriangleBvh, planes: &SweepTables, span: &ArcSpan, cap: f64) -> f64 {
    if bvh.nodes.is_empty() || cap.is_nan() || cap <= 0.0 {
        return cap;
    }
    let mut best = cap;
    let n = planes.faces.len();
    if n <= 32 {
        // The planes first, all at once against `cap` (as in [`face_lower_bound`]): a face whose
        // plane alone is farther than `cap` from the arc cannot lower the bound, whatever the
        // order of the faces.
        let arc = &span.arc;
        let [px, py, pz, pk] = &planes.plane;
        let (c, e1, e2) = (arc.c, arc.e1 * arc.rho, arc.e2 * arc.rho);
        let mut far = [false; 32];
        for (k, far) in far[..n].iter_mut().enumerate() {
            let (x, y, z) = (px[k], py[k], pz[k]);
            let a = (x * c.x + y * c.y + z * c.z - pk[k]).abs();
            let b = x * e1.x + y * e1.y + z * e1.z;
            let d = x * e2.x + y * e2.y + z * e2.z;
            let m = a - cap - 1e-9 * (a + cap);
            *far = m > 0.0 && m * m > (b * b + d * d) * (1.0 + 1e-6);
        }
        for (f, _) in planes.faces.iter().zip(&far).filter(|(_, far)| !**far) {
            best = best.min(face_lower_bound(f, span, best));
            if best <= 0.0 {
                return 0.0;
            }
        }
        return best;
    }
    let b = span.bounds;
    let query = Aabb {
        min: b.min - cap,
        max: b.max + cap,
    };
    let mut stack = [0u32; 64];
    let mut sp = 1usize;
    while sp > 0 {
        sp -= 1;
        let node = &bvh.nodes[stack[sp] as usize];
        if !node.bounds.overlaps(&query) {
            continue;
        }
        if node.is_leaf() {
            let s = node.first as usize;
            for slot in s..s + node.count as usize {
                best = best.min(face_lower_bound(&planes.faces[slot], span, best));
                if best <= 0.0 {
                    return 0.0;
                }
            }
        } else {
            if sp + 2 > stack.len() {
                return 0.0; // deeper than the stack: no bound
            }
            stack[sp] = node.first;
            stack[sp + 1] = node.first + 1;
            sp += 2;
        }
    }
    best
}

/// Radii of the balls about a point that a rotation's arc certifies: `(inside, outside)`, at
/// most one of them positive ([`SweepTables::ball_radii`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BallRadii {
    /// Every point within this distance of the point stays inside the solid at every pose.
    pub inside: f64,
    /// Every point within this distance of the point is outside the solid at some pose.
    pub outside: f64,
}

/// The most pieces an arc is cut into for [`SweepTables::ball_radii`] (a power of two).
pub const MAX_ARC_PIECES: usize = 64;

impl SweepTables {
    /// The distance from `p` to the surface up to `cap` (`cap` where none is nearer) and
    /// whether `p` is inside: [`SweepTables::signed`] with the search stopped at `cap`.
    fn signed_capped(&self, solid: &MeshSolid, p: DVec3, cap: f64, scale: f64) -> (f64, bool) {
        let (d2, slot) = self.nearest(solid.bvh(), p, cap * cap);
        if slot == usize::MAX {
            return (cap, solid.contains(p));
        }
        let d = d2.sqrt();
        if d == 0.0 {
            return (0.0, false);
        }
        if self.orient != 0.0 {
            let f = &self.faces[slot];
            let pd = f.n.dot(p) - f.nk;
            if !f.flat && pd.abs() >= d * (1.0 - 1e-9) && d > 1e-9 * scale {
                return (d, pd * self.orient < 0.0);
            }
        }
        (d, solid.contains(p))
    }

    /// `min(target, L)` with L a lower bound of the distance from `arc` to the surface: the least
    /// bound of [`arc_lower_bound`] over equal pieces of the arc no longer than `len` (at most
    /// [`MAX_ARC_PIECES`]). A face's bound takes the least plane and edge distances over the
    /// piece independently, which on a long arc can be far below the true distance (the arc
    /// passes beside a long facet, beyond one edge here and another there); over a short piece
    /// it is near it. (Halving pieces only where their bound is low was tried: the boxes of the
    /// long pieces hold many faces, and it cost about 5× more on the oblique bracket.)
    fn arc_bound_in_pieces(
        &self,
        solid: &MeshSolid,
        arc: &Arc,
        target: f64,
        len: f64,
        tol: f64,
    ) -> f64 {
        let k = ((arc.rho * arc.sweep / len.max(f64::MIN_POSITIVE)).ceil() as usize)
            .clamp(1, MAX_ARC_PIECES);
        let d = arc.sweep / k as f64;
        let sc = d.sin_cos();
        let mut best = target;
        for j in 0..k {
            let (sn, cs) = (j as f64 * d).sin_cos();
            let piece = Arc {
                e1: cs * arc.e1 + sn * arc.e2,
                e2: -sn * arc.e1 + cs * arc.e2,
                sweep: d,
                ..*arc
            };
            best = best.min(arc_lower_bound(
                solid.bvh(),
                self,
                &ArcSpan::new(piece, sc),
                best,
            ));
            if best <= 2.0 * tol {
                break;
            }
        }
        best
    }

    /// The distance-ball certificates of `x` under the rotation `motion` (the motion these
    /// tables were built for), radii capped at `cap`, less `tol`:
    ///
    /// - inside: where `x` starts inside at distance d0 from the surface and the lower bound L
    ///   of the distance from its arc to the surface (`arc_bound_in_pieces`, pieces no longer
    ///   than `cap / 2`, capped at d0 and `cap`) is positive, the arc — connected, starting inside — never comes within L of the surface,
    ///   so the moved `x` is inside at depth at least L at every pose, and every point within
    ///   L of `x` stays within L of the moved `x` (the motion is rigid): inside all along;
    /// - outside: where `x` is outside at distance d at the start, the end or half-way, every
    ///   point within d of `x` is outside at that pose.
    ///
    /// `None` for motions other than rotations.
    pub fn ball_radii(
        &self,
        solid: &MeshSolid,
        motion: &Motion,
        x: DVec3,
        cap: f64,
        tol: f64,
    ) -> Option<BallRadii> {
        if !matches!(motion, Motion::Rotation { .. }) {
            return None;
        }
        let (axis, pivot, from, to, _) = motion.turn()?;
        let scale = solid.bounds().size().max_element();
        let y0 = self.ends[0].transform_point3(x);
        let (d0, in0) = self.signed_capped(solid, y0, cap + tol, scale);
        if !in0 {
            return Some(BallRadii {
                inside: 0.0,
                outside: (d0 - tol).max(0.0),
            });
        }
        let l = match Arc::new(y0, axis, pivot, to - from) {
            Some(arc) => self.arc_bound_in_pieces(solid, &arc, d0.min(cap), 0.5 * cap, tol),
            None => d0,
        };
        if l > 2.0 * tol {
            return Some(BallRadii {
                inside: (l - tol).min(cap),
                outside: 0.0,
            });
        }
        for pose in [self.ends[1], motion.pose(0.5)] {
            let (d, inside) = self.signed_capped(solid, pose.transform_point3(x), cap + tol, scale);
            if !inside {
                return Some(BallRadii {
                    inside: 0.0,
                    outside: (d - tol).max(0.0),
                });
            }
        }
        Some(BallRadii::default())
    }
}

/// A margin −msd at a point, as far as it was evaluated ([`SweptMargin::margin_until`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MarginAt {
    /// The margin (to the tolerance of [`SweptMargin`]).
    Exact(f64),
    /// The margin exceeds the threshold; the value is a lower bound of it, above the threshold.
    Above(f64),
    /// The margin is at most the threshold; the value is an upper bound of it, not above it.
    AtMost(f64),
}

/// The margin −[`min_signed_distance`](crate::geom::trajectory::min_signed_distance) of containment in `solid` under `motion`, evaluated fast
/// for rotations (see the module documentation); other motions are sphere traced throughout.
pub struct SweptMargin<'a> {
    solid: &'a MeshSolid,
    planes: &'a SweepTables,
    motion: &'a Motion,
    delta: f64,
    scale: f64,
    tol: f64,
}

impl<'a> SweptMargin<'a> {
    /// The margin of containment in `solid` under `motion`, with the trace's step floor `delta`
    /// (as [`min_signed_distance`](crate::geom::trajectory::min_signed_distance)); the tolerance of end-decided values is 1e-12 of the solid's
    /// size.
    pub fn new(
        solid: &'a MeshSolid,
        planes: &'a SweepTables,
        motion: &'a Motion,
        delta: f64,
    ) -> Self {
        let scale = solid.bounds().size().max_element();
        SweptMargin {
            solid,
            planes,
            motion,
            delta,
            scale,
            tol: 1e-12 * scale,
        }
    }

    /// The tolerance of end-decided values.
    pub fn tolerance(&self) -> f64 {
        self.tol
    }

    /// The arc of `y0` under a rotation (`None` for other motions and points on the axis).
    fn arc(&self, y0: DVec3) -> Option<Arc> {
        let Motion::Rotation {
            axis,
            pivot,
            from,
            to,
        } = self.motion
        else {
            return None;
        };
        Arc::new(y0, *axis, *pivot, to - from)
    }

    fn span(&self, y0: DVec3) -> Option<ArcSpan> {
        self.arc(y0)
            .map(|a| ArcSpan::new(a, self.planes.sweep_sin_cos))
    }

    /// The sphere trace of [`min_signed_distance`](crate::geom::trajectory::min_signed_distance) (the same poses, each distance the least of the
    /// same closest-point computation), stopped once the margin is known to exceed `t`.
    fn trace(&self, x: DVec3, t: f64) -> MarginAt {
        let (solid, m, delta) = (self.solid, self.motion, self.delta);
        let bvh = solid.bvh();
        let v = m.speed_bound(x);
        let mut s = 0.0;
        let mut min = f64::INFINITY;
        let mut inside = solid.contains(m.pose(0.0).transform_point3(x));
        loop {
            let y = m.pose(s).transform_point3(x);
            let d = self.planes.nearest(bvh, y, f64::INFINITY).0.sqrt();
            if d < 2.0 * delta {
                inside = solid.contains(y);
            }
            min = min.min(if inside { d } else { -d });
            if -min > t {
                // Stopped early or at the end: above the threshold either way.
                return MarginAt::Above(-min);
            }
            if s >= 1.0 || v == 0.0 {
                return MarginAt::Exact(-min);
            }
            s = (s + d.max(delta) / v).min(1.0);
        }
    }

    /// The margin at `x`, worked out only as far as needed to tell whether it exceeds `t`
    /// (`t = ∞`: in full). [`MarginAt::Exact`] values equal −[`min_signed_distance`](crate::geom::trajectory::min_signed_distance) to within
    /// [`SweptMargin::tolerance`] (exactly where the sphere trace runs).
    pub fn margin_until(&self, x: DVec3, t: f64) -> MarginAt {
        let y0 = self.planes.ends[0].transform_point3(x);
        // (The arc's box only where its bound is sought: from a start inside.)
        let Some(arc) = self.arc(y0) else {
            return self.trace(x, t);
        };
        let bvh = self.solid.bvh();
        let (d0, in0) = self.planes.signed(self.solid, y0, self.scale);
        let y1 = self.planes.ends[1].transform_point3(x);
        // The arc's bound up to the start's distance: it bounds the end's distance too, so the
        // start decides when the bound reaches it, and the end when the bound reaches the end.
        let mut clear = f64::NEG_INFINITY;
        let mut end = None;
        if in0 && d0 > self.tol {
            let span = ArcSpan::new(arc, self.planes.sweep_sin_cos);
            clear = arc_lower_bound(bvh, self.planes, &span, d0);
            if clear >= d0 - self.tol {
                return MarginAt::Exact(-d0);
            }
            let (d1, in1) = self.planes.signed(self.solid, y1, self.scale);
            if in1 && d1 < d0 && clear >= d1 - self.tol {
                return MarginAt::Exact(-d1);
            }
            end = Some((d1, in1));
        }
        let (d1, in1) = end.unwrap_or_else(|| self.planes.signed(self.solid, y1, self.scale));
        let sd0 = if in0 { d0 } else { -d0 };
        let sd1 = if in1 { d1 } else { -d1 };
        let lo = (-sd0).max(-sd1);
        if lo > t {
            return MarginAt::Above(lo);
        }
        // Clear of the surface by more than −t all along (the bound above went up to d0, which
        // is at least −t here): the margin is below t.
        if t.is_finite() && in0 && in1 && clear >= (-t).max(0.0) + self.tol {
            return MarginAt::AtMost(-clear);
        }
        self.trace(x, t)
    }

    /// Bounds `(lo, hi)` of the margin at every point within `rho` of `x`: `lo` may stop at any
    /// value above `ceiling` (then `hi` is infinite), and `hi` is not worked out below `floor`
    /// (it may then be any value at least `floor`). `None` for motions other than rotations.
    pub fn bounds(&self, x: DVec3, rho: f64, ceiling: f64, floor: f64) -> Option<(f64, f64)> {
        if !matches!(self.motion, Motion::Rotation { .. }) {
            return None;
        }
        let y0 = self.planes.ends[0].transform_point3(x);
        let (d0, in0) = self.planes.signed(self.solid, y0, self.scale);
        let sd0 = if in0 { d0 } else { -d0 };
        if -sd0 - rho > ceiling {
            return Some((-sd0 - rho, f64::INFINITY));
        }
        let y1 = self.planes.ends[1].transform_point3(x);
        let (d1, in1) = self.planes.signed(self.solid, y1, self.scale);
        let sd1 = if in1 { d1 } else { -d1 };
        let lo = (-sd0).max(-sd1) - rho;
        if lo > ceiling {
            return Some((lo, f64::INFINITY));
        }
        let mut hi = f64::INFINITY;
        if in0 && in1 {
            let cap = (rho - floor).min(d0.min(d1));
            let lb = match self.span(y0) {
                Some(span) => arc_lower_bound(self.solid.bvh(), self.planes, &span, cap),
                None => cap,
            };
            if lb > 0.0 {
                hi = rho - lb;
            }
        }
        Some((lo, hi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::pmc::PmcMethod;
    use crate::geom::trajectory::min_signed_distance;

    fn latch() -> MeshSolid {
        let m = crate::geom::load_mesh(concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.obj"))
            .expect("latch mesh");
        MeshSolid::new(&m, PmcMethod::Parity).expect("closed")
    }

    #[test]
    fn sinusoid_range_matches_sampling() {
        let mut s = 7u64;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let (a, b, c) = (r(), r(), r());
            let sweep = (r() + 1.0) * std::f64::consts::PI;
            let (sn, cs) = sweep.sin_cos();
            let (lo, hi) = sinusoid_range(a, b, c, sweep, cs, sn);
            let mut slo = f64::INFINITY;
            let mut shi = f64::NEG_INFINITY;
            for i in 0..=2000 {
                let phi = sweep * i as f64 / 2000.0;
                let f = a + b * phi.cos() + c * phi.sin();
                slo = slo.min(f);
                shi = shi.max(f);
            }
            assert!(lo <= slo + 1e-12 && lo >= slo - 1e-5, "{lo} vs {slo}");
            assert!(hi >= shi - 1e-12 && hi <= shi + 1e-5, "{hi} vs {shi}");
        }
    }

    #[test]
    fn nearest_and_side_match_the_bvh_and_the_point_test() {
        let solid = latch();
        let motion = Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0)
            .expect("rotation");
        let planes = SweepTables::new(&solid, &motion);
        assert_eq!(planes.orient, 1.0);
        let scale = solid.bounds().size().max_element();
        for i in 0..4000 {
            let f = i as f64;
            let p = DVec3::new(
                (f * 0.6180339).fract() * 64.0 - 2.0,
                (f * 0.4142135).fract() * 44.0 - 2.0,
                (f * 0.7320508).fract() * 7.0 - 1.0,
            );
            let (d2, _) = planes.nearest(solid.bvh(), p, f64::INFINITY);
            assert!((d2.sqrt() - solid.bvh().distance(p)).abs() <= 1e-12);
            let (_, inside) = planes.signed(&solid, p, scale);
            assert_eq!(inside, solid.contains(p), "{p}");
        }
    }

    #[test]
    fn arc_bounds_skipping_far_planes_equal_the_bound_over_every_face() {
        let solid = latch();
        let motion = Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0)
            .expect("rotation");
        let planes = SweepTables::new(&solid, &motion);
        let fast = SweptMargin::new(&solid, &planes, &motion, 1e-4 * 60.0);
        let mut skipped = 0;
        for i in 0..3000 {
            let f = i as f64;
            let x = DVec3::new(
                (f * 0.6180339).fract() * 64.0 - 2.0,
                (f * 0.4142135).fract() * 44.0 - 2.0,
                (f * 0.7320508).fract() * 7.0 - 1.0,
            );
            let Some(span) = fast.span(x) else { continue };
            for cap in [0.01, 0.1, 0.5, 3.0, 1e3] {
                let every = planes
                    .faces
                    .iter()
                    .map(|f| face_lower_bound(f, &span, f64::INFINITY))
                    .fold(cap, f64::min)
                    .max(0.0);
                assert_eq!(
                    arc_lower_bound(solid.bvh(), &planes, &span, cap),
                    every,
                    "{x}, cap {cap}"
                );
                skipped += (every == cap) as usize;
            }
        }
        assert!(skipped > 1000, "only {skipped} bounds at the cap");
    }

    #[test]
    fn swept_margin_matches_the_sphere_trace() {
        let solid = latch();
        let motion = Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0)
            .expect("rotation");
        let planes = SweepTables::new(&solid, &motion);
        let delta = 1e-4 * 60.0;
        let fast = SweptMargin::new(&solid, &planes, &motion, delta);
        let mut ends = 0;
        for i in 0..3000 {
            let f = i as f64;
            let x = DVec3::new(
                (f * 0.6180339).fract() * 60.0,
                (f * 0.4142135).fract() * 40.0,
                (f * 0.7320508).fract() * 5.0,
            );
            let want = -min_signed_distance(&solid, &motion, x, delta);
            match fast.margin_until(x, f64::INFINITY) {
                MarginAt::Exact(m) => {
                    assert!((m - want).abs() <= fast.tolerance(), "{x}: {m} vs {want}");
                    ends += 1;
                }
                MarginAt::Above(m) => assert!(m == want, "{x}: {m} vs {want}"),
                MarginAt::AtMost(_) => panic!("no threshold, no bound"),
            }
            for t in [-0.3, 0.0, 0.2] {
                match fast.margin_until(x, t) {
                    MarginAt::Exact(m) => assert!((m - want).abs() <= fast.tolerance()),
                    MarginAt::Above(m) => assert!(m > t && m <= want + fast.tolerance()),
                    MarginAt::AtMost(m) => assert!(m <= t && want <= m + fast.tolerance()),
                }
            }
            let (lo, hi) = fast.bounds(x, 0.3, f64::INFINITY, -1.0).expect("rotation");
            for k in 0..6 {
                let y = x + 0.3
                    * [
                        DVec3::X,
                        -DVec3::X,
                        DVec3::Y,
                        -DVec3::Y,
                        DVec3::Z,
                        -DVec3::Z,
                    ][k];
                let m = -min_signed_distance(&solid, &motion, y, delta);
                assert!(lo <= m + 1e-9, "{y}: lo {lo} > {m}");
                assert!(hi >= m - 1e-9, "{y}: hi {hi} < {m}");
            }
        }
        assert!(ends > 1000, "only {ends} end-decided margins");
    }
}

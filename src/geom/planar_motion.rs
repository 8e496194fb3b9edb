//! Motions cut into parts that are planar in a frame of their own: every rotation or screw about
//! a fixed axis, in any direction, and every straight translation.
//!
//! **Parts.** A motion is cut into parts, each a rigid start pose P (where the part takes the
//! world point x: to P(x)) followed by one elementary move E(t), t ∈ [0, 1]:
//! - a rotation or screw: E(t) = rotation by up to δ about a fixed line, plus up to `advance`
//!   along it;
//! - a straight translation by d.
//!
//! A rotation or screw is one part; a polyline translation one part per segment; a keyframe
//! segment one part when its rotation (the slerp between its keys, which stays on the great
//! circle of the two quaternions, so about the fixed axis of q_b q_a⁻¹, at angles between 0 and
//! its angle whatever glam's interpolation speed) is about a line: the lerped translation's part
//! across the axis must be at most [`MAX_DRIFT`] tolerances (its size is then added to the reach
//! of every box, see [`Part::drift`]); a sequence's parts are those of its parts, each later one
//! after the pose where the earlier ones left the point (`τᵢ(t) τᵢ(0)⁻¹`, as [`Motion::pose`]).
//! A keyframe segment that turns while it translates across its axis has no part: the motion is
//! then not planar (`None`) and the caller uses the ball test.
//!
//! **Frames.** Each part is planar in a frame (u, v, w) whose w axis is its rotation axis (a
//! translation: any w across it): its points keep w but for the shift along w (a screw's advance,
//! a translation's w component), which is the same for every point, and move in the (u, v)
//! plane along a circular arc or a segment. The frames are right-handed orthonormal bases; where
//! a part's axis is a grid axis e_k the frame is (e_{k+1}, e_{k+2}, e_k), exactly (a permutation
//! of coordinates, no rounding), and [`PlanarMotion::grid_axis`] says so. Translations use the
//! frame of the part before them where they lie across its axis, any other frame where they lie
//! across that, and otherwise a frame of their own (a grid frame where they have no component
//! along a grid axis), up to [`MAX_FRAMES`] frames; past that, the frame where their w component
//! is least, the slab widened by it. Consecutive parts in one frame form a *group*, which the
//! swept-slab test sees as one path and one slab.
//!
//! **What a box does.** A rigid box B (here: P(box) at a part's start) has, in a part's frame, a
//! w-range [w(centre) ± Σ_j h_j |M_wj|] (M = frame · P's rotation, the box's edges e_j in the
//! frame) and a projection onto (u, v) that is a convex polygon (a hexagon in general) within
//! r = max over its corners of their in-plane distance from the projected centre. The rotation
//! about w keeps both, and a shift along w moves the range by the shift. So under the part every
//! point of the box stays within r, in (u, v), of the path of the centre, and within the w-range
//! widened by the part's shift range: the region the swept-slab test needs.

use std::f64::consts::PI;
use std::ops::Range;

use glam::{DAffine3, DMat3, DQuat, DVec2, DVec3};

use crate::geom::motion::Motion;
use crate::geom::planar_sweep::Piece;

/// The most frames one motion's parts are spread over (each is a copy of the mesh's BVH).
pub const MAX_FRAMES: usize = 8;

/// A keyframe segment's translation across its rotation axis, in tolerances, up to which it is
/// taken as a rotation about a fixed line (the drift added to the reach of every box).
pub const MAX_DRIFT: f64 = 1e3;

/// How far apart (the sine of the angle) two unit axes may be and share a frame: rounding only.
/// A frame's w must be the axis itself: a point at distance ρ turning by δ about an axis off by
/// ε strays about ρ δ ε from the arc the frame sees.
const PARALLEL: f64 = 1e-14;

/// `Some(k)` where the unit vector `a` is exactly ±e_k (its other components zero).
fn grid_axis_of(a: DVec3) -> Option<usize> {
    (0..3).find(|&k| a[(k + 1) % 3] == 0.0 && a[(k + 2) % 3] == 0.0 && a[k] != 0.0)
}

/// A right-handed orthonormal frame: world → (u, v, w) is `rot · p`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Rows u, v, w: the frame coordinates of p are `rot * p`.
    pub rot: DMat3,
    /// `Some(k)` where w is the grid axis e_k and (u, v) = (e_{k+1}, e_{k+2}).
    pub grid_axis: Option<usize>,
}

impl Frame {
    /// The frame of grid axis `k`: (e_{k+1}, e_{k+2}, e_k).
    pub fn grid(k: usize) -> Frame {
        let e = |i: usize| DVec3::AXES[i % 3];
        Frame {
            rot: DMat3::from_cols(e(k + 1), e(k + 2), e(k)).transpose(),
            grid_axis: Some(k),
        }
    }

    /// A frame whose w axis is the unit vector `w` (the grid frame where `w` is +e_k; for −e_k
    /// [`PlanarMotion::new`] takes the grid frame and folds the sign into the part).
    pub fn about(w: DVec3) -> Frame {
        if let Some(k) = grid_axis_of(w).filter(|&k| w[k] > 0.0) {
            return Frame::grid(k);
        }
        let j = (0..3)
            .min_by(|&a, &b| w[a].abs().total_cmp(&w[b].abs()))
            .unwrap_or(0);
        let u = w.cross(DVec3::AXES[j]).normalize();
        let v = w.cross(u);
        Frame {
            rot: DMat3::from_cols(u, v, w).transpose(),
            grid_axis: None,
        }
    }

    /// The w axis in world coordinates.
    pub fn w(&self) -> DVec3 {
        self.rot.row(2)
    }

    /// Frame coordinates (u, v, w) of the world point `p`.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.rot * p
    }
}

/// The elementary move of a part, in its frame's coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Move {
    /// Rotation by angles between 0 and `delta` (counter-clockwise about +w for δ > 0) about the
    /// line along w through `pivot` (u, v), and shifts along w between 0 and `advance`.
    Turn {
        /// The axis's (u, v).
        pivot: DVec2,
        /// The angle turned, radians.
        delta: f64,
        /// The shift along w at the end (a screw's advance).
        advance: f64,
    },
    /// Translation by `d` (u, v, w) at constant direction.
    Slide {
        /// The displacement.
        d: DVec3,
    },
}

/// One part of a motion: a start pose and an elementary move in a frame.
#[derive(Clone, Copy, Debug)]
pub struct Part {
    /// Index of the part's frame.
    pub frame: usize,
    /// Where the part takes a world point at its start.
    pub start: DAffine3,
    /// The move after it.
    pub moves: Move,
    /// The motion's parameter range the part covers.
    pub s0: f64,
    /// End of the parameter range.
    pub s1: f64,
    /// How far, in (u, v), points may stray from the arc or segment of [`Part::moves`] (a
    /// keyframe segment's translation across its axis; 0 otherwise).
    pub drift: f64,
}

impl Part {
    /// The w shift range of the move: every point's w lies in w(start) + [lo, hi].
    pub fn shift(&self) -> (f64, f64) {
        let a = match self.moves {
            Move::Turn { advance, .. } => advance,
            Move::Slide { d } => d.z,
        };
        (a.min(0.0), a.max(0.0))
    }

    /// The in-plane radius and the w half-extent, in `frame`, of the box of half-extents `h`
    /// (world axes) moved by the part's start pose (see the module doc).
    pub fn extents(&self, frame: &Frame, h: DVec3) -> (f64, f64) {
        let m = frame.rot * self.start.matrix3;
        let hw = h.x * m.x_axis.z.abs() + h.y * m.y_axis.z.abs() + h.z * m.z_axis.z.abs();
        let (a, b, c) = (
            m.x_axis.truncate() * h.x,
            m.y_axis.truncate() * h.y,
            m.z_axis.truncate() * h.z,
        );
        let r2 = [a + b + c, a + b - c, a - b + c, a - b - c]
            .iter()
            .map(|p| p.length_squared())
            .fold(0.0, f64::max);
        (r2.sqrt(), hw)
    }

    /// The path in (u, v) of the centre `c` (world) under the part, pushed to `out`; returns
    /// the centre's w-range over the part.
    pub fn path_into(&self, frame: &Frame, c: DVec3, out: &mut Vec<Piece>) -> (f64, f64) {
        let y = frame.apply(self.start.transform_point3(c));
        let p = y.truncate();
        match self.moves {
            Move::Turn { pivot, delta, .. } => out.extend(Piece::arc(pivot, p, delta)),
            Move::Slide { d } => out.push(if d.x == 0.0 && d.y == 0.0 {
                Piece::Point(p)
            } else {
                Piece::Segment(p, p + d.truncate())
            }),
        }
        let (lo, hi) = self.shift();
        (y.z + lo, y.z + hi)
    }
}

/// A motion as parts planar in their frames (see the module doc).
#[derive(Clone, Debug)]
pub struct PlanarMotion {
    motion: Motion,
    frames: Vec<Frame>,
    parts: Vec<Part>,
    groups: Vec<(usize, Range<usize>)>,
}

/// A part before it is given a frame: move in world coordinates.
#[derive(Clone, Copy, Debug)]
enum Raw {
    Turn {
        axis: DVec3,
        pivot: DVec3,
        delta: f64,
        advance: f64,
        drift: f64,
    },
    Slide(DVec3),
}

impl PlanarMotion {
    /// The motion cut into planar parts, or `None` where a part is not a rotation about a fixed
    /// line, a screw or a translation (a keyframe segment that turns while it translates across
    /// its axis). `tol`: the contact tolerance (how far a translation may move along an axis and
    /// still count as across it).
    pub fn new(motion: &Motion, tol: f64) -> Option<PlanarMotion> {
        let mut raw = Vec::new();
        if !raw_parts(motion, DAffine3::IDENTITY, 0.0, 1.0, tol, &mut raw) {
            return None;
        }
        let mut frames: Vec<Frame> = Vec::new();
        // Rotation axes first: each its frame, parallel axes sharing one.
        let find = |frames: &[Frame], a: DVec3| {
            frames
                .iter()
                .position(|f| f.w().cross(a).length() <= PARALLEL)
        };
        for (_, r) in &raw {
            if let Raw::Turn { axis, .. } = r
                && find(&frames, *axis).is_none()
            {
                frames.push(match grid_axis_of(*axis) {
                    Some(k) => Frame::grid(k),
                    None => Frame::about(*axis),
                });
            }
        }
        if frames.is_empty() {
            // Translations only: a grid axis that all of them lie across, as before.
            let slides: Vec<DVec3> = raw
                .iter()
                .filter_map(|(_, r)| match r {
                    Raw::Slide(d) => Some(*d),
                    Raw::Turn { .. } => None,
                })
                .collect();
            if let Some(k) = (0..3)
                .rev()
                .find(|&k| slides.iter().all(|d| d[k].abs() <= tol))
            {
                frames.push(Frame::grid(k));
            }
        }
        let mut parts: Vec<Part> = Vec::with_capacity(raw.len());
        for (i, (base, r)) in raw.iter().enumerate() {
            let (frame, moves, drift) = match *r {
                Raw::Turn {
                    axis,
                    pivot,
                    delta,
                    advance,
                    drift,
                } => {
                    let f = find(&frames, axis)?;
                    let sign = frames[f].w().dot(axis).signum();
                    let pivot = frames[f].apply(pivot).truncate();
                    (
                        f,
                        Move::Turn {
                            pivot,
                            delta: sign * delta,
                            advance: sign * advance,
                        },
                        drift,
                    )
                }
                Raw::Slide(d) => {
                    let across = |f: &Frame| f.w().dot(d).abs() <= tol;
                    let prev = (i > 0).then(|| parts[i - 1].frame);
                    let f = match prev.filter(|&p| across(&frames[p])) {
                        Some(p) => p,
                        None => match frames.iter().position(across) {
                            Some(p) => p,
                            None if frames.len() < MAX_FRAMES => {
                                frames.push(match (0..3).rev().find(|&k| d[k].abs() <= tol) {
                                    Some(k) => Frame::grid(k),
                                    None => {
                                        let j = (0..3)
                                            .min_by(|&a, &b| d[a].abs().total_cmp(&d[b].abs()))
                                            .unwrap_or(0);
                                        Frame::about(d.cross(DVec3::AXES[j]).normalize())
                                    }
                                });
                                frames.len() - 1
                            }
                            None => (0..frames.len())
                                .min_by(|&a, &b| {
                                    frames[a]
                                        .w()
                                        .dot(d)
                                        .abs()
                                        .total_cmp(&frames[b].w().dot(d).abs())
                                })
                                .unwrap_or(0),
                        },
                    };
                    (
                        f,
                        Move::Slide {
                            d: frames[f].rot * d,
                        },
                        0.0,
                    )
                }
            };
            parts.push(Part {
                frame,
                start: base.start,
                moves,
                s0: base.s0,
                s1: base.s1,
                drift,
            });
        }
        let mut groups: Vec<(usize, Range<usize>)> = Vec::new();
        for (i, p) in parts.iter().enumerate() {
            match groups.last_mut() {
                Some((f, r)) if *f == p.frame => r.end = i + 1,
                _ => groups.push((p.frame, i..i + 1)),
            }
        }
        Some(PlanarMotion {
            motion: motion.clone(),
            frames,
            parts,
            groups,
        })
    }

    /// The motion.
    pub fn motion(&self) -> &Motion {
        &self.motion
    }

    /// The frames.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    /// The parts, in the motion's order.
    pub fn parts(&self) -> &[Part] {
        &self.parts
    }

    /// Runs of consecutive parts in one frame: (frame, parts).
    pub fn groups(&self) -> &[(usize, Range<usize>)] {
        &self.groups
    }

    /// `Some(k)` where the whole motion is planar about grid axis k (one frame, a grid frame):
    /// points keep their k coordinate up to the shift along it.
    pub fn grid_axis(&self) -> Option<usize> {
        match self.frames.as_slice() {
            [f] => f.grid_axis,
            _ => None,
        }
    }

    /// The index of a part covering parameter `s` (clamped to [0, 1]).
    pub fn part_at(&self, s: f64) -> usize {
        let s = s.clamp(0.0, 1.0);
        self.parts
            .iter()
            .position(|p| s <= p.s1)
            .unwrap_or(self.parts.len().saturating_sub(1))
    }

    /// The path of the centre `x` in the frame of each group, pieces of group g after those of
    /// the groups before it (for tests).
    pub fn path(&self, x: DVec3) -> Vec<Piece> {
        let mut out = Vec::new();
        for p in &self.parts {
            p.path_into(&self.frames[p.frame], x, &mut out);
        }
        out
    }
}

/// A part's start, its parameter range, and its raw move.
#[derive(Clone, Copy, Debug)]
struct Base {
    start: DAffine3,
    s0: f64,
    s1: f64,
}

/// Push the parts of `m` run after the pose `pre`, over the parameter range [s0, s1]; false
/// where one is not planar.
fn raw_parts(
    m: &Motion,
    pre: DAffine3,
    s0: f64,
    s1: f64,
    tol: f64,
    out: &mut Vec<(Base, Raw)>,
) -> bool {
    let at = |a: f64| s0 + (s1 - s0) * a;
    if let Some((axis, pivot, from, to, advance)) = m.turn() {
        out.push((
            Base {
                start: m.pose(0.0) * pre,
                s0,
                s1,
            },
            Raw::Turn {
                axis,
                pivot,
                delta: to - from,
                advance,
                drift: 0.0,
            },
        ));
        return true;
    }
    match m {
        Motion::Rotation { .. } | Motion::Screw { .. } => {} // a turn, pushed above
        Motion::Translation { path } => {
            let total: f64 = path.windows(2).map(|w| w[0].distance(w[1])).sum();
            let mut done = 0.0;
            for w in path.windows(2) {
                let l = w[0].distance(w[1]);
                let (a, b) = if total > 0.0 {
                    (done / total, (done + l) / total)
                } else {
                    (0.0, 1.0)
                };
                done += l;
                out.push((
                    Base {
                        start: DAffine3::from_translation(w[0]) * pre,
                        s0: at(a),
                        s1: at(b.min(1.0)),
                    },
                    Raw::Slide(w[1] - w[0]),
                ));
            }
            if path.len() < 2 {
                out.push((
                    Base {
                        start: DAffine3::from_translation(
                            path.first().copied().unwrap_or_default(),
                        ) * pre,
                        s0,
                        s1,
                    },
                    Raw::Slide(DVec3::ZERO),
                ));
            }
        }
        Motion::Keyframes(k) => {
            let n = (k.len() - 1) as f64;
            for (i, w) in k.windows(2).enumerate() {
                let qa = DQuat::from_mat3(&w[0].matrix3);
                let mut qb = DQuat::from_mat3(&w[1].matrix3);
                if qa.dot(qb) < 0.0 {
                    qb = -qb; // the path glam's slerp takes
                }
                let (ta, tb) = (w[0].translation, w[1].translation);
                let base = Base {
                    start: DAffine3::from_rotation_translation(qa, ta) * pre,
                    s0: at(i as f64 / n),
                    s1: at((i + 1) as f64 / n),
                };
                let (axis, angle) = (qb * qa.inverse()).to_axis_angle();
                let angle = if angle > PI { angle - 2.0 * PI } else { angle };
                if angle == 0.0 || !axis.is_finite() {
                    out.push((base, Raw::Slide(tb - ta)));
                    continue;
                }
                let axis = axis.normalize();
                let dt = tb - ta;
                let along = dt.dot(axis);
                let drift = (dt - axis * along).length();
                if drift > MAX_DRIFT * tol {
                    return false;
                }
                // x ↦ W(φ)(y − ta) + ta + f Δt with y the point at the key: a turn about the
                // line through ta, shifted along it and drifting across it by at most `drift`.
                out.push((
                    base,
                    Raw::Turn {
                        axis,
                        pivot: ta,
                        delta: angle,
                        advance: along,
                        drift,
                    },
                ));
            }
        }
        Motion::Sequence(parts) => {
            let n = parts.len() as f64;
            let mut acc = DAffine3::IDENTITY;
            for (i, p) in parts.iter().enumerate() {
                let (a, b) = (at(i as f64 / n), at((i + 1) as f64 / n));
                let pre_i = if i == 0 {
                    pre
                } else {
                    p.pose(0.0).inverse() * acc * pre
                };
                if !raw_parts(p, pre_i, a, b, tol, out) {
                    return false;
                }
                acc = if i == 0 {
                    p.pose(1.0)
                } else {
                    p.relative(1.0) * acc
                };
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn motions() -> Vec<Motion> {
        let key = |q: DQuat, t: DVec3| DAffine3::from_rotation_translation(q, t);
        let a = DVec3::new(0.3, -0.5, 0.8).normalize();
        vec![
            Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 5.0, -21.0).unwrap(),
            Motion::rotation_deg(DVec3::new(1.0, 2.0, 3.0), DVec3::ONE, 0.0, 25.0).unwrap(),
            Motion::screw_deg(DVec3::new(0.0, 1.0, 1.0), DVec3::X, 10.0, 50.0, 0.3).unwrap(),
            Motion::translation(vec![DVec3::ZERO, DVec3::X, DVec3::new(1.0, 2.0, 0.5)]).unwrap(),
            Motion::keyframes(vec![
                key(DQuat::from_rotation_y(0.2), DVec3::new(1.0, 0.0, 0.0)),
                key(
                    DQuat::from_axis_angle(a, 0.5) * DQuat::from_rotation_y(0.2),
                    DVec3::new(1.0, 0.0, 0.0) + 0.4 * a,
                ),
                key(
                    DQuat::from_axis_angle(a, 0.5) * DQuat::from_rotation_y(0.2),
                    DVec3::new(1.5, 0.2, 0.0),
                ),
            ])
            .unwrap(),
            Motion::Sequence(vec![
                Motion::rotation_deg(DVec3::new(1.0, 1.0, 0.2), DVec3::ZERO, 10.0, 40.0).unwrap(),
                Motion::translation(vec![DVec3::Y, DVec3::new(0.0, 1.0, 2.0)]).unwrap(),
                Motion::Sequence(vec![
                    Motion::screw_deg(DVec3::X, DVec3::Y, -20.0, 30.0, -0.4).unwrap(),
                    Motion::rotation_deg(DVec3::new(1.0, 1.0, 0.2), DVec3::Z, 0.0, -15.0).unwrap(),
                ]),
            ]),
        ]
    }

    /// The least distance, in (u, v), from `p` to the pieces.
    fn to_path(pieces: &[Piece], p: DVec2) -> f64 {
        pieces
            .iter()
            .map(|q| q.distance_to_point(p))
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn every_pose_of_a_motion_puts_a_box_inside_the_reach_of_the_part_that_covers_it() {
        let x = DVec3::new(0.7, -1.1, 0.4);
        let h = DVec3::new(0.3, 0.2, 0.1);
        for m in motions() {
            let pm = PlanarMotion::new(&m, 1e-9).expect("planar parts");
            for i in 0..=2000 {
                let s = i as f64 / 2000.0;
                let pose = m.pose(s);
                let part = &pm.parts()[pm.part_at(s)];
                let f = &pm.frames()[part.frame];
                let mut path = Vec::new();
                let (w0, w1) = part.path_into(f, x, &mut path);
                let (r, hw) = part.extents(f, h);
                // The centre on the path and in the slab; every corner within r and hw.
                let y = f.apply(pose.transform_point3(x));
                let d = to_path(&path, y.truncate());
                assert!(
                    d <= 1e-9 + part.drift,
                    "{m}: s = {s}: centre {d} off its path"
                );
                assert!(y.z >= w0 - 1e-9 && y.z <= w1 + 1e-9, "{m}: s = {s}: w");
                for k in 0..8 {
                    let sgn = |b: usize| if k & b == 0 { -1.0 } else { 1.0 };
                    let corner = x + DVec3::new(sgn(1) * h.x, sgn(2) * h.y, sgn(4) * h.z);
                    let q = f.apply(pose.transform_point3(corner));
                    assert!(
                        (q - y).truncate().length() <= r + 1e-9,
                        "{m}: corner radius"
                    );
                    assert!((q.z - y.z).abs() <= hw + 1e-9, "{m}: corner w");
                }
            }
        }
    }

    #[test]
    fn the_extents_are_tight_a_corner_reaches_them() {
        let m = Motion::rotation_deg(DVec3::new(1.0, 2.0, 3.0), DVec3::ONE, 0.0, 25.0).unwrap();
        let pm = PlanarMotion::new(&m, 1e-9).unwrap();
        let (part, f) = (&pm.parts()[0], &pm.frames()[0]);
        let h = DVec3::new(0.3, 0.2, 0.1);
        let (r, hw) = part.extents(f, h);
        let (mut rmax, mut wmax) = (0.0f64, 0.0f64);
        for k in 0..8 {
            let sgn = |b: usize| if k & b == 0 { -1.0 } else { 1.0 };
            let q = f.rot * DVec3::new(sgn(1) * h.x, sgn(2) * h.y, sgn(4) * h.z);
            rmax = rmax.max(q.truncate().length());
            wmax = wmax.max(q.z.abs());
        }
        assert!((r - rmax).abs() < 1e-15 && (hw - wmax).abs() < 1e-15);
        assert!(r < h.length() - 1e-3, "tighter than the half-diagonal");
    }

    #[test]
    fn frames_are_right_handed_and_grid_axes_keep_their_grid_frame() {
        for w in [
            DVec3::new(1.0, 2.0, 3.0).normalize(),
            DVec3::new(-0.2, 0.0, 1.0).normalize(),
            DVec3::X,
            DVec3::Y,
            DVec3::Z,
        ] {
            let f = Frame::about(w);
            let (u, v, ww) = (f.rot.row(0), f.rot.row(1), f.rot.row(2));
            assert!((u.cross(v) - ww).length() < 1e-15 && (ww - w).length() < 1e-15);
        }
        let rz = Motion::rotation_deg(DVec3::NEG_Z, DVec3::ONE, 0.0, 30.0).unwrap();
        assert_eq!(PlanarMotion::new(&rz, 1e-9).unwrap().grid_axis(), Some(2));
        let t = Motion::translation(vec![DVec3::ZERO, DVec3::new(1.0, 2.0, 0.0)]).unwrap();
        assert_eq!(PlanarMotion::new(&t, 1e-9).unwrap().grid_axis(), Some(2));
        // An axis off z by 1e-7 rad is not taken as z: its frame is its own.
        let near_z =
            Motion::rotation_deg(DVec3::new(1e-7, 0.0, 1.0), DVec3::ONE, 0.0, 30.0).unwrap();
        let pm = PlanarMotion::new(&near_z, 1e-9).unwrap();
        assert_eq!(pm.grid_axis(), None);
        assert!(
            pm.frames()[0]
                .w()
                .cross(DVec3::new(1e-7, 0.0, 1.0).normalize())
                .length()
                < 1e-15
        );
        let skew = Motion::rotation_deg(DVec3::new(1.0, 1.0, 0.0), DVec3::ONE, 0.0, 30.0).unwrap();
        let pm = PlanarMotion::new(&skew, 1e-9).unwrap();
        assert_eq!((pm.grid_axis(), pm.frames().len()), (None, 1));
        // A keyframe segment that turns while it moves across its axis has no planar part.
        let k = Motion::keyframes(vec![
            DAffine3::IDENTITY,
            DAffine3::from_rotation_translation(DQuat::from_rotation_z(0.3), DVec3::X),
        ])
        .unwrap();
        assert!(PlanarMotion::new(&k, 1e-9).is_none());
    }
}

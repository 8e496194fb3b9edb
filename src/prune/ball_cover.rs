//! Distance-ball certificates of a boundary cell under a rotation: samples on a lattice over the
//! cell, each with the radius of a ball proved inside E at every pose (or outside at one pose),
//! and the cell's sub-boxes that those balls cover.
//!
//! **Samples.** For a lattice point x, [`SweepTables::ball_radii`] gives the radius L of a ball
//! about x of which every point stays inside E all along (x starts inside, and the closed-form
//! lower bound of the distance from its arc to ∂E is L: the moved x is at depth ≥ L at every
//! pose and the motion is rigid), or the radius d of a ball of which every point is outside E at
//! the start, the end or half-way (x is outside at distance d there). Radii are capped at the
//! cell's diagonal (no larger ball covers more of the cell) and reduced by the contact tolerance.
//!
//! **Cover.** The cell is a box of the lattice (2^levels steps per axis; a planar grid's cell is
//! a section, one layer). A box is split into m^d micro-boxes (m = [`MICRO`]); a micro-box is
//! proved inside when its farthest point from some sample's centre is nearer than that sample's
//! inside radius (the closed micro-box lies in the open ball), outside likewise. The samples
//! tried are the box's corners and its parent's. A box whose micro-boxes are all inside (or all
//! outside) is decided; otherwise it is halved along every axis of the cell and its halves are
//! decided the same way, down to `levels`; at the last level its micro-boxes proved inside count
//! towards the certified volume, those proved outside towards the outside volume, and the rest
//! is undecided. A cell is kept when every box of it was decided inside. Neighbouring cells of a
//! block share the samples on their common faces ([`Samples`]).
//!
//! Why it pays against the swept box tests of [`crate::prune::certify`]: a box test decides a
//! sub-box only when the whole region it sweeps misses ∂E, so the undecided band is about a
//! sub-box thick; balls about lattice points reach up to the boundary of U, and the union of the
//! corners' balls leaves a band of about a fifth of the lattice step uncovered (for a plane
//! boundary, a point at height h under the nearest corner at height h + δ and lateral offset s is
//! covered when s² ≤ h² + 2hδ), so the same certified volume needs a coarser lattice.

use std::collections::HashMap;

use glam::DVec3;

use crate::geom::motion::Motion;
use crate::geom::pmc::MeshSolid;
use crate::geom::sweep_margin::{BallRadii, SweepTables};

/// Micro-boxes per axis of each box, for the cover test (measured on the oblique bracket at
/// voxel 0.5, 2 levels: 4 → −3.76% of V∞ in 4.5 CPU s, 8 → −2.78% in 6.8 s, 16 → −2.30% in
/// 23.5 s).
pub const MICRO: usize = 8;

/// The ball certificates of one envelope under one rotation.
pub struct BallCover<'a> {
    solid: &'a MeshSolid,
    motion: &'a Motion,
    tables: SweepTables,
    tol: f64,
    /// A wrong method, for the tests to catch: the start pose's distance as the inside radius.
    #[cfg(test)]
    start_only: bool,
}

/// What the cover of one cell proved.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cover {
    /// Volume proved inside U.
    pub inside: f64,
    /// Volume proved outside U.
    pub outside: f64,
    /// Lattice samples evaluated.
    pub samples: u64,
    /// Boxes of the last level left (partly) undecided.
    pub leaves: u64,
    /// Whether every point of the cell was proved inside.
    pub all_in: bool,
}

/// One sample: its point and its radii.
#[derive(Clone, Copy)]
struct Ball {
    x: DVec3,
    r: BallRadii,
}

/// Samples shared by the cells of one grid decided with the same levels (so the same lattice
/// and the same cap): keyed by their lattice point over the whole grid, so that a point on the
/// face between two boundary cells is evaluated once.
#[derive(Default)]
pub struct Samples {
    map: HashMap<u64, Ball>,
}

/// Decided boxes, as `(min, max, inside)`.
type Boxes = Vec<(DVec3, DVec3, bool)>;

/// The lattice of one cell: corner, step, samples evaluated so far, and where decided boxes are
/// listed (tests).
struct Lattice<'b> {
    min: DVec3,
    step: DVec3,
    cap: f64,
    seen: &'b mut Samples,
    offset: [u64; 3],
    planar: bool,
    boxes: Option<&'b mut Boxes>,
}

impl<'a> BallCover<'a> {
    /// The certificates of containment in `solid` under `motion` with contact tolerance `tol`,
    /// or `None` where `motion` is not a rotation.
    pub fn new(solid: &'a MeshSolid, motion: &'a Motion, tol: f64) -> Option<Self> {
        if !matches!(motion, Motion::Rotation { .. }) {
            return None;
        }
        Some(Self {
            solid,
            motion,
            tables: SweepTables::new(solid, motion),
            tol,
            #[cfg(test)]
            start_only: false,
        })
    }

    /// The radii of the balls about `x` (capped at `cap`).
    pub fn radii(&self, x: DVec3, cap: f64) -> BallRadii {
        #[cfg(test)]
        if self.start_only {
            let scale = self.solid.bounds().size().max_element();
            let y0 = self.motion.pose(0.0).transform_point3(x);
            let (d, inside) = self.tables.signed(self.solid, y0, scale);
            let r = (d - self.tol).clamp(0.0, cap);
            return if inside {
                BallRadii {
                    inside: r,
                    outside: 0.0,
                }
            } else {
                BallRadii {
                    inside: 0.0,
                    outside: r,
                }
            };
        }
        self.tables
            .ball_radii(self.solid, self.motion, x, cap, self.tol)
            .unwrap_or_default()
    }

    /// Decide the cell of centre `c` and half-extents `h` (h.z = 0 for a planar grid's section)
    /// down to `levels` halvings.
    pub fn cover(&self, c: DVec3, h: DVec3, planar: bool, levels: u32) -> Cover {
        self.cover_into(
            (c, h),
            planar,
            levels,
            None,
            (&mut Samples::default(), [0; 3]),
        )
    }

    /// [`BallCover::cover`] of the cell at grid coordinates `cell`, with the samples of its
    /// neighbours decided before (same grid, same `levels`) taken from `samples`.
    pub fn cover_shared(
        &self,
        (c, h): (DVec3, DVec3),
        planar: bool,
        levels: u32,
        cell: [usize; 3],
        samples: &mut Samples,
    ) -> Cover {
        let n = 1u64 << levels;
        let offset = cell.map(|i| i as u64 * n);
        self.cover_into((c, h), planar, levels, None, (samples, offset))
    }

    /// [`BallCover::cover`], also listing every box it decided as `(min, max, inside)` (for
    /// tests: every point of an inside box must stay inside, every point of an outside box
    /// must leave).
    pub fn cover_boxes(&self, c: DVec3, h: DVec3, planar: bool, levels: u32) -> (Cover, Boxes) {
        let mut boxes = Vec::new();
        let cover = self.cover_into(
            (c, h),
            planar,
            levels,
            Some(&mut boxes),
            (&mut Samples::default(), [0; 3]),
        );
        (cover, boxes)
    }

    /// The cover of the cell (c, h), listing decided boxes to `boxes`, with the samples `seen`
    /// keyed by lattice point plus `offset` (the cell's first lattice point over the grid).
    fn cover_into(
        &self,
        (c, h): (DVec3, DVec3),
        planar: bool,
        levels: u32,
        boxes: Option<&mut Boxes>,
        (seen, offset): (&mut Samples, [u64; 3]),
    ) -> Cover {
        let n = 1u32 << levels;
        let mut lat = Lattice {
            min: c - h,
            step: 2.0 * h / n as f64,
            cap: 2.0 * h.length(),
            seen,
            offset,
            planar,
            boxes,
        };
        let mut out = Cover {
            all_in: true,
            ..Cover::default()
        };
        self.visit(&mut lat, [0, 0, 0], n, &[], levels, &mut out);
        out
    }

    fn sample(&self, lat: &mut Lattice, p: [u32; 3], out: &mut Cover) -> Ball {
        let g = [0, 1, 2].map(|a| lat.offset[a] + p[a] as u64);
        let key = (g[0] << 42) | (g[1] << 21) | g[2];
        if let Some(b) = lat.seen.map.get(&key) {
            return *b;
        }
        out.samples += 1;
        let x = lat.min + lat.step * DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let b = Ball {
            x,
            r: self.radii(x, lat.cap),
        };
        lat.seen.map.insert(key, b);
        b
    }

    /// Decide the box of lattice corner `lo` and `size` steps per axis, `levels` more halvings;
    /// `parent`: the samples at its parent's corners.
    fn visit(
        &self,
        lat: &mut Lattice,
        lo: [u32; 3],
        size: u32,
        parent: &[Ball],
        levels: u32,
        out: &mut Cover,
    ) {
        let corners = if lat.planar { 4 } else { 8 };
        let mut balls = [Ball {
            x: DVec3::ZERO,
            r: BallRadii::default(),
        }; 16];
        for (k, b) in balls[..corners].iter_mut().enumerate() {
            let p = [
                lo[0] + size * (k as u32 & 1),
                lo[1] + size * ((k as u32 >> 1) & 1),
                lo[2] + size * ((k as u32 >> 2) & 1),
            ];
            *b = self.sample(lat, p, out);
        }
        let np = parent.len().min(16 - corners);
        balls[corners..corners + np].copy_from_slice(&parent[..np]);
        let balls = &balls[..corners + np];
        let min = lat.min + lat.step * DVec3::new(lo[0] as f64, lo[1] as f64, lo[2] as f64);
        let ext = lat.step * size as f64;
        let max = min + ext;
        let vol = if lat.planar {
            ext.x * ext.y
        } else {
            ext.x * ext.y * ext.z
        };
        let last = levels == 0 || size == 1;
        let (nin, nout, total) = micro_cover(
            balls,
            min,
            max,
            lat.planar,
            last,
            if last { lat.boxes.as_deref_mut() } else { None },
        );
        if nin == total {
            out.inside += vol;
            if let (Some(b), false) = (lat.boxes.as_deref_mut(), last) {
                b.push((min, max, true));
            }
            return;
        }
        if nout == total {
            out.outside += vol;
            out.all_in = false;
            if let (Some(b), false) = (lat.boxes.as_deref_mut(), last) {
                b.push((min, max, false));
            }
            return;
        }
        if last {
            let mv = vol / total as f64;
            out.inside += nin as f64 * mv;
            out.outside += nout as f64 * mv;
            out.leaves += 1;
            out.all_in = false;
            return;
        }
        let half = size / 2;
        let mut own = [balls[0]; 8];
        own[..corners].copy_from_slice(&balls[..corners]);
        let own = &own[..corners];
        let kz = if lat.planar { 1 } else { 2 };
        for dz in 0..kz {
            for dy in 0..2 {
                for dx in 0..2 {
                    let clo = [lo[0] + dx * half, lo[1] + dy * half, lo[2] + dz * half];
                    self.visit(lat, clo, half, own, levels - 1, out);
                }
            }
        }
    }
}

/// The squared farthest distance from `x` to the box [min, max].
fn farthest2(x: DVec3, min: DVec3, max: DVec3) -> f64 {
    (x - min).abs().max((max - x).abs()).length_squared()
}

/// Of the micro-boxes of [min, max] (m per axis, one layer when `planar`): how many lie in an
/// inside ball, how many in an outside ball, and how many there are; with `boxes`, each decided
/// micro-box is listed (the whole box where one ball decides it). Without `counts` the scan
/// stops once the box is known to be neither all inside nor all outside (then the counts
/// returned are only below the total).
fn micro_cover(
    balls: &[Ball],
    min: DVec3,
    max: DVec3,
    planar: bool,
    counts: bool,
    mut boxes: Option<&mut Boxes>,
) -> (usize, usize, usize) {
    let mz = if planar { 1 } else { MICRO };
    let total = MICRO * MICRO * mz;
    // The balls with a radius, as (centre, squared radius), inside ones and outside ones.
    let (mut ins, mut outs) = ([(DVec3::ZERO, 0.0); 16], [(DVec3::ZERO, 0.0); 16]);
    let (mut ni, mut no) = (0, 0);
    for b in balls {
        if b.r.inside > 0.0 {
            ins[ni] = (b.x, b.r.inside * b.r.inside);
            ni += 1;
        } else if b.r.outside > 0.0 {
            outs[no] = (b.x, b.r.outside * b.r.outside);
            no += 1;
        }
    }
    let (ins, outs) = (&ins[..ni], &outs[..no]);
    let mut whole = |inside: bool| {
        if let Some(b) = boxes.as_deref_mut() {
            b.push((min, max, inside));
        }
    };
    if ins.iter().any(|&(x, r2)| farthest2(x, min, max) < r2) {
        whole(true);
        return (total, 0, total);
    }
    if outs.iter().any(|&(x, r2)| farthest2(x, min, max) < r2) {
        whole(false);
        return (0, total, total);
    }
    if ins.is_empty() && outs.is_empty() {
        return (0, 0, total);
    }
    let d = (max - min) / MICRO as f64;
    let (mut nin, mut nout) = (0, 0);
    for k in 0..mz {
        for j in 0..MICRO {
            for i in 0..MICRO {
                let a = min + d * DVec3::new(i as f64, j as f64, k as f64);
                let b = if planar {
                    DVec3::new(a.x + d.x, a.y + d.y, a.z)
                } else {
                    a + d
                };
                if ins.iter().any(|&(x, r2)| farthest2(x, a, b) < r2) {
                    nin += 1;
                    if let Some(out) = boxes.as_deref_mut() {
                        out.push((a, b, true));
                    }
                } else if outs.iter().any(|&(x, r2)| farthest2(x, a, b) < r2) {
                    nout += 1;
                    if let Some(out) = boxes.as_deref_mut() {
                        out.push((a, b, false));
                    }
                }
                let seen = i + MICRO * (j + MICRO * k) + 1;
                if !counts && nin < seen && nout < seen {
                    // Some micro-box is not inside and some is not outside: mixed.
                    return (nin, nout, total);
                }
            }
        }
    }
    (nin, nout, total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Solid;
    use crate::geom::pmc::PmcMethod;
    use crate::geom::trajectory::trajectory_meets_surface;

    fn bracket() -> MeshSolid {
        let m = crate::geom::load_mesh(concat!(env!("CARGO_MANIFEST_DIR"), "/data/bracket.obj"))
            .expect("bracket mesh");
        MeshSolid::new(&m, PmcMethod::Auto).expect("closed")
    }

    struct Rng(u64);
    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The exact reference: the point starts inside and its arc never meets the surface.
    fn stays(solid: &MeshSolid, m: &Motion, x: DVec3) -> bool {
        solid.contains(m.pose(0.0).transform_point3(x)) && !trajectory_meets_surface(solid, m, x)
    }

    /// Every decided box of cells around the surface, sampled at its corners, edge and face
    /// midpoints, centre and random interior points: (points checked, points on the wrong side,
    /// inside volume, outside volume).
    fn check(
        cover: &BallCover,
        solid: &MeshSolid,
        m: &Motion,
        seed: u64,
    ) -> (usize, usize, f64, f64) {
        // Cells from one stream, sample points from another: the cells do not depend on how
        // many boxes were decided.
        let mut rng = Rng(seed);
        let mut pick = Rng(seed ^ 0x9e37_79b9_7f4a_7c15);
        let bvh = solid.bvh();
        let (mut n, mut bad, mut vin, mut vout) = (0, 0, 0.0, 0.0);
        for _ in 0..16 {
            // A cell about a random triangle's random point.
            let t = bvh.tris[(rng.unit() * bvh.tris.len() as f64) as usize % bvh.tris.len()];
            let (a, b) = (rng.unit(), rng.unit());
            let (a, b) = if a + b > 1.0 {
                (1.0 - a, 1.0 - b)
            } else {
                (a, b)
            };
            let p = t[0] + a * (t[1] - t[0]) + b * (t[2] - t[0]);
            let e = 0.8 + 0.8 * rng.unit();
            let c = p + DVec3::new(rng.unit() - 0.5, rng.unit() - 0.5, rng.unit() - 0.5) * e;
            let h = DVec3::splat(0.5 * e);
            let (got, boxes) = cover.cover_boxes(c, h, false, 2);
            vin += got.inside;
            vout += got.outside;
            for (lo, hi, inside) in boxes {
                let mut pts = Vec::new();
                for k in 0..27 {
                    let f = |d: usize| [0.0, 0.5, 1.0][d];
                    let w = DVec3::new(f(k % 3), f((k / 3) % 3), f(k / 9));
                    pts.push(lo + (hi - lo) * w);
                }
                for _ in 0..2 {
                    let w = DVec3::new(pick.unit(), pick.unit(), pick.unit());
                    pts.push(lo + (hi - lo) * w);
                }
                for x in pts {
                    n += 1;
                    if stays(solid, m, x) != inside {
                        bad += 1;
                    }
                }
            }
        }
        (n, bad, vin, vout)
    }

    #[test]
    fn every_point_of_a_box_the_balls_decide_is_on_the_side_the_exact_arc_test_finds() {
        let solid = bracket();
        let b = solid.bounds();
        let mid = 0.5 * (b.min + b.max);
        let tol = 1e-9 * b.size().max_element();
        let motions = [
            // Oblique, about the centre; oblique about an off-centre pivot, the other way and
            // not from rest; about a grid axis through a corner of the bounds.
            Motion::rotation_deg(DVec3::new(0.35, -0.45, 0.82), mid, 0.0, 25.0).unwrap(),
            Motion::rotation_deg(DVec3::new(-0.7, 0.2, 0.4), b.min, 10.0, -30.0).unwrap(),
            Motion::rotation_deg(DVec3::Z, b.max, 0.0, 40.0).unwrap(),
        ];
        for (i, m) in motions.iter().enumerate() {
            let cover = BallCover::new(&solid, m, tol).expect("a rotation");
            let (n, bad, vin, vout) = check(&cover, &solid, m, 11 + i as u64);
            assert_eq!(bad, 0, "motion {i}: {bad} of {n} points on the wrong side");
            assert!(n > 2000, "motion {i}: only {n} points checked");
            assert!(
                vin > 0.0 && vout > 0.0,
                "motion {i}: inside {vin}, outside {vout}"
            );
            // A wrong method: balls of the start pose's distance, as if the part did not move.
            let wrong = BallCover {
                start_only: true,
                ..BallCover::new(&solid, m, tol).expect("a rotation")
            };
            let (nw, bad, _, _) = check(&wrong, &solid, m, 11 + i as u64);
            eprintln!(
                "motion {i}: {n} points, inside {vin:.3}, outside {vout:.3}; start-pose balls: {bad} of {nw} wrong"
            );
            let n = nw;
            assert!(
                bad > 0,
                "motion {i}: the start-pose balls were not caught ({n} points)"
            );
        }
    }

    #[test]
    fn the_cover_of_a_cell_deep_inside_or_far_outside_is_decided_whole() {
        let solid = bracket();
        let b = solid.bounds();
        let m = Motion::rotation_deg(DVec3::Z, 0.5 * (b.min + b.max), 0.0, 1.0).unwrap();
        let cover = BallCover::new(&solid, &m, 1e-9).expect("a rotation");
        let far = cover.cover(b.max + DVec3::splat(5.0), DVec3::splat(0.25), false, 3);
        assert_eq!(far.outside, 0.125);
        assert!(!far.all_in);
        assert!(far.samples <= 8);
    }
}

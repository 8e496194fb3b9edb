//! Certified (`inner`) cells of containment under a motion: an octree over the grid, every box
//! decided by whether the region it sweeps meets the envelope's surface, refined to sub-cells at
//! the boundary.
//!
//! A box is *clear* when the region it sweeps under the motion never meets ∂E. A box is
//! connected and each of its points moves continuously, so a clear box lies wholly on one side of
//! ∂E at every pose: all of it is inside E all along iff its centre is inside at the first pose,
//! and all of it is outside otherwise. Blocks of cells are tested first and split where they are
//! not clear, down to the cells; a cell that is not clear is split into 2^d sub-cells, down to
//! [`SUBCELL_LEVELS`] levels. A cell is kept when every part of it is decided inside, which
//! certifies every point of it; the certified volume also counts the inside sub-cells of the
//! boundary cells (a finer certified set), the outside volume what was proved to leave E, and
//! what is left after the last level is undecided: the exact maximal element's volume lies
//! between the certified volume and the certified plus undecided volume.
//!
//! The swept test is [`PlanarMotion::box_clear`] (exact swept slab against the triangles) for
//! rotations about a grid axis and translations across it, and otherwise the ball of the box's
//! half-diagonal by certified sphere tracing ([`crate::geom::trajectory::ball_sweep_clear`]).
//!
//! Under a planar motion a boundary cell's swept-slab test collects every triangle in its reach,
//! and its sub-cells (and their probes) test only those, passing their own lists down: a sub-box
//! sweeps inside its box's region (its centre's path stays within the distance between the
//! centres, and that distance plus its half-diagonal is at most the box's), so no triangle out of
//! the box's reach can be in the sub-box's. The answers are those of the whole mesh
//! (`planar_sweep`'s tests compare them); on the rocker arm this takes the inner time from 55.7 s
//! to 22.9 s at 256 voxels.

use glam::{DAffine3, DVec3};
use rayon::prelude::*;

use crate::geom::motion::Motion;
use crate::geom::planar_sweep::{PlanarMotion, SlabSweep, Sweep as SlabVerdict};
use crate::geom::pmc::MeshSolid;
use crate::geom::trajectory::{ball_sweep_clear, has_exact_test, trajectory_meets_surface};
use crate::geom::{GridSpec, Solid};

/// Levels of sub-cells below a grid cell at the boundary: down to 1/8 of the cell's edge.
pub const SUBCELL_LEVELS: u32 = 3;

/// Cells along each axis of the blocks handed to threads (the octree's roots).
const BLOCK: usize = 16;

/// Poses at which a box that is not clear is probed for lying wholly outside E.
const PROBE_POSES: usize = 16;

/// The result of a certified classification.
#[derive(Clone, Debug)]
pub struct Certified {
    /// Cells of which every point satisfies the constraint (and selected by the mask).
    pub cells: Vec<bool>,
    /// Volume proved inside: the kept cells plus the inside sub-cells of boundary cells.
    pub certified_volume: f64,
    /// Volume proved outside.
    pub outside_volume: f64,
    /// Volume neither proved inside nor outside at the finest level.
    pub undecided_volume: f64,
    /// Which swept test decided the boxes: `swept_slab` or `swept_ball`.
    pub test: &'static str,
}

/// How boxes are decided.
enum Sweep<'a> {
    Slab(SlabSweep<'a>),
    Ball,
}

/// A box test's answer: clear, or not, and then whether halving the box along every axis (not
/// only across a planar motion's axis) could help.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Verdict {
    Clear,
    Meets { split_axis: bool },
}

/// The octree classifier of one envelope and motion.
pub struct Certifier<'a> {
    envelope: &'a MeshSolid,
    motion: &'a Motion,
    sweep: Sweep<'a>,
    tol: f64,
    levels: u32,
    exact_centre: bool,
    start: DAffine3,
    probes: Vec<DAffine3>,
}

#[derive(Default, Clone, Copy)]
struct Tally {
    inside: f64,
    outside: f64,
}

impl<'a> Certifier<'a> {
    /// The classifier for points that must stay inside `envelope` under `motion`, refining
    /// boundary cells `levels` times.
    pub fn new(envelope: &'a MeshSolid, motion: &'a Motion, levels: u32) -> Self {
        let tol = 1e-9 * envelope.bounds().size().max_element();
        let sweep = match PlanarMotion::new(motion, tol) {
            Some(p) => Sweep::Slab(SlabSweep::new(p, envelope.bvh(), tol)),
            None => Sweep::Ball,
        };
        Self {
            envelope,
            motion,
            sweep,
            tol,
            levels,
            exact_centre: has_exact_test(motion),
            start: motion.pose(0.0),
            probes: (0..PROBE_POSES)
                .map(|j| motion.pose(j as f64 / (PROBE_POSES - 1) as f64))
                .collect(),
        }
    }

    /// The name of the swept test that certifies cells under `motion` for `envelope`, without
    /// building the test.
    pub fn test_for(envelope: &MeshSolid, motion: &Motion) -> &'static str {
        let tol = 1e-9 * envelope.bounds().size().max_element();
        match PlanarMotion::new(motion, tol) {
            Some(_) => "swept_slab",
            None => "swept_ball",
        }
    }

    /// The name of the swept test used.
    pub fn test(&self) -> &'static str {
        match self.sweep {
            Sweep::Slab(_) => "swept_slab",
            Sweep::Ball => "swept_ball",
        }
    }

    /// Whether the box of centre `c` and half-extents `h` sweeps clear of ∂E.
    pub fn clear(&self, c: DVec3, h: DVec3) -> bool {
        self.test_box(c, h) == Verdict::Clear
    }

    fn test_box(&self, c: DVec3, h: DVec3) -> Verdict {
        match &self.sweep {
            Sweep::Slab(p) => verdict_of(p.box_test(c, h)),
            Sweep::Ball => {
                if ball_sweep_clear(self.envelope, self.motion, c, h.length()) {
                    Verdict::Clear
                } else {
                    Verdict::Meets { split_axis: true }
                }
            }
        }
    }

    /// The axis a planar motion keeps (halved only where a slanted face is in reach).
    fn kept_axis(&self) -> Option<usize> {
        match &self.sweep {
            Sweep::Slab(p) => Some(p.motion().axis()),
            Sweep::Ball => None,
        }
    }

    /// Whether at one of [`PROBE_POSES`] poses the whole box lies outside E (its disc times slab
    /// under a planar motion, its ball otherwise, clear of ∂E with the centre outside), so every
    /// point of it leaves E: the box is proved infeasible.
    ///
    /// With `candidates` (the triangles in reach of a box containing this one, under a planar
    /// motion), the swept and at-rest tests look at those only: the centre's path and the box at
    /// every pose lie inside the region the containing box sweeps.
    fn leaves_somewhere(&self, c: DVec3, h: DVec3, candidates: Option<&[u32]>) -> bool {
        if let (Sweep::Slab(p), Some(cands)) = (&self.sweep, candidates) {
            if p.box_test_among(c, DVec3::ZERO, cands, None) == SlabVerdict::Clear && self.inside(c)
            {
                return false; // the centre stays inside
            }
            return self.probes.iter().any(|pose| {
                let y = pose.transform_point3(c);
                p.box_test_at_rest_among(y, h, cands) == SlabVerdict::Clear
                    && !self.envelope.contains(y)
            });
        }
        if self.exact_centre
            && !trajectory_meets_surface(self.envelope, self.motion, c)
            && self.inside(c)
        {
            return false; // the centre stays inside: no pose can put the whole box outside
        }
        self.probes.iter().any(|pose| {
            let y = pose.transform_point3(c);
            let clear = match &self.sweep {
                Sweep::Slab(p) => p.box_test_at_rest(y, h) == SlabVerdict::Clear,
                Sweep::Ball => self.envelope.bvh().distance(y) > h.length() + self.tol,
            };
            clear && !self.envelope.contains(y)
        })
    }

    fn inside(&self, c: DVec3) -> bool {
        self.envelope.contains(self.start.transform_point3(c))
    }

    /// Classify the cells of `spec` selected by `mask`.
    pub fn classify(&self, spec: &GridSpec, mask: &[bool]) -> Certified {
        let d = spec.dims;
        let planar = spec.is_planar();
        let nb = [
            d[0].div_ceil(BLOCK),
            d[1].div_ceil(BLOCK),
            d[2].div_ceil(BLOCK),
        ];
        let blocks: Vec<(Vec<usize>, Tally)> = (0..nb[0] * nb[1] * nb[2])
            .into_par_iter()
            .map(|b| {
                let (bi, bj, bk) = (b % nb[0], (b / nb[0]) % nb[1], b / (nb[0] * nb[1]));
                let lo = [bi * BLOCK, bj * BLOCK, bk * BLOCK];
                let hi = [
                    (lo[0] + BLOCK).min(d[0]),
                    (lo[1] + BLOCK).min(d[1]),
                    (lo[2] + BLOCK).min(d[2]),
                ];
                let mut kept = Vec::new();
                let mut tally = Tally::default();
                let any = (lo[2]..hi[2]).any(|k| {
                    (lo[1]..hi[1]).any(|j| (lo[0]..hi[0]).any(|i| mask[spec.index(i, j, k)]))
                });
                if any {
                    self.block(spec, planar, mask, lo, hi, &mut kept, &mut tally);
                }
                (kept, tally)
            })
            .collect();
        let mut cells = vec![false; spec.len()];
        let mut tally = Tally::default();
        for (kept, t) in blocks {
            for i in kept {
                cells[i] = true;
            }
            tally.inside += t.inside;
            tally.outside += t.outside;
        }
        let total = mask.iter().filter(|&&m| m).count() as f64 * spec.cell_volume();
        Certified {
            cells,
            certified_volume: tally.inside,
            outside_volume: tally.outside,
            undecided_volume: (total - tally.inside - tally.outside).max(0.0),
            test: self.test(),
        }
    }

    /// The box of cells [lo, hi) as centre and half-extents (a planar grid's boxes are sections).
    fn cell_box(spec: &GridSpec, planar: bool, lo: [usize; 3], hi: [usize; 3]) -> (DVec3, DVec3) {
        let a = spec.spacing;
        let min = spec.origin + DVec3::new(lo[0] as f64, lo[1] as f64, lo[2] as f64) * a;
        let max = spec.origin + DVec3::new(hi[0] as f64, hi[1] as f64, hi[2] as f64) * a;
        let mut c = 0.5 * (min + max);
        let mut h = 0.5 * (max - min);
        if planar {
            c.z = spec.center(0, 0, 0).z;
            h.z = 0.0;
        }
        (c, h)
    }

    #[allow(clippy::too_many_arguments)]
    fn block(
        &self,
        spec: &GridSpec,
        planar: bool,
        mask: &[bool],
        lo: [usize; 3],
        hi: [usize; 3],
        kept: &mut Vec<usize>,
        tally: &mut Tally,
    ) {
        let (c, h) = Self::cell_box(spec, planar, lo, hi);
        let single = (0..3).all(|a| hi[a] - lo[a] == 1);
        let verdict = self.test_box(c, h);
        // A box decided as a whole: every selected cell in it inside (kept) or outside.
        let mut decide = |inside: bool| {
            let v = spec.cell_volume();
            for k in lo[2]..hi[2] {
                for j in lo[1]..hi[1] {
                    for i in lo[0]..hi[0] {
                        let idx = spec.index(i, j, k);
                        if !mask[idx] {
                            continue;
                        }
                        if inside {
                            kept.push(idx);
                            tally.inside += v;
                        } else {
                            tally.outside += v;
                        }
                    }
                }
            }
        };
        if verdict == Verdict::Clear {
            decide(self.inside(c));
            return;
        }
        if self.leaves_somewhere(c, h, None) {
            decide(false);
            return;
        }
        if single {
            let idx = spec.index(lo[0], lo[1], lo[2]);
            if mask[idx] {
                // The triangles in reach of the cell: its sub-cells need test only those.
                let mut near = Vec::new();
                let verdict = match &self.sweep {
                    Sweep::Slab(p) if self.levels > 1 => {
                        verdict_of(p.box_test_collect(c, h, &mut near))
                    }
                    _ => verdict,
                };
                let candidates = matches!(self.sweep, Sweep::Slab(_)) && self.levels > 1;
                let split_axis = matches!(verdict, Verdict::Meets { split_axis: true });
                let (t, all_in) = self.split(
                    c,
                    h,
                    planar,
                    split_axis,
                    self.levels,
                    candidates.then_some(&near[..]),
                );
                if all_in {
                    kept.push(idx);
                }
                tally.inside += t.inside;
                tally.outside += t.outside;
            }
            return;
        }
        let halves = |a: usize| -> Vec<(usize, usize)> {
            if hi[a] - lo[a] > 1 {
                let m = lo[a] + (hi[a] - lo[a]) / 2;
                vec![(lo[a], m), (m, hi[a])]
            } else {
                vec![(lo[a], hi[a])]
            }
        };
        for &(k0, k1) in &halves(2) {
            for &(j0, j1) in &halves(1) {
                for &(i0, i1) in &halves(0) {
                    self.block(spec, planar, mask, [i0, j0, k0], [i1, j1, k1], kept, tally);
                }
            }
        }
    }

    /// Decide the halves of a box that is not clear, `level` more times (across every axis,
    /// or only across a planar motion's axis when `split_axis` is false); whether all of it was
    /// proved inside.
    /// `candidates`: the triangles in reach of the box, where the swept-slab test found them
    /// (its sub-boxes test only those), or `None` to test against the whole mesh.
    fn split(
        &self,
        c: DVec3,
        h: DVec3,
        planar: bool,
        split_axis: bool,
        level: u32,
        candidates: Option<&[u32]>,
    ) -> (Tally, bool) {
        let mut t = Tally::default();
        if level == 0 {
            return (t, false);
        }
        // Which axes are halved.
        let mut halve = [true, true, !planar];
        if let (Some(k), false) = (self.kept_axis(), split_axis) {
            halve[k] = false;
        }
        let q = DVec3::new(
            if halve[0] { 0.5 * h.x } else { h.x },
            if halve[1] { 0.5 * h.y } else { h.y },
            if halve[2] { 0.5 * h.z } else { h.z },
        );
        let v = if planar {
            4.0 * q.x * q.y
        } else {
            8.0 * q.x * q.y * q.z
        };
        let mut all_in = true;
        // Clear children all contain the parent's centre, so their union is connected and
        // misses ∂E: they lie on one side, found once.
        let mut side: Option<bool> = None;
        let mut near = Vec::new();
        for s in 0..8usize {
            if (0..3).any(|a| !halve[a] && s & (1 << a) != 0) {
                continue;
            }
            let off = |a: usize| {
                if !halve[a] {
                    0.0
                } else if s & (1 << a) == 0 {
                    -q[a]
                } else {
                    q[a]
                }
            };
            let cc = c + DVec3::new(off(0), off(1), off(2));
            // Below the last level nothing is split: a first triangle in reach decides.
            let verdict = match (&self.sweep, candidates) {
                (Sweep::Slab(p), Some(cands)) => {
                    near.clear();
                    verdict_of(p.box_test_among(cc, q, cands, (level > 1).then_some(&mut near)))
                }
                _ => self.test_box(cc, q),
            };
            match verdict {
                Verdict::Clear => {
                    if *side.get_or_insert_with(|| self.inside(cc)) {
                        t.inside += v;
                    } else {
                        t.outside += v;
                        all_in = false;
                    }
                }
                Verdict::Meets { split_axis } => {
                    if level == 1 {
                        // The last level: nothing below to find inside; left undecided.
                        all_in = false;
                    } else if self.leaves_somewhere(cc, q, candidates.map(|_| &near[..])) {
                        t.outside += v;
                        all_in = false;
                    } else {
                        let (sub, a) = self.split(
                            cc,
                            q,
                            planar,
                            split_axis,
                            level - 1,
                            candidates.map(|_| &near[..]),
                        );
                        t.inside += sub.inside;
                        t.outside += sub.outside;
                        all_in &= a;
                    }
                }
            }
        }
        (t, all_in)
    }
}

fn verdict_of(v: SlabVerdict) -> Verdict {
    match v {
        SlabVerdict::Clear => Verdict::Clear,
        SlabVerdict::Meets { slanted } => Verdict::Meets {
            split_axis: slanted,
        },
    }
}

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
//! The swept test is [`SlabSweep::box_test`] (exact swept slab against the triangles, in the
//! frame of each part of the motion: [`PlanarMotion`]) for every rotation, screw, translation,
//! keyframe segment about a fixed line and sequence of these, and otherwise (a keyframe segment
//! that turns while it translates across its axis) the ball of the box's half-diagonal by
//! certified sphere tracing ([`crate::geom::trajectory::ball_sweep_clear`]). Where the whole
//! motion is planar about one grid axis, a box whose reach holds only faces parallel to the axis
//! is not halved along it; otherwise boxes are halved along every axis.
//!
//! Every rotation or screw by less than a full turn, and every sequence or keyframes turning
//! about one fixed line ([`PolarTurn`]), on a 3D grid goes through the polar unsweep instead
//! ([`PolarUnsweep`], [`Certifier::standard`] with [`POLAR_SPLIT`]; the slabs widened by the
//! shifts along the axis), and no octree runs: the
//! region of [`POLAR_SPLIT`] bands and slabs per cell edge is grouped ([`POLAR_GROUP`] × that,
//! a group's sectors being the angles all its members' sectors hold, so they lie in the fine
//! ones; then groups of a whole cell); blocks of [`POLAR_BLOCK`]³ cells the whole-cell groups
//! hold are kept, those with no point a group sector may hold are dropped (the groups' angles
//! united over two cells, [`crate::geom::polar_unsweep::PolarRegion::spread`], tested by the
//! block's ball, [`PolarUnsweep::may_meet`]: 19,652 of the oblique bracket's 30,000 blocks,
//! the first pass from 0.42–0.47 s to 0.36–0.37 s, alternating runs on the idle machine; the
//! latch's at voxel 0.1 from 0.82 s to 0.26 s; kept cells unchanged), then each selected cell whose centre a group sector may hold is kept when the
//! groups hold it ([`PolarUnsweep::box_inside`]) or, [`POLAR_CELL_SPLIT`] levels down, all its
//! eighths ([`PolarUnsweep::box_held`]; a cell with a corner or an undecided leaf's centre in
//! no fine sector is hopeless and dropped). The adaptive passes then split the cells left partly
//! undecided deeper against the fine region, level by level down to [`POLAR_MAX_CELL_SPLIT`],
//! the least undecided first, while the box tests fit the budget ([`POLAR_REFINE_BUDGET`] times
//! the first pass's). The certified volume is that of the sectors lying in selected cells (a
//! summed-volume table of the mask; every sector when the box holding them all lies in selected
//! cells), or the kept cells' if larger: both are sets proved inside U. The outside volume is
//! the mask's less the lattice's points not proved outside by a free outside interval. Measured
//! (`FEASIBLE_POLAR_DEBUG=1 cargo bench --bench unsweep`, one run on the shared 2-core machine):
//! latch −0.045% of V∞ in 0.73× the centre time, oblique bracket −0.707% in 2.45×, rocker arm
//! −0.487% in 2.31× (the README's bench table has the run; an earlier run under more load gave
//! 0.83×, 3.02× and 2.70×; the oblique bracket on an idle machine, center then fastest, 3.06×
//! in the twelfth session's alternating runs), against 1.18×,
//! 11.3× and 4.2× with the octree down to the cells first, and −0.39% (0.84×), −1.28% (54×) and
//! −1.65% (21×) by sub-cells and balls. The rest of this paragraph and the next apply to the
//! other motions, to 2D grids, and to [`Certifier::new`] without [`Certifier::with_polar`].
//!
//! Under a rotation about an axis that is not a grid axis, boundary cells are decided instead by
//! distance balls at lattice samples ([`BallCover`], [`BALL_LEVELS`] levels; deeper only under an
//! explicit budget, [`BALL_REFINE_BUDGET`] being none): no face is parallel to such an axis, so a sub-box test halves boxes along every
//! axis (8 children a level) and its disc × slab region is loose, while a sample's ball reaches
//! the boundary of the feasible set itself. Measured (`cargo bench --bench unsweep -- oblique
//! subbox`, one run) on the oblique bracket at voxel 0.25: balls at 2 levels certify −1.28% of
//! V∞ in 30.5 s, sub-box tests at 3 levels with the adaptive budget −2.50% in 25.6 s. About a
//! grid axis the sub-box tests win (consecutive runs of a first version of the balls, arc pieces
//! as long as the cell's diagonal and no shared samples, no adaptive pass: the latch at voxel 0.25,
//! −1.04% in 0.28 s against −0.86% in 6.0 s; the rocker arm at 128 voxels, −3.52% in 2.6 s
//! against −4.35% in 5.5 s), so they stay there.
//!
//! Under a planar motion a boundary cell's swept-slab test collects every triangle in its reach,
//! and its sub-cells (and their probes) test only those, passing their own lists down: a sub-box
//! sweeps inside its box's region (its centre's path stays within the distance between the
//! centres, and that distance plus its half-diagonal is at most the box's), so no triangle out of
//! the box's reach can be in the sub-box's. The answers are those of the whole mesh
//! (`planar_sweep`'s tests compare them); on the rocker arm this takes the inner time from 55.7 s
//! to 22.9 s at 256 voxels.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use glam::{DAffine3, DVec3};
use rayon::prelude::*;

use crate::geom::motion::Motion;
use crate::geom::planar_motion::PlanarMotion;
use crate::geom::planar_sweep::{Near, SlabSweep, Sweep as SlabVerdict};
use crate::geom::pmc::MeshSolid;
use crate::geom::polar_unsweep::{Held, PolarRegion, PolarTurn, PolarUnsweep, box_corner};
use crate::geom::trajectory::{ball_sweep_clear, has_exact_test, trajectory_meets_surface};
use crate::geom::{GridSpec, Solid};
use crate::prune::ball_cover::{BallCover, Cover, Samples};

/// Levels of sub-cells below every grid cell at the boundary: down to 1/8 of the cell's edge.
pub const SUBCELL_LEVELS: u32 = 3;

/// Levels of the ball cover's lattice below every grid cell at the boundary, where the balls
/// decide boundary cells (rotations about an axis other than a grid axis): down to 1/4 of the
/// cell's edge, each box split into [`crate::prune::ball_cover::MICRO`]³ micro-boxes.
pub const BALL_LEVELS: u32 = 2;

/// The deepest level the adaptive refinement takes a boundary cell to: 1/64 of its edge.
pub const MAX_SUBCELL_LEVELS: u32 = 6;

/// The adaptive refinement's global budget, as a multiple of the sub-box tests of the first
/// pass (every boundary cell to [`SUBCELL_LEVELS`]).
pub const REFINE_BUDGET: f64 = 1.0;

/// The adaptive refinement's budget where distance balls decide boundary cells: none (measured
/// on the oblique bracket at voxel 0.25: a budget of the first pass's samples took the
/// certified volume from −2.095% to −2.024% of V∞ for 1.9× the time).
pub const BALL_REFINE_BUDGET: f64 = 0.0;

/// Bands and slabs of the polar unsweep per cell edge, where it certifies the volume (rotations
/// on 3D grids): see [`crate::geom::polar_unsweep`]. The loss halves and the cost of the polar
/// pass grows 4× with each doubling (`cargo bench --bench unsweep -- levels polar [bracket]`):
/// on the rocker arm at 256 voxels 8 gave −1.09% of V∞, 16 −0.55%, 32 −0.27%.
pub const POLAR_SPLIT: u32 = 18;

/// Bands and slabs of the fine polar region per band and slab of the grouped region that
/// decides kept cells ([`crate::geom::polar_unsweep::PolarRegion::grouped`]): with
/// [`POLAR_SPLIT`], a sixth of a cell (a cell's footprint then meets about 12 × 12 of them,
/// where the fine region's would be 32 × 32).
pub const POLAR_GROUP: usize = 3;

/// Levels of halving of a cell that the grouped region does not hold whole: it is kept when
/// all its eighths are held (tighter footprints), down to this depth.
pub const POLAR_CELL_SPLIT: u32 = 2;

/// The polar unsweep's adaptive budget, as a multiple of the box tests of its first pass
/// ([`Certifier::standard`]). Measured on the oblique bracket at voxel 0.25 (`FEASIBLE_POLAR_DEBUG=1
/// cargo bench --bench unsweep -- oblique`, budgets in one sitting): the first pass keeps 260,824
/// whole cells; 0.1 keeps 2,744 more in 0.07 s, 0.25 5,086 more in 0.21 s, 0.5 6,670 in 0.28 s,
/// 1.0 7,426 in 0.45 s (the whole inner classification takes about 2.6 s).
pub const POLAR_REFINE_BUDGET: f64 = 0.25;

/// The deepest level the polar unsweep's adaptive passes take a cell to (1/16 of its edge),
/// where [`POLAR_CELL_SPLIT`] levels do not hold it whole ([`Certifier::with_budget`]'s budget).
pub const POLAR_MAX_CELL_SPLIT: u32 = 4;

/// Cells along each axis of the blocks the coarse polar region is asked to hold whole before
/// their cells are tested one by one.
pub const POLAR_BLOCK: usize = 4;

/// Cells along each axis of the blocks handed to threads (the octree's roots).
const BLOCK: usize = 16;

/// Poses at which a box that is not clear is probed for lying wholly outside E.
const PROBE_POSES: usize = 6;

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
    /// Which swept test decided the boxes: `swept_slab`, `swept_slab_balls` (the swept slab for
    /// blocks and cells, distance balls for the boundary cells' sub-boxes) or `swept_ball`.
    pub test: &'static str,
    /// How deep boundary cells were refined, and at what cost.
    pub refinement: Refinement,
}

/// What the refinement of boundary cells did: the first pass takes every boundary cell to
/// `base_levels`; then, level by level, the cells with the most volume still undecided are
/// refined one level deeper while the estimated cost fits the budget.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Refinement {
    /// Sub-cell levels of the first pass.
    pub base_levels: u32,
    /// The deepest level any cell reached (the polar unsweep: at least [`POLAR_CELL_SPLIT`]
    /// where a cell was tried by its eighths, 0 where every cell was decided whole).
    pub depth_reached: u32,
    /// Sub-box tests of the first pass (lattice samples where distance balls decide boundary
    /// cells; the polar unsweep: box tests against its sectors).
    pub first_pass_tests: u64,
    /// Sub-box tests the adaptive passes may spend (estimated before each level).
    pub budget_tests: u64,
    /// Sub-box tests the adaptive passes spent.
    pub spent_tests: u64,
    /// Boundary cells refined past `base_levels` (the polar unsweep: cells its adaptive passes
    /// split deeper than [`POLAR_CELL_SPLIT`]).
    pub cells_refined: usize,
    /// Where the polar unsweep certified the volume ([`crate::geom::polar_unsweep`]): bands and
    /// slabs per cell edge (0 where it was not used).
    pub polar_split: u32,
}

/// How boxes are decided.
enum Sweep {
    Slab(SlabSweep),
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
    sweep: Sweep,
    tol: f64,
    levels: u32,
    budget: f64,
    exact_centre: bool,
    start: DAffine3,
    probes: Vec<(f64, DAffine3)>,
    balls: Option<BallCover<'a>>,
    polar: Option<PolarUnsweep<'a>>,
    polar_split: u32,
    polar_split_w: u32,
}

#[derive(Default, Clone, Copy)]
struct Tally {
    inside: f64,
    outside: f64,
    /// Sub-boxes tested.
    tests: u64,
    /// Sub-boxes left undecided at the last level.
    leaves: u64,
}

/// What the polar unsweep's first pass found of a block of [`POLAR_BLOCK`]³ cells.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Block {
    /// Held whole by the whole-cell groups: every selected cell of it is kept.
    In,
    /// No point of it may lie in a medium sector ([`PolarUnsweep::may_meet`]): none is.
    Out,
    /// Its cells are tried one by one.
    Cells,
}

/// A boundary cell after a pass: where it is and what was proved.
#[derive(Clone, Copy)]
struct Boundary {
    idx: usize,
    tally: Tally,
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
        let balls = match &sweep {
            // Rotations about an axis that is not a grid axis (measured: the balls certify more
            // volume per second there; about a grid axis the sub-box tests do).
            Sweep::Slab(p) if p.motion().grid_axis().is_none() => {
                BallCover::new(envelope, motion, tol)
            }
            _ => None,
        };
        Self {
            envelope,
            motion,
            sweep,
            tol,
            levels,
            budget: 0.0,
            exact_centre: has_exact_test(motion),
            balls,
            polar: None,
            polar_split: 0,
            polar_split_w: 0,
            start: motion.pose(0.0),
            probes: (0..PROBE_POSES)
                .map(|j| {
                    let s = j as f64 / (PROBE_POSES - 1) as f64;
                    (s, motion.pose(s))
                })
                .collect(),
        }
    }

    /// Boundary cells decided by sub-box tests even where distance balls would decide them (to
    /// compare the two; [`Certifier::standard`] chooses).
    pub fn with_sub_boxes(mut self) -> Self {
        self.balls = None;
        self
    }

    /// With the polar unsweep certifying the volume, `split` bands and slabs per cell edge, where
    /// the motion is a rotation by less than a full turn (otherwise unchanged): boundary cells
    /// are then kept when the polar region holds them, not refined by sub-boxes or balls, on 3D
    /// grids (a one-layer 2D grid keeps the octree's method).
    pub fn with_polar(self, split: u32) -> Self {
        self.with_polar_splits(split, split)
    }

    /// [`Certifier::with_polar`] with `split_rho` bands and `split_w` slabs per cell edge
    /// (`polar_split` reports the bands).
    pub fn with_polar_splits(mut self, split_rho: u32, split_w: u32) -> Self {
        if split_rho > 0 && split_w > 0 {
            self.polar = PolarUnsweep::new(self.envelope, self.motion, self.tol);
            if self.polar.is_some() {
                self.polar_split = split_rho;
                self.polar_split_w = split_w;
            }
        }
        self
    }

    /// With adaptive refinement: after the first pass, boundary cells are refined deeper (up to
    /// [`MAX_SUBCELL_LEVELS`]), most undecided volume first, while the sub-box tests fit
    /// `budget` times those of the first pass (0: no refinement past `levels`).
    pub fn with_budget(mut self, budget: f64) -> Self {
        self.budget = budget.max(0.0);
        self
    }

    /// The classifier with the standard depth and budget of the method that decides boundary
    /// cells: [`BALL_LEVELS`] and [`BALL_REFINE_BUDGET`] where distance balls do,
    /// [`SUBCELL_LEVELS`] and [`REFINE_BUDGET`] where sub-box tests do, [`POLAR_REFINE_BUDGET`]
    /// where the polar unsweep does.
    pub fn standard(envelope: &'a MeshSolid, motion: &'a Motion) -> Self {
        let c = Self::new(envelope, motion, SUBCELL_LEVELS).with_polar(POLAR_SPLIT);
        if c.polar.is_some() {
            c.with_budget(POLAR_REFINE_BUDGET)
        } else if c.balls.is_some() {
            Self {
                levels: BALL_LEVELS,
                ..c
            }
            .with_budget(BALL_REFINE_BUDGET)
        } else {
            c.with_budget(REFINE_BUDGET)
        }
    }

    /// The name of the swept test that certifies cells under `motion` for `envelope` on a grid
    /// that is `planar` (one layer: the polar unsweep does not run there) or not, without
    /// building the test: the `test` that [`Certifier::classify`] reports.
    pub fn test_for(envelope: &MeshSolid, motion: &Motion, planar: bool) -> &'static str {
        let tol = 1e-9 * envelope.bounds().size().max_element();
        if !planar && PolarTurn::of(motion, tol).is_some() {
            return "swept_slab_polar";
        }
        match PlanarMotion::new(motion, tol) {
            Some(p) if p.grid_axis().is_none() && matches!(motion, Motion::Rotation { .. }) => {
                "swept_slab_balls"
            }
            Some(_) => "swept_slab",
            None => "swept_ball",
        }
    }

    /// The name of the swept test used.
    pub fn test(&self) -> &'static str {
        if self.polar.is_some() {
            return "swept_slab_polar";
        }
        match (&self.sweep, &self.balls) {
            (Sweep::Slab(_), Some(_)) => "swept_slab_balls",
            (Sweep::Slab(_), None) => "swept_slab",
            (Sweep::Ball, _) => "swept_ball",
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
            Sweep::Slab(p) => p.motion().grid_axis(),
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
    fn leaves_somewhere(&self, c: DVec3, h: DVec3, candidates: Option<&Near>) -> bool {
        if let (Sweep::Slab(p), Some(cands)) = (&self.sweep, candidates) {
            if p.box_test_among(c, DVec3::ZERO, cands, None) == SlabVerdict::Clear && self.inside(c)
            {
                return false; // the centre stays inside
            }
            return self.probes.iter().any(|(s, pose)| {
                p.box_test_at_pose(*s, c, h, Some(cands)) == SlabVerdict::Clear
                    && !self.envelope.contains(pose.transform_point3(c))
            });
        }
        if self.exact_centre
            && !trajectory_meets_surface(self.envelope, self.motion, c)
            && self.inside(c)
        {
            return false; // the centre stays inside: no pose can put the whole box outside
        }
        self.probes.iter().any(|(s, pose)| {
            let y = pose.transform_point3(c);
            let clear = match &self.sweep {
                Sweep::Slab(p) => p.box_test_at_pose(*s, c, h, None) == SlabVerdict::Clear,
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
        // The polar unsweep decides every cell on 3D grids, without the octree.
        if let Some(p) = self.polar.as_ref().filter(|_| !planar) {
            return self.classify_polar(p, spec, mask);
        }
        let levels = self.levels;
        let nb = [
            d[0].div_ceil(BLOCK),
            d[1].div_ceil(BLOCK),
            d[2].div_ceil(BLOCK),
        ];
        let blocks: Vec<(Vec<usize>, Tally, Vec<Boundary>)> = (0..nb[0] * nb[1] * nb[2])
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
                let mut edge = Vec::new();
                let any = (lo[2]..hi[2]).any(|k| {
                    (lo[1]..hi[1]).any(|j| (lo[0]..hi[0]).any(|i| mask[spec.index(i, j, k)]))
                });
                if any {
                    let mut samples = Samples::default();
                    let mut out = (&mut kept, &mut tally, &mut edge, &mut samples);
                    self.block(spec, planar, levels, mask, lo, hi, &mut out);
                }
                (kept, tally, edge)
            })
            .collect();
        let mut cells = vec![false; spec.len()];
        let mut tally = Tally::default();
        let mut edge = Vec::new();
        for (kept, t, e) in blocks {
            for i in kept {
                cells[i] = true;
            }
            tally.inside += t.inside;
            tally.outside += t.outside;
            edge.extend(e);
        }
        let total = mask.iter().filter(|&&m| m).count() as f64 * spec.cell_volume();
        let refinement = self.refine(spec, planar, &mut edge, &mut cells, &mut tally);
        let test = if self.polar.is_some() {
            // A one-layer grid: the octree's own method.
            Self::new(self.envelope, self.motion, self.levels).test()
        } else {
            self.test()
        };
        Certified {
            cells,
            certified_volume: tally.inside,
            outside_volume: tally.outside,
            undecided_volume: (total - tally.inside - tally.outside).max(0.0),
            test,
            refinement,
        }
    }

    /// [`Certifier::classify`] by the polar unsweep alone (no octree): the region of
    /// `polar_split` bands and slabs per cell edge; a selected cell is kept when the sectors of
    /// its grouped form ([`POLAR_GROUP`]) hold it ([`PolarUnsweep::box_inside`]; whole blocks
    /// of cells first, and a cell's centre must lie in a fine sector); the certified volume is the larger of the kept cells'
    /// and that of the fine region's sectors lying in selected cells (a sector whose box meets a
    /// cell not selected, or leaves the grid, is not counted); the outside volume is what the
    /// fine region proves outside U ([`crate::geom::polar_unsweep::PolarRegion::outside_of`]).
    fn classify_polar(&self, p: &PolarUnsweep, spec: &GridSpec, mask: &[bool]) -> Certified {
        let t = std::time::Instant::now();
        let region = p.region(
            spec.spacing / f64::from(self.polar_split),
            spec.spacing / f64::from(self.polar_split_w),
        );
        let t_region = t.elapsed().as_secs_f64();
        // Grouped regions (every point of their sectors is in a fine sector): bands × slabs of
        // a sixth of a cell, and of a whole cell.
        let medium = region.grouped(POLAR_GROUP);
        let per_cell = (self.polar_split as usize).div_ceil(POLAR_GROUP).max(1);
        let coarse = medium.grouped(per_cell);
        // The medium sectors' angles spread over groups of two cells: what rules blocks out.
        let spread = medium.spread(2 * per_cell);
        let t_coarse = t.elapsed().as_secs_f64();
        // Blocks of POLAR_BLOCK³ cells held whole by the coarse sectors first (the interior),
        // or with no point a medium sector may hold (far from U: none of their cells passes
        // `may_hold` below), then the cells of the others one by one.
        let d = spec.dims;
        let nb = d.map(|n| n.div_ceil(POLAR_BLOCK));
        let blocks: Vec<Block> = (0..nb[0] * nb[1] * nb[2])
            .into_par_iter()
            .map(|b| {
                let lo =
                    [b % nb[0], (b / nb[0]) % nb[1], b / (nb[0] * nb[1])].map(|x| x * POLAR_BLOCK);
                let hi = [0, 1, 2].map(|a| (lo[a] + POLAR_BLOCK).min(d[a]));
                let (c, h) = Self::cell_box(spec, false, lo, hi);
                if !p.may_meet(&spread, c, h) {
                    Block::Out
                } else if p.box_inside(&coarse, c, h) {
                    Block::In
                } else {
                    Block::Cells
                }
            })
            .collect();
        // Cells tried by their eighths (the coarse sectors do not hold them whole), down to
        // POLAR_CELL_SPLIT levels; those neither kept nor hopeless go to the adaptive passes.
        let tests = AtomicU64::new(0);
        let tried = AtomicUsize::new(0);
        let open = std::sync::Mutex::new(Vec::new());
        let mut cells: Vec<bool> = mask
            .par_iter()
            .enumerate()
            .with_min_len(256)
            .map(|(idx, &m)| {
                m && {
                    let [i, j, k] = spec.coords(idx);
                    let b =
                        (i / POLAR_BLOCK) + nb[0] * ((j / POLAR_BLOCK) + nb[1] * (k / POLAR_BLOCK));
                    match blocks[b] {
                        Block::In => return true,
                        Block::Out => return false,
                        Block::Cells => {}
                    }
                    // A cell whose centre no medium sector may hold is not tested further (a
                    // necessary condition: every coarse sector lies in medium ones, and
                    // box_inside looks at the centre's band × slab).
                    let (c, h) = Self::cell_box(spec, false, [i, j, k], [i + 1, j + 1, k + 1]);
                    if !p.may_hold(&medium, c) {
                        return false;
                    }
                    tests.fetch_add(1, Ordering::Relaxed);
                    if p.box_inside(&coarse, c, h) {
                        return true;
                    }
                    // Nor a cell with a corner in no fine sector: no box holding it is held.
                    if !polar_corners_may_hold(p, &region, c, h) {
                        return false;
                    }
                    tried.fetch_add(1, Ordering::Relaxed);
                    let held = p.box_held(&medium, &region, c, h, POLAR_CELL_SPLIT);
                    tests.fetch_add(held.tests, Ordering::Relaxed);
                    if held.fraction >= 1.0 {
                        return true;
                    }
                    if !held.hopeless {
                        open.lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .push((idx, held));
                    }
                    false
                }
            })
            .collect();
        let mut open = open.into_inner().unwrap_or_else(|e| e.into_inner());
        open.sort_unstable_by_key(|&(idx, _)| idx);
        let first = tests.into_inner();
        let t_first = t.elapsed().as_secs_f64();
        let kept_first = cells.par_iter().filter(|&&k| k).count();
        let refinement = self.refine_polar(p, &region, spec, &mut open, &mut cells, first);
        let t_cells = t.elapsed().as_secs_f64();
        let v = spec.cell_volume();
        let kept = cells.par_iter().filter(|&&k| k).count() as f64 * v;
        let total = mask.par_iter().filter(|&&m| m).count() as f64 * v;
        let masked = MaskCount::new(spec, mask);
        let all_selected = masked.all_selected(spec, p.bounds(), 4.0 * self.tol);
        let in_mask: f64 = if all_selected {
            region.volume // every sector lies in the box, and every cell meeting it is selected
        } else {
            region
                .chunks
                .par_iter()
                .flat_map_iter(|c| c.iter())
                .filter(|s| masked.all_selected(spec, p.sector_bounds(&region, s), 4.0 * self.tol))
                .map(|s| region.volume_of(s))
                .sum()
        };
        if std::env::var_os("FEASIBLE_POLAR_DEBUG").is_some() {
            let per_block = POLAR_BLOCK.pow(3) as f64;
            eprintln!(
                "polar cells: {} blocks, {} held whole ({:.0} cells at most), {} ruled out, {kept_first} kept by the first pass in {:.2} s ({} tried by their eighths), {} after the adaptive passes in {:.2} s ({refinement:?})",
                blocks.len(),
                blocks.iter().filter(|&&b| b == Block::In).count(),
                blocks.iter().filter(|&&b| b == Block::In).count() as f64 * per_block,
                blocks.iter().filter(|&&b| b == Block::Out).count(),
                t_first - t_coarse,
                tried.load(Ordering::Relaxed),
                cells.iter().filter(|&&k| k).count(),
                t_cells - t_first,
            );
            eprintln!(
                "polar: region {t_region:.2} s ({} bands x {} slabs, {} clips, {} band clips, {} side tests, {} sectors), coarse {:.2} s, cells {:.2} s, total {:.2} s; all selected: {all_selected}",
                region.bands,
                region.slabs,
                region.clips,
                region.band_clips,
                region.side_tests,
                region.sector_count(),
                t_coarse - t_region,
                t_cells - t_coarse,
                t.elapsed().as_secs_f64(),
            );
        }
        let certified = kept.max(in_mask);
        let outside = region.outside_of(total);
        Certified {
            cells,
            certified_volume: certified,
            outside_volume: outside,
            undecided_volume: (total - certified - outside).max(0.0),
            test: "swept_slab_polar",
            refinement: Refinement {
                depth_reached: if tried.into_inner() > 0 {
                    refinement.depth_reached
                } else {
                    0
                },
                ..refinement
            },
        }
    }

    /// The adaptive passes of the polar unsweep over the cells `open` that the first pass tried
    /// down to [`POLAR_CELL_SPLIT`] levels and neither kept nor found hopeless (a point of them
    /// in no fine sector): each level down to [`POLAR_MAX_CELL_SPLIT`], those with the least
    /// volume still undecided first (a cell is kept only when none of it is left, so these are
    /// the ones a deeper split can finish), split again from the cell down against the fine
    /// region `fine` (whose sectors hold the grouped ones', so a deeper split holds all that the
    /// shallower one did) while the estimated tests fit the budget, [`Certifier::with_budget`]
    /// times the first pass's `first` box tests. A cell's estimate is its last cost plus 8 tests
    /// for each sub-box left undecided; the order and the choice depend on earlier passes only,
    /// so the result does not depend on thread timing. The certified volume is the fine
    /// sectors' either way: the passes decide which cells are kept whole.
    fn refine_polar(
        &self,
        p: &PolarUnsweep,
        fine: &PolarRegion,
        spec: &GridSpec,
        open: &mut Vec<(usize, Held)>,
        cells: &mut [bool],
        first: u64,
    ) -> Refinement {
        let mut r = Refinement {
            base_levels: POLAR_CELL_SPLIT,
            depth_reached: POLAR_CELL_SPLIT,
            first_pass_tests: first,
            budget_tests: (self.budget * first as f64) as u64,
            polar_split: self.polar_split,
            ..Refinement::default()
        };
        let mut refined = std::collections::HashSet::new();
        for level in POLAR_CELL_SPLIT + 1..=POLAR_MAX_CELL_SPLIT {
            open.sort_by(|(a, ha), (b, hb)| hb.fraction.total_cmp(&ha.fraction).then(a.cmp(b)));
            let mut take = 0;
            let mut est = 0u64;
            for (_, h) in open.iter() {
                let e = h.tests + 8 * h.undecided;
                if r.spent_tests + est + e > r.budget_tests {
                    break;
                }
                est += e;
                take += 1;
            }
            if take == 0 {
                break;
            }
            let results: Vec<(usize, Held)> = open[..take]
                .par_iter()
                .map(|&(idx, _)| {
                    let [i, j, k] = spec.coords(idx);
                    let (c, h) = Self::cell_box(spec, false, [i, j, k], [i + 1, j + 1, k + 1]);
                    (idx, p.box_held(fine, fine, c, h, level))
                })
                .collect();
            for (slot, (idx, held)) in results.into_iter().enumerate() {
                r.spent_tests += held.tests;
                refined.insert(idx);
                if held.fraction >= 1.0 {
                    cells[idx] = true;
                }
                open[slot] = (idx, held);
            }
            open.retain(|(_, h)| h.fraction < 1.0 && !h.hopeless);
            r.depth_reached = level;
        }
        r.cells_refined = refined.len();
        r
    }

    /// The adaptive passes over the boundary cells `edge` of the first pass (see
    /// [`Refinement`]): each level, the cells with undecided volume, most first, are split again
    /// one level deeper (from the cell down, so every answer is that of a fresh split at that
    /// depth) while the estimated tests fit what is left of the budget. A deeper split decides
    /// everything the shallower one did (the same tests above its last level), so the volumes
    /// only grow. The estimate of a cell is its last cost plus 2^d tests for each leaf left
    /// undecided (d the axes halved); the order and the choice depend on the first pass only,
    /// so the result does not depend on thread timing.
    fn refine(
        &self,
        spec: &GridSpec,
        planar: bool,
        edge: &mut [Boundary],
        cells: &mut [bool],
        tally: &mut Tally,
    ) -> Refinement {
        let first: u64 = edge.iter().map(|b| b.tally.tests).sum();
        let mut r = Refinement {
            base_levels: self.levels,
            depth_reached: if edge.is_empty() { 0 } else { self.levels },
            first_pass_tests: first,
            budget_tests: (self.budget * first as f64) as u64,
            ..Refinement::default()
        };
        if self.budget <= 0.0 || self.levels == 0 {
            return r;
        }
        let v = spec.cell_volume();
        let fan: u64 = match (&self.balls, planar) {
            (Some(_), true) => 5,
            (Some(_), false) => 19,
            (None, true) => 4,
            (None, false) => 8,
        };
        let mut refined = vec![false; edge.len()];
        for level in self.levels + 1..=MAX_SUBCELL_LEVELS {
            let undecided = |b: &Boundary| v - b.tally.inside - b.tally.outside;
            let mut order: Vec<usize> = (0..edge.len())
                .filter(|&i| undecided(&edge[i]) > 1e-12 * v && edge[i].tally.leaves > 0)
                .collect();
            order.sort_by(|&a, &b| {
                undecided(&edge[b])
                    .total_cmp(&undecided(&edge[a]))
                    .then(edge[a].idx.cmp(&edge[b].idx))
            });
            let mut chosen = Vec::new();
            let mut est = 0u64;
            for i in order {
                let e = edge[i].tally.tests + fan * edge[i].tally.leaves;
                if r.spent_tests + est + e > r.budget_tests {
                    break;
                }
                est += e;
                chosen.push(i);
            }
            if chosen.is_empty() {
                break;
            }
            let results: Vec<(usize, Tally, bool)> = chosen
                .par_iter()
                .map(|&i| {
                    let (t, a) = self.refine_cell(spec, planar, edge[i].idx, level);
                    (i, t, a)
                })
                .collect();
            for (i, t, a) in results {
                let old = edge[i].tally;
                tally.inside += t.inside - old.inside;
                tally.outside += t.outside - old.outside;
                r.spent_tests += t.tests;
                if a {
                    cells[edge[i].idx] = true;
                }
                edge[i].tally = t;
                refined[i] = true;
            }
            r.depth_reached = level;
        }
        r.cells_refined = refined.iter().filter(|&&x| x).count();
        r
    }

    /// Split boundary cell `idx` (not clear, not proved outside) `levels` deep.
    fn refine_cell(&self, spec: &GridSpec, planar: bool, idx: usize, levels: u32) -> (Tally, bool) {
        let [i, j, k] = spec.coords(idx);
        let (c, h) = Self::cell_box(spec, planar, [i, j, k], [i + 1, j + 1, k + 1]);
        let verdict = self.test_box(c, h);
        self.boundary_cell(c, h, planar, levels, verdict)
    }

    /// The sub-cells of a boundary cell (its swept test said `verdict`), `levels` deep: under a
    /// planar motion its swept test again, collecting the triangles in reach (its sub-cells need
    /// test only those), then [`Certifier::split`].
    fn boundary_cell(
        &self,
        c: DVec3,
        h: DVec3,
        planar: bool,
        levels: u32,
        verdict: Verdict,
    ) -> (Tally, bool) {
        if let Some(b) = &self.balls {
            return tally_of(b.cover(c, h, planar, levels));
        }
        let mut near = Near::default();
        let verdict = match &self.sweep {
            Sweep::Slab(p) if levels > 1 => verdict_of(p.box_test_collect(c, h, &mut near)),
            _ => verdict,
        };
        let candidates = matches!(self.sweep, Sweep::Slab(_)) && levels > 1;
        let split_axis = matches!(verdict, Verdict::Meets { split_axis: true });
        let (mut t, all_in) = self.split(
            c,
            h,
            planar,
            split_axis,
            levels,
            candidates.then_some(&near),
        );
        t.tests += 1;
        (t, all_in)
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
        levels: u32,
        mask: &[bool],
        lo: [usize; 3],
        hi: [usize; 3],
        out: &mut Out,
    ) {
        let (c, h) = Self::cell_box(spec, planar, lo, hi);
        let single = (0..3).all(|a| hi[a] - lo[a] == 1);
        let verdict = self.test_box(c, h);
        let (kept, tally, edge, samples) = out;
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
                let (t, all_in) = match &self.balls {
                    Some(b) => tally_of(b.cover_shared((c, h), planar, levels, lo, samples)),
                    None => self.boundary_cell(c, h, planar, levels, verdict),
                };
                if all_in {
                    kept.push(idx);
                }
                tally.inside += t.inside;
                tally.outside += t.outside;
                edge.push(Boundary { idx, tally: t });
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
                    let mut out = (&mut **kept, &mut **tally, &mut **edge, &mut **samples);
                    self.block(
                        spec,
                        planar,
                        levels,
                        mask,
                        [i0, j0, k0],
                        [i1, j1, k1],
                        &mut out,
                    );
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
        candidates: Option<&Near>,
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
        let mut near = Near::default();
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
            t.tests += 1;
            // Below the last level nothing is split: a first triangle in reach decides.
            let verdict = match (&self.sweep, candidates) {
                (Sweep::Slab(p), Some(cands)) => {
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
                        t.leaves += 1;
                    } else if self.leaves_somewhere(cc, q, candidates.map(|_| &near)) {
                        t.outside += v;
                        all_in = false;
                    } else {
                        let (sub, a) = self.split(
                            cc,
                            q,
                            planar,
                            split_axis,
                            level - 1,
                            candidates.map(|_| &near),
                        );
                        t.inside += sub.inside;
                        t.outside += sub.outside;
                        t.tests += sub.tests;
                        t.leaves += sub.leaves;
                        all_in &= a;
                    }
                }
            }
        }
        (t, all_in)
    }
}

/// Selected cells counted over boxes of cells: a summed-volume table of the mask.
struct MaskCount {
    sums: Vec<u32>,
    dims: [usize; 3],
}

impl MaskCount {
    fn new(spec: &GridSpec, mask: &[bool]) -> Self {
        let [nx, ny, nz] = spec.dims;
        let (sx, sy) = (nx + 1, ny + 1);
        let mut sums = vec![0u32; sx * sy * (nz + 1)];
        let at = |i: usize, j: usize, k: usize| (k * sy + j) * sx + i;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let m = u32::from(mask[spec.index(i, j, k)]);
                    sums[at(i + 1, j + 1, k + 1)] = m
                        + sums[at(i, j + 1, k + 1)]
                        + sums[at(i + 1, j, k + 1)]
                        + sums[at(i + 1, j + 1, k)]
                        - sums[at(i, j, k + 1)]
                        - sums[at(i, j + 1, k)]
                        - sums[at(i + 1, j, k)]
                        + sums[at(i, j, k)];
                }
            }
        }
        Self {
            sums,
            dims: spec.dims,
        }
    }

    /// Whether every cell meeting the world box (lo, hi) is in the grid and selected; the box
    /// may pass the grid's faces by `tol` (the contact tolerance: the sectors' boxes are widened
    /// by it against rounding, and a grid fitted to the envelope's box has its faces there).
    fn all_selected(&self, spec: &GridSpec, (lo, hi): (DVec3, DVec3), tol: f64) -> bool {
        let a = spec.spacing;
        let mut r = [(0usize, 0usize); 3];
        for ax in 0..3 {
            let l = (lo[ax] - spec.origin[ax]) / a;
            let h = (hi[ax] - spec.origin[ax]) / a;
            if l < -tol / a || h > self.dims[ax] as f64 + tol / a {
                return false;
            }
            let (l, h) = (l.max(0.0), h.min(self.dims[ax] as f64));
            // Cells from floor(l) to ceil(h) (exclusive), one more each side against rounding.
            let i0 = (l.floor() as usize).saturating_sub(1);
            let i1 = ((h.ceil() as usize) + 1).min(self.dims[ax]);
            r[ax] = (i0, i1);
        }
        let (sx, sy) = (self.dims[0] + 1, self.dims[1] + 1);
        let at = |i: usize, j: usize, k: usize| self.sums[(k * sy + j) * sx + i] as i64;
        let ([i0, j0, k0], [i1, j1, k1]) = ([r[0].0, r[1].0, r[2].0], [r[0].1, r[1].1, r[2].1]);
        let n = at(i1, j1, k1) - at(i0, j1, k1) - at(i1, j0, k1) - at(i1, j1, k0)
            + at(i0, j0, k1)
            + at(i0, j1, k0)
            + at(i1, j0, k0)
            - at(i0, j0, k0);
        n == ((i1 - i0) * (j1 - j0) * (k1 - k0)) as i64
    }
}

/// What a block's walk collects: kept cells, volumes, boundary cells, and the ball samples its
/// boundary cells share.
type Out<'o> = (
    &'o mut Vec<usize>,
    &'o mut Tally,
    &'o mut Vec<Boundary>,
    &'o mut Samples,
);

/// Whether a sector of `region` may hold each corner of the box of centre `c` and half-extents
/// `h` (taken 1e-6 of the box inside, off the faces between cells): a necessary condition of the
/// box, or any split of it, being held by `region` or a region whose sectors lie in its.
fn polar_corners_may_hold(p: &PolarUnsweep, region: &PolarRegion, c: DVec3, h: DVec3) -> bool {
    let d = (1.0 - 1e-6) * h;
    (0..8).all(|k| p.may_hold(region, box_corner(c, d, k)))
}

/// A ball cover's volumes and samples as a tally, and whether all of the cell is inside.
fn tally_of(cv: Cover) -> (Tally, bool) {
    let t = Tally {
        inside: cv.inside,
        outside: cv.outside,
        tests: cv.samples,
        leaves: cv.leaves,
    };
    (t, cv.all_in)
}

fn verdict_of(v: SlabVerdict) -> Verdict {
    match v {
        SlabVerdict::Clear => Verdict::Clear,
        SlabVerdict::Meets { slanted } => Verdict::Meets {
            split_axis: slanted,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::pmc::PmcMethod;

    /// The latch's envelope and its swing, 21° clockwise about the pivot.
    fn latch_swing() -> (MeshSolid, Motion) {
        let m = crate::geom::load_mesh(concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.obj"))
            .expect("latch");
        let e = MeshSolid::new(&m, PmcMethod::Auto).expect("closed");
        let motion =
            Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0).expect("motion");
        (e, motion)
    }

    /// The test the report names ([`Certifier::test_for`]) is the one that ran: the polar
    /// unsweep on a 3D grid, the octree's swept slab on a one-layer grid (where the polar pass
    /// does not run).
    #[test]
    fn the_named_test_is_the_one_that_ran_on_3d_and_one_layer_grids() {
        let (e, motion) = latch_swing();
        let b = e.bounds();
        let spec3 = GridSpec::covering(b.min, b.max, 2.0).expect("grid");
        let n = ((b.max - b.min) / 2.0).ceil().as_uvec3();
        let spec2 = GridSpec::new(
            DVec3::new(b.min.x, b.min.y, 2.0),
            2.0,
            [n.x as usize, n.y as usize, 1],
        )
        .expect("grid");
        assert!(spec2.is_planar() && !spec3.is_planar());
        let c = Certifier::standard(&e, &motion);
        for spec in [spec3, spec2] {
            let got = c.classify(&spec, &vec![true; spec.len()]);
            assert_eq!(got.test, Certifier::test_for(&e, &motion, spec.is_planar()));
        }
        assert_ne!(
            Certifier::test_for(&e, &motion, true),
            Certifier::test_for(&e, &motion, false)
        );
    }

    #[test]
    fn the_polar_refinement_reports_the_depth_its_cells_were_tried_at() {
        // The latch swung about z on a 3D grid: cells that the whole-cell sectors do not hold
        // are tried by their eighths, POLAR_CELL_SPLIT levels down (deeper where the adaptive
        // passes take them), and the report says so (with the polar split), not the octree's
        // depth 0.
        let (e, motion) = latch_swing();
        let b = e.bounds();
        let spec = GridSpec::covering(b.min, b.max, 1.0).expect("grid");
        let got = Certifier::standard(&e, &motion).classify(&spec, &vec![true; spec.len()]);
        let r = got.refinement;
        assert_eq!(got.test, "swept_slab_polar");
        assert_eq!(r.polar_split, POLAR_SPLIT);
        assert!(r.first_pass_tests > 0, "{r:?}");
        assert!(r.cells_refined < spec.len(), "{r:?}");
        assert!(r.depth_reached >= POLAR_CELL_SPLIT, "{r:?}");
        assert!(r.depth_reached <= POLAR_MAX_CELL_SPLIT, "{r:?}");
    }

    #[test]
    fn the_polar_adaptive_passes_keep_more_whole_cells_within_their_budget_and_each_stays_inside() {
        // The bracket swung 25° about an oblique axis through its centre, voxel 1: the cells
        // that two levels of eighths leave partly undecided are split deeper, least undecided
        // first, within the budget. The kept cells are a superset of those without the passes
        // (budget 0), more of them, and every point sampled in the added ones (corners and edge
        // midpoints 1e-6 of a cell inside, the centre, random interior points) stays inside
        // along the exact arc.
        use crate::geom::trajectory::trajectory_meets_surface;
        let m = crate::geom::load_mesh(concat!(env!("CARGO_MANIFEST_DIR"), "/data/bracket.obj"))
            .expect("bracket");
        let e = MeshSolid::new(&m, PmcMethod::Auto).expect("closed");
        let b = e.bounds();
        let axis = DVec3::new(0.35, -0.45, 0.82);
        let motion = Motion::rotation_deg(axis, 0.5 * (b.min + b.max), 0.0, 25.0).expect("motion");
        let spec = GridSpec::covering(b.min, b.max, 1.0).expect("grid");
        let mask = vec![true; spec.len()];
        let got = Certifier::standard(&e, &motion).classify(&spec, &mask);
        let base = Certifier::standard(&e, &motion)
            .with_budget(0.0)
            .classify(&spec, &mask);
        let (r, r0) = (got.refinement, base.refinement);
        assert_eq!(got.test, "swept_slab_polar");
        assert_eq!(r.base_levels, POLAR_CELL_SPLIT);
        assert_eq!(r.first_pass_tests, r0.first_pass_tests);
        assert_eq!(
            r.budget_tests,
            (POLAR_REFINE_BUDGET * r.first_pass_tests as f64) as u64
        );
        assert!(
            r.spent_tests > 0 && r.spent_tests <= r.budget_tests,
            "{r:?}"
        );
        assert!(r.depth_reached > POLAR_CELL_SPLIT, "{r:?}");
        assert!(r.depth_reached <= POLAR_MAX_CELL_SPLIT, "{r:?}");
        assert!(r.cells_refined > 0, "{r:?}");
        assert_eq!(
            (r0.depth_reached, r0.cells_refined, r0.spent_tests),
            (2, 0, 0)
        );
        assert!((0..spec.len()).all(|i| !base.cells[i] || got.cells[i]));
        let added: Vec<usize> = (0..spec.len())
            .filter(|&i| got.cells[i] && !base.cells[i])
            .collect();
        assert!(!added.is_empty() && added.len() <= r.cells_refined, "{r:?}");
        let mut seed = 11u64;
        let mut unit = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let d = 0.5 - 1e-6;
        let mut bad = 0;
        for &i in &added {
            let c = spec.center_of(i);
            let mut pts = vec![c];
            for x in [-d, 0.0, d] {
                for y in [-d, 0.0, d] {
                    for z in [-d, 0.0, d] {
                        // Corners and edge midpoints (two or three coordinates at ± d).
                        let ends = [x, y, z].iter().filter(|&&t| t != 0.0).count();
                        if ends >= 2 {
                            pts.push(c + DVec3::new(x, y, z) * spec.spacing);
                        }
                    }
                }
            }
            for _ in 0..8 {
                pts.push(c + DVec3::new(unit(), unit(), unit()) * spec.spacing);
            }
            bad += pts
                .iter()
                .filter(|&&x| {
                    !e.contains(motion.pose(0.0).transform_point3(x))
                        || trajectory_meets_surface(&e, &motion, x)
                })
                .count();
        }
        assert_eq!(bad, 0, "of {} added cells", added.len());
        assert!(got.certified_volume >= base.certified_volume);
        // The wrong rule, keeping the cells not kept that two levels of eighths hold at least
        // half of, is caught by the same samples.
        let p = PolarUnsweep::new(&e, &motion, 1e-9 * b.size().max_element()).expect("turn");
        let fine = p.region(spec.spacing / 18.0, spec.spacing / 18.0);
        let medium = fine.grouped(POLAR_GROUP);
        let caught = (0..spec.len())
            .filter(|&i| !got.cells[i])
            .filter(|&i| {
                let [x, y, z] = spec.coords(i);
                let (c, h) = Certifier::cell_box(&spec, false, [x, y, z], [x + 1, y + 1, z + 1]);
                p.box_held(&medium, &medium, c, h, POLAR_CELL_SPLIT)
                    .fraction
                    >= 0.5
            })
            .filter(|&i| {
                let c = spec.center_of(i);
                [-d, d].iter().any(|&x| {
                    [-d, d].iter().any(|&y| {
                        [-d, d].iter().any(|&z| {
                            let q = c + DVec3::new(x, y, z) * spec.spacing;
                            !e.contains(motion.pose(0.0).transform_point3(q))
                                || trajectory_meets_surface(&e, &motion, q)
                        })
                    })
                })
            })
            .count();
        assert!(caught > 0, "the samples never catch a half-held cell");
    }

    #[test]
    fn the_polar_volume_counts_only_sectors_in_selected_cells() {
        // The latch swung about z on a 3D grid, with the cells of x < 30 selected: the
        // certified volume stays below U's volume there (the exact test at the centres of a
        // fine lattice of that half, an independent reference) and below the whole grid's.
        let (e, motion) = latch_swing();
        let b = e.bounds();
        let spec = GridSpec::covering(b.min, b.max, 1.0).expect("grid");
        let all = vec![true; spec.len()];
        let half: Vec<bool> = (0..spec.len())
            .map(|i| spec.center_of(i).x < 30.0)
            .collect();
        let c = Certifier::standard(&e, &motion);
        let (whole, part) = (c.classify(&spec, &all), c.classify(&spec, &half));
        assert_eq!(whole.test, "swept_slab_polar");
        let h = 0.25;
        let n = ((DVec3::new(30.0, b.max.y, b.max.z) - b.min) / h)
            .ceil()
            .as_uvec3();
        let mut count = 0usize;
        for k in 0..n.z {
            for j in 0..n.y {
                for i in 0..n.x {
                    let x = b.min + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * h;
                    if e.contains(x) && !trajectory_meets_surface(&e, &motion, x) {
                        count += 1;
                    }
                }
            }
        }
        let v_half = count as f64 * h * h * h;
        assert!(
            part.certified_volume > 0.5 * v_half,
            "{} vs {v_half}",
            part.certified_volume
        );
        assert!(
            part.certified_volume <= 1.01 * v_half,
            "{} vs {v_half}",
            part.certified_volume
        );
        assert!(part.certified_volume < whole.certified_volume);
        // Every kept cell is selected.
        assert!((0..spec.len()).all(|i| !part.cells[i] || half[i]));
    }
}

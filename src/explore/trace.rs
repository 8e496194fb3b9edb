//! PareTO tracing (Suresh 2010, "A 199-line Matlab code for Pareto-optimal tracing in topology optimization"; Suresh lab's PyTO): the front of compliance against volume, by fixed-point iterations on the thresholded sensitivity.
//!
//! From the start set at volume fraction 1, each step lowers the target by Δv and iterates to
//! a fixed point: solve (warm-started), sensitivity T̂ ([`crate::explore::combine`]), smooth it
//! (elements → nodes → elements), average with the previous iteration's field, take the
//! nodal field's superlevel set at the τ that meets the target volume
//! ([`crate::explore::threshold`]), until the compliance changes by less than `tolerance`.
//!
//! Invariants: every design is a subset of the start set; frozen elements (preserved, touching
//! a support or a load) stay solid; a step that disconnects a load from the supports, jumps
//! the compliance (local exponent above `jump_exponent`) or does not converge is retried with
//! half the step, down to `min_step`. At `min_step` a non-converged step is accepted and
//! flagged, and so is a jump up to `max_jump_ratio` (a topology change, e.g. a member cut, that
//! no smaller step avoids) unless the previous point was one too; a larger jump, a second
//! jump in a row or a disconnection there stops the trace.
//! Δv grows by 1.5 up to `max_step` where the front is flat.
//!
//! Limits on the delivered designs (`mass_limit`, `max_displacement`) are measured on what is
//! delivered and checked: the cells of fraction ≥ ½ (their mass; their displacement by one more
//! solve of the 0/1 design). A mass limit lands a design at the limit and lets the trace go on;
//! the heavier points are intermediate iterates, returned in
//! [`ParetoFront::undelivered`](crate::explore::ParetoFront), not in its points or designs. A
//! displacement bound stops the trace at the first step that crosses it; points above it are
//! undelivered too. When nothing is delivered the trace is an [`Error::Infeasible`] that names
//! the constraint.
//!
//! One extension of Suresh's loop: the averaging with the previous field is 50/50 for the first
//! `relax_after` inner iterations, then the new field's share decays geometrically (×0.8 per
//! iteration). Near topology changes the plain loop can cycle between two designs forever; the
//! decaying share makes the design, and so the compliance, settle.
//!
//! On several ranks ([`trace_on`]) every FE solve (and a term's adjoint solve) is distributed
//! over them where the sparse solve is ([`crate::fea::solve::distributes`]). The sensitivity
//! (without terms and filters), the smoothing and the level set are split too: each rank works
//! on the elements it owns in the solver's split and the layers of neighbours they read
//! ([`crate::explore::local`]), with one process's arithmetic there; τ is a global bisection on
//! reduced counts and a distributed radix selection ([`LevelSet::find_on`]), and the design is
//! all-gathered from the ranks' cells ([`LevelSet::density_on`]), so every rank holds the same
//! design, the bits of one process. Connectivity, the floating-material clean-up and the step
//! control run on every rank on that gathered design (a gather of the fine label map, not a
//! distributed union-find). The compliance sums the solver's per-case values, which may round
//! with the thread schedule, so after each solve every rank takes rank 0's
//! ([`crate::dist::Communicator::broadcast_f64`]): every decision of the loop is then taken
//! from the same bits on every rank, and the trace is rank 0's.

use std::time::Instant;

use rayon::prelude::*;

use crate::cancel::{self, Flow};
use crate::dist::{Communicator, Serial};
use crate::error::{Error, Result};
use crate::explore::combine::{Analysed, Sensitivity, sensitivity_on};
use crate::explore::connect::{clear_floating, disconnected_load};
use crate::explore::filter::Filter;
use crate::explore::front::{Design, FrontPoint, ParetoFront, StopReason, Undelivered};
use crate::explore::local::Local;
use crate::explore::settings::Settings;
use crate::explore::start::{Roles, Start};
use crate::explore::term::Term;
use crate::explore::thin::clear_thin;
use crate::explore::threshold::LevelSet;
use crate::fea::{Model, Solution, Solver, SolverOptions};

/// Relative CG residual of the inner iterates that do not end a step's loop; the iterate that
/// ends it is solved again to the full tolerance, warm-started, on the same hierarchy. (1e-6
/// leaves the benchmark fronts as they are with full-tolerance iterates; 1e-5 moved the 2D
/// one past a topology change.)
pub const INNER_TOLERANCE: f64 = 1e-6;

/// The tracer's view of the caller's observer: `Err(Error::Cancelled)` stops the trace.
type Observer<'a> = dyn FnMut(&Progress) -> Result<()> + 'a;

/// What the tracer is doing, for progress bars and logs.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// The start set has been analysed.
    Start,
    /// One fixed-point iteration finished.
    Inner,
    /// A step was accepted as a front point.
    Accepted,
    /// A step was rejected and will be retried with a smaller Δv.
    Retry(String),
}

/// A progress report.
#[derive(Clone, Debug)]
pub struct Progress {
    /// What happened.
    pub event: Event,
    /// The targeted volume fraction.
    pub volume_fraction: f64,
    /// The current Δv.
    pub step: f64,
    /// The inner iteration (0 outside the inner loop).
    pub inner_iteration: usize,
    /// The latest compliance.
    pub compliance: f64,
}

/// Trace the Pareto front of `model` from `start`; see the module doc. `terms` and `filters`
/// shape the sensitivity; `observer` sees every iteration and may stop the trace
/// ([`crate::cancel`]: it then returns [`Error::Cancelled`]).
pub fn trace<R: Flow>(
    model: &Model,
    start: &Start,
    settings: &Settings,
    terms: &mut [Box<dyn Term>],
    filters: &[Box<dyn Filter>],
    observer: &mut impl FnMut(&Progress) -> R,
) -> Result<ParetoFront> {
    trace_on(&Serial, model, start, settings, terms, filters, observer)
}

/// [`trace`] on the ranks of `comm` (every rank calls it with the same model, start, settings,
/// terms and filters): the solves are distributed over them, the rest replicated (see the
/// module doc), and every rank returns rank 0's front.
pub fn trace_on<R: Flow>(
    comm: &dyn Communicator,
    model: &Model,
    start: &Start,
    settings: &Settings,
    terms: &mut [Box<dyn Term>],
    filters: &[Box<dyn Filter>],
    observer: &mut impl FnMut(&Progress) -> R,
) -> Result<ParetoFront> {
    let observer = &mut |p: &Progress| cancel::check(observer(p).flow());
    let cpu0 = crate::dist::cpu_seconds();
    let mut tracer = Tracer::new(comm, model, start, settings)?;
    let mut cur = tracer.initial(terms, filters, observer)?;
    let mut front = tracer.begin(&cur);
    // The lightest delivered design so far (kept at the end), when limits can exclude points.
    let limited = settings.mass_limit.is_some() || settings.max_displacement.is_some();
    let mut any_delivered = tracer.delivered(&cur);
    let mut last_delivered = (limited && any_delivered).then(|| cur.design(&tracer));
    let mut step = settings.step;
    let mut spent = Spent::default();
    let stop_reason = loop {
        let Some(target) = tracer.next_target(cur.target, step) else {
            break tracer.end_reason(cur.target);
        };
        let at_min = step <= settings.min_step * (1.0 + 1e-9);
        let outcome = tracer.attempt(&cur, target, step, at_min, terms, filters, observer)?;
        spent.add(&outcome.spent);
        match outcome.result {
            Ok(next) => {
                step = tracer.adapt(step, &cur, &next);
                tracer.record(&mut front, &next, &mut spent);
                if limited && tracer.delivered(&next) {
                    if !any_delivered {
                        // The first delivered design is always kept.
                        front.designs.push(next.design(&tracer));
                    }
                    any_delivered = true;
                    last_delivered = Some(next.design(&tracer));
                }
                tracer.refine_mass_landmark(&next);
                cur = next;
            }
            Err(why) if at_min => break tracer.failure(why),
            Err(why) => {
                observer(&tracer.progress(Event::Retry(why.to_string()), target, step, 0, 0.0))?;
                step = (0.5 * step).max(settings.min_step);
            }
        }
    };
    front
        .designs
        .push(last_delivered.unwrap_or_else(|| cur.design(&tracer)));
    front
        .designs
        .sort_by(|a, b| b.volume_fraction.total_cmp(&a.volume_fraction));
    front
        .designs
        .dedup_by(|a, b| (a.volume_fraction - b.volume_fraction).abs() < 1e-12);
    front.stop_reason = stop_reason;
    tracer.log_cpu(crate::dist::cpu_seconds() - cpu0);
    deliver(&mut front, settings)?;
    Ok(front)
}

/// Split the traced points into the delivered family and the undelivered iterates (above the
/// mass limit or the displacement bound); keep only the delivered designs. No delivered point
/// is the error "no feasible design exists", naming the constraint that excludes them.
fn deliver(front: &mut ParetoFront, s: &Settings) -> Result<()> {
    let above_mass = |p: &FrontPoint| s.mass_limit.is_some_and(|m| p.mass.is_some_and(|x| x > m));
    let above_disp = |p: &FrontPoint| {
        s.max_displacement
            .is_some_and(|b| p.design_max_displacement.is_some_and(|d| d > b))
    };
    let traced = std::mem::take(&mut front.points);
    let last = traced.last().cloned();
    for p in traced {
        let (m, d) = (above_mass(&p), above_disp(&p));
        if m || d {
            front.undelivered.push(Undelivered {
                point: p,
                above_mass_limit: m,
                above_max_displacement: d,
            });
        } else {
            front.points.push(p);
        }
    }
    let kept: Vec<f64> = front.points.iter().map(|p| p.volume_fraction).collect();
    front
        .designs
        .retain(|d| kept.iter().any(|&v| (v - d.volume_fraction).abs() < 1e-12));
    if !front.points.is_empty() {
        return Ok(());
    }
    let stopped = match &front.stop_reason {
        StopReason::MinVolumeFraction => "it reached min_volume_fraction".to_string(),
        StopReason::MaxDisplacement { exceeded } => {
            format!("it stopped where the displacement reached {exceeded:.4e}")
        }
        StopReason::CannotRecover { why } => format!("it stopped early: {why}"),
        StopReason::OnlyFrozenLeft => "only frozen material was left".into(),
    };
    let lightest = last.as_ref();
    let u = &front.undelivered;
    if let Some(m) = s.mass_limit
        && u.iter().all(|x| x.above_mass_limit)
    {
        let (vf, mass) =
            lightest.map_or((1.0, 0.0), |p| (p.volume_fraction, p.mass.unwrap_or(0.0)));
        return Err(Error::Infeasible(format!(
            "no feasible design exists: constraint `mass limit` ([explore] mass_limit = {m:e}): every traced design is heavier; the lightest, at volume fraction {vf:.3}, weighs {mass:.4e} ({stopped}); raise mass_limit, or lower min_volume_fraction below {:.3} if the trace reached it",
            vf * m / mass.max(f64::MIN_POSITIVE)
        )));
    }
    let b = s.max_displacement.unwrap_or(0.0);
    let best = u
        .iter()
        .filter(|x| !x.above_mass_limit)
        .filter_map(|x| {
            x.point
                .design_max_displacement
                .map(|d| (d, x.point.volume_fraction))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap_or((0.0, 1.0));
    let within = if s.mass_limit.is_some() {
        "every traced design within the mass limit exceeds it"
    } else {
        "every traced design exceeds it"
    };
    Err(Error::Infeasible(format!(
        "no feasible design exists: constraint `max displacement` ([explore] max_displacement = {b:e}): {within}; the least is {:.4e} at volume fraction {:.3} ({stopped}); raise max_displacement{}",
        best.0,
        best.1,
        if s.mass_limit.is_some() {
            " or mass_limit"
        } else {
            ""
        }
    )))
}

/// Why a step failed.
#[derive(Clone, Debug)]
enum Failure {
    Disconnected(String),
    Jump(f64),
    JumpAgain(f64),
    NotConverged(usize),
    Displacement(f64),
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Disconnected(l) => write!(f, "load '{l}' lost its connection to the supports"),
            Failure::Jump(r) => write!(f, "the compliance jumped by a factor {r:.3}"),
            Failure::JumpAgain(r) => write!(
                f,
                "the compliance jumped by a factor {r:.3} right after an accepted jump: the \
                 front is steeper than the smallest step can follow"
            ),
            Failure::NotConverged(n) => {
                write!(f, "the inner loop did not converge in {n} iterations")
            }
            Failure::Displacement(d) => {
                write!(f, "the design's displacement {d:.4e} exceeds the bound")
            }
        }
    }
}

/// Solves and time spent since the last accepted point.
#[derive(Clone, Copy, Debug, Default)]
struct Spent {
    solves: usize,
    cg: usize,
    seconds: f64,
    setup: f64,
    solve: f64,
}

impl Spent {
    fn add_solve(&mut self, sol: &Solution) {
        self.solves += 1;
        self.cg += sol.iterations();
        self.setup += sol.setup_seconds;
        self.solve += sol.seconds;
    }

    fn add(&mut self, o: &Spent) {
        self.solves += o.solves;
        self.cg += o.cg;
        self.seconds += o.seconds;
        self.setup += o.setup;
        self.solve += o.solve;
    }
}

/// An analysed design (a front point once accepted).
struct Current {
    /// The targeted volume fraction (steps are taken from it).
    target: f64,
    /// The volume fraction reached (within one sub-cell of the target).
    vf: f64,
    density: Vec<f64>,
    solution: Solution,
    compliance: f64,
    max_displacement: f64,
    /// Smoothed, averaged element field that the design was thresholded from.
    field: Vec<f64>,
    nodal: Vec<f64>,
    tau: f64,
    /// T̂ of this design (the next step's first input).
    sens: Sensitivity,
    inner: usize,
    converged: bool,
    step: f64,
    /// The compliance ratio of a jump accepted at the smallest step.
    jump: Option<f64>,
    /// Mass of the cells of fraction ≥ ½ (with a material density).
    mass: Option<f64>,
    /// Displacement of the cells of fraction ≥ ½ as a 0/1 design (with a displacement bound).
    design_disp: Option<f64>,
}

impl Current {
    fn design(&self, t: &Tracer) -> Design {
        Design {
            volume_fraction: self.vf,
            density: self.density.clone(),
            nodal_field: t
                .local
                .whole_nodal(t.comm, &t.model.lattice, &self.field, &self.nodal),
            tau: self.tau,
            start: t.roles.start.clone(),
            frozen: t.roles.frozen.clone(),
        }
    }
}

struct Outcome {
    result: std::result::Result<Current, Failure>,
    spent: Spent,
}

struct Tracer<'a> {
    model: &'a Model,
    /// The ranks tracing together.
    comm: &'a dyn Communicator,
    /// One solver for every design of the trace: its hierarchy is kept between solves.
    solver: std::cell::RefCell<Solver<'a>>,
    settings: &'a Settings,
    roles: Roles,
    /// This rank's share of the elements (the whole box on one rank).
    local: Local,
    /// Frozen elements in all.
    frozen_count: usize,
    /// This rank's CPU seconds in the split part of the loop (sensitivity with its terms,
    /// smoothing, level set, τ, the design's gather) and in the replicated part
    /// (connectivity, floating material, displacement and mass of the design).
    cpu: std::cell::Cell<[f64; 2]>,
    weights: Vec<f64>,
    /// Start-set size in elements.
    start_count: f64,
    /// Volume fraction of the frozen elements.
    frozen_vf: f64,
    /// The last target: the minimum volume fraction.
    last_vf: f64,
    /// Volume fractions to land on, decreasing.
    landmarks: Vec<f64>,
    /// Targets whose designs are kept: `designs_at` and the mass limit's.
    keep: Vec<f64>,
    /// The target meant to land on the mass limit, and how often it was lowered.
    mass_target: Option<(f64, usize)>,
}

impl<'a> Tracer<'a> {
    fn new(
        comm: &'a dyn Communicator,
        model: &'a Model,
        start: &Start,
        settings: &'a Settings,
    ) -> Result<Self> {
        settings.validate(model)?;
        let roles = Roles::new(model, start)?;
        let start_count = roles.start.iter().filter(|&&s| s).count() as f64;
        let frozen_vf = roles.frozen.iter().filter(|&&f| f).count() as f64 / start_count;
        let last_vf = settings.min_volume_fraction;
        let mut landmarks: Vec<f64> = settings.designs_at.clone();
        landmarks.push(last_vf);
        let mut keep = settings.designs_at.clone();
        // A design lands on the mass limit (the heaviest, so stiffest, delivered one).
        let mut mass_target = None;
        if let Some(m) = settings.mass_limit {
            let full = model.material.density * start_count * model.element.volume;
            let v = m / full;
            if v > last_vf + 1e-9 && v < 1.0 - 1e-9 {
                landmarks.push(v);
                keep.push(v);
                mass_target = Some((v, 0));
            }
        }
        landmarks.sort_by(|a, b| b.total_cmp(a));
        let local = Local::new(comm, model, &roles);
        let frozen_count = roles.frozen.iter().filter(|&&f| f).count();
        Ok(Tracer {
            local,
            frozen_count,
            cpu: std::cell::Cell::new([0.0; 2]),
            model,
            comm,
            solver: std::cell::RefCell::new(Solver::on(model, comm)),
            settings,
            roles,
            weights: settings.weights(model),
            start_count,
            frozen_vf,
            last_vf,
            landmarks,
            keep,
            mass_target,
        })
    }

    /// Run `f`, adding its CPU time (this process, 10 ms ticks) to part `slot` of
    /// [`Tracer::cpu`].
    fn timed<T>(&self, slot: usize, f: impl FnOnce() -> T) -> T {
        let t0 = crate::dist::cpu_seconds();
        let out = f();
        let mut c = self.cpu.get();
        c[slot] += crate::dist::cpu_seconds() - t0;
        self.cpu.set(c);
        out
    }

    /// Log (debug level, rank 0) every rank's CPU time in the trace and in its split and
    /// replicated parts (the rest is the solves). Every rank calls it (a gather).
    fn log_cpu(&self, total: f64) {
        let [split, repl] = self.cpu.get();
        let (m, n2, n3) = self.local.sizes();
        let mine: Vec<u8> = [total, split, repl, m as f64, n2 as f64, n3 as f64]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let Some(parts) = self.comm.gather_bytes(&mine) else {
            return;
        };
        for (r, p) in parts.iter().enumerate() {
            let v: Vec<f64> = p
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                .collect();
            log::debug!(
                "trace CPU, rank {r} of {}: {:.1} s, of which split loop {:.1} s (sensitivity, \
                 smoothing, level set, τ, gather; {:.0} owned elements, {:.0} with two layers, \
                 {:.0} with three) and replicated loop {:.1} s (connectivity, floating material, \
                 design displacement and mass); the rest is solves",
                parts.len(),
                v[0],
                v[1],
                v[3],
                v[4],
                v[5],
                v[2]
            );
        }
    }

    /// Whether a design is delivered: within the mass limit and the displacement bound.
    fn delivered(&self, c: &Current) -> bool {
        let s = self.settings;
        !(s.mass_limit.is_some_and(|m| c.mass.is_some_and(|x| x > m))
            || s.max_displacement
                .is_some_and(|b| c.design_disp.is_some_and(|d| d > b)))
    }

    /// The design at the mass limit's target is weighed by its cells (fraction ≥ ½), which can
    /// weigh a little more than its fractional volume: then land once more, proportionally
    /// lower (at most three times).
    fn refine_mass_landmark(&mut self, c: &Current) {
        let (Some(m), Some(mass), Some((t, n))) =
            (self.settings.mass_limit, c.mass, self.mass_target)
        else {
            return;
        };
        if (c.target - t).abs() > 1e-12 || mass <= m || n >= 3 {
            return;
        }
        let v = t * m / mass * (1.0 - 1e-3);
        if v <= self.last_vf + 1e-9 {
            return;
        }
        self.landmarks.push(v);
        self.landmarks.sort_by(|a, b| b.total_cmp(a));
        self.keep.push(v);
        self.mass_target = Some((v, n + 1));
    }

    /// Mass of the cells of fraction ≥ ½; `None` without a material density.
    fn cell_mass(&self, density: &[f64]) -> Option<f64> {
        let rho = self.model.material.density;
        (rho > 0.0).then(|| {
            rho * self.model.element.volume * density.iter().filter(|&&d| d >= 0.5).count() as f64
        })
    }

    /// With a displacement bound: the largest displacement of the cells of fraction ≥ ½ as a
    /// 0/1 design (what `check` analyses), by one more solve warm-started from `sol` unless
    /// the design is 0/1 already.
    fn design_displacement(
        &self,
        density: &[f64],
        sol: &Solution,
        spent: &mut Spent,
    ) -> Result<Option<f64>> {
        if self.settings.max_displacement.is_none() {
            return Ok(None);
        }
        if density.iter().all(|&d| d == 0.0 || d == 1.0) {
            return Ok(Some(self.max_displacement(density, sol)));
        }
        let cells: Vec<f64> = density
            .iter()
            .map(|&d| if d >= 0.5 { 1.0 } else { 0.0 })
            .collect();
        let (s, _) = self.solve(&cells, Some(sol), self.tolerance())?;
        spent.add_solve(&s);
        Ok(Some(self.max_displacement(&cells, &s)))
    }

    fn progress(&self, event: Event, vf: f64, step: f64, inner: usize, c: f64) -> Progress {
        Progress {
            event,
            volume_fraction: vf,
            step,
            inner_iteration: inner,
            compliance: c,
        }
    }

    /// The start set, analysed.
    fn initial(
        &self,
        terms: &mut [Box<dyn Term>],
        filters: &[Box<dyn Filter>],
        observer: &mut Observer,
    ) -> Result<Current> {
        let density: Vec<f64> = self.roles.start.iter().map(|&s| s as u8 as f64).collect();
        let (solution, compliance) = self.solve(&density, None, self.tolerance())?;
        let sens = self.sensitivity(&density, &solution, 1.0, terms, filters)?;
        let lat = &self.model.lattice;
        let mut field = vec![0.0; lat.num_elems()];
        let mut nodal = vec![0.0; lat.num_nodes()];
        self.local.smooth(lat, &sens.field, &mut field, &mut nodal);
        self.local.to_nodes(lat, &field, &mut nodal);
        let tau = self
            .local
            .start_nodes_min(self.comm, lat, &nodal, &self.roles);
        observer(&self.progress(Event::Start, 1.0, 0.0, 0, compliance))?;
        let max_displacement = self.max_displacement(&density, &solution);
        Ok(Current {
            target: 1.0,
            vf: 1.0,
            mass: self.cell_mass(&density),
            design_disp: self.settings.max_displacement.map(|_| max_displacement),
            max_displacement,
            density,
            solution,
            compliance,
            field,
            nodal,
            tau,
            sens,
            inner: 0,
            converged: true,
            step: 0.0,
            jump: None,
        })
    }

    fn begin(&self, cur: &Current) -> ParetoFront {
        let mut front = ParetoFront {
            points: Vec::new(),
            designs: vec![cur.design(self)],
            stop_reason: StopReason::MinVolumeFraction,
            undelivered: Vec::new(),
        };
        let spent = Spent {
            solves: 1,
            cg: cur.solution.iterations(),
            seconds: cur.solution.seconds,
            setup: cur.solution.setup_seconds,
            solve: cur.solution.seconds,
        };
        front.points.push(self.point(cur, &spent));
        front
    }

    /// One step: the fixed-point loop at `target`, or why it failed.
    #[allow(clippy::too_many_arguments)]
    fn attempt(
        &self,
        prev: &Current,
        target: f64,
        step: f64,
        at_min: bool,
        terms: &mut [Box<dyn Term>],
        filters: &[Box<dyn Filter>],
        observer: &mut Observer,
    ) -> Result<Outcome> {
        let t0 = Instant::now();
        let lat = &self.model.lattice;
        let s = self.settings;
        let mut spent = Spent::default();
        let mut field = prev.field.clone();
        let mut smoothed = vec![0.0; lat.num_elems()];
        let mut nodal = vec![0.0; lat.num_nodes()];
        let mut sens = prev.sens.clone();
        let mut warm = &prev.solution;
        let mut last: Option<Current> = None;
        let mut j_prev = prev.compliance;
        let target_elems = target * self.start_count;
        let mut result = Err(Failure::NotConverged(s.max_inner_iterations));
        for it in 1..=s.max_inner_iterations {
            // Half old, half new; past `relax_after` iterations the new share decays by 0.8 per
            // iteration, so that a loop caught in a cycle settles instead of oscillating.
            let alpha = 0.5 * 0.8f64.powi(it.saturating_sub(s.relax_after) as i32);
            let t0 = crate::dist::cpu_seconds();
            self.local
                .smooth(lat, &sens.field, &mut smoothed, &mut nodal);
            self.local.relax(&mut field, &smoothed, alpha);
            self.local.to_nodes(lat, &field, &mut nodal);
            let ls = if self.local.is_whole() {
                LevelSet::new(
                    lat,
                    &nodal,
                    &self.roles.active,
                    &self.roles.frozen,
                    s.subsamples,
                )
            } else {
                LevelSet::from_elems(
                    lat,
                    &nodal,
                    self.local.level_cells(),
                    self.frozen_count,
                    s.subsamples,
                )
            };
            // τ and the design are the same bits on every rank (see the module doc).
            let tau = ls.find_on(self.comm, target_elems)?;
            let mut density = ls.density_on(self.comm, tau, &self.roles.frozen);
            let mut c = self.cpu.get();
            c[0] += crate::dist::cpu_seconds() - t0;
            self.cpu.set(c);
            let disconnected = self.timed(1, || {
                if s.clear_thin {
                    let n = clear_thin(lat, &self.roles, &mut density);
                    log::debug!("threshold: cleared {n} thin or dust elements");
                }
                let l = s
                    .check_connectivity
                    .then(|| disconnected_load(lat, &self.roles, &density))
                    .flatten();
                if l.is_none() {
                    clear_floating(lat, &self.roles, &mut density);
                }
                l
            });
            if let Some(l) = disconnected {
                result = Err(Failure::Disconnected(l));
                break;
            }
            // Inner iterates are solved to a looser tolerance; the one that ends the loop is
            // solved again to the full tolerance (from the loose solution, on the same
            // hierarchy) before its compliance and sensitivity are used.
            let (mut solution, mut compliance) =
                self.solve(&density, Some(warm), self.inner_tolerance())?;
            spent.add_solve(&solution);
            let converged = it >= 2 && (compliance - j_prev).abs() <= s.tolerance * compliance;
            if (converged || it == s.max_inner_iterations)
                && self.inner_tolerance() > self.tolerance()
            {
                (solution, compliance) = self.solve(&density, Some(&solution), self.tolerance())?;
                spent.add_solve(&solution);
            }
            sens = self.sensitivity(&density, &solution, target, terms, filters)?;
            observer(&self.progress(Event::Inner, target, step, it, compliance))?;
            j_prev = compliance;
            let (vf, max_displacement) = self.timed(1, || {
                (
                    density.iter().sum::<f64>() / self.start_count,
                    self.max_displacement(&density, &solution),
                )
            });
            let cur = Current {
                target,
                vf,
                max_displacement,
                density,
                solution,
                compliance,
                field: field.clone(),
                nodal: nodal.clone(),
                tau,
                sens: sens.clone(),
                inner: it,
                converged,
                step,
                jump: None,
                mass: None,
                design_disp: None,
            };
            last = Some(cur);
            warm = &last.as_ref().expect("just set").solution;
            if converged {
                break;
            }
        }
        if let Some(mut cur) = last.take() {
            let ratio = cur.compliance / prev.compliance;
            let jumped = ratio > (prev.vf / cur.vf).powf(s.jump_exponent);
            // At the smallest step a bounded jump is a topology change no smaller step avoids;
            // jumps in a row are not one change but a front steeper than the steps can follow.
            let accept_jump = at_min && ratio <= s.max_jump_ratio && prev.jump.is_none();
            if jumped && accept_jump {
                cur.jump = Some(ratio);
            }
            let rejected = jumped && !accept_jump;
            if !rejected {
                cur.mass = self.timed(1, || self.cell_mass(&cur.density));
                cur.design_disp =
                    self.design_displacement(&cur.density, &cur.solution, &mut spent)?;
            }
            // The bound stops the trace where a step takes the displacement from within it to
            // above it; a start set above it (a floppy island the first steps remove) does not.
            let crossed = match (s.max_displacement, cur.design_disp, prev.design_disp) {
                (Some(b), Some(d), Some(p)) => d > b && p <= b,
                _ => false,
            };
            result = if rejected {
                Err(if at_min && prev.jump.is_some() {
                    Failure::JumpAgain(ratio)
                } else {
                    Failure::Jump(ratio)
                })
            } else if crossed {
                Err(Failure::Displacement(cur.design_disp.unwrap_or(0.0)))
            } else if !cur.converged && !at_min {
                Err(Failure::NotConverged(cur.inner))
            } else {
                Ok(cur)
            };
        }
        spent.seconds = t0.elapsed().as_secs_f64();
        if let Ok(c) = &result {
            observer(&self.progress(Event::Accepted, c.vf, step, c.inner, c.compliance))?;
        }
        Ok(Outcome { result, spent })
    }

    /// The CG tolerance of the front's points.
    fn tolerance(&self) -> f64 {
        self.settings
            .solver_tolerance
            .unwrap_or(self.model.options.tolerance)
    }

    /// The CG tolerance of inner iterates that do not end the loop: [`INNER_TOLERANCE`], or
    /// the full one when that is looser.
    fn inner_tolerance(&self) -> f64 {
        self.tolerance().max(INNER_TOLERANCE)
    }

    fn solve(&self, density: &[f64], warm: Option<&Solution>, tol: f64) -> Result<(Solution, f64)> {
        let void = self.model.material.void_scale;
        let scale: Vec<f64> = density.par_iter().map(|&d| d.max(void)).collect();
        let opts = SolverOptions {
            tolerance: tol,
            ..self.model.options
        };
        let sol = self
            .solver
            .borrow_mut()
            .solve(&scale, warm, &opts)
            .map_err(|e| match e {
                Error::Invalid(m) => Error::Numerical(m),
                e => e,
            })?;
        let mut j = [sol
            .cases
            .iter()
            .zip(&self.weights)
            .map(|(c, w)| w * c.compliance)
            .sum()];
        // The steps are decided on rank 0's compliance (see the module doc).
        self.comm.broadcast_f64(&mut j);
        Ok((sol, j[0]))
    }

    fn sensitivity(
        &self,
        density: &[f64],
        solution: &Solution,
        vf: f64,
        terms: &mut [Box<dyn Term>],
        filters: &[Box<dyn Filter>],
    ) -> Result<Sensitivity> {
        let void = self.model.material.void_scale;
        let scale: Vec<f64> = density.par_iter().map(|&d| d.max(void)).collect();
        let a = Analysed {
            model: self.model,
            roles: &self.roles,
            density,
            scale: &scale,
            solution,
            weights: &self.weights,
            volume_fraction: vf,
            comm: self.comm,
        };
        self.timed(0, || sensitivity_on(&a, &self.local, terms, filters))
    }

    /// Largest nodal displacement over nodes of elements with fraction ≥ ½, over all cases.
    fn max_displacement(&self, density: &[f64], sol: &Solution) -> f64 {
        let lat = &self.model.lattice;
        let (d, nn) = (lat.dim, lat.nodes_per_elem());
        let mut solid_node = vec![false; lat.num_nodes()];
        for (e, &f) in density.iter().enumerate() {
            if f >= 0.5 {
                let [i, j, k] = lat.elem_coords(e);
                lat.elem_nodes(i, j, k)[..nn]
                    .iter()
                    .for_each(|&n| solid_node[n] = true);
            }
        }
        sol.cases
            .iter()
            .map(|c| {
                c.displacement
                    .to_box()
                    .par_chunks(d)
                    .zip(&solid_node)
                    .filter(|(_, s)| **s)
                    .map(|(u, _)| u.iter().map(|x| x * x).sum::<f64>().sqrt())
                    .reduce(|| 0.0, f64::max)
            })
            .fold(0.0, f64::max)
    }

    /// The next target below `vf`: `vf − step`, but not past a landmark or the frozen volume.
    fn next_target(&self, vf: f64, step: f64) -> Option<f64> {
        let floor = self.last_vf.max(self.frozen_vf);
        if vf <= floor + 1e-9 {
            return None;
        }
        let landmark = self
            .landmarks
            .iter()
            .copied()
            .find(|&l| l < vf - 1e-9)
            .unwrap_or(floor);
        Some((vf - step).max(landmark).max(floor))
    }

    fn end_reason(&self, vf: f64) -> StopReason {
        if self.frozen_vf >= self.last_vf && vf <= self.frozen_vf + 1e-9 {
            StopReason::OnlyFrozenLeft
        } else {
            StopReason::MinVolumeFraction
        }
    }

    fn failure(&self, why: Failure) -> StopReason {
        match why {
            Failure::Displacement(d) => StopReason::MaxDisplacement { exceeded: d },
            w => StopReason::CannotRecover { why: w.to_string() },
        }
    }

    /// The next Δv after an accepted step: up by 1.5 (to `max_step`) where the front is flat,
    /// otherwise back towards the nominal `step`.
    fn adapt(&self, step: f64, prev: &Current, next: &Current) -> f64 {
        let s = self.settings;
        if !next.converged {
            step
        } else if next.compliance < s.flat_ratio * prev.compliance {
            (1.5 * step).min(s.max_step)
        } else {
            (1.5 * step).min(s.step)
        }
    }

    fn point(&self, c: &Current, spent: &Spent) -> FrontPoint {
        FrontPoint {
            volume_fraction: c.vf,
            volume: c.vf * self.start_count * self.model.element.volume,
            compliance: c.compliance,
            max_displacement: c.max_displacement,
            inner_iterations: c.inner,
            converged: c.converged,
            jump: c.jump,
            solves: spent.solves,
            cg_iterations: spent.cg,
            seconds: spent.seconds,
            setup_seconds: spent.setup,
            solve_seconds: spent.solve,
            step: c.step,
            tau: c.tau,
            terms: c.sens.terms.clone(),
            mass: c.mass,
            design_max_displacement: c.design_disp,
        }
    }

    /// Add an accepted design to the front (and keep it when it sits on `designs_at`).
    fn record(&self, front: &mut ParetoFront, c: &Current, spent: &mut Spent) {
        front.points.push(self.point(c, spent));
        *spent = Spent::default();
        let target = c.target;
        if self.keep.iter().any(|&v| (v - target).abs() <= 1e-9) {
            front.designs.push(c.design(self));
        }
    }
}

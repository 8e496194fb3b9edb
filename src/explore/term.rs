//! The contract between the tracer and a constraint's sensitivity field: [`Term`].
//!
//! A *global* constraint (support volume, stress p-norm) contributes its topological
//! sensitivity, which the tracer normalises by its largest magnitude over the design and adds
//! with a weight (augmented TSF, paper eq. 76). A *local* constraint (tool inaccessibility)
//! contributes its violation field g(x) ∈ [0, 1], added with a weight (penalised TSF, eq. 77).
//! Sign convention for both: a larger field value means "removing material here hurts", so the
//! element is kept longer. The tracer keeps the superlevel set {T̂ ≥ τ}.

use crate::dist::Communicator;
use crate::error::Result;
use crate::fea::{Model, Solution};

/// How the tracer combines a term's field with the compliance sensitivity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TermRole {
    /// A global constraint: its TSF is normalised and added with a weight (eq. 76).
    Augment,
    /// A local constraint: its violation field in [0, 1] is added with a weight (eq. 77).
    Penalty,
}

/// The design the tracer is analysing, as a term sees it.
pub struct DesignState<'a> {
    /// The analysis model (grid, material, supports, loads).
    pub model: &'a Model,
    /// Per-element material fraction in [0, 1] (cut elements fractional, void 0); the
    /// stiffness scale the solve used is this fraction floored at the void stiffness.
    pub density: &'a [f64],
    /// The FE solution for this design (every load case).
    pub solution: &'a Solution,
    /// Per-element element-centre stress of each load case, `[case][element * ncomp + c]`, in
    /// Voigt order (2D: xx, yy, xy; 3D: xx, yy, zz, yz, xz, xy), already scaled by the
    /// element's stiffness scale.
    pub stress: &'a [Vec<f64>],
    /// Elements the tracer may remove (the start set minus frozen elements).
    pub active: &'a [bool],
    /// The volume fraction being targeted in this step (of the start set's volume).
    pub volume_fraction: f64,
    /// The ranks that analyse the design together (every rank evaluates the term; a term's own
    /// solves, e.g. an adjoint, go through them): [`crate::dist::Serial`] in one process.
    pub comm: &'a dyn Communicator,
}

/// What a term returns for one design.
#[derive(Clone, Debug, Default)]
pub struct TermEval {
    /// The quantity the constraint bounds (e.g. support volume, stress p-norm), in the model's units.
    pub value: f64,
    /// Per element: the TSF of `value` (role `Augment`: change of `value` per unit volume
    /// removed at the element; larger = removing hurts more), or the violation g(x) in [0, 1]
    /// (role `Penalty`). Length = number of elements.
    pub field: Vec<f64>,
    /// The bound on `value`, if the constraint has one (feasible when `value <= limit`).
    pub limit: Option<f64>,
}

/// A constraint's contribution to the augmented and penalised TSF.
pub trait Term: Send {
    /// The constraint's name, for reports and CSV columns.
    fn name(&self) -> &str;
    /// Augment (global) or penalty (local).
    fn role(&self) -> TermRole;
    /// Evaluate the term on a design.
    fn evaluate(&mut self, state: &DesignState) -> Result<TermEval>;
    /// The weight at this volume fraction (adaptive schedules; e.g. the paper's 0.01 → 0.2).
    fn weight(&self, volume_fraction: f64) -> f64;
}

//! Phase 2, exploration: PareTO tracing of the Pareto front of compliance against volume inside the maximal element.
//!
//! The tracer starts from the maximal element at volume fraction 1 and removes material step by
//! step; each step is brought back to the front by a fixed-point iteration on the thresholded,
//! augmented (global constraints) and penalised (local constraints) topological sensitivity
//! field (paper sections 5.3–5.4; Suresh 2010). Terms for constraints other than compliance
//! implement [`Term`], design filters [`Filter`].
//!
//! One concept per file: [`tsf`] (hole sensitivities of the compliance, 2D and 3D),
//! [`combine`] (augmented and penalised field), [`smooth`] (nodal averaging), [`threshold`]
//! (level set and its fractional volume), [`thin`] (the minimum member thickness),
//! [`connect`] (load paths), [`start`] (start set and
//! frozen elements), [`settings`], [`front`] (results), [`trace`] (the loop); the terms
//! [`support`], [`stress`], [`tool`] (with their settings in [`terms`]) and [`filters`].
//!
//! ```
//! use feasible::explore::{self, Settings, Start};
//! use feasible::fea::{Face, Load, LoadKind, Material, Model, Region, SolverOptions, Support};
//! use feasible::geom::GridSpec;
//! use glam::DVec3;
//!
//! let grid = GridSpec::new(DVec3::ZERO, 1.0, [24, 12, 1])?;
//! let wall = Support { name: "wall".into(), region: Region::Face(Face::parse("x-")?), fix: [true; 3] };
//! let tip = Load {
//!     name: "tip".into(), case: "default".into(),
//!     region: Region::Point(DVec3::new(24.0, 6.0, 0.0)),
//!     kind: LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
//! };
//! let model = Model::new(grid, Material::default(), &[wall], &[tip], SolverOptions::default())?;
//! let settings = Settings { min_volume_fraction: 0.6, ..Settings::default() };
//! let front = explore::trace(&model, &Start::domain(&model), &settings, &mut [], &[], &mut |_| {})?;
//! let last = front.points.last().unwrap();
//! assert!((last.volume_fraction - 0.6).abs() < 0.01);
//! assert!(last.compliance > front.points[0].compliance);
//! # Ok::<(), feasible::Error>(())
//! ```

pub mod combine;
pub mod connect;
pub mod filter;
pub mod filters;
pub mod front;
pub mod local;
pub mod settings;
pub mod smooth;
pub mod start;
pub mod stress;
pub mod support;
pub mod term;
pub mod terms;
pub mod thin;
pub mod threshold;
pub mod tool;
pub mod trace;
pub mod tsf;

pub use filter::Filter;
pub use filters::{Extrusion, FeatureSize, FilterSettings, Mirror, build_filter};
pub use front::{Design, FrontPoint, ParetoFront, StopReason, TermPoint, Undelivered};
pub use settings::Settings;
pub use start::Start;
pub use stress::{StressSettings, StressTerm};
pub use support::{SupportSettings, SupportTerm};
pub use term::{DesignState, Term, TermEval, TermRole};
pub use terms::{TermSettings, WeightSettings, build_term};
pub use tool::{ToolSettings, ToolTerm};
pub use trace::{Event, Progress, trace, trace_on};

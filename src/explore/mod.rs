//! Phase 2, exploration: PareTO tracing of the Pareto front of compliance against volume inside the maximal element.
//!
//! The tracer starts from the maximal element at volume fraction 1 and removes material step by
//! step; each step is brought back to the front by a fixed-point iteration on the thresholded,
//! augmented (global constraints) and penalised (local constraints) topological sensitivity
//! field (paper sections 5.3–5.4; Suresh 2010). Terms for constraints other than compliance
//! implement [`Term`].

pub mod filter;
pub mod filters;
pub mod terms;
pub mod stress;
pub mod support;
pub mod term;
pub mod tool;

pub use filter::Filter;
pub use filters::{Extrusion, FeatureSize, FilterSettings, Mirror, build_filter};
pub use terms::{TermSettings, WeightSettings, build_term};
pub use stress::{StressSettings, StressTerm};
pub use support::{SupportSettings, SupportTerm};
pub use term::{DesignState, Term, TermEval, TermRole};
pub use tool::{ToolSettings, ToolTerm};

//! `feasible`: explore the feasible design space of a part under heterogeneous constraints.
//!
//! Phase 1 (prune) intersects the maximal elements of all pointwise constraints;
//! phase 2 (explore) traces the Pareto front of compliance against volume inside it.
#![warn(missing_docs)]

pub mod cli;
pub mod error;
pub mod fea;
pub mod geom;

pub use error::{Error, Result};

//! The paper's workflow: classify every requirement, plan the phases, check designs against all of them.
//!
//! A problem file states heterogeneous requirements; [`classify`] gives each its class
//! (pointwise, global, local, filter, stop, objective) with the paper's reason, [`Plan`] orders
//! them into phases (prune the pointwise constraints up front, in any order; explore with the
//! rest as TSF terms, filters and stop criteria; check), and [`check`] evaluates every
//! requirement on any design, whoever made it, by forward solvers independent of the ones that
//! pruned.
//!
//! ```no_run
//! use feasible::problem::Problem;
//! use feasible::workflow::{Checker, Plan, read_design};
//!
//! let problem = Problem::read("data/latch.toml".as_ref())?;
//! println!("{}", Plan::new(&problem)?);
//! let mut checker = Checker::new(&problem)?;
//! let design = read_design("out/latch/maximal.stl".as_ref(), checker.grid())?;
//! let report = checker.check(&design)?;
//! println!("{report}");
//! assert!(report.all_ok);
//! # Ok::<(), feasible::Error>(())
//! ```

pub mod check;
pub mod classify;
pub mod design;
pub mod mesh_check;
pub mod plan;

pub use check::{CheckReport, CheckRow, Checker, check};
pub use classify::{Class, Requirement, Source, classify, explore_terms};
pub use design::{DeliveredMesh, DesignInput, read_design, read_design_plate};
pub use plan::{Phase, Plan, Step};

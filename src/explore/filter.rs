//! The contract for design filters: [`Filter`] maps an element field to a filtered one.
//!
//! The tracer applies the filters, in order, to the combined (augmented and penalised) element
//! sensitivity before thresholding, so the superlevel set inherits the filter's property: a
//! field constant along an axis gives an extrusion (2.5D), a mirror-symmetric field a symmetric
//! design, a field smoothed over a radius a minimum feature size.

use crate::fea::Lattice;

/// A linear or nonlinear map on per-element fields that the tracer applies before thresholding.
pub trait Filter: Send + Sync {
    /// A short name for reports (e.g. "extrusion z", "mirror x = 30", "feature 2.0").
    fn name(&self) -> String;
    /// Filter `field` (one value per element of `lattice`, element index order) in place.
    /// `active` marks the elements the tracer may change; a filter must not move sensitivity
    /// into inactive elements' decisions beyond what its property requires.
    fn apply(&self, lattice: &Lattice, active: &[bool], field: &mut [f64]);
}

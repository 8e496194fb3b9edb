//! Load paths: is every load still connected to a support through material? A flood fill over face-adjacent elements.
//!
//! Material is an element with a fraction of at least ½ ([`SOLID_FRACTION`]): the cells of the
//! design as it is written (`.grid`, `check`), so that a sliver of a few sub-cells, which the
//! fractional model lets carry load but the delivered part does not have, never counts as a
//! load path. Elements that share only an edge or a corner do not connect (a one-node hinge
//! carries no moment). The fill starts from the
//! elements touching supported nodes; a load whose elements it does not reach floats on the
//! ersatz void material, and the tracer rejects the step. Under gravity (a body force) every
//! piece of material is loaded by its own weight, so material the fill does not reach is a
//! disconnected load too: exploration never produces an island that carries load.

use crate::explore::start::Roles;
use crate::fea::Lattice;

/// The fraction from which an element is material of the delivered design (the threshold of
/// the written `.grid` and of the solid nodes of the displacement bound).
pub const SOLID_FRACTION: f64 = 0.5;

/// The name of the first load not connected to a support through material elements,
/// or `None` when all are. Under gravity ([`Roles::body_force`]), material not connected to a
/// support carries its weight: it is reported as `gravity (N elements not connected to a
/// support)`.
pub fn disconnected_load(lat: &Lattice, roles: &Roles, density: &[f64]) -> Option<String> {
    let seen = reached(lat, roles, density);
    if let Some(name) = roles
        .loads
        .iter()
        .find(|(_, elems)| !elems.iter().any(|&e| seen[e]))
        .map(|(name, _)| name.clone())
    {
        return Some(name);
    }
    if roles.body_force {
        let floating = (0..seen.len())
            .filter(|&e| density[e] >= SOLID_FRACTION && !seen[e])
            .count();
        if floating > 0 {
            return Some(format!(
                "gravity ({floating} elements not connected to a support carry their weight)"
            ));
        }
    }
    None
}

/// The material elements connected to a support through face-adjacent material.
pub fn reached(lat: &Lattice, roles: &Roles, density: &[f64]) -> Vec<bool> {
    reached_from(lat, roles, density, |d| d >= SOLID_FRACTION)
}

/// Clear (set to 0) the material that floats: elements with a positive fraction that no path
/// of face-adjacent elements with material joins to a support (frozen elements stay). Returns
/// how many were cleared. Such material is held by the ersatz void alone: it carries nothing,
/// and its near-rigid-body modes (stiffness contrast 1/`void_stiffness`) are what made CG slow
/// on the thresholded designs of real parts (the rocker arm at 1 mm: past 600 iterations per
/// solve and growing at vf 0.7 with them, at most 214 without; README, real parts).
///
/// Material joined to the supports only through cut elements (fraction below ½) stays: in the
/// fractional model those carry load, and clearing it makes the compliance jump (the 2D
/// cantilever then stops at vf 0.307 on a jump of 1.47 instead of reaching 0.3).
pub fn clear_floating(lat: &Lattice, roles: &Roles, density: &mut [f64]) -> usize {
    let seen = reached_from(lat, roles, density, |d| d > 0.0);
    let clear: Vec<usize> = (0..density.len())
        .filter(|&e| density[e] > 0.0 && !seen[e] && !roles.frozen[e])
        .collect();
    clear.iter().for_each(|&e| density[e] = 0.0);
    clear.len()
}

/// The elements whose fraction passes `material`, connected to a support through
/// face-adjacent such elements.
fn reached_from(
    lat: &Lattice,
    roles: &Roles,
    density: &[f64],
    material: impl Fn(f64) -> bool,
) -> Vec<bool> {
    let ne = lat.num_elems();
    let mut seen = vec![false; ne];
    let mut stack: Vec<usize> = (0..ne)
        .filter(|&e| roles.supported[e] && material(density[e]))
        .collect();
    stack.iter().for_each(|&e| seen[e] = true);
    while let Some(e) = stack.pop() {
        for o in lat.face_neighbours(e).into_iter().flatten() {
            if !seen[o] && material(density[o]) {
                seen[o] = true;
                stack.push(o);
            }
        }
    }
    seen
}

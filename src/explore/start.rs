//! The start set of a trace (the maximal element, or the whole domain) and the elements it must keep (frozen).
//!
//! Invariant: the tracer only removes material from the start set, so every design is a subset
//! of it. Frozen elements are the preserved cells plus every start element that touches a
//! supported node (`model.supports[].dofs`) or a loaded node (`model.cases[].loads[].nodes`):
//! they stay solid, so no support or load ever ends up on void.

use crate::error::{Error, Result};
use crate::fea::Model;
use crate::geom::Occupancy;
use crate::prune::MaximalElement;

/// Where the trace starts: the cells it may use, and the ones it must keep.
#[derive(Clone, Debug)]
pub struct Start {
    /// The start set (volume fraction 1), on the model's grid.
    pub occupancy: Occupancy,
    /// Cells that must stay material (empty: none); inside `occupancy`.
    pub preserved: Vec<bool>,
}

impl Start {
    /// The whole domain of `model` (its active cells, [`Model::active`]), nothing preserved.
    pub fn domain(model: &Model) -> Start {
        let mut occupancy = Occupancy::filled(model.grid, true);
        if let Some(a) = &model.active {
            occupancy.cells.copy_from_slice(a);
        }
        Start {
            occupancy,
            preserved: Vec::new(),
        }
    }

    /// A pruned maximal element, with its preserved cells.
    pub fn maximal(m: &MaximalElement) -> Start {
        Start {
            occupancy: m.occupancy.clone(),
            preserved: m.preserved.clone(),
        }
    }

    /// An arbitrary occupancy, nothing preserved.
    pub fn occupancy(o: Occupancy) -> Start {
        Start {
            occupancy: o,
            preserved: Vec::new(),
        }
    }
}

/// Per-element roles derived from a start set and a model.
#[derive(Clone, Debug)]
pub struct Roles {
    /// In the start set.
    pub start: Vec<bool>,
    /// Kept solid throughout (subset of `start`).
    pub frozen: Vec<bool>,
    /// May be removed: `start && !frozen`.
    pub active: Vec<bool>,
    /// Elements that touch a supported node (subset of `start`).
    pub supported: Vec<bool>,
    /// Per load (over all cases): the start elements touching its nodes (empty for gravity).
    pub loads: Vec<(String, Vec<usize>)>,
    /// Whether a case has a body force (gravity with a positive density): then every element
    /// is loaded by its weight and must stay connected to a support.
    pub body_force: bool,
}

impl Roles {
    /// Derive the roles; errors when the start set does not match the grid, is empty, misses a
    /// support entirely, or a load acts outside it.
    pub fn new(model: &Model, start: &Start) -> Result<Roles> {
        let lat = model.lattice;
        let ne = lat.num_elems();
        if start.occupancy.spec.dims != model.grid.dims {
            return Err(Error::Invalid(format!(
                "start set grid {:?} does not match the domain grid {:?}",
                start.occupancy.spec.dims, model.grid.dims
            )));
        }
        if !start.preserved.is_empty() && start.preserved.len() != ne {
            return Err(Error::Invalid(format!(
                "start set has {} preserved flags for {ne} elements",
                start.preserved.len()
            )));
        }
        let inside = &start.occupancy.cells;
        if !inside.iter().any(|&c| c) {
            return Err(Error::Infeasible("the start set is empty".into()));
        }
        if let Some(e) = (0..start.preserved.len()).find(|&e| start.preserved[e] && !inside[e]) {
            return Err(Error::Infeasible(format!(
                "preserved element {e} (cell {:?}) lies outside the start set",
                lat.elem_coords(e)
            )));
        }
        let d = lat.dim;
        let nn = lat.nodes_per_elem();
        let mut node_fixed = vec![false; lat.num_nodes()];
        for s in &model.supports {
            for &g in &s.dofs {
                node_fixed[g / d] = true;
            }
        }
        let touches = |e: usize, mark: &[bool]| {
            let [i, j, k] = lat.elem_coords(e);
            lat.elem_nodes(i, j, k)[..nn].iter().any(|&n| mark[n])
        };
        let supported: Vec<bool> = (0..ne)
            .map(|e| inside[e] && touches(e, &node_fixed))
            .collect();
        if !supported.iter().any(|&s| s) {
            return Err(Error::Infeasible(
                "no element of the start set touches a support".into(),
            ));
        }
        let mut loads = Vec::new();
        let mut frozen: Vec<bool> = (0..ne)
            .map(|e| supported[e] || start.preserved.get(e).copied().unwrap_or(false))
            .collect();
        let mut mark = vec![false; lat.num_nodes()];
        for case in &model.cases {
            for l in &case.loads {
                if l.nodes.is_empty() {
                    continue;
                }
                l.nodes.iter().for_each(|&n| mark[n] = true);
                let elems: Vec<usize> = (0..ne)
                    .filter(|&e| inside[e] && touches(e, &mark))
                    .collect();
                l.nodes.iter().for_each(|&n| mark[n] = false);
                if elems.is_empty() {
                    return Err(Error::Infeasible(format!(
                        "load '{}' (case '{}') acts outside the start set",
                        l.name, case.name
                    )));
                }
                elems.iter().for_each(|&e| frozen[e] = true);
                loads.push((l.name.clone(), elems));
            }
        }
        let active = (0..ne).map(|e| inside[e] && !frozen[e]).collect();
        let body_force = model.material.density > 0.0
            && model.cases.iter().any(|c| c.gravity != glam::DVec3::ZERO);
        let roles = Roles {
            start: inside.clone(),
            frozen,
            active,
            supported,
            loads,
            body_force,
        };
        if body_force {
            let density: Vec<f64> = inside.iter().map(|&c| c as u8 as f64).collect();
            let seen = crate::explore::connect::reached(&lat, &roles, &density);
            let floating = (0..ne).filter(|&e| inside[e] && !seen[e]).count();
            if floating > 0 {
                return Err(Error::Infeasible(format!(
                    "under gravity, {floating} elements of the start set are not connected to a support (through faces) and would float on the ersatz material carrying their weight; remove them from the start set or support them"
                )));
            }
        }
        Ok(roles)
    }
}

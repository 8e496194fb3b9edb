//! A model's stiffness system on its sparse active grid: the compact numbering of the active
//! elements and their nodes, the maps to and from the box's numbering, and PCG with the sparse
//! V-cycle.
//!
//! The compact system is the dense system restricted to the active nodes: the dense path holds
//! every node outside the model by an identity row ([`crate::fea::Model::fixed`]) and gives the
//! elements outside stiffness 0, so both have the same solution, to the solver's tolerance. The
//! maps are gathers and scatters by the levels' box indices; vectors outside the active set
//! are zero.

use crate::error::Result;
use crate::fea::active::bricks::BrickSet;
use crate::fea::active::hierarchy::ActiveHierarchy;
use crate::fea::active::level::{ActiveLevel, NONE};
use crate::fea::active::material::{MaterialHierarchy, MaterialSystem};
use crate::fea::deflation::{Deflated, Deflation};
use crate::fea::field::{ActiveNodes, NodalField};
use crate::fea::model::{Model, SolverOptions};
use crate::fea::multigrid::{CoarseSpace, MultigridOptions};
use crate::fea::operator::dot;
use crate::fea::solve::{Preconditioned, pcg_system};
use rayon::prelude::*;
use std::sync::Arc;

/// The compact system of a model and its sparse multigrid hierarchy.
pub struct ActiveSystem {
    h: ActiveHierarchy,
    opts: MultigridOptions,
    /// The compact element scales the hierarchy was built for.
    built_for: Vec<f64>,
    /// The shared element matrix (for the deflation space's `K Z`).
    ke: Vec<f64>,
    /// The rigid motions of the design's free pieces ([`MultigridOptions::deflate`]).
    deflation: Option<Deflation>,
    /// The fine level's nodes, shared by the solutions' fields.
    nodes: Arc<ActiveNodes>,
    /// Per compact element, its place among the active elements in ascending box order
    /// ([`ActiveSystem::from_box_order`]), built on first use.
    box_order: std::sync::OnceLock<Vec<u32>>,
    /// The material-aware coarse space of the current design ([`CoarseSpace::Material`]); the
    /// geometric levels of `h` then hold no numbers.
    material: Option<MaterialHierarchy>,
}

/// One solve's result in the box numbering.
pub struct ActiveSolve {
    /// Displacements, one value per dof of the box lattice (zero outside the active set).
    pub displacement: Vec<f64>,
    /// CG iterations.
    pub iterations: usize,
    /// `‖f − K u‖ / ‖f‖` on the compact system.
    pub relative_residual: f64,
}

impl Preconditioned for ActiveHierarchy {
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.apply_level(0, x, y);
    }
    fn fixed(&self) -> &[usize] {
        ActiveHierarchy::fixed(self)
    }
    fn precondition(&mut self, r: &[f64], z: &mut [f64], scratch: &mut [f64]) {
        ActiveHierarchy::precondition(self, r, z, scratch);
    }
}

impl ActiveSystem {
    /// The sparse system of `model`: its active elements ([`Model::active`], all cells when
    /// `None`), their nodes, and the supports' fixed dofs among them.
    pub fn new(model: &Model, opts: &MultigridOptions) -> Result<Self> {
        let lat = model.lattice;
        let set = match &model.active {
            Some(a) => BrickSet::from_mask(lat.dim, lat.elems, a),
            None => BrickSet::from_mask(lat.dim, lat.elems, &vec![true; lat.num_elems()]),
        };
        let level = ActiveLevel::new(lat, set)?;
        let d = lat.dim;
        let fixed_mask: Vec<bool> = (0..level.num_dofs())
            .map(|i| model.is_support_dof(d * level.node_box(i / d) + i % d))
            .collect();
        Self::from_parts(level, &model.element.stiffness, fixed_mask, opts)
    }

    /// The system of the active elements of `fine` with shared element matrix `ke` and fixed
    /// dofs `fixed_mask` (one flag per dof of `fine`), without a [`Model`]: nothing of the size
    /// of the box is allocated (for domains whose box would not fit).
    pub fn from_parts(
        fine: ActiveLevel,
        ke: &[f64],
        fixed_mask: Vec<bool>,
        opts: &MultigridOptions,
    ) -> Result<Self> {
        let nodes = Arc::new(ActiveNodes::of_level(&fine));
        let h = ActiveHierarchy::new(fine, ke, fixed_mask, opts)?;
        Ok(Self {
            nodes,
            box_order: std::sync::OnceLock::new(),
            h,
            opts: *opts,
            built_for: Vec::new(),
            ke: ke.to_vec(),
            deflation: None,
            material: None,
        })
    }

    /// The multigrid options it was built with.
    pub fn options(&self) -> &MultigridOptions {
        &self.opts
    }

    /// The fine level's nodes: where this system's [`NodalField`]s live.
    pub fn nodes(&self) -> &Arc<ActiveNodes> {
        &self.nodes
    }

    /// The compact dof vector `v` as a field on this system's nodes.
    pub fn field(&self, v: Vec<f64>) -> NodalField {
        NodalField::on_nodes(self.h.fine().lat.dim, v, self.nodes.clone())
    }

    /// The hierarchy.
    pub fn hierarchy(&self) -> &ActiveHierarchy {
        &self.h
    }

    /// Number of multigrid levels (of the material coarse space when it is used).
    pub fn num_levels(&self) -> usize {
        self.material
            .as_ref()
            .map_or(self.h.num_levels(), MaterialHierarchy::num_levels)
    }

    /// The material-aware coarse space of the current design, when
    /// [`CoarseSpace::Material`] is set.
    pub fn material(&self) -> Option<&MaterialHierarchy> {
        self.material.as_ref()
    }

    /// Per active element (compact order), the value of the box array `v`.
    pub fn gather_elems(&self, v: &[f64]) -> Vec<f64> {
        let fine = self.h.fine();
        (0..fine.num_elems()).map(|e| v[fine.elem_box(e)]).collect()
    }

    /// Per active element (compact order), the value of `v`, which holds one value per active
    /// element in ascending box order (a design given on the model's cells only).
    pub fn from_box_order(&self, v: &[f64]) -> Vec<f64> {
        let order = self.box_order.get_or_init(|| {
            let fine = self.h.fine();
            let mut by_box: Vec<(usize, u32)> = (0..fine.num_elems())
                .into_par_iter()
                .map(|e| (fine.elem_box(e), e as u32))
                .collect();
            by_box.par_sort_unstable();
            let mut order = vec![0u32; by_box.len()];
            for (i, &(_, e)) in by_box.iter().enumerate() {
                order[e as usize] = i as u32;
            }
            order
        });
        order.iter().map(|&i| v[i as usize]).collect()
    }

    /// Per compact dof, the value of the box dof vector `v`.
    pub fn gather_dofs(&self, v: &[f64]) -> Vec<f64> {
        let fine = self.h.fine();
        let d = fine.lat.dim;
        (0..fine.num_dofs())
            .map(|i| v[d * fine.node_box(i / d) + i % d])
            .collect()
    }

    /// The box dof vector of compact `v` (zero outside the active set).
    pub fn scatter_dofs(&self, v: &[f64]) -> Vec<f64> {
        let fine = self.h.fine();
        let d = fine.lat.dim;
        let mut out = vec![0.0; fine.lat.num_dofs()];
        for (i, &x) in v.iter().enumerate() {
            out[d * fine.node_box(i / d) + i % d] = x;
        }
        out
    }

    /// Load case `c`'s force on the compact dofs for compact element scales `scale`, the fixed
    /// dofs included: [`Model::force`] restricted to the active nodes, with the same bits (each
    /// node adds its elements' weights in the box's element order).
    pub fn case_load(&self, model: &Model, c: usize, scale: &[f64]) -> Vec<f64> {
        let fine = self.h.fine();
        let (d, nn) = (fine.lat.dim, fine.lat.nodes_per_elem());
        let case = &model.cases[c];
        let mut f = self.gather_dofs(&case.force);
        let g = case.gravity;
        if g != glam::DVec3::ZERO && model.material.density > 0.0 {
            let w = model.material.density * model.element.volume / nn as f64;
            f.par_chunks_mut(d).enumerate().for_each(|(n, fn_)| {
                // The element with node n as corner l lies below it by l's bits: a larger l is
                // an earlier element of the box.
                for l in (0..nn).rev() {
                    let e = fine.incidence[n][l];
                    if e != NONE {
                        let s = scale[e as usize];
                        for a in 0..d {
                            fn_[a] += w * s.min(1.0) * g[a];
                        }
                    }
                }
            });
        }
        f
    }

    /// `f` with its fixed dofs set to zero (the right-hand side of the compact system). Call it
    /// after [`ActiveSystem::set_design`], which settles the fixed dofs.
    pub fn zero_fixed(&self, f: &mut [f64]) {
        for &i in self.h.fixed() {
            f[i] = 0.0;
        }
    }

    /// Build the hierarchy's numbers for the box element scales `scale` (kept if unchanged).
    pub fn set_design(&mut self, scale: &[f64]) -> Result<()> {
        let compact = self.gather_elems(scale);
        self.set_compact_design(&compact)
    }

    /// Build the hierarchy's numbers for compact element scales (the fine level's order).
    pub fn set_compact_design(&mut self, compact: &[f64]) -> Result<()> {
        if compact != self.built_for.as_slice() {
            self.built_for.clear();
            self.deflation = None;
            self.material = None;
            match self.opts.coarse_space {
                CoarseSpace::Geometric => self.h.set_design(compact)?,
                CoarseSpace::Material => {
                    self.h.set_fine_scale(compact);
                    self.material = Some(MaterialHierarchy::new(&self.h, &self.opts)?);
                }
            }
            if self.opts.deflate {
                let fine = self.h.fine();
                let mut fixed = vec![false; fine.num_dofs()];
                for &d in self.h.fixed() {
                    fixed[d] = true;
                }
                self.deflation = Deflation::pieces(fine, compact, &fixed, &self.ke)?;
            }
            self.built_for = compact.to_vec();
        }
        Ok(())
    }

    /// The deflation space of the current design, if it has free pieces.
    pub fn deflation(&self) -> Option<&Deflation> {
        self.deflation.as_ref()
    }

    /// PCG on the compact system for compact right-hand side `f` (zero at fixed dofs): the
    /// compact solution, iterations and relative residual `‖f − K u‖ / ‖f‖`.
    pub fn solve_compact(
        &mut self,
        f: &[f64],
        x0: Option<&[f64]>,
        opts: &SolverOptions,
    ) -> Result<(Vec<f64>, usize, f64)> {
        let r = match (&mut self.material, &mut self.deflation) {
            (Some(cycle), Some(deflation)) => pcg_system(
                &mut Deflated {
                    inner: &mut MaterialSystem {
                        fine: &self.h,
                        cycle,
                    },
                    deflation,
                },
                f.to_vec(),
                x0,
                opts,
            )?,
            (Some(cycle), None) => pcg_system(
                &mut MaterialSystem {
                    fine: &self.h,
                    cycle,
                },
                f.to_vec(),
                x0,
                opts,
            )?,
            (None, Some(deflation)) => pcg_system(
                &mut Deflated {
                    inner: &mut self.h,
                    deflation,
                },
                f.to_vec(),
                x0,
                opts,
            )?,
            (None, None) => pcg_system(&mut self.h, f.to_vec(), x0, opts)?,
        };
        let mut ku = vec![0.0; f.len()];
        self.h.apply_level(0, &r.x, &mut ku);
        let fnorm = dot(f, f).sqrt();
        let rnorm = ku
            .iter()
            .zip(f)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let rel = if fnorm > 0.0 { rnorm / fnorm } else { 0.0 };
        Ok((r.x, r.iterations, rel))
    }

    /// Solve for the box right-hand side `f` (zero at fixed dofs) with the design of the last
    /// [`ActiveSystem::set_design`], starting from the box vector `warm` when given.
    pub fn solve(
        &mut self,
        f: &[f64],
        warm: Option<&[f64]>,
        opts: &SolverOptions,
    ) -> Result<ActiveSolve> {
        let fc = self.gather_dofs(f);
        let x0 = warm.map(|w| self.gather_dofs(w));
        let (x, iterations, relative_residual) = self.solve_compact(&fc, x0.as_deref(), opts)?;
        Ok(ActiveSolve {
            displacement: self.scatter_dofs(&x),
            iterations,
            relative_residual,
        })
    }
}

//! The analysis sections of a problem: material (presets and overrides), solver, supports and loads → [`Model`].

use std::path::Path;
use std::sync::Arc;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::fea::bc::{Face, Load, LoadKind, Region, Support};
use crate::fea::element::{Material, Plane};
use crate::fea::model::{Model, SolverOptions};
use crate::fea::multigrid::MultigridOptions;
use crate::geom::{Occupancy, Solid};
use crate::problem::Problem;
use crate::problem::material::{preset, preset_names};
use crate::problem::spec::{BoxSpec, MaterialSpec, MaterialTable, RegionSpec};
use crate::prune::Mode;

/// Loads a mesh file as a [`Solid`] (for `mesh` regions and designs given as meshes).
pub fn load_solid(path: &Path) -> Result<Arc<dyn Solid + Send + Sync>> {
    let mesh = crate::geom::load_mesh(path)?;
    let solid = crate::geom::MeshSolid::new(&mesh, crate::geom::PmcMethod::Auto)
        .map_err(|e| Error::format(path, e.to_string()))?;
    Ok(Arc::new(solid))
}

impl Problem {
    /// The material: a preset, a preset with overrides, or every value given.
    pub fn material(&self) -> Result<Material> {
        let spec = self.file.material.as_ref().ok_or_else(|| {
            self.err(format!(
                "an analysis needs a material: add `material = \"SS304\"` (presets: {}) or a [material] table with youngs_modulus and poisson_ratio",
                preset_names()
            ))
        })?;
        let table = match spec {
            MaterialSpec::Preset(name) => MaterialTable {
                preset: Some(name.clone()),
                ..MaterialTable::default()
            },
            MaterialSpec::Table(t) => t.clone(),
        };
        let base = match &table.preset {
            Some(name) => Some(preset(name).ok_or_else(|| {
                self.err(format!(
                    "material preset \"{name}\" is unknown; presets are {} (or give youngs_modulus and poisson_ratio)",
                    preset_names()
                ))
            })?),
            None => None,
        };
        let need = |v: Option<f64>, from: Option<f64>, key: &str| -> Result<f64> {
            v.or(from).ok_or_else(|| {
                self.err(format!(
                    "[material] needs `{key}` (or `preset = \"NAME\"`, one of {})",
                    preset_names()
                ))
            })
        };
        if self.dim() == 3 && (table.plane.is_some() || table.thickness.is_some()) {
            return Err(self.err("[material] plane and thickness apply to 2D problems only"));
        }
        let material = Material {
            youngs_modulus: need(
                table.youngs_modulus,
                base.map(|p| p.youngs_modulus),
                "youngs_modulus",
            )?,
            poisson_ratio: need(
                table.poisson_ratio,
                base.map(|p| p.poisson_ratio),
                "poisson_ratio",
            )?,
            density: table.density.or(base.map(|p| p.density)).unwrap_or(0.0),
            void_scale: table.void_stiffness.unwrap_or(1e-6),
            plane: table.plane.unwrap_or(Plane::Stress),
            thickness: table.thickness.unwrap_or(1.0),
        };
        material.validate().map_err(|e| self.err(e))?;
        Ok(material)
    }

    /// Solver settings from `[solver]` (defaults for missing keys).
    pub fn solver_options(&self) -> Result<SolverOptions> {
        let d = SolverOptions::default();
        let s = &self.file.solver;
        let options = SolverOptions {
            method: s.method.unwrap_or(d.method),
            tolerance: s.tolerance.unwrap_or(d.tolerance),
            max_iterations: s.max_iterations.unwrap_or(d.max_iterations),
            direct_max_dofs: s.direct_max_dofs.unwrap_or(d.direct_max_dofs),
            multigrid: MultigridOptions {
                smoother: s.smoother.unwrap_or(d.multigrid.smoother),
                omega: s.jacobi_omega.unwrap_or(d.multigrid.omega),
                sweeps: s.smoothing_sweeps.unwrap_or(d.multigrid.sweeps),
                max_coarse_dofs: s.max_coarse_dofs.unwrap_or(d.multigrid.max_coarse_dofs),
                coarse_precision: s.coarse_precision.unwrap_or(d.multigrid.coarse_precision),
                deflate: s.deflate_pieces.unwrap_or(d.multigrid.deflate),
                cycle: s.cycle.unwrap_or(d.multigrid.cycle),
                coarse_space: s.coarse_space.unwrap_or(d.multigrid.coarse_space),
            },
            check_islands: true,
            layout: s.layout.unwrap_or(d.layout),
        };
        if !(options.multigrid.omega > 0.0 && options.multigrid.omega < 1.0) {
            return Err(self.err(format!(
                "[solver] jacobi_omega = {} must be in (0, 1)",
                options.multigrid.omega
            )));
        }
        Ok(options)
    }

    /// The supports as library values.
    pub fn supports(&self) -> Result<Vec<Support>> {
        let dim = self.dim();
        let mut supports = Vec::new();
        for (i, s) in self.file.supports.iter().enumerate() {
            let name = s.name.clone().unwrap_or(format!("support {}", i + 1));
            let region = self
                .node_region(&s.region, dim)
                .map_err(|e| self.err(format!("[[support]] '{name}': {e}")))?;
            let mut fix = [s.fix.is_none(); 3];
            for a in s.fix.iter().flatten() {
                let axis = match a.as_str() {
                    "x" => 0,
                    "y" => 1,
                    "z" if dim == 3 => 2,
                    _ => {
                        return Err(self.err(format!(
                            "support '{name}': fix entry {a:?} is not one of {}",
                            if dim == 3 {
                                "\"x\", \"y\", \"z\""
                            } else {
                                "\"x\", \"y\""
                            }
                        )));
                    }
                };
                fix[axis] = true;
            }
            supports.push(Support { name, region, fix });
        }
        Ok(supports)
    }

    /// The loads as library values.
    pub fn loads(&self) -> Result<Vec<Load>> {
        let dim = self.dim();
        let mut loads = Vec::new();
        for (i, l) in self.file.loads.iter().enumerate() {
            let name = l.name.clone().unwrap_or(format!("load {}", i + 1));
            let count = [l.force.is_some(), l.pressure.is_some(), l.gravity.is_some()]
                .iter()
                .filter(|&&b| b)
                .count();
            if count != 1 {
                return Err(self.err(format!(
                    "load '{name}' must have exactly one of force, pressure, gravity"
                )));
            }
            let kind = if let Some(f) = &l.force {
                LoadKind::Force(
                    vector(f, dim, &format!("load '{name}' force")).map_err(|e| self.err(e))?,
                )
            } else if let Some(p) = l.pressure {
                LoadKind::Pressure(p)
            } else {
                let g = l.gravity.as_deref().unwrap_or(&[]);
                LoadKind::Gravity(
                    vector(g, dim, &format!("load '{name}' gravity")).map_err(|e| self.err(e))?,
                )
            };
            let region = match (&l.region, kind) {
                (Some(_), LoadKind::Gravity(_)) => {
                    return Err(self.err(format!(
                        "load '{name}': `region` does not belong to a gravity load (gravity acts on all the material, by its density); remove `region`"
                    )));
                }
                (Some(r), _) => self
                    .node_region(r, dim)
                    .map_err(|e| self.err(format!("[[load]] '{name}': {e}")))?,
                (None, LoadKind::Gravity(_)) => Region::Box {
                    min: DVec3::splat(f64::MIN),
                    max: DVec3::splat(f64::MAX),
                },
                (None, _) => {
                    return Err(self.err(format!("load '{name}' needs a region")));
                }
            };
            loads.push(Load {
                name,
                case: l.case.clone().unwrap_or_else(|| "default".into()),
                region,
                kind,
            });
        }
        Ok(loads)
    }

    /// Build the analysis model (grid, material, supports, loads, solver), once per problem.
    pub fn model(&self) -> Result<Model> {
        let grid = self.grid()?;
        let material = self.material()?;
        let options = self.solver_options()?;
        let supports = self.supports()?;
        let loads = self.loads()?;
        let cells = self.domain_design()?;
        let active = cells.as_ref().map(|o| o.cells.as_slice());
        Model::on_cells(grid, material, &supports, &loads, options, active).map_err(|e| self.err(e))
    }

    /// The model for exploring from `start`: only the start set's cells are in the system.
    ///
    /// Exploration only removes material, so no design it traces has solid outside its start
    /// set; the cells outside would sit at the void stiffness in a box model and are left out
    /// here (with their nodes), which changes a compliance by that void stiffness only (see
    /// `tests/sparse_grid.rs`). Supports and loads select among the start set's nodes, so a
    /// load whose region the pruning emptied is an error, not a force on void. A start set that
    /// covers the whole box gives the box model ([`Problem::model`]).
    pub fn model_on(&self, start: &Occupancy) -> Result<Model> {
        if start.cells.iter().all(|&c| c) {
            return self.model();
        }
        let grid = self.grid()?;
        if start.spec.dims != grid.dims {
            return Err(self.err(format!(
                "the start set's grid {:?} is not the problem's {:?}",
                start.spec.dims, grid.dims
            )));
        }
        let material = self.material()?;
        let options = self.solver_options()?;
        let supports = self.supports()?;
        let loads = self.loads()?;
        Model::on_cells(
            grid,
            material,
            &supports,
            &loads,
            options,
            Some(&start.cells),
        )
        .map_err(|e| self.err(e))
    }

    /// The model for analysing `design` (`analyze --design`): only its cells within the
    /// domain's are in the system, so a part's analysis costs its own cells, not its box's.
    ///
    /// Supports and loads select among the design's nodes, as on exploration's start set
    /// ([`Problem::model_on`]); the pieces that no face joins to a support are left out, and
    /// the islands among them are reported as the solve reports them, a loaded one as an error
    /// ([`Model::on_design_cells`]). The compliance differs from that of the design on the
    /// domain's model by the void stiffness only (`tests/analyze_cells.rs`).
    pub fn model_of_design(&self, design: &Occupancy) -> Result<Model> {
        let grid = self.grid()?;
        if design.spec.dims != grid.dims {
            return Err(self.err(format!(
                "the design's grid {:?} is not the problem's {:?}; read it onto the problem's grid",
                design.spec.dims, grid.dims
            )));
        }
        let mut cells = design.cells.clone();
        let domain = self.domain_design()?;
        if let Some(domain) = &domain {
            for (c, &d) in cells.iter_mut().zip(&domain.cells) {
                *c &= d;
            }
        }
        if !cells.iter().any(|&c| c) {
            return Err(self.err(
                "the design has no solid cell inside the domain: nothing to analyse; check that \
                 the design file is of this problem",
            ));
        }
        let material = self.material()?;
        let options = self.solver_options()?;
        let supports = self.supports()?;
        let loads = self.loads()?;
        Model::on_design_cells(
            grid,
            material,
            &supports,
            &loads,
            options,
            &cells,
            domain.as_ref().map(|d| d.cells.as_slice()),
        )
        .map_err(|e| match e {
            Error::Numerical(m) => Error::Numerical(format!("{}: {m}", self.path.display())),
            e => self.err(e),
        })
    }

    /// The design the problem describes before any pruning: the domain's cells (centre inside)
    /// for a mesh domain, `None` (every cell solid) for a box.
    pub fn domain_design(&self) -> Result<Option<Occupancy>> {
        let (domain, voxel) = self.domain()?;
        match domain {
            crate::prune::Domain::Box { .. } => Ok(None),
            d @ crate::prune::Domain::Mesh(_) => {
                let spec = d
                    .grid(voxel)
                    .map_err(|e| self.err(format!("[domain] voxel: {e}")))?;
                Ok(Some(d.cells(spec, Mode::Center)))
            }
        }
    }

    fn node_region(&self, r: &RegionSpec, dim: usize) -> Result<Region> {
        let n = [
            r.bounds.is_some(),
            r.face.is_some(),
            r.point.is_some(),
            r.mesh.is_some(),
        ]
        .iter()
        .filter(|&&b| b)
        .count();
        if n != 1 {
            return Err(Error::Invalid(
                "a region needs exactly one of box, face, point, mesh".into(),
            ));
        }
        if let Some(b) = &r.bounds {
            let (min, max) = box_of(b, dim, "region box")?;
            return Ok(Region::Box { min, max });
        }
        if let Some(f) = &r.face {
            return Ok(Region::Face(Face::parse(f)?));
        }
        if let Some(p) = &r.point {
            return Ok(Region::Point(vector(p, dim, "region point")?));
        }
        let path = self.resolve(r.mesh.as_deref().unwrap_or(Path::new("")));
        // As in pruning, a mesh region must be closed: its inside is undefined otherwise.
        let mesh = crate::geom::load_mesh(&path)?;
        let solid = crate::prune::constraints::closed_solid(
            &mesh,
            &format!("region mesh {}", path.display()),
        )?;
        Ok(Region::Solid(Arc::new(solid)))
    }
}

fn vector(v: &[f64], dim: usize, what: &str) -> Result<DVec3> {
    if v.len() != dim {
        return Err(Error::Invalid(format!(
            "{what} has {} components; this problem is {dim}D",
            v.len()
        )));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(Error::Invalid(format!("{what} {v:?} is not finite")));
    }
    Ok(DVec3::new(v[0], v[1], if dim == 3 { v[2] } else { 0.0 }))
}

fn box_of(b: &BoxSpec, dim: usize, what: &str) -> Result<(DVec3, DVec3)> {
    if b.min.len() != dim || b.max.len() != dim {
        return Err(Error::Invalid(format!(
            "{what}: min and max need {dim} coordinates each (got {} and {})",
            b.min.len(),
            b.max.len()
        )));
    }
    let min = vector(&b.min, dim, what)?;
    let max = vector(&b.max, dim, what)?;
    if max.cmplt(min).any() {
        return Err(Error::Invalid(format!(
            "{what}: max {max} is below min {min}"
        )));
    }
    Ok((min, max))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Problem> {
        Problem::parse(text, Path::new("test.toml"))
    }

    #[test]
    fn an_unknown_key_is_named_with_its_line() {
        let text = "[domain]\nbox = { min = [0, 0], max = [4, 2] }\nvoxel = 1.0\nvoxels = 2\n\
                    [material]\nyoungs_modulus = 1.0\npoisson_ratio = 0.3\n";
        let e = parse(text).unwrap_err().to_string();
        assert!(e.contains("voxels") && e.contains("line 4"), "{e}");
    }

    #[test]
    fn the_cantilever_example_builds_its_model() {
        let text = r#"
[domain]
box = { min = [0, 0, 0], max = [48, 12, 12] }
voxel = 4.0
[material]
youngs_modulus = 1000.0
poisson_ratio = 0.3
[[support]]
region = { box = { min = [0, 0, 0], max = [0, 12, 12] } }
fix = ["x", "y", "z"]
[[load]]
region = { box = { min = [48, 0, 0], max = [48, 12, 12] } }
force = [0, 0, -1]
"#;
        let m = parse(text).unwrap().model().unwrap();
        assert_eq!(m.grid.dims, [12, 3, 3]);
        assert_eq!(m.supports[0].dofs.len(), 16 * 3);
        let f = &m.cases[0].force;
        assert!((f.iter().sum::<f64>() + 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_non_finite_modulus_is_an_error_naming_the_key() {
        let text = "[domain]\nbox = { min = [0, 0], max = [4, 2] }\nvoxel = 1.0\n\
                    [material]\nyoungs_modulus = nan\npoisson_ratio = 0.3\n\
                    [[support]]\nregion = { face = \"x-\" }\n";
        let e = parse(text).unwrap().model().err().unwrap().to_string();
        assert!(
            e.contains("youngs_modulus") && e.contains("test.toml"),
            "{e}"
        );
    }

    #[test]
    fn a_preset_gives_its_values_and_keys_override_them() {
        let base = "[domain]\nbox = { min = [0, 0, 0], max = [4, 2, 2] }\nvoxel = 1.0\n";
        let m = parse(&format!("material = \"SS304\"\n{base}"))
            .unwrap()
            .material()
            .unwrap();
        assert_eq!(m.youngs_modulus, 193_000.0);
        assert_eq!(m.density, 8.0e-9);
        let m = parse(&format!(
            "{base}[material]\npreset = \"Al6061\"\npoisson_ratio = 0.31\n"
        ))
        .unwrap()
        .material()
        .unwrap();
        assert_eq!((m.youngs_modulus, m.poisson_ratio), (68_900.0, 0.31));
        let e = parse(&format!("material = \"steel\"\n{base}"))
            .unwrap()
            .material()
            .unwrap_err()
            .to_string();
        assert!(e.contains("steel") && e.contains("SS304"), "{e}");
        let e = parse(base).unwrap().material().unwrap_err().to_string();
        assert!(e.contains("needs a material"), "{e}");
    }
}

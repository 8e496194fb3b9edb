//! The analysis problem file (TOML): domain box and voxel, material, solver, supports and loads; every key is documented in the README.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::DVec3;
use serde::Deserialize;

use crate::error::{Error, Result};
use crate::fea::bc::{Face, Load, LoadKind, Region, Support};
use crate::fea::element::{Material, Plane};
use crate::fea::model::{Method, Model, SolverOptions};
use crate::fea::multigrid::MultigridOptions;
use crate::geom::{GridSpec, Solid};

/// The whole file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemFile {
    /// The design domain and its voxel grid.
    pub domain: DomainSpec,
    /// The material.
    pub material: MaterialSpec,
    /// Solver settings (all optional).
    #[serde(default)]
    pub solver: SolverSpec,
    /// Supports, `[[support]]`.
    #[serde(default, rename = "support")]
    pub supports: Vec<SupportSpec>,
    /// Loads, `[[load]]`.
    #[serde(default, rename = "load")]
    pub loads: Vec<LoadSpec>,
    /// Pointwise constraints, read by `feasible prune` (see `prune::problem`).
    #[serde(default, rename = "constraint")]
    pub constraints: Option<toml::Value>,
    /// Preserved regions, read by `feasible prune`.
    #[serde(default)]
    pub preserve: Option<toml::Value>,
    /// Exploration settings, read by `feasible explore`.
    #[serde(default)]
    pub explore: Option<toml::Value>,
}

/// `[domain]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSpec {
    /// The domain box; two coordinates per corner make a 2D problem.
    #[serde(rename = "box")]
    pub bounds: BoxSpec,
    /// Voxel edge length.
    pub voxel: f64,
    /// Pruning's default classification mode (read by `feasible prune`).
    #[serde(default)]
    pub mode: Option<toml::Value>,
    /// Pruning's regularization flag (read by `feasible prune`).
    #[serde(default)]
    pub regularize: Option<toml::Value>,
}

/// `{ min = [..], max = [..] }` with 2 or 3 coordinates.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Minimum corner.
    pub min: Vec<f64>,
    /// Maximum corner.
    pub max: Vec<f64>,
}

/// `[material]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Young's modulus.
    pub youngs_modulus: f64,
    /// Poisson ratio.
    pub poisson_ratio: f64,
    /// Mass density (for gravity), default 0.
    #[serde(default)]
    pub density: f64,
    /// Ersatz stiffness of void relative to solid, default 1e-6.
    #[serde(default = "default_void")]
    pub void_stiffness: f64,
    /// 2D: "stress" (default) or "strain".
    #[serde(default)]
    pub plane: Option<Plane>,
    /// 2D: thickness, default 1.
    #[serde(default)]
    pub thickness: Option<f64>,
}

fn default_void() -> f64 {
    1e-6
}

/// `[solver]`.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// "auto" (default), "multigrid" or "direct".
    pub method: Option<Method>,
    /// Relative residual tolerance, default 1e-8.
    pub tolerance: Option<f64>,
    /// CG iteration limit, default 2000.
    pub max_iterations: Option<usize>,
    /// Jacobi sweeps before and after each coarse correction, default 1.
    pub smoothing_sweeps: Option<usize>,
    /// Jacobi damping, default 0.6.
    pub jacobi_omega: Option<f64>,
    /// Coarsest multigrid level size (dofs), default 8000.
    pub max_coarse_dofs: Option<usize>,
    /// "auto" solves directly up to this many dofs, default 5000.
    pub direct_max_dofs: Option<usize>,
}

/// A region: exactly one of `box`, `face`, `point`, `mesh`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionSpec {
    /// Grid nodes in a box (boundary included).
    #[serde(rename = "box")]
    pub bounds: Option<BoxSpec>,
    /// Nodes on a domain face: "x-", "x+", "y-", "y+", "z-", "z+".
    pub face: Option<String>,
    /// The node nearest to a point.
    pub point: Option<Vec<f64>>,
    /// Nodes inside a closed mesh (path relative to the problem file).
    pub mesh: Option<PathBuf>,
}

/// `[[support]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportSpec {
    /// Name for messages and reports (default "support N").
    pub name: Option<String>,
    /// Where.
    pub region: RegionSpec,
    /// Fixed axes, subset of ["x", "y", "z"]; default all.
    pub fix: Option<Vec<String>>,
}

/// `[[load]]`: exactly one of `force`, `pressure`, `gravity`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    /// Name for messages and reports (default "load N").
    pub name: Option<String>,
    /// Load case name (default "default"); cases are solved one after the other.
    pub case: Option<String>,
    /// Where (not for gravity).
    pub region: Option<RegionSpec>,
    /// Total force, shared equally by the selected nodes.
    pub force: Option<Vec<f64>>,
    /// Pressure on a face region (force per area, positive pushes inward).
    pub pressure: Option<f64>,
    /// Body acceleration (times the material density).
    pub gravity: Option<Vec<f64>>,
}

/// Loads a mesh file as a [`Solid`] (for `mesh` regions and `--design`).
pub fn load_solid(path: &Path) -> Result<Arc<dyn Solid + Send + Sync>> {
    let mesh = crate::geom::load_mesh(path)?;
    let solid = crate::geom::MeshSolid::new(&mesh, crate::geom::PmcMethod::Auto)
        .map_err(|e| Error::format(path, e.to_string()))?;
    Ok(Arc::new(solid))
}

impl ProblemFile {
    /// Parse a problem file; errors name the file, the line and the offending key.
    pub fn read(path: &Path) -> Result<ProblemFile> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text).map_err(|m| Error::format(path, m))
    }

    /// Parse problem text.
    pub fn parse(text: &str) -> std::result::Result<ProblemFile, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    /// The voxel grid of the domain.
    pub fn grid(&self) -> Result<GridSpec> {
        let (min, max, _) = box_of(&self.domain.bounds, None, "[domain] box")?;
        GridSpec::covering(min, max, self.domain.voxel)
            .map_err(|e| Error::Invalid(format!("[domain]: {e}")))
    }

    /// Spatial dimension: 2 when the domain box has two coordinates.
    pub fn dim(&self) -> usize {
        if self.domain.bounds.min.len() == 2 {
            2
        } else {
            3
        }
    }

    /// Build the analysis model; `base` is the directory that relative mesh paths start from.
    pub fn model(&self, base: &Path) -> Result<Model> {
        let dim = self.dim();
        let grid = self.grid()?;
        let m = &self.material;
        if dim == 3 && (m.plane.is_some() || m.thickness.is_some()) {
            return Err(Error::Invalid(
                "[material] plane and thickness apply to 2D problems only".into(),
            ));
        }
        let material = Material {
            youngs_modulus: m.youngs_modulus,
            poisson_ratio: m.poisson_ratio,
            density: m.density,
            void_scale: m.void_stiffness,
            plane: m.plane.unwrap_or(Plane::Stress),
            thickness: m.thickness.unwrap_or(1.0),
        };
        let d = SolverOptions::default();
        let s = &self.solver;
        let options = SolverOptions {
            method: s.method.unwrap_or(d.method),
            tolerance: s.tolerance.unwrap_or(d.tolerance),
            max_iterations: s.max_iterations.unwrap_or(d.max_iterations),
            direct_max_dofs: s.direct_max_dofs.unwrap_or(d.direct_max_dofs),
            multigrid: MultigridOptions {
                omega: s.jacobi_omega.unwrap_or(d.multigrid.omega),
                sweeps: s.smoothing_sweeps.unwrap_or(d.multigrid.sweeps),
                max_coarse_dofs: s.max_coarse_dofs.unwrap_or(d.multigrid.max_coarse_dofs),
            },
            check_islands: true,
        };
        if !(options.multigrid.omega > 0.0 && options.multigrid.omega < 1.0) {
            return Err(Error::Invalid(format!(
                "[solver] jacobi_omega = {} must be in (0, 1)",
                options.multigrid.omega
            )));
        }
        let mut supports = Vec::new();
        for (i, s) in self.supports.iter().enumerate() {
            let name = s.name.clone().unwrap_or(format!("support {}", i + 1));
            let region = region_of(&s.region, dim, base).map_err(|e| named(&name, e))?;
            let mut fix = [s.fix.is_none(); 3];
            for a in s.fix.iter().flatten() {
                let axis = match a.as_str() {
                    "x" => 0,
                    "y" => 1,
                    "z" if dim == 3 => 2,
                    _ => {
                        return Err(Error::Invalid(format!(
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
        let mut loads = Vec::new();
        for (i, l) in self.loads.iter().enumerate() {
            let name = l.name.clone().unwrap_or(format!("load {}", i + 1));
            let count = [l.force.is_some(), l.pressure.is_some(), l.gravity.is_some()]
                .iter()
                .filter(|&&b| b)
                .count();
            if count != 1 {
                return Err(Error::Invalid(format!(
                    "load '{name}' must have exactly one of force, pressure, gravity"
                )));
            }
            let kind = if let Some(f) = &l.force {
                LoadKind::Force(vector(f, dim, &format!("load '{name}' force"))?)
            } else if let Some(p) = l.pressure {
                LoadKind::Pressure(p)
            } else {
                let g = l.gravity.as_deref().unwrap_or(&[]);
                LoadKind::Gravity(vector(g, dim, &format!("load '{name}' gravity"))?)
            };
            let region = match (&l.region, kind) {
                (Some(r), _) => region_of(r, dim, base).map_err(|e| named(&name, e))?,
                (None, LoadKind::Gravity(_)) => Region::Box {
                    min: DVec3::splat(f64::MIN),
                    max: DVec3::splat(f64::MAX),
                },
                (None, _) => {
                    return Err(Error::Invalid(format!("load '{name}' needs a region")));
                }
            };
            loads.push(Load {
                name,
                case: l.case.clone().unwrap_or_else(|| "default".into()),
                region,
                kind,
            });
        }
        Model::new(grid, material, &supports, &loads, options)
    }
}

fn named(name: &str, e: Error) -> Error {
    Error::Invalid(format!("'{name}': {e}"))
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

fn box_of(b: &BoxSpec, dim: Option<usize>, what: &str) -> Result<(DVec3, DVec3, usize)> {
    let d = b.min.len();
    if !(d == 2 || d == 3) || b.max.len() != d || dim.is_some_and(|x| x != d) {
        return Err(Error::Invalid(format!(
            "{what}: min and max need {} coordinates each (got {} and {})",
            dim.map_or("2 or 3".to_string(), |x| x.to_string()),
            b.min.len(),
            b.max.len()
        )));
    }
    let min = vector(&b.min, d, what)?;
    let max = vector(&b.max, d, what)?;
    if max.cmplt(min).any() {
        return Err(Error::Invalid(format!(
            "{what}: max {max} is below min {min}"
        )));
    }
    Ok((min, max, d))
}

fn region_of(r: &RegionSpec, dim: usize, base: &Path) -> Result<Region> {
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
        let (min, max, _) = box_of(b, Some(dim), "region box")?;
        return Ok(Region::Box { min, max });
    }
    if let Some(f) = &r.face {
        return Ok(Region::Face(Face::parse(f)?));
    }
    if let Some(p) = &r.point {
        return Ok(Region::Point(vector(p, dim, "region point")?));
    }
    let path = base.join(r.mesh.as_deref().unwrap_or(Path::new("")));
    Ok(Region::Solid(load_solid(&path)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_is_named() {
        let text = "[domain]\nbox = { min = [0, 0], max = [4, 2] }\nvoxel = 1.0\nvoxels = 2\n\
                    [material]\nyoungs_modulus = 1.0\npoisson_ratio = 0.3\n";
        let e = ProblemFile::parse(text).unwrap_err();
        assert!(e.contains("voxels"), "{e}");
    }

    #[test]
    fn issue_example_builds() {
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
        let p = ProblemFile::parse(text).unwrap();
        let m = p.model(Path::new(".")).unwrap();
        assert_eq!(m.grid.dims, [12, 3, 3]);
        assert_eq!(m.supports[0].dofs.len(), 16 * 3);
        let f = &m.cases[0].force;
        assert!((f.iter().sum::<f64>() + 1.0).abs() < 1e-12);
    }

    #[test]
    fn nan_and_bad_values_are_errors() {
        let text = "[domain]\nbox = { min = [0, 0], max = [4, 2] }\nvoxel = 1.0\n\
                    [material]\nyoungs_modulus = nan\npoisson_ratio = 0.3\n\
                    [[support]]\nregion = { face = \"x-\" }\n";
        let p = ProblemFile::parse(text).unwrap();
        let e = p.model(Path::new(".")).err().unwrap().to_string();
        assert!(e.contains("youngs_modulus"), "{e}");
    }
}

//! The problem file: one typed schema ([`spec`]) for every command, read once into a [`Problem`].
//!
//! A problem states the domain and its voxel grid, the pointwise constraints, preserved regions,
//! material, supports, loads, solver and exploration settings. `prune`, `analyze` and `explore`
//! all read the same file: every file one command accepts, the others accept, and each takes the
//! sections it needs as library values ([`Problem::domain`], [`Problem::constraints`],
//! [`Problem::preserved`], [`Problem::model`]). Paths are relative to the problem file. Errors
//! name the file, the key and what to do.

pub mod analysis;
pub mod material;
pub mod motion;
pub mod prune;
pub mod spec;

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::geom::{GridSpec, TriMesh, load_mesh};

pub use spec::ProblemFile;

/// A parsed problem file with the path its relative paths start from.
#[derive(Clone, Debug)]
pub struct Problem {
    /// The file it came from (used in messages and to resolve relative paths).
    pub path: PathBuf,
    /// The parsed file.
    pub file: ProblemFile,
}

impl Problem {
    /// Read and parse a problem file; unknown keys and bad values are errors naming the key and line.
    pub fn read(path: &Path) -> Result<Problem> {
        if path.is_dir() {
            return Err(Error::format(path, "is a directory, not a problem file"));
        }
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parse problem text as if read from `path` (relative paths start from its folder).
    pub fn parse(text: &str, path: &Path) -> Result<Problem> {
        let file: ProblemFile =
            toml::from_str(text).map_err(|e| Error::format(path, e.to_string()))?;
        Ok(Problem {
            path: path.to_path_buf(),
            file,
        })
    }

    /// The problem's name: `name = …`, else the file stem.
    pub fn name(&self) -> String {
        self.file.name.clone().unwrap_or_else(|| {
            self.path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "problem".into())
        })
    }

    /// The folder that relative paths start from.
    pub fn base(&self) -> &Path {
        match self.path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        }
    }

    /// `p` relative to the problem file's folder (absolute paths unchanged).
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base().join(p)
        }
    }

    /// Load a mesh named by `key`; errors name the problem file and the key.
    pub fn mesh(&self, p: &Path, key: &str) -> Result<TriMesh> {
        load_mesh(self.resolve(p)).map_err(|e| self.err(format!("{key}: {e}")))
    }

    /// An error about this problem file.
    pub fn err(&self, m: impl std::fmt::Display) -> Error {
        Error::format(&self.path, m.to_string())
    }

    /// The spatial dimension: 2 when the domain box has two coordinates per corner, else 3.
    pub fn dim(&self) -> usize {
        match &self.file.domain.bounds {
            Some(b) if b.min.len() == 2 => 2,
            _ => 3,
        }
    }

    /// A 2D part's thickness, `[material] thickness` (default 1), used alike in mass, in every
    /// 3D export (the maximal set's mesh and the designs' meshes are the planar outline extruded
    /// over [`crate::geom::isosurface::plate_z`]: from the grid's plane, `z = 0`, up to
    /// `z = thickness`) and in reading a 3D mesh back as a 2D design;
    /// `None` for a 3D problem.
    pub fn thickness(&self) -> Option<f64> {
        if self.dim() != 2 {
            return None;
        }
        Some(match &self.file.material {
            Some(crate::problem::spec::MaterialSpec::Table(t)) => t.thickness.unwrap_or(1.0),
            _ => 1.0,
        })
    }

    /// The voxel grid of the domain: cells of edge `[domain] voxel` covering its box or mesh.
    pub fn grid(&self) -> Result<GridSpec> {
        let (domain, voxel) = self.domain()?;
        domain
            .grid(voxel)
            .map_err(|e| self.err(format!("[domain] voxel: {e}")))
    }

    /// Refuse `work` on `model` when its estimated peak memory exceeds the budget, like
    /// [`Problem::check_memory`], counting the cells the solve holds: the model's cells alone on
    /// the sparse layout ([`crate::fea::Model::sparse`]), every cell of the box on the dense one.
    /// Call [`Problem::check_memory`] with [`crate::memory::Work::Model`] before building it.
    pub fn check_model_memory(
        &self,
        what: &str,
        model: &crate::fea::Model,
        work: crate::memory::Work,
    ) -> Result<()> {
        let cells = match model.sparse(&model.options) {
            true => model.num_cells(),
            false => model.lattice.num_elems(),
        };
        crate::memory::check(what, work, cells as u64, model.grid.spacing, self.dim())
            .map_err(|e| self.err(format!("[domain] voxel: {e}")))
    }

    /// Refuse `work` (what a command does on the domain grid) when its estimated peak memory
    /// exceeds the available memory or `--max-memory` ([`crate::memory::check`]); the error
    /// names the file, the estimate and the `[domain] voxel` that would fit. Pruning work is
    /// costed with FFT grids when a constraint needs them.
    pub fn check_memory(&self, what: &str, work: crate::memory::Work) -> Result<()> {
        use crate::memory::Work;
        // Counted from the domain's box before the grid is built, so that a grid too large to
        // build gets the same answer: the estimate and the voxel that fits.
        let (domain, voxel) = self.domain()?;
        let b = domain.bounds();
        let cells = GridSpec::covering_cells(b.min, b.max, voxel).unwrap_or(0.0);
        let fft = self.file.constraints.iter().any(|c| {
            matches!(
                c.kind.as_str(),
                "fixture_accessibility" | "minkowski_containment"
            )
        });
        let work = match work {
            Work::Prune if fft => Work::PruneFft,
            w => w,
        };
        let check = |w: Work| {
            crate::memory::check(
                what,
                w,
                cells.min(u64::MAX as f64) as u64,
                voxel,
                self.dim(),
            )
            .map_err(|e| self.err(format!("[domain] voxel: {e}")))
        };
        check(work)?;
        // Commands that analyse also prune first when there are constraints.
        if matches!(work, Work::Analyze | Work::Explore) && fft {
            check(Work::PruneFft)?;
        }
        Ok(())
    }
}

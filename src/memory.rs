//! Memory guards: every command estimates its peak memory from the grid before it allocates,
//! and stops with an error that gives the estimate and the voxel size that would fit.
//!
//! The budget is the process-wide limit set by [`set_limit`] (the CLI's `--max-memory`) when
//! there is one, else the machine's available memory (`MemAvailable` in `/proc/meminfo`).
//! Without either (no `/proc/meminfo`, no limit) nothing is refused.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

/// The limit set by [`set_limit`], bytes; 0 means none.
static LIMIT: AtomicU64 = AtomicU64::new(0);

/// Set a process-wide memory limit in bytes (the CLI's `--max-memory`); `None` clears it.
pub fn set_limit(bytes: Option<u64>) {
    LIMIT.store(bytes.unwrap_or(0), Ordering::Relaxed);
}

/// The machine's available memory in bytes (`MemAvailable` of `/proc/meminfo`), if known.
pub fn available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    parse_meminfo(&text)
}

/// `MemAvailable` of the text of `/proc/meminfo`, in bytes.
pub fn parse_meminfo(text: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// The budget: the limit set by [`set_limit`], else the available memory.
pub fn budget() -> Option<u64> {
    let limit = LIMIT.load(Ordering::Relaxed);
    if limit > 0 { Some(limit) } else { available() }
}

/// Parse a size such as `8GiB`, `512MiB`, `2G`, `1.5GB`, `4096` (bytes); binary (KiB, MiB, GiB,
/// TiB) and decimal (kB, MB, GB, TB) units, `K`, `M`, `G`, `T` alone meaning binary.
pub fn parse_size(s: &str) -> std::result::Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let value: f64 = num
        .parse()
        .map_err(|_| format!("`{s}` is not a size; write e.g. 8GiB, 512MiB or 2000000000"))?;
    let mult: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kib" => 1024.0,
        "m" | "mib" => 1024f64.powi(2),
        "g" | "gib" => 1024f64.powi(3),
        "t" | "tib" => 1024f64.powi(4),
        "kb" => 1e3,
        "mb" => 1e6,
        "gb" => 1e9,
        "tb" => 1e12,
        u => {
            return Err(format!(
                "`{s}`: unknown unit `{u}`; use B, KiB, MiB, GiB, TiB (or kB, MB, GB, TB)"
            ));
        }
    };
    let bytes = value * mult;
    if !(bytes.is_finite() && bytes >= 1.0) {
        return Err(format!("`{s}` must be a positive size"));
    }
    Ok(bytes.min(u64::MAX as f64) as u64)
}

/// A byte count for messages: `1.5 GiB`, `312 MiB`, `900 B`.
pub fn human(bytes: f64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{v:.0} {}", UNITS[u])
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// Peak bytes per grid cell of each command's work (measured on the benchmarks, rounded up):
/// occupancy grids and the isosurface for pruning and voxelizing, plus the padded FFT grids of
/// fixture accessibility and Minkowski containment, the multigrid hierarchy of an analysis, and
/// the fields of an exploration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Work {
    /// `mesh voxelize`: occupancy and isosurface.
    Voxelize,
    /// Pruning without FFT constraints.
    Prune,
    /// Pruning with FFT correlations (fixture accessibility, Minkowski containment).
    PruneFft,
    /// Building an analysis model: its arrays over the box (element flags, load vectors, the
    /// design read onto the grid), before the part's own cost ([`Work::Analyze`] on the cells
    /// that the solve holds).
    Model,
    /// One linear-elastic analysis.
    Analyze,
    /// An exploration (analysis plus fields and designs).
    Explore,
}

impl Work {
    /// Bytes per cell of this work on a grid of dimension `dim`.
    pub fn bytes_per_cell(self, dim: usize) -> f64 {
        let three = dim == 3;
        match self {
            Work::Voxelize => 16.0,
            Work::Prune => 24.0,
            // Measured: a 10^8-cell box builds its sparse model in 1.07 GiB (about 11 bytes a
            // cell), plus the design's occupancy and the domain's.
            Work::Model => {
                if three {
                    32.0
                } else {
                    24.0
                }
            }
            // Real FFTs on a grid padded to twice the size along each axis, a few of them.
            Work::PruneFft => {
                if three {
                    320.0
                } else {
                    160.0
                }
            }
            // Matrix-free operator, CG vectors (3 dofs a node in 3D), multigrid hierarchy.
            Work::Analyze => {
                if three {
                    600.0
                } else {
                    200.0
                }
            }
            Work::Explore => {
                if three {
                    1000.0
                } else {
                    400.0
                }
            }
        }
    }
}

/// Refuse `work` on `cells` cells of size `voxel` (dimension `dim`) when its estimated peak
/// memory exceeds the budget ([`budget`]); the error gives the estimate, the budget and the
/// voxel size that would fit.
pub fn check(what: &str, work: Work, cells: u64, voxel: f64, dim: usize) -> Result<()> {
    check_with(what, work, cells, voxel, dim, budget())
}

/// [`check`] against an explicit budget (`None`: no limit).
pub fn check_with(
    what: &str,
    work: Work,
    cells: u64,
    voxel: f64,
    dim: usize,
    budget: Option<u64>,
) -> Result<()> {
    let Some(budget) = budget else {
        return Ok(());
    };
    let estimate = cells as f64 * work.bytes_per_cell(dim) + 64.0 * 1024.0 * 1024.0;
    if estimate <= budget as f64 {
        return Ok(());
    }
    // Cells scale as voxel^-dim; aim at 90% of the budget, round up to two significant digits.
    let usable = (0.9 * budget as f64 - 64.0 * 1024.0 * 1024.0).max(1.0);
    let ratio = (cells as f64 * work.bytes_per_cell(dim) / usable).powf(1.0 / dim as f64);
    let fit = round_up_2(voxel * ratio.max(1.0));
    Err(Error::Invalid(format!(
        "{what} would need about {} for {cells} cells at voxel {voxel}, more than the {} \
         it may use (the machine's available memory, or --max-memory); use a voxel of at \
         least {fit}",
        human(estimate),
        human(budget as f64),
    )))
}

/// Refuse to allocate `bytes` for `what` when it exceeds the budget.
pub fn check_bytes(what: &str, bytes: u64) -> Result<()> {
    match budget() {
        Some(b) if bytes > b => Err(Error::Invalid(format!(
            "{what} would need {}, more than the {} it may use (the machine's available memory, or --max-memory)",
            human(bytes as f64),
            human(b as f64)
        ))),
        _ => Ok(()),
    }
}

/// `x` rounded up to two significant digits.
fn round_up_2(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return x;
    }
    let p = 10f64.powi(x.log10().floor() as i32 - 1);
    let r = (x / p).ceil() * p;
    // Print cleanly: round the representation to the digits kept.
    let digits = (-(p.log10().round()) as i32).max(0) as usize;
    format!("{r:.digits$}").parse().unwrap_or(r)
}

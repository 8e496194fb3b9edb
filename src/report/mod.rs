//! Reports: typed, serde-derived records that every command writes, and images of grid sections.
//!
//! The same quantity has the same key everywhere: one [`GridReport`] block (origin, spacing,
//! dims, cell count) in every report; volumes in the problem's length unit cubed (squared times
//! thickness in 2D is not applied: 2D volumes are areas); times in seconds.

pub mod html;
mod image;
pub mod records;

pub use image::{palette, register_font, section_png, sections_png, sections_scale, write_png};
pub use records::*;

use std::path::Path;

use crate::error::{Error, Result};

/// Write `value` as pretty-printed JSON to `path`.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| Error::format(path, format!("cannot serialise the report: {e}")))?;
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// `x` rounded to 12 significant digits, and −0 made 0: for messages, so that an angle read in
/// degrees and converted twice prints `30`, not `29.999999999999996`.
pub fn tidy(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return if x == 0.0 { 0.0 } else { x };
    }
    format!("{x:.11e}").parse().unwrap_or(x)
}

/// `x` in scientific notation with `digits` decimals, zero (either sign) as `0`: `1.23456e3`,
/// never `-0.000000e0`.
pub fn sci(x: f64, digits: usize) -> String {
    if x == 0.0 {
        "0".into()
    } else {
        format!("{x:.digits$e}")
    }
}

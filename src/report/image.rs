//! Section images: grid layers painted cell by cell into a PNG (one z-layer, or a 3D grid's three middle sections), and a palette for constraints.

use std::path::Path;

use crate::error::{Error, Result};
use crate::geom::GridSpec;

/// Paint a z-section (layer `k`) of `spec`: each layer of `paint` colours its cells, later layers
/// on top; `scale` pixels per cell; the image's up is +y.
pub fn section_png(
    path: &Path,
    spec: &GridSpec,
    k: usize,
    paint: &[(&[bool], [u8; 3])],
    scale: usize,
) -> Result<()> {
    let s = scale.max(1);
    let [nx, ny, _] = spec.dims;
    let mut img = Canvas::new(nx * s, ny * s);
    img.section(spec, Section { axis: 2, layer: k }, paint, s, 0);
    img.save(path)
}

/// The three middle sections of a 3D grid side by side — z (x right, y up), y (x right, z up),
/// x (y right, z up) — with a 2-cell gap; a grid one cell thick gives its one layer only.
pub fn sections_png(
    path: &Path,
    spec: &GridSpec,
    paint: &[(&[bool], [u8; 3])],
    scale: usize,
) -> Result<()> {
    let [nx, ny, nz] = spec.dims;
    if nz == 1 {
        return section_png(path, spec, 0, paint, scale);
    }
    let s = scale.max(1);
    let gap = 2 * s;
    let w = (nx + nx + ny) * s + 2 * gap;
    let h = ny.max(nz) * s;
    let mut img = Canvas::new(w, h);
    img.section(
        spec,
        Section {
            axis: 2,
            layer: nz / 2,
        },
        paint,
        s,
        0,
    );
    img.section(
        spec,
        Section {
            axis: 1,
            layer: ny / 2,
        },
        paint,
        s,
        nx * s + gap,
    );
    img.section(
        spec,
        Section {
            axis: 0,
            layer: nx / 2,
        },
        paint,
        s,
        2 * (nx * s + gap),
    );
    img.save(path)
}

/// Pixels per cell for [`sections_png`]: the picture about 1200 pixels wide, 1 to 8 per cell.
pub fn sections_scale(spec: &GridSpec) -> usize {
    let [nx, ny, nz] = spec.dims;
    let width = if nz == 1 { nx } else { 2 * nx + ny };
    (1200 / width.max(ny).max(nz)).clamp(1, 8)
}

/// Write an 8-bit RGB image (`rgb.len() == 3 w h`, rows top to bottom) as a PNG.
pub fn write_png(path: &Path, w: usize, h: usize, rgb: &[u8]) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc
        .write_header()
        .map_err(|e| Error::format(path, e.to_string()))?;
    wr.write_image_data(rgb)
        .map_err(|e| Error::format(path, e.to_string()))?;
    Ok(())
}

/// A grid section: the cells with coordinate `layer` along `axis`.
#[derive(Clone, Copy)]
struct Section {
    axis: usize,
    layer: usize,
}

/// A white RGB canvas.
struct Canvas {
    w: usize,
    h: usize,
    rgb: Vec<u8>,
}

impl Canvas {
    fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            rgb: vec![255; 3 * w * h],
        }
    }

    /// Paint `sec` with its first in-plane axis to the right and the second up, bottom-aligned,
    /// starting at column `x0`.
    fn section(
        &mut self,
        spec: &GridSpec,
        sec: Section,
        paint: &[(&[bool], [u8; 3])],
        s: usize,
        x0: usize,
    ) {
        let (a, b) = match sec.axis {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let (na, nb) = (spec.dims[a], spec.dims[b]);
        for v in 0..nb {
            for u in 0..na {
                let mut c = [0usize; 3];
                c[sec.axis] = sec.layer;
                c[a] = u;
                c[b] = v;
                let idx = spec.index(c[0], c[1], c[2]);
                let mut col = [255u8, 255, 255];
                for (cells, pc) in paint {
                    if cells[idx] {
                        col = *pc;
                    }
                }
                for dy in 0..s {
                    let row = self.h - 1 - (v * s + dy);
                    for dx in 0..s {
                        let p = 3 * (row * self.w + x0 + u * s + dx);
                        self.rgb[p..p + 3].copy_from_slice(&col);
                    }
                }
            }
        }
    }

    fn save(&self, path: &Path) -> Result<()> {
        write_png(path, self.w, self.h, &self.rgb)
    }
}

/// Register the bundled DejaVu Sans (data/fonts, Bitstream Vera licence) as plotters'
/// "sans-serif" for bitmap plots; idempotent.
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../data/fonts/DejaVuSans.ttf");
        // The bundled font is a valid TrueType file; a failure only loses text in bitmaps.
        let _ =
            plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, bytes);
    });
}

/// A distinct colour for the i-th constraint.
pub fn palette(i: usize) -> [u8; 3] {
    const P: [[u8; 3]; 8] = [
        [228, 26, 28],
        [255, 127, 0],
        [152, 78, 163],
        [77, 175, 74],
        [166, 86, 40],
        [247, 129, 191],
        [153, 153, 153],
        [255, 217, 47],
    ];
    P[i % P.len()]
}

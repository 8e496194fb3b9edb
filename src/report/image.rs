//! Section images: a z-layer of a grid painted cell by cell into a PNG, and a palette for constraints.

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
    let [nx, ny, _] = spec.dims;
    let s = scale.max(1);
    let (w, h) = (nx * s, ny * s);
    let mut img = vec![255u8; w * h * 3];
    for j in 0..ny {
        for i in 0..nx {
            let idx = spec.index(i, j, k);
            let mut col = [255u8, 255, 255];
            for (cells, c) in paint {
                if cells[idx] {
                    col = *c;
                }
            }
            for dy in 0..s {
                let row = (ny - 1 - j) * s + dy;
                for dx in 0..s {
                    let p = 3 * (row * w + i * s + dx);
                    img[p..p + 3].copy_from_slice(&col);
                }
            }
        }
    }
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc
        .write_header()
        .map_err(|e| Error::format(path, e.to_string()))?;
    wr.write_image_data(&img)
        .map_err(|e| Error::format(path, e.to_string()))?;
    Ok(())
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

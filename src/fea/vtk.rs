//! VTK XML ImageData (`.vti`) export of nodal and element fields for ParaView, and reading a cell field back as a design.

use std::fmt::Write as _;
use std::path::Path;

use base64::Engine as _;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::geom::{GridSpec, Occupancy};

/// A named field to export: `components` values per point (node) or per cell (element).
pub struct Field<'a> {
    /// Array name shown in ParaView.
    pub name: &'a str,
    /// Values per entry (1 scalar, 3 vector).
    pub components: usize,
    /// The values, entry-major.
    pub values: &'a [f64],
}

fn encode(values: &[f64]) -> String {
    let mut bytes = Vec::with_capacity(8 + 8 * values.len());
    bytes.extend_from_slice(&((8 * values.len()) as u64).to_le_bytes());
    for v in values {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// Write a `.vti` file on the grid's node lattice: point fields have one entry per grid node
/// (corner), cell fields one per cell. A planar grid is written with zero z extent.
pub fn write_vti(path: &Path, grid: &GridSpec, points: &[Field], cells: &[Field]) -> Result<()> {
    let [nx, ny, nz] = grid.dims;
    let ez = if grid.is_planar() { 0 } else { nz };
    let npts = (nx + 1) * (ny + 1) * (ez + 1);
    let ncells = nx * ny * nz;
    let h = grid.spacing;
    let o = grid.origin;
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        s,
        "<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">"
    );
    let _ = writeln!(
        s,
        "  <ImageData WholeExtent=\"0 {nx} 0 {ny} 0 {ez}\" Origin=\"{} {} {}\" Spacing=\"{h} {h} {h}\">",
        o.x, o.y, o.z
    );
    let _ = writeln!(s, "    <Piece Extent=\"0 {nx} 0 {ny} 0 {ez}\">");
    for (tag, fields, n) in [("PointData", points, npts), ("CellData", cells, ncells)] {
        let _ = writeln!(s, "      <{tag}>");
        for f in fields {
            if f.values.len() != n * f.components {
                return Err(Error::Invalid(format!(
                    "VTK field '{}' has {} values, expected {}",
                    f.name,
                    f.values.len(),
                    n * f.components
                )));
            }
            let _ = writeln!(
                s,
                "        <DataArray type=\"Float64\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"binary\">",
                f.name, f.components
            );
            s.push_str(&encode(f.values));
            s.push('\n');
            let _ = writeln!(s, "        </DataArray>");
        }
        let _ = writeln!(s, "      </{tag}>");
    }
    let _ = writeln!(s, "    </Piece>\n  </ImageData>\n</VTKFile>");
    std::fs::write(path, s).map_err(|e| Error::io(path, e))
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!("{name}=\"");
    let i = tag.find(&key)? + key.len();
    let j = tag[i..].find('"')?;
    Some(&tag[i..i + j])
}

/// Read a design from a `.vti` written by this tool (or any ImageData with a cell array, ascii
/// or inline binary Float64/Float32 with a UInt64 or UInt32 header): the cell array named
/// `design`, `density` or `occupancy`, else the first; cells with value ≥ 0.5 are solid.
/// The grid must equal `grid`.
pub fn read_design_vti(path: &Path, grid: &GridSpec) -> Result<Occupancy> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let fail = |m: String| Error::format(path, m);
    let image = text
        .find("<ImageData")
        .map(|i| &text[i..i + text[i..].find('>').unwrap_or(0)])
        .ok_or_else(|| fail("no <ImageData> element: not a VTK ImageData file".into()))?;
    let ext: Vec<usize> = attr(image, "WholeExtent")
        .unwrap_or("")
        .split_whitespace()
        .filter_map(|v| v.parse().ok())
        .collect();
    if ext.len() != 6 {
        return Err(fail("missing or bad WholeExtent".into()));
    }
    let span =
        |a: usize| {
            ext[2 * a + 1].checked_sub(ext[2 * a]).ok_or_else(|| {
            fail(format!(
                "WholeExtent \"{}\" ends before it starts on axis {a}; write \"0 nx 0 ny 0 nz\"",
                ext.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(" ")
            ))
        })
        };
    let dims = [span(0)?, span(1)?, span(2)?.max(1)];
    if dims != grid.dims {
        return Err(fail(format!(
            "design grid {dims:?} cells differs from the problem's grid {:?}; use the same domain and voxel",
            grid.dims
        )));
    }
    // The lattice, not only its size: the design's cells must be the problem's cells.
    let triple = |key: &str| -> Result<DVec3> {
        let v: Vec<f64> = attr(image, key)
            .unwrap_or("")
            .split_whitespace()
            .filter_map(|v| v.parse().ok())
            .collect();
        match v[..] {
            [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(DVec3::new(x, y, z)),
            _ => Err(fail(format!("missing or bad {key} (three numbers)"))),
        }
    };
    let (origin, spacing) = (triple("Origin")?, triple("Spacing")?);
    let tol = 1e-6 * grid.spacing;
    let planar_z = grid.is_planar() && ext[5] == ext[4];
    // A 2D problem's cells have no z extent: its plane's z is a convention, not compared.
    let mut off = (origin - grid.origin).abs();
    if planar_z {
        off.z = 0.0;
    }
    if off.max_element() > tol {
        return Err(fail(format!(
            "Origin {origin} differs from the problem's grid origin {}; use the same domain and voxel",
            grid.origin
        )));
    }
    if (spacing.x - grid.spacing).abs() > tol
        || (spacing.y - grid.spacing).abs() > tol
        || (!planar_z && (spacing.z - grid.spacing).abs() > tol)
    {
        return Err(fail(format!(
            "Spacing {spacing} differs from the problem's voxel {}; use the same voxel",
            grid.spacing
        )));
    }
    let big_header = text.contains("header_type=\"UInt64\"");
    let cd = text
        .find("<CellData")
        .ok_or_else(|| fail("no <CellData>: the design needs a cell array".into()))?;
    let cd_end = text[cd..]
        .find("</CellData>")
        .map_or(text.len(), |j| cd + j);
    let section = &text[cd..cd_end];
    let mut arrays = Vec::new();
    let mut at = 0;
    while let Some(i) = section[at..].find("<DataArray") {
        let start = at + i;
        let close = section[start..]
            .find('>')
            .map(|j| start + j)
            .unwrap_or(section.len());
        let end = section[close..]
            .find("</DataArray>")
            .map_or(section.len(), |j| close + j);
        arrays.push((&section[start..close], section[close + 1..end].trim()));
        at = end;
    }
    let pick = ["design", "density", "occupancy"]
        .iter()
        .find_map(|n| arrays.iter().find(|(t, _)| attr(t, "Name") == Some(n)))
        .or(arrays.first())
        .ok_or_else(|| fail("<CellData> holds no DataArray".into()))?;
    let (tag, body) = *pick;
    let ty = attr(tag, "type").unwrap_or("Float64");
    let values: Vec<f64> = match attr(tag, "format").unwrap_or("ascii") {
        "ascii" => body
            .split_whitespace()
            .map(|v| v.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| fail(format!("bad number in the cell array: {e}")))?,
        "binary" => {
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(body.split_whitespace().collect::<String>())
                .map_err(|e| fail(format!("bad base64 in the cell array: {e}")))?;
            let skip = if big_header { 8 } else { 4 };
            let data = bytes.get(skip..).unwrap_or(&[]);
            match ty {
                "Float64" => data
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                    .collect(),
                "Float32" => data
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().unwrap_or([0; 4])) as f64)
                    .collect(),
                "UInt8" | "Int8" => data.iter().map(|&b| b as f64).collect(),
                t => return Err(fail(format!("unsupported cell array type {t}"))),
            }
        }
        f => {
            return Err(fail(format!(
                "unsupported DataArray format {f:?}; use ascii or binary"
            )));
        }
    };
    if values.len() != grid.len() {
        return Err(fail(format!(
            "the cell array has {} values for {} cells",
            values.len(),
            grid.len()
        )));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(fail(format!("cell {i} of the design is not finite")));
    }
    Ok(Occupancy {
        spec: *grid,
        cells: values.iter().map(|&v| v >= 0.5).collect(),
    })
}

//! VTK XML export of nodal and element fields for ParaView: ImageData (`.vti`, the whole box) or UnstructuredGrid (`.vtu`, the model's cells only), and reading a `.vti` cell field back as a design.
//!
//! A `.vti` has one value per cell and node of the grid's box, whatever the part fills of it; a
//! `.vtu` lists the cells of a [`CellList`] as hexahedra (quads in 2D) on their corner nodes
//! only, so a part in a 10^8-cell box writes its own cells. Both use inline binary arrays
//! (base64 of a UInt64 byte count and the little-endian values); the `.vtu` is streamed to the
//! file, array by array, without building the text in memory.

use std::fmt::Write as _;
use std::path::Path;

use base64::Engine as _;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::fea::cells::{CellList, CellNodes};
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

/// Refuse a field whose length is not `n` entries of its components (`what`: "point" or
/// "cell", for the message).
fn check_field_lengths(fields: &[Field], n: usize, what: &str) -> Result<()> {
    match fields.iter().find(|f| f.values.len() != n * f.components) {
        Some(f) => Err(Error::Invalid(format!(
            "VTK {what} field '{}' has {} values, expected {} ({n} {what}s × {} components)",
            f.name,
            f.values.len(),
            n * f.components,
            f.components
        ))),
        None => Ok(()),
    }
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
    check_field_lengths(points, npts, "point")?;
    check_field_lengths(cells, ncells, "cell")?;
    for (tag, fields) in [("PointData", points), ("CellData", cells)] {
        let _ = writeln!(s, "      <{tag}>");
        for f in fields {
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

/// The corners of a VTK hexahedron (type 12) in its point order, as offsets along x, y, z; a
/// quad (type 9) is the first four with z = 0.
const VTK_HEX_CORNERS: [[usize; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [1, 1, 0],
    [0, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [1, 1, 1],
    [0, 1, 1],
];

/// One inline binary `DataArray` streamed to `out`: the UInt64 byte count of the values, then
/// the values, base64-encoded as one stream.
fn stream_array<W: std::io::Write>(
    out: &mut W,
    head: &str,
    bytes: u64,
    write_values: impl FnOnce(&mut dyn std::io::Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    writeln!(out, "        <DataArray {head} format=\"binary\">")?;
    {
        let mut enc = base64::write::EncoderWriter::new(
            &mut *out,
            &base64::engine::general_purpose::STANDARD,
        );
        std::io::Write::write_all(&mut enc, &bytes.to_le_bytes())?;
        let mut buf = std::io::BufWriter::with_capacity(1 << 16, &mut enc);
        write_values(&mut buf)?;
        std::io::Write::flush(&mut buf)?;
        drop(buf);
        enc.finish()?;
    }
    writeln!(out, "\n        </DataArray>")
}

/// Write a `.vtu` (VTK XML UnstructuredGrid) of the cells of `cells` on `grid`: one hexahedron
/// (3D) or quad (2D) per cell, in the list's order, on the cells' corner nodes (`nodes`, from
/// [`CellList::nodes`], in ascending box order). Point fields hold one entry per node of
/// `nodes`, cell fields one per cell; a cell array `box_cell` gives each cell's box index
/// ([`GridSpec::index`] order), so the file maps back onto the grid.
pub fn write_vtu(
    path: &Path,
    grid: &GridSpec,
    cells: &CellList,
    nodes: &CellNodes,
    points: &[Field],
    cell_fields: &[Field],
) -> Result<()> {
    let lat = *cells.lattice();
    let planar = lat.dim == 2;
    let (np, nc) = (nodes.len(), cells.len());
    let corners = if planar { 4 } else { 8 };
    check_field_lengths(points, np, "point")?;
    check_field_lengths(cell_fields, nc, "cell")?;
    let io = |e: std::io::Error| Error::io(path, e);
    let file = std::fs::File::create(path).map_err(io)?;
    let mut out = std::io::BufWriter::with_capacity(1 << 20, file);
    let write = |out: &mut std::io::BufWriter<std::fs::File>| -> std::io::Result<()> {
        use std::io::Write as _;
        writeln!(out, "<?xml version=\"1.0\"?>")?;
        writeln!(
            out,
            "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">"
        )?;
        writeln!(out, "  <UnstructuredGrid>")?;
        writeln!(
            out,
            "    <Piece NumberOfPoints=\"{np}\" NumberOfCells=\"{nc}\">"
        )?;
        for (tag, fields) in [("PointData", points), ("CellData", cell_fields)] {
            writeln!(out, "      <{tag}>")?;
            for f in fields {
                let head = format!(
                    "type=\"Float64\" Name=\"{}\" NumberOfComponents=\"{}\"",
                    f.name, f.components
                );
                stream_array(out, &head, 8 * f.values.len() as u64, |w| {
                    f.values
                        .iter()
                        .try_for_each(|v| w.write_all(&v.to_le_bytes()))
                })?;
            }
            if tag == "CellData" {
                let head = "type=\"Int64\" Name=\"box_cell\" NumberOfComponents=\"1\"";
                stream_array(out, head, 8 * nc as u64, |w| {
                    cells
                        .iter()
                        .try_for_each(|e| w.write_all(&(e as i64).to_le_bytes()))
                })?;
            }
            writeln!(out, "      </{tag}>")?;
        }
        writeln!(out, "      <Points>")?;
        let head = "type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\"";
        stream_array(out, head, 24 * np as u64, |w| {
            nodes.iter().try_for_each(|n| {
                let [i, j, k] = lat.node_coords(n);
                let p = crate::fea::bc::node_position(grid, [i, j, k]);
                let z = if planar { grid.origin.z } else { p.z };
                [p.x, p.y, z]
                    .iter()
                    .try_for_each(|v| w.write_all(&v.to_le_bytes()))
            })
        })?;
        writeln!(out, "      </Points>")?;
        writeln!(out, "      <Cells>")?;
        let head = "type=\"Int64\" Name=\"connectivity\"";
        stream_array(out, head, 8 * (corners * nc) as u64, |w| {
            cells.iter().try_for_each(|e| {
                let [i, j, k] = lat.elem_coords(e);
                VTK_HEX_CORNERS[..corners].iter().try_for_each(|o| {
                    let n = lat.node(i + o[0], j + o[1], k + o[2]);
                    // Every corner of a listed cell is one of its nodes.
                    let r = nodes.rank(n).unwrap_or(usize::MAX);
                    w.write_all(&(r as i64).to_le_bytes())
                })
            })
        })?;
        let head = "type=\"Int64\" Name=\"offsets\"";
        stream_array(out, head, 8 * nc as u64, |w| {
            (1..=nc).try_for_each(|c| w.write_all(&((corners * c) as i64).to_le_bytes()))
        })?;
        let head = "type=\"UInt8\" Name=\"types\"";
        let ty: u8 = if planar { 9 } else { 12 };
        stream_array(out, head, nc as u64, |w| {
            (0..nc).try_for_each(|_| w.write_all(&[ty]))
        })?;
        writeln!(out, "      </Cells>")?;
        writeln!(out, "    </Piece>\n  </UnstructuredGrid>\n</VTKFile>")?;
        out.flush()
    };
    write(&mut out).map_err(io)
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
    if !text.contains("<CellData") {
        return Err(fail("no <CellData>: the design needs a cell array".into()));
    }
    let arrays = section_arrays(&text, "CellData");
    let pick = ["design", "density", "occupancy"]
        .iter()
        .find_map(|n| arrays.iter().find(|(t, _)| attr(t, "Name") == Some(n)))
        .or(arrays.first())
        .ok_or_else(|| fail("<CellData> holds no DataArray".into()))?;
    let (tag, body) = *pick;
    let values = decode_array(tag, body, big_header, &fail)?;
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

/// The values of one `DataArray` (its opening tag and body), ascii or inline binary (base64 of a
/// UInt64 or UInt32 byte count and the little-endian values), as f64: Float64, Float32, Int64,
/// Int32, UInt32, UInt8 or Int8.
fn decode_array(
    tag: &str,
    body: &str,
    big_header: bool,
    fail: &dyn Fn(String) -> Error,
) -> Result<Vec<f64>> {
    let name = attr(tag, "Name").unwrap_or("?");
    let ty = attr(tag, "type").unwrap_or("Float64");
    match attr(tag, "format").unwrap_or("ascii") {
        "ascii" => body
            .split_whitespace()
            .map(|v| v.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| fail(format!("bad number in the array '{name}': {e}"))),
        "binary" => {
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(body.split_whitespace().collect::<String>())
                .map_err(|e| fail(format!("bad base64 in the array '{name}': {e}")))?;
            let skip = if big_header { 8 } else { 4 };
            let data = bytes.get(skip..).unwrap_or(&[]);
            fn le<const N: usize>(c: &[u8]) -> [u8; N] {
                c.try_into().unwrap_or([0; N])
            }
            Ok(match ty {
                "Float64" => data
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(le(c)))
                    .collect(),
                "Float32" => data
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes(le(c)) as f64)
                    .collect(),
                "Int64" => data
                    .chunks_exact(8)
                    .map(|c| i64::from_le_bytes(le(c)) as f64)
                    .collect(),
                "Int32" => data
                    .chunks_exact(4)
                    .map(|c| i32::from_le_bytes(le(c)) as f64)
                    .collect(),
                "UInt32" => data
                    .chunks_exact(4)
                    .map(|c| u32::from_le_bytes(le(c)) as f64)
                    .collect(),
                "UInt8" | "Int8" => data.iter().map(|&b| b as f64).collect(),
                t => return Err(fail(format!("unsupported type {t} of the array '{name}'"))),
            })
        }
        f => Err(fail(format!(
            "unsupported DataArray format {f:?} of the array '{name}'; use ascii or binary"
        ))),
    }
}

/// The `DataArray`s of `text` between `<{section}` and its end tag: (opening tag, body).
fn section_arrays<'a>(text: &'a str, section: &str) -> Vec<(&'a str, &'a str)> {
    let Some(from) = text.find(&format!("<{section}")) else {
        return Vec::new();
    };
    let to = text[from..]
        .find(&format!("</{section}>"))
        .map_or(text.len(), |j| from + j);
    let part = &text[from..to];
    let mut arrays = Vec::new();
    let mut at = 0;
    while let Some(i) = part[at..].find("<DataArray") {
        let start = at + i;
        let close = part[start..].find('>').map_or(part.len(), |j| start + j);
        let end = part[close..]
            .find("</DataArray>")
            .map_or(part.len(), |j| close + j);
        arrays.push((&part[start..close], part[(close + 1).min(end)..end].trim()));
        at = end;
    }
    arrays
}

/// Read a design from a `.vtu` written by `feasible analyze --vtk vtu` (or any UnstructuredGrid
/// with the same arrays): the cell array `box_cell` gives each cell's index in `grid`
/// ([`GridSpec::index`] order), the cell array named `design`, `density` or `occupancy` (else
/// the first other one) its value; cells with value ≥ 0.5 are solid, and cells the file does
/// not list are void. Each cell's first point must be the lowest corner of its grid cell (to
/// 1e-6 of a voxel), so a file from another grid is refused.
pub fn read_design_vtu(path: &Path, grid: &GridSpec) -> Result<Occupancy> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let fail = |m: String| Error::format(path, m);
    if !text.contains("<UnstructuredGrid") {
        return Err(fail(
            "no <UnstructuredGrid> element: not a VTK UnstructuredGrid file".into(),
        ));
    }
    let big_header = text.contains("header_type=\"UInt64\"");
    let named = |section: &str, name: &str| -> Result<Option<Vec<f64>>> {
        section_arrays(&text, section)
            .into_iter()
            .find(|(t, _)| attr(t, "Name") == Some(name))
            .map(|(t, b)| decode_array(t, b, big_header, &fail))
            .transpose()
    };
    let cell_arrays = section_arrays(&text, "CellData");
    let box_cell = named("CellData", "box_cell")?.ok_or_else(|| {
        fail(
            "no cell array 'box_cell' (each cell's index in the problem's grid, as \
             `feasible analyze --vtk vtu` writes it); a .vtu design needs it"
                .into(),
        )
    })?;
    let pick = ["design", "density", "occupancy"]
        .iter()
        .find_map(|n| cell_arrays.iter().find(|(t, _)| attr(t, "Name") == Some(n)))
        .or_else(|| {
            cell_arrays
                .iter()
                .find(|(t, _)| attr(t, "Name") != Some("box_cell"))
        })
        .ok_or_else(|| fail("<CellData> holds no design array besides 'box_cell'".into()))?;
    let values = decode_array(pick.0, pick.1, big_header, &fail)?;
    let points = section_arrays(&text, "Points")
        .first()
        .map(|(t, b)| decode_array(t, b, big_header, &fail))
        .transpose()?
        .ok_or_else(|| fail("no <Points> array".into()))?;
    let conn = named("Cells", "connectivity")?
        .ok_or_else(|| fail("no <Cells> array 'connectivity'".into()))?;
    let offsets =
        named("Cells", "offsets")?.ok_or_else(|| fail("no <Cells> array 'offsets'".into()))?;
    let n = box_cell.len();
    if values.len() != n || offsets.len() != n {
        return Err(fail(format!(
            "{n} cells in 'box_cell' but {} design values and {} offsets",
            values.len(),
            offsets.len()
        )));
    }
    let [nx, ny, nz] = grid.dims;
    let mut cells = vec![false; grid.len()];
    let tol = 1e-6 * grid.spacing;
    for c in 0..n {
        let e = box_cell[c];
        if !(e >= 0.0 && e.fract() == 0.0 && (e as usize) < grid.len()) {
            return Err(fail(format!(
                "cell {c}: box_cell {e} is no cell of the problem's {nx}×{ny}×{nz} grid; use the \
                 same domain and voxel"
            )));
        }
        let e = e as usize;
        let first = if c == 0 { 0.0 } else { offsets[c - 1] };
        let p = conn
            .get(first as usize)
            .map(|&p| p as usize)
            .filter(|&p| 3 * p + 2 < points.len())
            .ok_or_else(|| fail(format!("cell {c}: its connectivity names no point")))?;
        let at = DVec3::new(points[3 * p], points[3 * p + 1], points[3 * p + 2]);
        let [i, j, k] = grid.coords(e);
        let corner = grid.origin + DVec3::new(i as f64, j as f64, k as f64) * grid.spacing;
        let mut off = (at - corner).abs();
        if grid.is_planar() {
            off.z = 0.0;
        }
        if off.max_element() > tol {
            return Err(fail(format!(
                "cell {c} (box cell {e}) starts at {at}, not at its grid corner {corner}; the \
                 file is on another grid: use the same domain and voxel"
            )));
        }
        if !values[c].is_finite() {
            return Err(fail(format!("cell {c} of the design is not finite")));
        }
        cells[e] = values[c] >= 0.5;
    }
    Ok(Occupancy { spec: *grid, cells })
}

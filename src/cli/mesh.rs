//! `feasible mesh …`: validation report, point classification, voxelization and format conversion.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use glam::DVec3;

use crate::geom::{self, MeshReport, MeshSolid, PmcMethod, Solid};

/// Mesh subcommands.
#[derive(Subcommand, Debug)]
pub enum MeshCommand {
    /// Print the validation report of a mesh (OBJ, glTF/GLB, STL).
    Info {
        /// The mesh file.
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Classify points against a mesh: one line per point, 1 inside, 0 outside.
    Classify {
        /// The mesh file.
        mesh: PathBuf,
        /// CSV of points, `x,y,z` per line (a header line is allowed).
        #[arg(long)]
        points: PathBuf,
        /// Point-membership method: auto (parity if closed, else winding), parity or winding.
        #[arg(long, default_value = "auto")]
        method: PmcMethod,
        /// Print timings as one JSON line on stderr.
        #[arg(long)]
        stats: bool,
    },
    /// Extrude a simple polygon along z into a closed prism mesh.
    Extrude {
        /// Corners `x,y` separated by spaces, e.g. "0,0 60,0 60,20 0,20".
        #[arg(long, allow_hyphen_values = true)]
        polygon: String,
        /// Lower z.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        from: f64,
        /// Upper z.
        #[arg(long, allow_hyphen_values = true)]
        to: f64,
        /// Output mesh (.stl, .obj or .glb).
        #[arg(long)]
        out: PathBuf,
    },
    /// Voxelize a mesh at cell centres and write the closed isosurface of the occupancy.
    Voxelize {
        /// The mesh file.
        mesh: PathBuf,
        /// Voxel edge length.
        #[arg(long)]
        voxel: f64,
        /// Output mesh (.stl, .obj or .glb).
        #[arg(long)]
        out: PathBuf,
        /// Point-membership method.
        #[arg(long, default_value = "auto")]
        method: PmcMethod,
    },
    /// Convert a mesh between formats (by extension).
    Convert {
        /// Input mesh.
        input: PathBuf,
        /// Output mesh (.stl, .obj or .glb).
        output: PathBuf,
    },
}

/// Run a mesh subcommand (`quiet`: no summary line, only warnings and errors).
pub fn run(cmd: MeshCommand, quiet: bool) -> Result<()> {
    match cmd {
        MeshCommand::Info { file, json } => {
            let mesh = geom::load_mesh(&file)?;
            let report = MeshReport::of(&mesh);
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}\n{}", file.display(), report.summary());
            }
            Ok(())
        }
        MeshCommand::Classify {
            mesh,
            points,
            method,
            stats,
        } => classify(&mesh, &points, method, stats),
        MeshCommand::Extrude {
            polygon,
            from,
            to,
            out,
        } => {
            let pts = polygon
                .split_whitespace()
                .enumerate()
                .map(|(i, c)| {
                    let xy: Vec<f64> = c.split(',').filter_map(|v| v.trim().parse().ok()).collect();
                    match xy[..] {
                        [x, y] => Ok(glam::DVec2::new(x, y)),
                        _ => bail!("--polygon corner {} `{c}` is not `x,y`", i + 1),
                    }
                })
                .collect::<Result<Vec<_>>>()?;
            let poly = geom::polygon::Polygon::new(pts).context("--polygon")?;
            let mesh = geom::polygon::Extrusion::new(poly, 2, from, to)?.to_mesh()?;
            geom::save_mesh(&mesh, &out)?;
            Ok(())
        }
        MeshCommand::Voxelize {
            mesh,
            voxel,
            out,
            method,
        } => {
            let m = geom::load_mesh(&mesh)?;
            let solid =
                MeshSolid::new(&m, method).with_context(|| format!("{}", mesh.display()))?;
            warn_parity_on_open(&mesh, &solid, method);
            let b = solid.bounds();
            if let Some(cells) = geom::GridSpec::covering_cells(b.min - voxel, b.max + voxel, voxel)
            {
                crate::memory::check(
                    "mesh voxelize",
                    crate::memory::Work::Voxelize,
                    cells.min(u64::MAX as f64) as u64,
                    voxel,
                    3,
                )
                .with_context(|| format!("--voxel {voxel}"))?;
            }
            let spec = geom::GridSpec::covering(b.min - voxel, b.max + voxel, voxel)
                .with_context(|| format!("--voxel {voxel}"))?;
            let t = Instant::now();
            let occ = geom::grid::voxelize(&solid, spec);
            let t_vox = t.elapsed().as_secs_f64();
            if occ.count() == 0 {
                bail!(
                    "--voxel {voxel}: no cell centre of the grid lies inside {} (its box is {} .. {}); nothing to write, use a voxel smaller than the mesh",
                    mesh.display(),
                    b.min,
                    b.max
                );
            }
            let surface = geom::isosurface::occupancy_surface(&occ)?;
            geom::save_mesh(&surface, &out)?;
            if !quiet {
                eprintln!(
                    "{} cells ({}x{}x{}), {} occupied, volume {:.9} (mesh {:.9}); voxelized in {:.3}s; wrote {} ({} triangles)",
                    spec.len(),
                    spec.dims[0],
                    spec.dims[1],
                    spec.dims[2],
                    occ.count(),
                    occ.volume(),
                    MeshReport::of(&m).signed_volume,
                    t_vox,
                    out.display(),
                    surface.triangles.len()
                );
            }
            Ok(())
        }
        MeshCommand::Convert { input, output } => {
            let mesh = geom::load_mesh(&input)?;
            geom::save_mesh(&mesh, &output)?;
            Ok(())
        }
    }
}

/// `--method parity` on a mesh that is not closed: ray parity may be wrong there (a warning,
/// the same for `classify` and `voxelize`).
fn warn_parity_on_open(mesh_path: &Path, solid: &MeshSolid, method: PmcMethod) {
    let report = solid.report();
    if method == PmcMethod::Parity && !report.parity_ok() {
        eprintln!(
            "warning: {} is not closed ({} boundary edges, {} non-manifold edges); ray parity may be wrong, use --method winding",
            mesh_path.display(),
            report.boundary_edges,
            report.non_manifold_edges
        );
    }
}

fn classify(mesh_path: &Path, points_path: &Path, method: PmcMethod, stats: bool) -> Result<()> {
    let mesh = geom::load_mesh(mesh_path)?;
    let pts = read_points(points_path)?;
    let t0 = Instant::now();
    let solid =
        MeshSolid::new(&mesh, method).with_context(|| format!("{}", mesh_path.display()))?;
    warn_parity_on_open(mesh_path, &solid, method);
    let build = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let inside = solid.classify(&pts);
    let classify = t1.elapsed().as_secs_f64();
    let out = std::io::stdout();
    let mut w = BufWriter::new(out.lock());
    for b in &inside {
        w.write_all(if *b { b"1\n" } else { b"0\n" })?;
    }
    w.flush()?;
    if stats {
        let report = crate::report::ClassifyStats {
            points: pts.len(),
            triangles: mesh.triangles.len(),
            method: solid.method().to_string(),
            build_seconds: build,
            classify_seconds: classify,
            points_per_second: pts.len() as f64 / classify.max(1e-12),
        };
        eprintln!("{}", serde_json::to_string(&report)?);
    }
    Ok(())
}

/// Read `x,y,z` lines; a first line that is not numeric is a header; `#` starts a comment.
pub fn read_points(path: &Path) -> Result<Vec<DVec3>> {
    if path.is_dir() {
        bail!(
            "{}: is a directory, not a CSV file of points",
            path.display()
        );
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the points file", path.display()))?;
    parse_points(&text).map_err(|m| anyhow::anyhow!("{}: {m}", path.display()))
}

/// Parse the text of a points CSV (see [`read_points`]), in parallel over chunks of lines.
pub fn parse_points(text: &str) -> std::result::Result<Vec<DVec3>, String> {
    use rayon::prelude::*;
    // The first content line is a header when one of its fields is not a number.
    let first = first_content_line(text);
    let header = text.lines().nth(first).is_some_and(|l| {
        l.split('#')
            .next()
            .unwrap_or("")
            .split([',', ';', ' ', '\t'])
            .filter(|s| !s.is_empty())
            .any(|f| f.parse::<f64>().is_err())
    });
    let skip = header.then_some(first);
    // Chunks of whole lines (cut after a newline, which is never inside a UTF-8 sequence).
    let bytes = text.as_bytes();
    let parts = (text.len() >> 16).clamp(1, 1024);
    let mut cuts = vec![0usize];
    for c in 1..parts {
        let mut at = (c * text.len() / parts).max(cuts[cuts.len() - 1]);
        while at < text.len() && bytes[at - 1] != b'\n' {
            at += 1;
        }
        cuts.push(at);
    }
    cuts.push(text.len());
    cuts.dedup();
    let chunks: Vec<&str> = cuts.windows(2).map(|w| &text[w[0]..w[1]]).collect();
    let mut first_line = Vec::with_capacity(chunks.len());
    let mut lines = 0;
    for c in &chunks {
        first_line.push(lines);
        lines += c.bytes().filter(|&b| b == b'\n').count();
    }
    let parsed: Vec<std::result::Result<Vec<DVec3>, String>> = chunks
        .par_iter()
        .zip(first_line)
        .map(|(chunk, first_line)| parse_point_lines(chunk, first_line, skip))
        .collect();
    let mut pts = Vec::with_capacity(parsed.iter().map(|p| p.as_ref().map_or(0, Vec::len)).sum());
    for p in parsed {
        pts.extend(p?);
    }
    Ok(pts)
}

/// The points of `text`, whose first line is line `first_line` (from 0) of the file; line
/// `skip` is the header.
fn parse_point_lines(
    text: &str,
    first_line: usize,
    skip: Option<usize>,
) -> std::result::Result<Vec<DVec3>, String> {
    let mut pts = Vec::with_capacity(text.len() / 40);
    for (ln, line) in text.lines().enumerate() {
        let ln = ln + first_line;
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() || skip == Some(ln) {
            continue;
        }
        let (mut v, mut fields, mut ok) = ([0.0; 3], 0, true);
        for f in line.split([',', ';', ' ', '\t']).filter(|s| !s.is_empty()) {
            match f.parse::<f64>() {
                Ok(x) if fields < 3 => v[fields] = x,
                Ok(_) => {}
                Err(_) => ok = false,
            }
            fields += 1;
        }
        if fields != 3 || !ok {
            return Err(format!(
                "line {}: expected three numbers `x,y,z`, got `{line}`",
                ln + 1
            ));
        }
        let p = DVec3::from_array(v);
        if !p.is_finite() {
            return Err(format!(
                "line {}: coordinate is not finite: `{line}`",
                ln + 1
            ));
        }
        pts.push(p);
    }
    Ok(pts)
}

fn first_content_line(text: &str) -> usize {
    text.lines()
        .position(|l| !l.split('#').next().unwrap_or("").trim().is_empty())
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunked_point_parsing_keeps_order_header_and_line_numbers() {
        // Large enough for many chunks; comments, blank lines and CRLF endings on the way.
        let mut text = String::from("# points\n\nx, y, z\r\n");
        let n = 20_000;
        for i in 0..n {
            text += &format!("{}.5;{} {}\t# c\r\n", i, -(i as i64), i * 2);
            if i % 997 == 0 {
                text += "\n   \n# note\n";
            }
        }
        let pts = parse_points(&text).unwrap();
        assert_eq!(pts.len(), n);
        for (i, p) in pts.iter().enumerate() {
            let i = i as f64;
            assert_eq!(*p, DVec3::new(i + 0.5, -i, 2.0 * i));
        }
        // An error deep in the file names its line.
        let bad_line = text.lines().count() - 5;
        let mut lines: Vec<&str> = text.lines().collect();
        lines[bad_line] = "1,2";
        let err = parse_points(&lines.join("\n")).unwrap_err();
        assert!(err.starts_with(&format!("line {}:", bad_line + 1)), "{err}");
        // A numeric first line is data, a second non-numeric line is an error.
        assert_eq!(parse_points("1,2,3\n4,5,6").unwrap().len(), 2);
        assert!(parse_points("1,2,3\nx,y,z").is_err());
        assert!(parse_points("1,2,nan").is_err());
    }
}

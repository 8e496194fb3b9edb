//! Wavefront OBJ through tobj: every object and group merged, polygons fan-triangulated.

use std::io::BufReader;

use glam::DVec3;

use super::finish;
use crate::geom::mesh::TriMesh;

/// Parse OBJ text. Material libraries are ignored (a missing `.mtl` is not an error).
pub fn parse_obj(bytes: &[u8]) -> Result<TriMesh, String> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    let mut reader = BufReader::new(bytes);
    let (models, _materials) =
        tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::GenericFailure))
            .map_err(|e| describe_error(bytes, e))?;
    let mut mesh = TriMesh::default();
    for m in &models {
        let pos = &m.mesh.positions;
        if pos.len() % 3 != 0 {
            return Err(format!("object `{}` has a truncated position list", m.name));
        }
        let off = mesh.vertices.len() as u64;
        mesh.vertices
            .extend(pos.chunks_exact(3).map(|c| DVec3::new(c[0], c[1], c[2])));
        let idx = &m.mesh.indices;
        if idx.len() % 3 != 0 {
            return Err(format!(
                "object `{}` has faces that are not triangles after triangulation",
                m.name
            ));
        }
        for c in idx.chunks_exact(3) {
            let t = [c[0] as u64 + off, c[1] as u64 + off, c[2] as u64 + off];
            if t.iter().any(|&i| i > u32::MAX as u64) {
                return Err("more than 2^32 vertices".into());
            }
            mesh.triangles.push(t.map(|i| i as u32));
        }
    }
    finish(mesh, |i| match nth_vertex_line(bytes, i) {
        Some(l) => format!("vertex {} (line {l})", i + 1),
        None => format!("vertex {}", i + 1),
    })
}

/// Turn a tobj error into a message that points at the offending line where we can find it.
fn describe_error(bytes: &[u8], e: tobj::LoadError) -> String {
    let text = String::from_utf8_lossy(bytes);
    let find = |prefix: &str, bad: &dyn Fn(&str) -> bool| {
        text.lines()
            .enumerate()
            .find(|(_, l)| {
                let t = l.trim_start();
                t.starts_with(prefix) && bad(t[prefix.len()..].trim())
            })
            .map(|(i, l)| format!(" at line {}: `{}`", i + 1, l.trim()))
            .unwrap_or_default()
    };
    let where_ = match e {
        tobj::LoadError::PositionParseError => find("v ", &|rest| {
            let n: Vec<_> = rest.split_whitespace().collect();
            n.len() < 3 || n.iter().take(3).any(|x| x.parse::<f64>().is_err())
        }),
        tobj::LoadError::FaceParseError
        | tobj::LoadError::InvalidPolygon
        | tobj::LoadError::FaceVertexOutOfBounds => {
            let nv = text
                .lines()
                .filter(|l| l.trim_start().starts_with("v "))
                .count() as i64;
            find("f ", &|rest| {
                let items: Vec<_> = rest.split_whitespace().collect();
                items.len() < 3
                    || items.iter().any(|it| {
                        match it.split('/').next().and_then(|x| x.parse::<i64>().ok()) {
                            Some(i) => i == 0 || i > nv || -i > nv,
                            None => true,
                        }
                    })
            })
        }
        _ => String::new(),
    };
    format!("malformed OBJ ({e}){where_}; fix that line or re-export the mesh")
}

/// Line number (1-based) of the `i`-th (0-based) `v` line.
fn nth_vertex_line(bytes: &[u8], i: usize) -> Option<usize> {
    String::from_utf8_lossy(bytes)
        .lines()
        .enumerate()
        .filter(|(_, l)| l.trim_start().starts_with("v "))
        .nth(i)
        .map(|(n, _)| n + 1)
}

/// Write OBJ text (`v` and 1-based `f` lines), full f64 precision.
pub fn write_obj(mesh: &TriMesh) -> String {
    use std::fmt::Write;
    let mut s = String::with_capacity(40 * (mesh.vertices.len() + mesh.triangles.len()));
    s.push_str("# written by feasible\n");
    for v in &mesh.vertices {
        let _ = writeln!(s, "v {} {} {}", v.x, v.y, v.z);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s
}

//! STL, binary and ASCII: facets are indexed by merging bit-identical corners.

use rustc_hash::FxHashMap as HashMap;

use glam::DVec3;

use super::finish;
use crate::geom::mesh::TriMesh;

/// Parse STL; binary when the size matches the facet count in the header, else ASCII.
pub fn parse_stl(bytes: &[u8]) -> Result<TriMesh, String> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        if 84 + 50 * n == bytes.len() as u64 {
            return parse_binary(bytes, n as usize);
        }
    }
    let head = &bytes[..bytes.len().min(512)];
    let starts_solid = String::from_utf8_lossy(head)
        .trim_start()
        .starts_with("solid");
    if starts_solid && std::str::from_utf8(bytes).is_ok() {
        return parse_ascii(bytes);
    }
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        return Err(format!(
            "binary STL header announces {n} facets ({} bytes) but the file has {} bytes: the file is truncated or corrupt",
            84 + 50 * n,
            bytes.len()
        ));
    }
    Err(format!(
        "not an STL file: {} bytes, too short for binary STL and not ASCII `solid …` text",
        bytes.len()
    ))
}

fn parse_binary(bytes: &[u8], n: usize) -> Result<TriMesh, String> {
    let mut b = Builder::default();
    for f in 0..n {
        let rec = &bytes[84 + 50 * f..84 + 50 * (f + 1)];
        let mut tri = [DVec3::ZERO; 3];
        for (c, v) in tri.iter_mut().enumerate() {
            let o = 12 + 12 * c;
            let x = |k: usize| {
                f32::from_le_bytes([rec[o + k], rec[o + k + 1], rec[o + k + 2], rec[o + k + 3]])
                    as f64
            };
            *v = DVec3::new(x(0), x(4), x(8));
        }
        b.push(tri);
    }
    b.finish(|i| format!("vertex of facet {}", i / 3 + 1))
}

fn parse_ascii(bytes: &[u8]) -> Result<TriMesh, String> {
    let text =
        std::str::from_utf8(bytes).map_err(|_| "ASCII STL is not valid UTF-8".to_string())?;
    let mut b = Builder::default();
    let mut corners: Vec<DVec3> = Vec::with_capacity(3);
    let mut in_loop = false;
    let mut saw_end = false;
    for (ln, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        let Some(word) = it.next() else { continue };
        let at = |m: &str| format!("line {}: {m}", ln + 1);
        match word {
            "solid" | "facet" | "endfacet" => {}
            "outer" => {
                if in_loop {
                    return Err(at("`outer loop` inside another loop"));
                }
                in_loop = true;
                corners.clear();
            }
            "vertex" => {
                if !in_loop {
                    return Err(at("`vertex` outside `outer loop`"));
                }
                let mut c = [0.0; 3];
                for v in c.iter_mut() {
                    *v = it
                        .next()
                        .and_then(|s| s.parse::<f64>().ok())
                        .ok_or_else(|| at("`vertex` needs three numbers"))?;
                }
                if it.next().is_some() {
                    return Err(at("`vertex` has more than three numbers"));
                }
                let p = DVec3::from_array(c);
                if !p.is_finite() {
                    return Err(at("vertex has a non-finite coordinate"));
                }
                corners.push(p);
            }
            "endloop" => {
                if !in_loop {
                    return Err(at("`endloop` without `outer loop`"));
                }
                in_loop = false;
                if corners.len() < 3 {
                    return Err(at(&format!(
                        "facet has {} vertices; STL facets are triangles",
                        corners.len()
                    )));
                }
                // Fan-triangulate polygons some exporters write.
                for k in 1..corners.len() - 1 {
                    b.push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            "endsolid" => saw_end = true,
            other => return Err(at(&format!("unexpected keyword `{other}`"))),
        }
    }
    if in_loop {
        return Err("file ends inside a facet: truncated ASCII STL".into());
    }
    if !saw_end && b.mesh.triangles.is_empty() {
        return Err("ASCII STL without facets or `endsolid`: truncated or not STL".into());
    }
    b.finish(|i| format!("vertex {}", i + 1))
}

/// Indexes facet corners by bit pattern.
#[derive(Default)]
struct Builder {
    mesh: TriMesh,
    map: HashMap<[u64; 3], u32>,
}

impl Builder {
    fn push(&mut self, tri: [DVec3; 3]) {
        let t = tri.map(|p| {
            let key = (p + DVec3::ZERO).to_array().map(f64::to_bits);
            let next = self.mesh.vertices.len() as u32;
            *self.map.entry(key).or_insert_with(|| {
                self.mesh.vertices.push(p);
                next
            })
        });
        self.mesh.triangles.push(t);
    }
    fn finish(self, what: impl Fn(usize) -> String) -> Result<TriMesh, String> {
        finish(self.mesh, what)
    }
}

/// Write binary STL (f32 coordinates, facet normals from the corners).
pub fn write_stl(mesh: &TriMesh) -> Vec<u8> {
    let mut out = Vec::with_capacity(84 + 50 * mesh.triangles.len());
    let mut header = [0u8; 80];
    let tag = b"binary STL written by feasible";
    header[..tag.len()].copy_from_slice(tag);
    out.extend_from_slice(&header);
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let n = (b - a).cross(c - a).normalize_or_zero();
        for v in [n, a, b, c] {
            for x in v.to_array() {
                out.extend_from_slice(&(x as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

//! Mesh files: load and save by extension — OBJ (tobj), glTF 2.0 `.gltf`/`.glb` (gltf), STL binary and ASCII, 3MF (zip + roxmltree).

mod gltf_io;
mod obj;
mod stl;
mod threemf;

use std::path::Path;

use crate::error::{Error, Result};
use crate::geom::mesh::TriMesh;

pub use gltf_io::{parse_gltf, write_glb};
pub use obj::{parse_obj, write_obj};
pub use stl::{parse_stl, write_stl};
pub use threemf::{parse_3mf, write_3mf, write_3mf_objects};

/// The mesh file formats, by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    /// Wavefront OBJ.
    Obj,
    /// glTF 2.0 JSON with external or embedded buffers.
    Gltf,
    /// glTF 2.0 binary.
    Glb,
    /// STL, binary or ASCII.
    Stl,
    /// 3MF package (core specification), millimetres.
    ThreeMf,
}

impl MeshFormat {
    /// The format named by `path`'s extension.
    pub fn of(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("obj") => Ok(Self::Obj),
            Some("gltf") => Ok(Self::Gltf),
            Some("glb") => Ok(Self::Glb),
            Some("stl") => Ok(Self::Stl),
            Some("3mf") => Ok(Self::ThreeMf),
            _ => Err(Error::format(
                path,
                "unknown mesh file extension; use .obj, .gltf, .glb, .stl or .3mf",
            )),
        }
    }
}

/// Read a triangle mesh, choosing the parser by extension. All objects, groups, nodes and
/// primitives are merged into one mesh (glTF node transforms applied). The result has finite
/// coordinates, indices in range and at least one triangle.
pub fn load_mesh(path: impl AsRef<Path>) -> Result<TriMesh> {
    let path = path.as_ref();
    let format = MeshFormat::of(path)?;
    if path.is_dir() {
        return Err(Error::format(path, "is a directory, not a mesh file"));
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mut skipped = Vec::new();
    let mesh = match format {
        MeshFormat::Obj => parse_obj(&bytes),
        MeshFormat::Stl => parse_stl(&bytes),
        MeshFormat::ThreeMf => parse_3mf(&bytes),
        MeshFormat::Gltf | MeshFormat::Glb => {
            let base = path.parent().unwrap_or(Path::new("."));
            gltf_io::parse_gltf_skipping(&bytes, Some(base)).map(|(m, s)| {
                skipped = s;
                m
            })
        }
    }
    .map_err(|m| Error::format(path, m))?;
    if mesh.triangles.is_empty() {
        let why = if skipped.is_empty() {
            String::new()
        } else {
            format!(" (skipped: {})", skipped.join("; "))
        };
        return Err(Error::format(
            path,
            format!("contains no triangles{why}; export the solid as a triangle mesh"),
        ));
    }
    for s in skipped {
        log::warn!("{}: {s}", path.display());
    }
    Ok(mesh)
}

/// Write a mesh, choosing the format by extension (STL is written binary, 3MF in millimetres).
pub fn save_mesh(mesh: &TriMesh, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    let bytes = match MeshFormat::of(path)? {
        MeshFormat::Obj => write_obj(mesh).into_bytes(),
        MeshFormat::Stl => write_stl(mesh),
        MeshFormat::Glb => write_glb(mesh).map_err(|m| Error::format(path, m))?,
        MeshFormat::ThreeMf => write_3mf(mesh).map_err(|m| Error::format(path, m))?,
        MeshFormat::Gltf => {
            return Err(Error::format(
                path,
                "writing .gltf is not supported; write .glb (binary glTF) instead",
            ));
        }
    };
    std::fs::write(path, bytes).map_err(|e| Error::io(path, e))
}

/// Finish a parsed mesh: check coordinates and indices, naming the element at fault.
pub(crate) fn finish(
    mesh: TriMesh,
    what_vertex: impl Fn(usize) -> String,
) -> Result<TriMesh, String> {
    if let Some(i) = mesh.vertices.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "{} has a non-finite coordinate ({}); replace NaN/inf with real numbers",
            what_vertex(i),
            mesh.vertices[i]
        ));
    }
    let n = mesh.vertices.len();
    if let Some((t, tri)) = mesh
        .triangles
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&i| i as usize >= n))
    {
        return Err(format!(
            "triangle {t} refers to vertex indices {tri:?} but there are only {n} vertices"
        ));
    }
    Ok(mesh)
}

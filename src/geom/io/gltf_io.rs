//! glTF 2.0 (`.gltf` with external or data-URI buffers, `.glb` binary) through the gltf crate.

use std::path::Path;

use base64::Engine;
use glam::{DMat4, DVec3};
use gltf::json;
use gltf::mesh::Mode;

use super::finish;
use crate::geom::mesh::TriMesh;

/// Parse glTF JSON or GLB bytes. `base` resolves relative buffer URIs (`None`: only embedded
/// buffers allowed). Every triangle primitive of every mesh node in the default scene (or of all
/// scenes when none is marked default, or all root nodes when there are no scenes) is merged, with
/// node transforms applied.
///
/// Primitives that are not triangles (points, lines) are skipped with a warning (`log`).
pub fn parse_gltf(bytes: &[u8], base: Option<&Path>) -> Result<TriMesh, String> {
    let (mesh, skipped) = parse_gltf_skipping(bytes, base)?;
    for s in skipped {
        log::warn!("{s}");
    }
    Ok(mesh)
}

/// [`parse_gltf`], returning the messages of the skipped (non-triangle) primitives instead of
/// logging them.
pub fn parse_gltf_skipping(
    bytes: &[u8],
    base: Option<&Path>,
) -> Result<(TriMesh, Vec<String>), String> {
    let mut skipped = Vec::new();
    let g = gltf::Gltf::from_slice(bytes).map_err(|e| format!("malformed glTF: {e}"))?;
    let buffers = load_buffers(&g, base)?;
    let mut mesh = TriMesh::default();
    let scene_roots: Vec<gltf::Node> = match g.default_scene().or_else(|| g.scenes().next()) {
        Some(s) => s.nodes().collect(),
        None => {
            // No scene: every node that is nobody's child.
            let mut is_child = vec![false; g.nodes().len()];
            for n in g.nodes() {
                for c in n.children() {
                    is_child[c.index()] = true;
                }
            }
            g.nodes().filter(|n| !is_child[n.index()]).collect()
        }
    };
    let mut stack: Vec<(gltf::Node, DMat4, usize)> = scene_roots
        .into_iter()
        .map(|n| (n, DMat4::IDENTITY, 0))
        .collect();
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > 256 {
            return Err("node hierarchy deeper than 256 levels (a cycle?)".into());
        }
        let local = node.transform().matrix();
        let m = parent * DMat4::from_cols_array_2d(&local.map(|c| c.map(|x| x as f64)));
        if let Some(gm) = node.mesh() {
            for prim in gm.primitives() {
                if let Some(s) = add_primitive(&mut mesh, &prim, &buffers, &m, &node, &gm)? {
                    skipped.push(s);
                }
            }
        }
        for c in node.children() {
            stack.push((c, m, depth + 1));
        }
    }
    let mesh = finish(mesh, |i| format!("vertex {i} (after node transforms)"))?;
    Ok((mesh, skipped))
}

fn load_buffers(g: &gltf::Gltf, base: Option<&Path>) -> Result<Vec<Vec<u8>>, String> {
    let mut out = Vec::new();
    for b in g.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => g.blob.clone().ok_or_else(|| {
                format!(
                    "buffer {} refers to the GLB binary chunk, which is missing",
                    b.index()
                )
            })?,
            gltf::buffer::Source::Uri(uri) => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let (_, payload) = rest
                        .split_once(";base64,")
                        .ok_or_else(|| format!("buffer {}: data URI is not base64", b.index()))?;
                    base64::engine::general_purpose::STANDARD
                        .decode(payload)
                        .map_err(|e| format!("buffer {}: bad base64 data URI: {e}", b.index()))?
                } else {
                    let base = base.ok_or_else(|| {
                        format!("buffer {} refers to external file `{uri}`", b.index())
                    })?;
                    let path = base.join(percent_decode(uri));
                    std::fs::read(&path).map_err(|e| {
                        format!(
                            "buffer {}: cannot read `{}`: {e}",
                            b.index(),
                            path.display()
                        )
                    })?
                }
            }
        };
        if data.len() < b.length() {
            return Err(format!(
                "buffer {} declares {} bytes but has {}: truncated file",
                b.index(),
                b.length(),
                data.len()
            ));
        }
        out.push(data);
    }
    Ok(out)
}

fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%'
            && i + 2 < bytes.len()
            && i + 2 < bytes.len()
            && let Ok(v) = u8::from_str_radix(&s[i + 1..i + 3], 16)
        {
            out.push(v);
            i += 3;
            continue;
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn add_primitive(
    mesh: &mut TriMesh,
    prim: &gltf::Primitive,
    buffers: &[Vec<u8>],
    m: &DMat4,
    node: &gltf::Node,
    gm: &gltf::Mesh,
) -> Result<Option<String>, String> {
    let what = || {
        format!(
            "node {} (`{}`), mesh {} (`{}`), primitive {}",
            node.index(),
            node.name().unwrap_or(""),
            gm.index(),
            gm.name().unwrap_or(""),
            prim.index()
        )
    };
    let mode = prim.mode();
    if !matches!(
        mode,
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    ) {
        return Ok(Some(format!(
            "{}: primitive mode {mode:?} is not a triangle mode; skipped (only triangles make a surface)",
            what()
        )));
    }
    let reader = prim.reader(|b| buffers.get(b.index()).map(|v| v.as_slice()));
    let positions: Vec<[f32; 3]> = reader
        .read_positions()
        .ok_or_else(|| format!("{}: no readable POSITION attribute", what()))?
        .collect();
    let n = positions.len();
    let idx: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..n as u32).collect(),
    };
    if let Some(&bad) = idx.iter().find(|&&i| i as usize >= n) {
        return Err(format!(
            "{}: index {bad} out of range ({n} vertices)",
            what()
        ));
    }
    let tris: Vec<[u32; 3]> = match mode {
        Mode::Triangles => {
            if !idx.len().is_multiple_of(3) {
                return Err(format!(
                    "{}: {} indices is not a multiple of 3",
                    what(),
                    idx.len()
                ));
            }
            idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
        }
        Mode::TriangleStrip => (2..idx.len())
            .map(|k| {
                if k % 2 == 0 {
                    [idx[k - 2], idx[k - 1], idx[k]]
                } else {
                    [idx[k - 1], idx[k - 2], idx[k]]
                }
            })
            .collect(),
        _ => (2..idx.len())
            .map(|k| [idx[0], idx[k - 1], idx[k]])
            .collect(),
    };
    let flip = m.determinant() < 0.0;
    let off = mesh.vertices.len() as u32;
    mesh.vertices.extend(
        positions
            .iter()
            .map(|p| m.transform_point3(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64))),
    );
    mesh.triangles.extend(tris.into_iter().map(|[a, b, c]| {
        if flip {
            [a + off, c + off, b + off]
        } else {
            [a + off, b + off, c + off]
        }
    }));
    Ok(None)
}

/// Write a binary glTF (GLB) with one mesh, one node and one scene (f32 positions, u32 indices).
pub fn write_glb(mesh: &TriMesh) -> Result<Vec<u8>, String> {
    use json::validation::Checked::Valid;
    use json::validation::USize64;
    let nv = mesh.vertices.len();
    let nt = mesh.triangles.len();
    let mut bin: Vec<u8> = Vec::with_capacity(12 * nv + 12 * nt);
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for v in &mesh.vertices {
        for a in 0..3 {
            let x = v[a] as f32;
            lo[a] = lo[a].min(x);
            hi[a] = hi[a].max(x);
            bin.extend_from_slice(&x.to_le_bytes());
        }
    }
    if nv == 0 {
        lo = [0.0; 3];
        hi = [0.0; 3];
    }
    let pos_len = bin.len();
    for t in &mesh.triangles {
        for &i in t {
            bin.extend_from_slice(&i.to_le_bytes());
        }
    }
    let idx_len = bin.len() - pos_len;
    let mut root = json::Root::default();
    let buffer = root.push(json::Buffer {
        byte_length: USize64(bin.len() as u64),
        name: None,
        uri: None,
        extensions: Default::default(),
        extras: Default::default(),
    });
    let view = |offset: usize, len: usize, target| json::buffer::View {
        buffer,
        byte_length: USize64(len as u64),
        byte_offset: Some(USize64(offset as u64)),
        byte_stride: None,
        name: None,
        target: Some(Valid(target)),
        extensions: Default::default(),
        extras: Default::default(),
    };
    let pos_view = root.push(view(0, pos_len, json::buffer::Target::ArrayBuffer));
    let idx_view = root.push(view(
        pos_len,
        idx_len,
        json::buffer::Target::ElementArrayBuffer,
    ));
    let pos_acc = root.push(json::Accessor {
        buffer_view: Some(pos_view),
        byte_offset: Some(USize64(0)),
        count: USize64(nv as u64),
        component_type: Valid(json::accessor::GenericComponentType(
            json::accessor::ComponentType::F32,
        )),
        extensions: Default::default(),
        extras: Default::default(),
        type_: Valid(json::accessor::Type::Vec3),
        min: Some(json::Value::from(lo.to_vec())),
        max: Some(json::Value::from(hi.to_vec())),
        name: None,
        normalized: false,
        sparse: None,
    });
    let idx_acc = root.push(json::Accessor {
        buffer_view: Some(idx_view),
        byte_offset: Some(USize64(0)),
        count: USize64(3 * nt as u64),
        component_type: Valid(json::accessor::GenericComponentType(
            json::accessor::ComponentType::U32,
        )),
        extensions: Default::default(),
        extras: Default::default(),
        type_: Valid(json::accessor::Type::Scalar),
        min: None,
        max: None,
        name: None,
        normalized: false,
        sparse: None,
    });
    let prim = json::mesh::Primitive {
        attributes: [(Valid(json::mesh::Semantic::Positions), pos_acc)].into(),
        extensions: Default::default(),
        extras: Default::default(),
        indices: Some(idx_acc),
        material: None,
        mode: Valid(Mode::Triangles),
        targets: None,
    };
    let m = root.push(json::Mesh {
        extensions: Default::default(),
        extras: Default::default(),
        name: Some("feasible".into()),
        primitives: vec![prim],
        weights: None,
    });
    let node = root.push(json::Node {
        mesh: Some(m),
        ..Default::default()
    });
    let scene = root.push(json::Scene {
        extensions: Default::default(),
        extras: Default::default(),
        name: None,
        nodes: vec![node],
    });
    root.scene = Some(scene);
    root.asset.generator = Some("feasible".into());
    let text = json::serialize::to_string(&root).map_err(|e| format!("glTF JSON: {e}"))?;
    let mut json_bytes = text.into_bytes();
    while json_bytes.len() % 4 != 0 {
        json_bytes.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: (12 + 8 + json_bytes.len() + 8 + bin.len()) as u32,
        },
        json: json_bytes.into(),
        bin: Some(bin.into()),
    };
    glb.to_vec().map_err(|e| format!("GLB: {e}"))
}

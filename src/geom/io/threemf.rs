//! 3MF (3D Manufacturing Format, core specification 1.3): a ZIP package (deflate) of
//! `[Content_Types].xml`, `_rels/.rels` and the model part `3D/3dmodel.model`.
//!
//! **Writing.** One `<object type="model">` with one `<mesh>` per input mesh, one build item per
//! object, no transforms (every placement is baked into the vertices), `unit="millimeter"`. The
//! coordinates are written in full `f64` precision (Rust's shortest round-trip form), so a round
//! trip returns the same vertices bit for bit. Entries carry the ZIP epoch time, so the bytes
//! depend only on the meshes.
//!
//! **Reading.** The root model part is the target of the package relationship of type
//! `…/3dmanufacturing/2013/01/3dmodel` in `_rels/.rels` (falling back to `3D/3dmodel.model`
//! when the package has none). Every build item is instantiated with its transform, objects
//! made of `<components>` recursively with theirs (3MF matrices act on row vectors: `p' = p·M`
//! with the translation in the last row; a transform of negative determinant mirrors, so its
//! triangles are reversed to keep the orientation). Coordinates are converted from the model's
//! `unit` (micron, millimeter, centimeter, inch, foot, meter) to millimetres. All instances are
//! merged into one mesh, as for the other formats. Components that point into other model parts
//! (the production extension's `p:path`) are refused with a message.
//!
//! Sources: 3MF Core Specification 1.3.0 (3MF Consortium), chapters 2-4 (package, model,
//! resources, build); Open Packaging Conventions (ECMA-376 part 2) for the content types and
//! relationships parts.

use std::io::{Cursor, Read, Write};

use glam::{DMat4, DVec3};
use rustc_hash::FxHashMap as HashMap;

use super::finish;
use crate::geom::mesh::TriMesh;

/// The namespace of the 3MF core model.
pub const CORE_NAMESPACE: &str = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02";
/// The relationship type of a package's root 3D model part.
const MODEL_RELATIONSHIP: &str = "http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel";
/// Where the writer puts the model part.
const MODEL_PART: &str = "3D/3dmodel.model";
/// Nesting depth beyond which component references are taken for a cycle.
const MAX_DEPTH: usize = 64;

const CONTENT_TYPES: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">
  <Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>
  <Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>
</Types>
"#;

const RELS: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">
  <Relationship Target="/3D/3dmodel.model" Id="rel0" Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/>
</Relationships>
"#;

/// Write one mesh as a 3MF package (one object, one build item).
pub fn write_3mf(mesh: &TriMesh) -> Result<Vec<u8>, String> {
    write_3mf_objects(&[("mesh", mesh)])
}

/// Write a 3MF package with one named object and one build item per mesh, in millimetres, with
/// no transforms: place the meshes (e.g. side by side) before writing.
pub fn write_3mf_objects(objects: &[(&str, &TriMesh)]) -> Result<Vec<u8>, String> {
    if objects.is_empty() {
        return Err("a 3MF package needs at least one object".into());
    }
    for (name, m) in objects {
        if m.triangles.is_empty() {
            return Err(format!(
                "object `{name}` has no triangles; 3MF objects of type model need a mesh"
            ));
        }
    }
    let model = model_xml(objects);
    let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default());
    for (name, text) in [
        ("[Content_Types].xml", CONTENT_TYPES),
        ("_rels/.rels", RELS),
        (MODEL_PART, model.as_str()),
    ] {
        zip.start_file(name, opts)
            .map_err(|e| format!("cannot add {name} to the 3MF package: {e}"))?;
        zip.write_all(text.as_bytes())
            .map_err(|e| format!("cannot write {name} into the 3MF package: {e}"))?;
    }
    let out = zip
        .finish()
        .map_err(|e| format!("cannot finish the 3MF package: {e}"))?;
    Ok(out.into_inner())
}

/// The model part's XML.
fn model_xml(objects: &[(&str, &TriMesh)]) -> String {
    use std::fmt::Write as _;
    let size: usize = objects
        .iter()
        .map(|(_, m)| 70 * m.vertices.len() + 50 * m.triangles.len())
        .sum();
    let mut s = String::with_capacity(size + 512);
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        s,
        "<model unit=\"millimeter\" xml:lang=\"en-US\" xmlns=\"{CORE_NAMESPACE}\">"
    );
    s.push_str(" <metadata name=\"Application\">feasible</metadata>\n <resources>\n");
    for (k, (name, m)) in objects.iter().enumerate() {
        let _ = writeln!(
            s,
            "  <object id=\"{}\" type=\"model\" name=\"{}\">\n   <mesh>\n    <vertices>",
            k + 1,
            escape(name)
        );
        for v in &m.vertices {
            let _ = writeln!(
                s,
                "     <vertex x=\"{}\" y=\"{}\" z=\"{}\"/>",
                v.x, v.y, v.z
            );
        }
        s.push_str("    </vertices>\n    <triangles>\n");
        for t in &m.triangles {
            let _ = writeln!(
                s,
                "     <triangle v1=\"{}\" v2=\"{}\" v3=\"{}\"/>",
                t[0], t[1], t[2]
            );
        }
        s.push_str("    </triangles>\n   </mesh>\n  </object>\n");
    }
    s.push_str(" </resources>\n <build>\n");
    for k in 0..objects.len() {
        let _ = writeln!(s, "  <item objectid=\"{}\"/>", k + 1);
    }
    s.push_str(" </build>\n</model>\n");
    s
}

/// XML attribute text.
fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// Parse a 3MF package: every build item of the root model, transforms applied, merged into one
/// mesh in millimetres (see the module documentation).
pub fn parse_3mf(bytes: &[u8]) -> Result<TriMesh, String> {
    let mut zip = zip::ZipArchive::new(Cursor::new(bytes))
        .map_err(|e| format!("not a 3MF file: not a ZIP package ({e})"))?;
    let names: Vec<String> = zip
        .file_names()
        .map(|n| n.map(|n| n.into_owned()))
        .collect::<Result<_, _>>()
        .map_err(|e| format!("a part name of the 3MF package is unreadable: {e}"))?;
    let part = root_model_part(&mut zip, &names)?;
    let text = read_part(&mut zip, &names, &part)?.ok_or_else(|| {
        format!("the package has no model part `{part}`; a 3MF file needs 3D/3dmodel.model")
    })?;
    parse_model(&text).map_err(|m| format!("{part}: {m}"))
}

/// The root model part named by `_rels/.rels`, or the conventional one.
fn root_model_part(
    zip: &mut zip::ZipArchive<Cursor<&[u8]>>,
    names: &[String],
) -> Result<String, String> {
    let Some(rels) = read_part(zip, names, "_rels/.rels")? else {
        return Ok(MODEL_PART.into());
    };
    let doc = roxmltree::Document::parse(&rels)
        .map_err(|e| format!("_rels/.rels is not well-formed XML: {e}"))?;
    let target = doc
        .descendants()
        .filter(|n| n.has_tag_name("Relationship"))
        .find(|n| n.attribute("Type") == Some(MODEL_RELATIONSHIP))
        .and_then(|n| n.attribute("Target"));
    Ok(match target {
        Some(t) => t.trim_start_matches('/').to_string(),
        None => MODEL_PART.into(),
    })
}

/// The text of part `name` (OPC part names compare case-insensitively), `None` when absent.
fn read_part(
    zip: &mut zip::ZipArchive<Cursor<&[u8]>>,
    names: &[String],
    name: &str,
) -> Result<Option<String>, String> {
    let Some(actual) = names.iter().find(|n| n.eq_ignore_ascii_case(name)) else {
        return Ok(None);
    };
    let mut f = zip
        .by_name(actual)
        .map_err(|e| format!("cannot open {actual} in the package: {e}"))?;
    let mut text = String::new();
    f.read_to_string(&mut text)
        .map_err(|e| format!("cannot read {actual} (corrupt or not UTF-8 text): {e}"))?;
    Ok(Some(text))
}

/// Millimetres per model unit.
fn unit_scale(unit: &str) -> Result<f64, String> {
    Ok(match unit {
        "micron" => 1e-3,
        "millimeter" => 1.0,
        "centimeter" => 10.0,
        "inch" => 25.4,
        "foot" => 304.8,
        "meter" => 1000.0,
        other => {
            return Err(format!(
                "<model unit=\"{other}\"> is not a 3MF unit; use micron, millimeter, centimeter, inch, foot or meter"
            ));
        }
    })
}

/// A resource object: its own mesh, or components.
enum Object {
    Mesh(TriMesh),
    Components(Vec<(u32, DMat4)>),
}

/// The first child element of `n` named `name`.
fn child<'a, 'i>(n: roxmltree::Node<'a, 'i>, name: &str) -> Option<roxmltree::Node<'a, 'i>> {
    n.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

/// The grandchildren of `n` named `name` under its children named `parent`.
fn elems<'a, 'i: 'a>(
    n: roxmltree::Node<'a, 'i>,
    parent: &'static str,
    name: &'static str,
) -> impl Iterator<Item = roxmltree::Node<'a, 'i>> {
    n.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == parent)
        .flat_map(move |p| {
            p.children()
                .filter(move |c| c.is_element() && c.tag_name().name() == name)
        })
}

fn parse_model(text: &str) -> Result<TriMesh, String> {
    let doc = roxmltree::Document::parse(text).map_err(|e| format!("not well-formed XML: {e}"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "model" {
        return Err(format!(
            "the root element is <{}>, not <model>",
            root.tag_name().name()
        ));
    }
    let scale = unit_scale(root.attribute("unit").unwrap_or("millimeter"))?;
    let mut objects: HashMap<u32, Object> = HashMap::default();
    if let Some(res) = child(root, "resources") {
        for o in res
            .children()
            .filter(|c| c.is_element() && c.tag_name().name() == "object")
        {
            let id = id_attr(&o, "id", "<object>")?;
            let obj = if let Some(m) = child(o, "mesh") {
                Object::Mesh(parse_mesh(&m, id)?)
            } else if let Some(cs) = child(o, "components") {
                let mut list = Vec::new();
                for c in cs.children().filter(|c| c.is_element()) {
                    if c.attributes().any(|a| a.name() == "path") {
                        return Err(format!(
                            "object {id} has a component in another model part (p:path); the production extension is not supported: merge the parts into one model"
                        ));
                    }
                    list.push((
                        id_attr(&c, "objectid", "<component>")?,
                        transform(
                            c.attribute("transform"),
                            &format!("component of object {id}"),
                        )?,
                    ));
                }
                Object::Components(list)
            } else {
                return Err(format!("object {id} has neither <mesh> nor <components>"));
            };
            objects.insert(id, obj);
        }
    }
    let build = child(root, "build").ok_or("the model has no <build> element")?;
    let mut mesh = TriMesh::default();
    let mut items = 0;
    for item in build
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "item")
    {
        if item.attributes().any(|a| a.name() == "path") {
            return Err(
                "a build item refers to another model part (p:path); the production extension is not supported".into(),
            );
        }
        let id = id_attr(&item, "objectid", "<item>")?;
        let m = transform(item.attribute("transform"), &format!("build item {id}"))?;
        instantiate(
            &objects,
            id,
            DMat4::from_scale(DVec3::splat(scale)) * m,
            0,
            &mut mesh,
        )?;
        items += 1;
    }
    if items == 0 {
        return Err("the <build> element has no <item>: nothing to print".into());
    }
    finish(mesh, |i| format!("vertex {i} (after the build transforms)"))
}

/// Append object `id` transformed by `m` (recursing into components).
fn instantiate(
    objects: &HashMap<u32, Object>,
    id: u32,
    m: DMat4,
    depth: usize,
    out: &mut TriMesh,
) -> Result<(), String> {
    if depth > MAX_DEPTH {
        return Err(format!(
            "components nest deeper than {MAX_DEPTH} levels at object {id} (a cycle?)"
        ));
    }
    match objects.get(&id) {
        None => Err(format!(
            "object {id} is referred to but not defined in <resources>"
        )),
        Some(Object::Mesh(mesh)) => {
            let off = out.vertices.len() as u64;
            if off + mesh.vertices.len() as u64 > u32::MAX as u64 {
                return Err("more than 2^32 vertices".into());
            }
            let off = off as u32;
            out.vertices
                .extend(mesh.vertices.iter().map(|&p| m.transform_point3(p)));
            let flip = m.determinant() < 0.0;
            out.triangles.extend(mesh.triangles.iter().map(|t| {
                let t = t.map(|i| i + off);
                if flip { [t[0], t[2], t[1]] } else { t }
            }));
            Ok(())
        }
        Some(Object::Components(list)) => {
            for &(c, cm) in list {
                instantiate(objects, c, m * cm, depth + 1, out)?;
            }
            Ok(())
        }
    }
}

fn parse_mesh(m: &roxmltree::Node<'_, '_>, id: u32) -> Result<TriMesh, String> {
    let mut mesh = TriMesh::default();
    for (k, v) in elems(*m, "vertices", "vertex").enumerate() {
        let mut c = [0.0; 3];
        for (x, a) in c.iter_mut().zip(["x", "y", "z"]) {
            *x = v
                .attribute(a)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .ok_or_else(|| {
                    format!("object {id}, vertex {k}: attribute `{a}` is missing or not a number")
                })?;
        }
        mesh.vertices.push(DVec3::from_array(c));
    }
    let n = mesh.vertices.len();
    for (k, t) in elems(*m, "triangles", "triangle").enumerate() {
        let mut tri = [0u32; 3];
        for (i, a) in tri.iter_mut().zip(["v1", "v2", "v3"]) {
            *i = t
                .attribute(a)
                .and_then(|s| s.trim().parse::<u32>().ok())
                .ok_or_else(|| {
                    format!(
                        "object {id}, triangle {k}: attribute `{a}` is missing or not a vertex index"
                    )
                })?;
            if *i as usize >= n {
                return Err(format!(
                    "object {id}, triangle {k}: {a}={i} but the object has {n} vertices"
                ));
            }
        }
        mesh.triangles.push(tri);
    }
    Ok(mesh)
}

fn id_attr(n: &roxmltree::Node<'_, '_>, attr: &str, what: &str) -> Result<u32, String> {
    n.attribute(attr)
        .and_then(|s| s.trim().parse::<u32>().ok())
        .ok_or_else(|| format!("{what} without a numeric `{attr}` attribute"))
}

/// A 3MF transform (12 numbers, row-vector convention) as a column-vector matrix; identity
/// when absent.
fn transform(attr: Option<&str>, what: &str) -> Result<DMat4, String> {
    let Some(s) = attr else {
        return Ok(DMat4::IDENTITY);
    };
    let v: Vec<f64> = s
        .split_whitespace()
        .map(str::parse::<f64>)
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{what}: transform `{s}` has a value that is not a number"))?;
    if v.len() != 12 || v.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "{what}: transform `{s}` needs 12 finite numbers (m00 m01 m02 m10 … m32)"
        ));
    }
    // Row i of the 3MF matrix (i < 3) is the image of axis i: column i here.
    Ok(DMat4::from_cols_array(&[
        v[0], v[1], v[2], 0.0, v[3], v[4], v[5], 0.0, v[6], v[7], v[8], 0.0, v[9], v[10], v[11],
        1.0,
    ]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> TriMesh {
        TriMesh {
            vertices: vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
                DVec3::new(0.0, 0.0, 1.0),
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    fn package(model: &str) -> Vec<u8> {
        let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
        let opts = zip::write::SimpleFileOptions::default();
        zip.start_file("3D/3dmodel.model", opts).unwrap();
        zip.write_all(model.as_bytes()).unwrap();
        zip.finish().unwrap().into_inner()
    }

    fn model_with(unit: &str, item: &str) -> String {
        format!(
            r#"<model unit="{unit}" xmlns="{CORE_NAMESPACE}"><resources>
<object id="3" type="model"><mesh><vertices>
<vertex x="0" y="0" z="0"/><vertex x="1" y="0" z="0"/><vertex x="0" y="1" z="0"/><vertex x="0" y="0" z="1"/>
</vertices><triangles>
<triangle v1="0" v2="2" v3="1"/><triangle v1="0" v2="1" v3="3"/><triangle v1="0" v2="3" v3="2"/><triangle v1="1" v2="2" v3="3"/>
</triangles></mesh></object>
<object id="4" type="model"><components><component objectid="3" transform="1 0 0 0 1 0 0 0 1 10 0 0"/></components></object>
</resources><build>{item}</build></model>"#
        )
    }

    #[test]
    fn a_written_package_reads_back_to_the_same_vertices_and_triangles() {
        let m = tetra();
        let back = parse_3mf(&write_3mf(&m).unwrap()).unwrap();
        assert_eq!(back.vertices, m.vertices);
        assert_eq!(back.triangles, m.triangles);
    }

    #[test]
    fn the_package_holds_the_three_core_parts_deflated_in_millimetres() {
        let bytes = write_3mf(&tetra()).unwrap();
        let mut zip = zip::ZipArchive::new(Cursor::new(&bytes[..])).unwrap();
        let mut names: Vec<String> = zip.file_names().map(|n| n.unwrap().into_owned()).collect();
        names.sort();
        assert_eq!(
            names,
            ["3D/3dmodel.model", "[Content_Types].xml", "_rels/.rels"]
        );
        for n in &names {
            let f = zip.by_name(n).unwrap();
            assert_eq!(f.compression(), zip::CompressionMethod::Deflated, "{n}");
        }
        let mut text = String::new();
        zip.by_name("3D/3dmodel.model")
            .unwrap()
            .read_to_string(&mut text)
            .unwrap();
        assert!(text.contains("unit=\"millimeter\""));
        assert!(!text.contains("transform="));
    }

    #[test]
    fn build_and_component_transforms_and_units_are_applied() {
        // Item: scale x by 2 and translate y by 5 (row-vector form), in centimetres; the
        // component adds 10 along x before it.
        let item = r#"<item objectid="4" transform="2 0 0 0 1 0 0 0 1 0 5 0"/>"#;
        let m = parse_3mf(&package(&model_with("centimeter", item))).unwrap();
        // Vertex (1,0,0): component -> (11,0,0); item -> (22,5,0); cm -> mm x10.
        assert_eq!(m.vertices[1], DVec3::new(220.0, 50.0, 0.0));
        assert_eq!(m.vertices[0], DVec3::new(200.0, 50.0, 0.0));
        assert!(m.signed_volume() > 0.0);
    }

    #[test]
    fn a_mirroring_transform_keeps_the_mesh_outward_oriented() {
        let item = r#"<item objectid="3" transform="-1 0 0 0 1 0 0 0 1 0 0 0"/>"#;
        let m = parse_3mf(&package(&model_with("millimeter", item))).unwrap();
        assert!((m.signed_volume() - 1.0 / 6.0).abs() < 1e-12);
        assert_eq!(m.vertices[1], DVec3::new(-1.0, 0.0, 0.0));
    }

    #[test]
    fn malformed_packages_are_refused_with_the_element_at_fault() {
        let bad_unit = parse_3mf(&package(&model_with("furlong", r#"<item objectid="3"/>"#)));
        assert!(bad_unit.unwrap_err().contains("furlong"));
        let missing = parse_3mf(&package(&model_with(
            "millimeter",
            r#"<item objectid="9"/>"#,
        )));
        assert!(missing.unwrap_err().contains("object 9"));
        let no_items = parse_3mf(&package(&model_with("millimeter", "")));
        assert!(no_items.unwrap_err().contains("no <item>"));
        assert!(parse_3mf(b"solid x").unwrap_err().contains("ZIP"));
        let bad_index = model_with("millimeter", r#"<item objectid="3"/>"#)
            .replace(r#"v1="1" v2="2" v3="3""#, r#"v1="1" v2="2" v3="7""#);
        assert!(
            parse_3mf(&package(&bad_index))
                .unwrap_err()
                .contains("v3=7")
        );
    }
}

//! Mesh files: OBJ groups and polygons, STL ASCII and binary, glTF node transforms, primitives
//! and modes, GLB and 3MF round trips.

use base64::Engine;
use feasible::geom::io::{
    parse_3mf, parse_gltf, parse_obj, parse_stl, write_3mf, write_3mf_objects, write_glb,
    write_obj, write_stl,
};
use feasible::geom::{MeshReport, TriMesh};
use glam::DVec3;

mod common;

const TET_OBJ: &str =
    "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\ng b\nf 1 4 3\nf 2 3 4\n";

#[test]
fn obj_merges_objects_and_triangulates_polygons() {
    let m = parse_obj(TET_OBJ.as_bytes()).unwrap();
    assert_eq!(m.triangles.len(), 4);
    let r = MeshReport::of(&m);
    assert!(r.is_watertight());
    assert!((r.signed_volume - 1.0 / 6.0).abs() < 1e-15);
    // A cube of quads, with negative (relative) indices and texture/normal indices.
    let cube = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nvt 0 0\nvn 0 0 1\n\
                f 1/1/1 4/1/1 3/1/1 2/1/1\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf -8 -4 -1 -5\n";
    let m = parse_obj(cube.as_bytes()).unwrap();
    assert_eq!(m.triangles.len(), 12);
    let r = MeshReport::of(&m);
    assert!(r.is_watertight(), "{}", r.summary());
    assert!((r.signed_volume - 1.0).abs() < 1e-15);
    assert_eq!(r.genus, Some(0));
}

#[test]
fn stl_ascii_and_binary_read_the_same_solid() {
    let tet = parse_obj(TET_OBJ.as_bytes()).unwrap();
    let mut ascii = String::from("solid tet\n");
    for t in 0..4 {
        ascii += "  facet normal 0 0 0\n    outer loop\n";
        for v in tet.corners(t) {
            ascii += &format!("      vertex {} {} {}\n", v.x, v.y, v.z);
        }
        ascii += "    endloop\n  endfacet\n";
    }
    ascii += "endsolid tet\n";
    let a = parse_stl(ascii.as_bytes()).unwrap();
    let b = parse_stl(&write_stl(&tet)).unwrap();
    for m in [&a, &b] {
        assert_eq!((m.vertices.len(), m.triangles.len()), (4, 4));
        let r = MeshReport::of(m);
        assert!(r.is_watertight());
        assert!((r.signed_volume - 1.0 / 6.0).abs() < 1e-7);
    }
    // A binary file whose 80-byte header starts with "solid" is still binary.
    let mut bin = write_stl(&tet);
    bin[..5].copy_from_slice(b"solid");
    assert_eq!(parse_stl(&bin).unwrap().triangles.len(), 4);
}

fn f32s(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[test]
fn gltf_applies_node_transforms_and_reads_every_triangle_primitive() {
    // Buffer: 4 positions (unit right triangle + apex), u16 indices of two triangles, then a strip.
    let pos = f32s(&[0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0., 1.]);
    let idx: Vec<u8> = [0u16, 1, 2, 0, 1, 3]
        .iter()
        .flat_map(|i| i.to_le_bytes())
        .collect();
    let mut buf = pos.clone();
    buf.extend(&idx);
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&buf)
    );
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},
        "buffers":[{{"byteLength":{},"uri":"{uri}"}}],
        "bufferViews":[{{"buffer":0,"byteLength":48}},{{"buffer":0,"byteOffset":48,"byteLength":12}}],
        "accessors":[
          {{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3","min":[0,0,0],"max":[1,1,1]}},
          {{"bufferView":1,"componentType":5123,"count":6,"type":"SCALAR"}}],
        "meshes":[{{"primitives":[
           {{"attributes":{{"POSITION":0}},"indices":1}},
           {{"attributes":{{"POSITION":0}},"mode":5}}]}}],
        "nodes":[{{"children":[1],"translation":[10,0,0]}},{{"mesh":0,"scale":[2,2,2]}}],
        "scenes":[{{"nodes":[0]}}],"scene":0}}"#,
        buf.len()
    );
    let m = parse_gltf(json.as_bytes(), None).unwrap();
    // 2 indexed triangles + a 4-vertex strip (2 triangles).
    assert_eq!(m.triangles.len(), 4);
    let b = m.bounds();
    assert_eq!(b.min, DVec3::new(10.0, 0.0, 0.0));
    assert_eq!(b.max, DVec3::new(12.0, 2.0, 2.0));
}

#[test]
fn glb_round_trip_keeps_topology_and_volume() {
    let tet = parse_obj(TET_OBJ.as_bytes()).unwrap();
    let back: TriMesh = parse_gltf(&write_glb(&tet).unwrap(), None).unwrap();
    assert_eq!(back.triangles, tet.triangles);
    assert_eq!(back.vertices, tet.vertices);
    let obj = parse_obj(write_obj(&tet).as_bytes()).unwrap();
    assert_eq!(obj, tet);
}

#[test]
fn a_3mf_round_trip_returns_every_vertex_bit_for_bit_and_every_triangle() {
    for name in ["spot.obj", "fandisk.obj"] {
        let m = feasible::geom::load_mesh(common::shared_mesh(name)).unwrap();
        let back = parse_3mf(&write_3mf(&m).unwrap()).unwrap();
        assert_eq!(back.triangles, m.triangles, "{name}");
        assert_eq!(back.vertices, m.vertices, "{name}");
        assert_eq!(back.signed_volume(), m.signed_volume());
        // Through files, by extension, as `mesh convert` does.
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("m.3mf");
        feasible::geom::save_mesh(&m, &p).unwrap();
        assert_eq!(feasible::geom::load_mesh(&p).unwrap(), m, "{name}");
        // The writer is deterministic: the same mesh gives the same bytes.
        assert_eq!(std::fs::read(&p).unwrap(), write_3mf(&m).unwrap());
    }
}

#[test]
fn a_multi_object_3mf_reads_back_as_every_object_merged_in_order() {
    let tet = parse_obj(TET_OBJ.as_bytes()).unwrap();
    let mut moved = tet.clone();
    for p in &mut moved.vertices {
        *p += DVec3::new(5.0, 0.0, 0.0);
    }
    let back = parse_3mf(&write_3mf_objects(&[("a", &tet), ("b & <c>", &moved)]).unwrap()).unwrap();
    let (n, t) = (tet.vertices.len(), tet.triangles.len());
    assert_eq!(back.vertices.len(), 2 * n);
    assert_eq!(&back.vertices[..n], &tet.vertices[..]);
    assert_eq!(&back.vertices[n..], &moved.vertices[..]);
    assert_eq!(back.triangles[t], tet.triangles[0].map(|i| i + n as u32));
    assert!((back.signed_volume() - 2.0 * tet.signed_volume()).abs() < 1e-15);
}

#[test]
fn mesh_convert_writes_a_3mf_that_reads_back_as_the_stl() {
    let d = tempfile::tempdir().unwrap();
    let tet = parse_obj(TET_OBJ.as_bytes()).unwrap();
    let stl = d.path().join("t.stl");
    std::fs::write(&stl, write_stl(&tet)).unwrap();
    let out = d.path().join("t.3mf");
    let (code, _, err) = common::feasible(&[
        "mesh",
        "convert",
        stl.to_str().unwrap(),
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let back = feasible::geom::load_mesh(&out).unwrap();
    assert_eq!(back, parse_stl(&write_stl(&tet)).unwrap());
}

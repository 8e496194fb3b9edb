//! Bad input gets a clear error naming the file and the problem, exit code 1, never a panic;
//! every parser we wrote is fuzzed on arbitrary bytes.

use std::process::Command;

use feasible::geom::io::{parse_gltf, parse_obj, parse_stl};
use feasible::geom::{MeshSolid, PmcMethod, TriMesh, load_mesh};
use glam::DVec3;
use proptest::prelude::*;

fn feasible(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_feasible"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn write(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> String {
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    p.to_str().unwrap().to_string()
}

fn expect_error(args: &[&str], needles: &[&str]) {
    let (code, _, err) = feasible(args);
    assert_eq!(code, 1, "{args:?}: exit code {code}, stderr: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    for n in needles {
        assert!(
            err.contains(n),
            "{args:?}: error `{err}` does not mention `{n}`"
        );
    }
}

#[test]
fn malformed_files_get_clear_errors() {
    let d = tempfile::tempdir().unwrap();
    let cube_obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    // OBJ: bad number, out-of-range face index, NaN coordinate, no faces.
    let p = write(&d, "badnum.obj", b"v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n");
    expect_error(&["mesh", "info", &p], &["badnum.obj", "line 2"]);
    let p = write(&d, "range.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n");
    expect_error(&["mesh", "info", &p], &["range.obj", "line 4"]);
    let p = write(&d, "nan.obj", b"v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n");
    expect_error(&["mesh", "info", &p], &["nan.obj", "vertex 3", "line 3"]);
    let p = write(&d, "empty.obj", b"# nothing\n");
    expect_error(&["mesh", "info", &p], &["empty.obj", "no triangles"]);
    // STL: truncated binary, garbage, ASCII with a bad vertex.
    let mut stl = vec![0u8; 80];
    stl.extend_from_slice(&10u32.to_le_bytes());
    stl.extend_from_slice(&[0u8; 120]);
    let p = write(&d, "trunc.stl", &stl);
    expect_error(&["mesh", "info", &p], &["trunc.stl", "truncated"]);
    let p = write(&d, "ascii.stl", b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid\n");
    expect_error(&["mesh", "info", &p], &["ascii.stl", "line 5"]);
    // glTF: malformed JSON, lines mode, missing external buffer.
    let p = write(
        &d,
        "bad.gltf",
        b"{\"asset\": {\"version\": \"2.0\"}, \"meshes\": [",
    );
    expect_error(&["mesh", "info", &p], &["bad.gltf", "malformed glTF"]);
    let lines = r#"{"asset":{"version":"2.0"},"buffers":[{"byteLength":36,"uri":"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA"}],
      "bufferViews":[{"buffer":0,"byteLength":36}],
      "accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}],
      "meshes":[{"primitives":[{"attributes":{"POSITION":0},"mode":1}]}],"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}],"scene":0}"#;
    let p = write(&d, "lines.gltf", lines.as_bytes());
    expect_error(
        &["mesh", "info", &p],
        &["lines.gltf", "not a triangle mode"],
    );
    let ext = lines.replace(
        "data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA",
        "missing.bin",
    );
    let p = write(&d, "ext.gltf", ext.as_bytes());
    expect_error(&["mesh", "info", &p], &["ext.gltf", "missing.bin"]);
    // Paths: missing, directory, unknown extension.
    expect_error(
        &["mesh", "info", "/nonexistent/part.obj"],
        &["/nonexistent/part.obj"],
    );
    let dir_obj = d.path().join("dir.obj");
    std::fs::create_dir(&dir_obj).unwrap();
    expect_error(&["mesh", "info", dir_obj.to_str().unwrap()], &["directory"]);
    let p = write(&d, "part.step", b"ISO-10303-21;");
    expect_error(&["mesh", "info", &p], &["part.step", "extension"]);
    // Points CSV: bad line, NaN.
    let mesh = write(&d, "tet.obj", cube_obj.as_bytes());
    let pts = write(&d, "pts.csv", b"x,y,z\n0.1,0.1,0.1\n0.2,oops,0.1\n");
    expect_error(
        &["mesh", "classify", &mesh, "--points", &pts],
        &["pts.csv", "line 3"],
    );
    let pts = write(&d, "nanpts.csv", b"0.1,0.1,NaN\n");
    expect_error(
        &["mesh", "classify", &mesh, "--points", &pts],
        &["nanpts.csv", "line 1"],
    );
}

#[test]
fn classify_cli_prints_one_line_per_point() {
    let d = tempfile::tempdir().unwrap();
    let tet = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    let mesh = write(&d, "tet.obj", tet.as_bytes());
    let pts = write(
        &d,
        "pts.csv",
        b"x,y,z\n0.1,0.1,0.1\n0.9,0.9,0.9\n# comment\n0.2 0.2 0.2\n-1,0,0\n",
    );
    for method in ["auto", "parity", "winding"] {
        let (code, out, err) = feasible(&[
            "mesh", "classify", &mesh, "--points", &pts, "--method", method,
        ]);
        assert_eq!(code, 0, "{err}");
        assert_eq!(out, "1\n0\n1\n0\n", "method {method}");
    }
}

#[test]
fn degenerate_solids_are_rejected_by_the_library() {
    assert!(MeshSolid::new(&TriMesh::default(), PmcMethod::Auto).is_err());
    let bad = TriMesh {
        vertices: vec![DVec3::ZERO, DVec3::X, DVec3::new(f64::NAN, 0.0, 0.0)],
        triangles: vec![[0, 1, 2]],
    };
    assert!(MeshSolid::new(&bad, PmcMethod::Auto).is_err());
    let oob = TriMesh {
        vertices: vec![DVec3::ZERO, DVec3::X, DVec3::Y],
        triangles: vec![[0, 1, 5]],
    };
    assert!(MeshSolid::new(&oob, PmcMethod::Auto).is_err());
    assert!(load_mesh("/nonexistent.stl").is_err());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, .. ProptestConfig::default() })]

    #[test]
    fn parsers_never_panic_on_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = parse_obj(&bytes);
        let _ = parse_stl(&bytes);
        let _ = parse_gltf(&bytes, None);
        let _ = feasible::cli::mesh::parse_points(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn parsers_never_panic_on_mutated_valid_files(seed in any::<u64>(), flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8), cut in any::<usize>()) {
        let tet = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
        let mesh = parse_obj(tet.as_bytes()).unwrap();
        let files = [
            tet.as_bytes().to_vec(),
            feasible::geom::io::write_stl(&mesh),
            feasible::geom::io::write_glb(&mesh).unwrap(),
            feasible::geom::io::write_obj(&mesh).into_bytes(),
        ];
        let mut f = files[(seed % 4) as usize].clone();
        for (at, b) in flips {
            let n = f.len();
            f[at % n] = b;
        }
        let n = f.len();
        f.truncate(cut % (n + 1));
        let _ = parse_obj(&f);
        let _ = parse_stl(&f);
        if let Ok(m) = parse_gltf(&f, None) {
            let _ = MeshSolid::new(&m, PmcMethod::Auto);
        }
    }
}

//! The design-grid checks of the FEA input: a design on another lattice is refused, a malformed
//! `.vti` is an error, never a panic.
#![allow(clippy::needless_range_loop)]

mod common;

use feasible::fea::{Face, Load, LoadKind, Material, Model, Region, SolverOptions, Support};
use feasible::geom::{GridSpec, Occupancy};
use glam::DVec3;

fn block_model(dims: [usize; 3], material: Material) -> Model {
    let grid = GridSpec::new(DVec3::new(0.3, -0.2, 0.1), 0.5, dims).unwrap();
    let support = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("x-").unwrap()),
        fix: [true; 3],
    };
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Face(Face::parse("x+").unwrap()),
        kind: LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
    };
    Model::new(
        grid,
        material,
        &[support],
        &[load],
        SolverOptions::default(),
    )
    .unwrap()
}

#[test]
fn a_design_on_a_grid_with_another_origin_or_spacing_is_refused() {
    let m = block_model([4, 2, 2], Material::default());
    let grid = m.grid;
    let same = Occupancy::filled(grid, true);
    assert!(m.element_scales(Some(&same)).is_ok());
    for (what, spec) in [
        (
            "origin",
            GridSpec {
                origin: grid.origin + DVec3::new(0.25, 0.0, 0.0),
                ..grid
            },
        ),
        (
            "spacing",
            GridSpec {
                spacing: 2.0 * grid.spacing,
                ..grid
            },
        ),
    ] {
        let err = m
            .element_scales(Some(&Occupancy::filled(spec, true)))
            .expect_err(what)
            .to_string();
        assert!(err.contains(what), "{what}: {err}");
    }
}

fn write_vti(
    dir: &tempfile::TempDir,
    extent: &str,
    origin: &str,
    spacing: &str,
) -> std::path::PathBuf {
    let p = dir.path().join("d.vti");
    let cells = vec!["1"; 4 * 2 * 2].join(" ");
    std::fs::write(
        &p,
        format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\">\n  <ImageData WholeExtent=\"{extent}\" Origin=\"{origin}\" Spacing=\"{spacing}\">\n    <Piece Extent=\"{extent}\">\n      <CellData>\n        <DataArray type=\"Float64\" Name=\"design\" format=\"ascii\">{cells}</DataArray>\n      </CellData>\n    </Piece>\n  </ImageData>\n</VTKFile>\n"
        ),
    )
    .unwrap();
    p
}

#[test]
fn a_vti_design_with_a_reversed_extent_or_another_lattice_is_an_error_not_a_panic() {
    let grid = GridSpec::new(DVec3::new(0.3, -0.2, 0.1), 0.5, [4, 2, 2]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let read = |p: &std::path::Path| feasible::fea::vtk::read_design_vti(p, &grid);
    let good = write_vti(&dir, "0 4 0 2 0 2", "0.3 -0.2 0.1", "0.5 0.5 0.5");
    assert_eq!(read(&good).unwrap().count(), 16);
    for (extent, origin, spacing, needle) in [
        ("4 0 0 2 0 2", "0.3 -0.2 0.1", "0.5 0.5 0.5", "WholeExtent"),
        ("0 4 0 2 0 2", "0 0 0", "0.5 0.5 0.5", "Origin"),
        ("0 4 0 2 0 2", "0.3 -0.2 0.1", "1 1 1", "Spacing"),
    ] {
        let p = write_vti(&dir, extent, origin, spacing);
        let r = std::panic::catch_unwind(|| read(&p));
        let err = r
            .unwrap_or_else(|_| panic!("{extent} / {origin} / {spacing}: panicked"))
            .expect_err(needle)
            .to_string();
        assert!(
            err.contains(needle) && err.contains("d.vti"),
            "{needle}: {err}"
        );
    }
}

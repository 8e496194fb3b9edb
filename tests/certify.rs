//! Forward checks that can fail, and the design-grid checks of the FEA input: a design on
//! another lattice is refused, a malformed `.vti` is an error, never a panic.
#![allow(clippy::needless_range_loop)]

mod common;

use common::cuboid_mesh;
use feasible::fea::{Face, Load, LoadKind, Material, Model, Region, SolverOptions, Support};
use feasible::geom::motion::Motion;
use feasible::geom::{Cuboid, GridSpec, Occupancy};
use feasible::prune::access::{Body, FixtureAccessibility, MinkowskiContainment};
use feasible::prune::{
    ContainmentUnderMotion, Domain, KeepRegion, Mode, PointwiseConstraint, Side, TrajectoryTest,
};
use glam::DVec3;

fn cuboid(min: DVec3, max: DVec3) -> Cuboid {
    Cuboid::new(min, max).unwrap()
}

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

#[test]
fn every_forward_check_fails_on_a_design_that_violates_its_constraint() {
    // The whole domain as the design violates each constraint below; each kind's check must say
    // so (ok = false, failures > 0), and the containment check says it sampled 720 poses.
    let env = cuboid_mesh(&cuboid(DVec3::ZERO, DVec3::new(4.0, 3.0, 2.0)));
    let region = cuboid_mesh(&cuboid(DVec3::splat(1.0), DVec3::new(3.0, 2.0, 1.5)));
    let head = cuboid_mesh(&cuboid(
        DVec3::new(-0.3, -0.3, 3.0),
        DVec3::new(0.6, 0.3, 4.0),
    ));
    let clamp = cuboid_mesh(&cuboid(
        DVec3::new(1.5, 1.0, 0.0),
        DVec3::new(2.5, 2.0, 3.5),
    ));
    let motion = Motion::rotation_deg(DVec3::Z, DVec3::new(2.0, 1.5, 0.0), 0.0, 30.0).unwrap();
    let cs: Vec<Box<dyn PointwiseConstraint>> = vec![
        Box::new(
            ContainmentUnderMotion::new("swing", &env, motion, TrajectoryTest::Exact).unwrap(),
        ),
        Box::new(KeepRegion::new("in", &region, Side::In).unwrap()),
        Box::new(KeepRegion::new("out", &region, Side::Out).unwrap()),
        Box::new(
            MinkowskiContainment::new(
                "body",
                &env,
                Body::Mesh(cuboid_mesh(&cuboid(DVec3::splat(-0.2), DVec3::splat(0.3)))),
            )
            .unwrap(),
        ),
        Box::new(FixtureAccessibility::new("clamp", &head, &[clamp], &[0.0, 45.0]).unwrap()),
    ];
    let domain = Domain::Box {
        min: DVec3::ZERO,
        max: DVec3::new(4.0, 3.0, 2.0),
    };
    let spec = domain.grid(0.25).unwrap();
    let design = domain.cells(spec, Mode::Center);
    for mode in [Mode::Center, Mode::Inner] {
        for c in &cs {
            let chk = c
                .check(&design, mode)
                .expect("every kind has a forward check");
            assert!(
                !chk.ok && chk.failures > 0 && chk.first_failure.is_some(),
                "{} ({mode:?}): {chk:?}",
                c.kind()
            );
            if c.kind() == "containment_under_motion" {
                assert!(!chk.exact && chk.poses == Some(720), "{chk:?}");
            } else {
                assert!(chk.exact && chk.poses.is_none(), "{chk:?}");
            }
            // The maximal element of the constraint passes its check.
            let ok = c.classify(&spec, mode, &design.cells).unwrap();
            let max = Occupancy { spec, cells: ok };
            let chk = c.check(&max, mode).unwrap();
            assert!(
                chk.ok,
                "{} ({mode:?}) fails on its own maximal element: {chk:?}",
                c.kind()
            );
        }
    }
}

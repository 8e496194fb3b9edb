//! Voxelization: row casting equals per-centre classification, and the voxel volume converges to
//! the mesh volume (which matches manifold3d to 1e-9, see cross_validation.rs).

mod common;

use common::{CLOSED, shared_mesh};
use feasible::geom::grid::{voxelize, voxelize_by_slabs};
use feasible::geom::{GridSpec, MeshReport, MeshSolid, PmcMethod, load_mesh};

#[test]
fn row_casting_equals_per_centre_classification() {
    for name in CLOSED {
        let mesh = load_mesh(shared_mesh(name)).unwrap();
        let solid = MeshSolid::new(&mesh, PmcMethod::Parity).unwrap();
        let b = solid.bounds();
        let h = b.size().max_element() / 48.0;
        let spec = GridSpec::covering(b.min - h, b.max + h, h).unwrap();
        let rows = voxelize(&solid, spec);
        let slabs = voxelize_by_slabs(&solid, spec);
        let diff = rows.cells.iter().zip(&slabs.cells).filter(|(a, b)| a != b).count();
        assert_eq!(diff, 0, "{name}: {diff} cells differ");
    }
}

#[test]
fn voxel_volume_converges_to_mesh_volume() {
    for name in CLOSED {
        let mesh = load_mesh(shared_mesh(name)).unwrap();
        let exact = MeshReport::of(&mesh).signed_volume;
        let solid = MeshSolid::new(&mesh, PmcMethod::Auto).unwrap();
        let b = solid.bounds();
        let mut errs = Vec::new();
        for n in [32.0, 64.0, 128.0, 256.0] {
            let h = b.size().max_element() / n;
            // RMS over several lattice offsets: one offset alone can cancel errors by luck.
            let mut sq = 0.0;
            for off in [0.1234, 0.377, 0.5831, 0.9001] {
                let spec = GridSpec::covering(b.min - off * h, b.max + h, h).unwrap();
                let v = voxelize(&solid, spec).volume();
                sq += ((v - exact) / exact).powi(2);
            }
            errs.push((sq / 4.0).sqrt());
        }
        let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        eprintln!(
            "{name}: RMS relative volume error at 32..256 voxels {:?}, observed orders {orders:.2?}",
            errs.iter().map(|e| format!("{e:.2e}")).collect::<Vec<_>>()
        );
        // Centre sampling is first order in h at worst; over 32..256 voxels it must show it.
        let order = (errs[0] / errs[3]).log2() / 3.0;
        assert!(order >= 0.8, "{name}: mean order {order} over 32..256 voxels: {errs:?}");
        assert!(errs[3] < 5e-3, "{name}: error {} at 256 voxels", errs[3]);
    }
}

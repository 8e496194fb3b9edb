//! Isosurfaces of planar grids (`dims[2] == 1`): marching triangles on the 2D Kuhn split, extruded
//! to one closed layer.
//!
//! The samples are contoured in 2D (marching triangles on the same split as the 3D path: every
//! lattice square cut along its `(1,1)` diagonal) and extruded to one layer of thickness
//! `spacing`, from `origin.z` to `origin.z + spacing`: caps triangulate the inside region, side
//! walls follow the contour; the result is closed, outward-oriented and 2-manifold. Vertices are
//! welded by keying them on the lattice point or edge they lie on.

use glam::DVec3;

use super::{Lattice, Source, check_count};
use crate::error::Result;
use crate::geom::grid::GridSpec;
use crate::geom::mesh::TriMesh;

/// The extruded contour of the planar grid `spec` (see the module documentation).
pub(super) fn extract_planar<S: Source>(spec: &GridSpec, src: &S) -> Result<TriMesh> {
    let lat = Lattice::new(spec, false);
    let [nx, ny, _] = lat.n;
    let inside = lat.inside(src, true);
    // 2D vertices: inside lattice points, then crossings on edges (1,0), (0,1), (1,1).
    const D2: [[usize; 3]; 3] = [[1, 0, 0], [0, 1, 0], [1, 1, 0]];
    let mut mask = vec![0u8; lat.len()];
    let mut base = vec![0u32; lat.len()];
    let mut flat: Vec<DVec3> = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let idx = lat.index([i, j, 0]);
            check_count(flat.len())?;
            base[idx] = flat.len() as u32;
            if inside[idx] {
                flat.push(lat.position([i, j, 0]));
            }
            for (b, d) in D2.iter().enumerate() {
                let q = [i + d[0], j + d[1], 0];
                if q[0] < nx && q[1] < ny && inside[lat.index(q)] != inside[idx] {
                    mask[idx] |= 1 << b;
                    flat.push(lat.crossing(src, [i, j, 0], *d, true));
                }
            }
        }
    }
    check_count(2 * flat.len())?;
    let point_id = |p: [usize; 2]| base[lat.index([p[0], p[1], 0])];
    let edge_id = |p: [usize; 2], q: [usize; 2]| -> u32 {
        let (lo, hi) = if (p[1], p[0]) < (q[1], q[0]) {
            (p, q)
        } else {
            (q, p)
        };
        let idx = lat.index([lo[0], lo[1], 0]);
        let code = (hi[0] - lo[0]) + 2 * (hi[1] - lo[1]) - 1;
        base[idx] + inside[idx] as u32 + (mask[idx] & ((1u8 << code) - 1)).count_ones()
    };
    let mut triangles = Vec::new();
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            // Two counter-clockwise triangles per square, split along (1,1).
            for t in [
                [[i, j], [i + 1, j], [i + 1, j + 1]],
                [[i, j], [i + 1, j + 1], [i, j + 1]],
            ] {
                let tin = t.map(|p| inside[lat.index([p[0], p[1], 0])]);
                if tin.iter().all(|&b| !b) {
                    continue;
                }
                // The inside polygon, counter-clockwise; remember the contour segment.
                let mut poly = [0u32; 4];
                let mut len = 0;
                let (mut exit, mut entry) = (None, None);
                for a in 0..3 {
                    let b = (a + 1) % 3;
                    if tin[a] {
                        poly[len] = point_id(t[a]);
                        len += 1;
                    }
                    if tin[a] != tin[b] {
                        let e = edge_id(t[a], t[b]);
                        poly[len] = e;
                        len += 1;
                        if tin[a] {
                            exit = Some(e);
                        } else {
                            entry = Some(e);
                        }
                    }
                }
                for s in 1..len - 1 {
                    let (a, b, c) = (poly[0], poly[s], poly[s + 1]);
                    triangles.push([2 * a + 1, 2 * b + 1, 2 * c + 1]); // top, normal +z
                    triangles.push([2 * a, 2 * c, 2 * b]); // bottom, normal -z
                }
                if let (Some(a), Some(b)) = (exit, entry) {
                    // Inside lies left of a -> b: the wall (a0, b0, b1, a1) faces outward.
                    triangles.push([2 * a, 2 * b, 2 * b + 1]);
                    triangles.push([2 * a, 2 * b + 1, 2 * a + 1]);
                }
            }
        }
    }
    let z0 = spec.origin.z;
    let z1 = z0 + spec.spacing;
    let vertices = flat
        .iter()
        .flat_map(|p| [DVec3::new(p.x, p.y, z0), DVec3::new(p.x, p.y, z1)])
        .collect();
    Ok(TriMesh {
        vertices,
        triangles,
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::{check_solid, spec};
    use super::*;
    use crate::geom::grid::{Occupancy, ScalarField};
    use crate::geom::isosurface::{isosurface, occupancy_surface};

    #[test]
    fn planar_grids_extrude_one_layer() {
        let h = 0.5;
        // A single pixel: its 2D Kuhn star (6 triangles of area h^2/2) scaled by 1/2, times h.
        let mut occ = Occupancy::filled(spec([3, 3, 1], h), false);
        occ.cells[4] = true;
        let mesh = occupancy_surface(&occ).unwrap();
        let v = check_solid(&mesh, h);
        assert!((v - 0.75 * h * h * h).abs() < 1e-12, "volume {v}");
        let b = mesh.bounds();
        assert!((b.min.z - -0.1).abs() < 1e-12 && (b.max.z - (-0.1 + h)).abs() < 1e-12);
        // A disc: area converges to pi r^2.
        let r = 1.0;
        let mut errs = Vec::new();
        for n in [8.0, 16.0, 32.0] {
            let h = r / n;
            let m = (2.0 * r / h) as usize + 4;
            let s = GridSpec::new(
                DVec3::new(
                    -0.5 * m as f64 * h + 0.013,
                    -0.5 * m as f64 * h - 0.007,
                    0.0,
                ),
                h,
                [m, m, 1],
            )
            .unwrap();
            let values = (0..s.len())
                .map(|i| r - s.center_of(i).truncate().length())
                .collect();
            let mesh = isosurface(&ScalarField { spec: s, values }, 0.0).unwrap();
            let v = check_solid(&mesh, h);
            errs.push((v / h - std::f64::consts::PI).abs() / std::f64::consts::PI);
        }
        let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        eprintln!("disc relative area errors {errs:?}, observed orders {orders:?}");
        for o in &orders {
            assert!(*o > 1.7, "convergence order {o} below 2nd order: {errs:?}");
        }
        // Pixels touching only at a corner, and a 2D checkerboard.
        let mut occ = Occupancy::filled(spec([2, 2, 1], h), false);
        occ.cells[0] = true;
        occ.cells[3] = true;
        check_solid(&occupancy_surface(&occ).unwrap(), h);
        let s = spec([7, 6, 1], h);
        let cells = (0..s.len())
            .map(|i| {
                let [a, b, _] = s.coords(i);
                (a + b) % 2 == 1
            })
            .collect();
        check_solid(
            &occupancy_surface(&Occupancy { spec: s, cells }).unwrap(),
            h,
        );
    }
}

//! Nodal averaging: element fields to nodes (mean of the adjacent elements) and back (mean of the corners).
//!
//! Suresh's PareTO smooths the element sensitivity by averaging it to the nodes and back; the
//! nodal field is also what the level set is taken of. Both maps are linear, keep constants,
//! and keep any symmetry or extrusion of the grid (a mirror-symmetric or z-constant element
//! field stays so), which the filters rely on.

use rayon::prelude::*;

use crate::fea::Lattice;

/// Node values: the mean of the (1 to 2^dim) elements around each node. `out` has one value per node.
pub fn to_nodes(lat: &Lattice, elem: &[f64], out: &mut [f64]) {
    let [nx, ny, nz] = lat.elems;
    let na = lat.nodes_per_axis();
    let zr = lat.dim == 3;
    out.par_iter_mut().enumerate().for_each(|(n, v)| {
        let (i, j, k) = (n % na[0], (n / na[0]) % na[1], n / (na[0] * na[1]));
        let (mut s, mut c) = (0.0, 0.0);
        let ks: &[usize] = if zr { &[0, 1] } else { &[1] };
        for &dk in ks {
            // Element layer k - 1 + dk (2D: the only layer, k = 0).
            let ek = if zr { k + dk } else { 1 };
            if ek == 0 || (zr && ek > nz) {
                continue;
            }
            for dj in 0..2 {
                let ej = j + dj;
                if ej == 0 || ej > ny {
                    continue;
                }
                for di in 0..2 {
                    let ei = i + di;
                    if ei == 0 || ei > nx {
                        continue;
                    }
                    s += elem[lat.elem(ei - 1, ej - 1, ek - 1)];
                    c += 1.0;
                }
            }
        }
        *v = s / c;
    });
}

/// Element values: the mean of each element's corner nodes.
pub fn to_elements(lat: &Lattice, nodal: &[f64], out: &mut [f64]) {
    let nn = lat.nodes_per_elem();
    let w = 1.0 / nn as f64;
    out.par_iter_mut().enumerate().for_each(|(e, v)| {
        let [i, j, k] = lat.elem_coords(e);
        let en = lat.elem_nodes(i, j, k);
        *v = w * en[..nn].iter().map(|&n| nodal[n]).sum::<f64>();
    });
}

/// Element → nodes → elements, in place; `nodal` is scratch of one value per node.
pub fn smooth(lat: &Lattice, elem: &mut [f64], nodal: &mut [f64]) {
    to_nodes(lat, elem, nodal);
    to_elements(lat, nodal, elem);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_and_linear_fields_survive() {
        for lat in [Lattice::new(2, [5, 3, 1]), Lattice::new(3, [4, 3, 2])] {
            let mut e = vec![2.5; lat.num_elems()];
            let mut n = vec![0.0; lat.num_nodes()];
            smooth(&lat, &mut e, &mut n);
            assert!(e.iter().all(|v| (v - 2.5).abs() < 1e-14));
            assert!(n.iter().all(|v| (v - 2.5).abs() < 1e-14));
        }
        // A field linear in x, away from the x boundary, is unchanged by the round trip.
        let lat = Lattice::new(2, [6, 2, 1]);
        let mut e: Vec<f64> = (0..lat.num_elems())
            .map(|i| lat.elem_coords(i)[0] as f64)
            .collect();
        let mut n = vec![0.0; lat.num_nodes()];
        smooth(&lat, &mut e, &mut n);
        for i in 1..5 {
            assert!((e[lat.elem(i, 0, 0)] - i as f64).abs() < 1e-14);
        }
    }

    #[test]
    fn mirror_symmetry_is_kept() {
        let lat = Lattice::new(3, [6, 3, 2]);
        let f = |i: usize| ((i as f64) - 2.5).abs().powi(2);
        let mut e: Vec<f64> = (0..lat.num_elems())
            .map(|x| {
                let c = lat.elem_coords(x);
                f(c[0]) + c[1] as f64 + 0.1 * c[2] as f64
            })
            .collect();
        let mut n = vec![0.0; lat.num_nodes()];
        smooth(&lat, &mut e, &mut n);
        for j in 0..3 {
            for i in 0..3 {
                let (a, b) = (e[lat.elem(i, j, 1)], e[lat.elem(5 - i, j, 1)]);
                assert!((a - b).abs() < 1e-12);
            }
        }
    }
}

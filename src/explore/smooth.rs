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
    out.par_iter_mut()
        .enumerate()
        .for_each(|(n, v)| *v = node_mean(lat, elem, n));
}

/// [`to_nodes`] at the listed `nodes` only (the others of `out` are left as they are): the same
/// arithmetic per node, so the same bits. It reads `elem` on the elements around them.
pub fn to_nodes_at(lat: &Lattice, elem: &[f64], nodes: &[usize], out: &mut [f64]) {
    let vals: Vec<f64> = nodes.par_iter().map(|&n| node_mean(lat, elem, n)).collect();
    nodes.iter().zip(vals).for_each(|(&n, v)| out[n] = v);
}

/// The mean of the elements around node `n` (in a fixed order: k, then j, then i).
#[inline]
fn node_mean(lat: &Lattice, elem: &[f64], n: usize) -> f64 {
    let [nx, ny, nz] = lat.elems;
    let na = lat.nodes_per_axis();
    let zr = lat.dim == 3;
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
    s / c
}

/// Element values: the mean of each element's corner nodes.
pub fn to_elements(lat: &Lattice, nodal: &[f64], out: &mut [f64]) {
    out.par_iter_mut()
        .enumerate()
        .for_each(|(e, v)| *v = corner_mean(lat, nodal, e));
}

/// [`to_elements`] at the listed `elems` only (the others of `out` are left as they are): the
/// same arithmetic per element, so the same bits. It reads `nodal` at their corners.
pub fn to_elements_at(lat: &Lattice, nodal: &[f64], elems: &[usize], out: &mut [f64]) {
    let vals: Vec<f64> = elems
        .par_iter()
        .map(|&e| corner_mean(lat, nodal, e))
        .collect();
    elems.iter().zip(vals).for_each(|(&e, v)| out[e] = v);
}

/// The mean of element `e`'s corner values.
#[inline]
fn corner_mean(lat: &Lattice, nodal: &[f64], e: usize) -> f64 {
    let nn = lat.nodes_per_elem();
    let w = 1.0 / nn as f64;
    let [i, j, k] = lat.elem_coords(e);
    let en = lat.elem_nodes(i, j, k);
    w * en[..nn].iter().map(|&n| nodal[n]).sum::<f64>()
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
    fn the_listed_maps_give_the_whole_maps_bits_where_listed_and_leave_the_rest() {
        let lat = Lattice::new(3, [5, 4, 3]);
        let e: Vec<f64> = (0..lat.num_elems())
            .map(|x| ((x * 7919) % 101) as f64 / 7.0 - 3.1)
            .collect();
        let mut whole_n = vec![0.0; lat.num_nodes()];
        to_nodes(&lat, &e, &mut whole_n);
        let nodes: Vec<usize> = (0..lat.num_nodes()).filter(|n| n % 3 == 1).collect();
        let mut part_n = vec![f64::NAN; lat.num_nodes()];
        to_nodes_at(&lat, &e, &nodes, &mut part_n);
        for n in 0..lat.num_nodes() {
            if n % 3 == 1 {
                assert_eq!(part_n[n].to_bits(), whole_n[n].to_bits(), "node {n}");
            } else {
                assert!(part_n[n].is_nan(), "node {n} was written");
            }
        }
        let mut whole_e = vec![0.0; lat.num_elems()];
        to_elements(&lat, &whole_n, &mut whole_e);
        let elems: Vec<usize> = (0..lat.num_elems()).filter(|x| x % 2 == 0).collect();
        let mut part_e = vec![f64::NAN; lat.num_elems()];
        to_elements_at(&lat, &whole_n, &elems, &mut part_e);
        for x in 0..lat.num_elems() {
            if x % 2 == 0 {
                assert_eq!(part_e[x].to_bits(), whole_e[x].to_bits(), "element {x}");
            } else {
                assert!(part_e[x].is_nan());
            }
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

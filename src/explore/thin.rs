//! Minimum member thickness: the design rule that clears material one cell thick and cut cells that touch no material, applied to every thresholded design.
//!
//! **Rule.** After the level set is thresholded, until nothing changes, every element that is
//! not frozen is cleared (its fraction set to 0) when it is
//!
//! * **thin**: material (fraction ≥ ½, [`SOLID_FRACTION`]) with, along some axis, no material
//!   on either side, where at least one of the two sides is a cell of the start set (void that
//!   the exploration made; a wall of the start set itself one cell thick, between the domain's
//!   outside on both sides, is the user's geometry and stays); or
//! * **dust**: a cut element (fraction in (0, ½)) that shares a face with no material element.
//!
//! All elements that qualify in a pass are cleared together, and only the face neighbours of
//! cleared elements are tested again in the next pass, so the result depends on the design
//! alone (not on an order or a thread count), and the work is one pass over the elements plus
//! what is cleared.
//!
//! **Why.** A member one cell thick bends at an energy far below that of its neighbours, and a
//! cut element beside no material is held by its own fraction only: both are near-mechanisms
//! ([`crate::fea::mechanisms`]) that the geometric coarse levels cannot represent, because the
//! member is thinner than their cells. Issue 23 measured them on the rocker arm at 1 mm,
//! explored to vf 0.7: without the rule the CG iterations per solve climb to 214 (and past 800
//! at 0.5 mm); with it they stay at most 63, median 27, for a front of the same compliance
//! (within 0.1% at equal volume; table below). The delivered part has no feature one voxel thick, which no
//! printer or mill holds to its size either. A thin member the load needs is cleared like any
//! other: the load then floats, and the tracer's load-path check rejects the step
//! ([`crate::explore::connect`]), so the step control tries a smaller one.
//!
//! **Off by default** (`[explore] clear_thin = true` turns it on). On coarse grids, where the
//! best members are one or two cells thick, the rule costs front quality and stops traces
//! early: the 2D and 3D cantilevers of the test suite (24×12, 30×10×10) lose their point
//! loads' thin members, the trace stops on a lost load path before vf 0.3, and the 2D front
//! is no longer monotone. The rule is for real parts at their resolution (the rocker arm's
//! problem file sets it); the dust part alone does not suffice there (the rocker's largest
//! count stays at 170).
//!
//! Measured (`feasible explore` of `data/rocker/rocker.toml` at voxel 1 mm, to vf 0.7, `-v`):
//!
//! | `clear_thin` | CG iterations per solve, largest / sum | compliance at vf ≈ 0.705 |
//! |---|---|---|
//! | false | 214 / 1,752 (27 solves), median 39 | 248.85 (vf 0.707) |
//! | true | 63 / 760 (28 solves), median 27 | 248.95 (vf 0.706) |
//! | dust only (experiment) | 170 / 1,536 (27 solves), median 36 | 250.24 (vf 0.692) |

use rayon::prelude::*;

use crate::explore::connect::SOLID_FRACTION;
use crate::explore::start::Roles;
use crate::fea::Lattice;

/// Clear the thin and dust elements of `density` (see the module doc), returning how many
/// were cleared.
pub fn clear_thin(lat: &Lattice, roles: &Roles, density: &mut [f64]) -> usize {
    let ne = lat.num_elems();
    let mut candidates: Vec<usize> = (0..ne).collect();
    let mut cleared = 0;
    let mut marked = vec![false; ne];
    loop {
        let clear: Vec<usize> = candidates
            .par_iter()
            .copied()
            .filter(|&e| qualifies(lat, roles, density, e))
            .collect();
        if clear.is_empty() {
            return cleared;
        }
        cleared += clear.len();
        clear.iter().for_each(|&e| density[e] = 0.0);
        candidates.clear();
        for &e in &clear {
            for n in lat.face_neighbours(e).into_iter().flatten() {
                if !marked[n] && density[n] > 0.0 {
                    marked[n] = true;
                    candidates.push(n);
                }
            }
        }
        candidates.sort_unstable();
        candidates.iter().for_each(|&n| marked[n] = false);
    }
}

/// Whether element `e` is thin or dust in `density`.
fn qualifies(lat: &Lattice, roles: &Roles, density: &[f64], e: usize) -> bool {
    let d = density[e];
    if d <= 0.0 || roles.frozen[e] {
        return false;
    }
    let nb = lat.face_neighbours(e);
    let material = |n: Option<usize>| n.is_some_and(|n| density[n] >= SOLID_FRACTION);
    if d < SOLID_FRACTION {
        return !nb.iter().any(|&n| material(n));
    }
    (0..lat.dim).any(|a| {
        let (lo, hi) = (nb[2 * a], nb[2 * a + 1]);
        let made_void = |n: Option<usize>| n.is_some_and(|n| roles.start[n]);
        !material(lo) && !material(hi) && (made_void(lo) || made_void(hi))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::start::Roles;

    /// Roles with every cell in the start set and none frozen.
    fn roles(ne: usize, frozen: &[usize]) -> Roles {
        let mut f = vec![false; ne];
        frozen.iter().for_each(|&e| f[e] = true);
        Roles {
            start: vec![true; ne],
            active: f.iter().map(|&x| !x).collect(),
            frozen: f,
            supported: vec![false; ne],
            loads: Vec::new(),
            body_force: false,
        }
    }

    /// The brute-force rule: recompute every element's status from scratch each pass.
    fn brute(lat: &Lattice, roles: &Roles, density: &mut [f64]) -> usize {
        let mut n = 0;
        loop {
            let clear: Vec<usize> = (0..density.len())
                .filter(|&e| qualifies(lat, roles, density, e))
                .collect();
            if clear.is_empty() {
                return n;
            }
            n += clear.len();
            clear.iter().for_each(|&e| density[e] = 0.0);
        }
    }

    #[test]
    fn a_one_cell_bar_is_cleared_and_a_two_cell_bar_stays_in_2d() {
        let lat = Lattice::new(2, [12, 8, 1]);
        let ne = lat.num_elems();
        let mut density = vec![0.0; ne];
        // A bar one cell thick along y (row 1) and one two cells thick (rows 4 and 5).
        for i in 1..11 {
            density[lat.elem(i, 1, 0)] = 1.0;
            density[lat.elem(i, 4, 0)] = 1.0;
            density[lat.elem(i, 5, 0)] = 1.0;
        }
        let n = clear_thin(&lat, &roles(ne, &[]), &mut density);
        assert_eq!(n, 10);
        assert!((1..11).all(|i| density[lat.elem(i, 1, 0)] == 0.0));
        assert!((1..11).all(|i| density[lat.elem(i, 4, 0)] == 1.0));
    }

    #[test]
    fn frozen_cells_stay_and_a_wall_of_the_start_set_itself_stays() {
        let lat = Lattice::new(3, [6, 6, 3]);
        let ne = lat.num_elems();
        // The start set is the middle layer only (z = 1): a wall one cell thick of the user's.
        let mut r = roles(ne, &[lat.elem(0, 0, 1)]);
        r.start = (0..ne).map(|e| lat.elem_coords(e)[2] == 1).collect();
        let mut density: Vec<f64> = r.start.iter().map(|&s| f64::from(u8::from(s))).collect();
        assert_eq!(clear_thin(&lat, &r, &mut density), 0);
        // A removed start cell makes its neighbours along x thin only where they have no
        // material on the other side: a one-cell column at x = 1 between void at x = 0 and
        // x = 2 (the frozen cell at x = 0, y = 0 is not cleared).
        for j in 0..6 {
            density[lat.elem(0, j, 1)] = 0.0;
            density[lat.elem(2, j, 1)] = 0.0;
        }
        density[lat.elem(0, 0, 1)] = 1.0;
        let n = clear_thin(&lat, &r, &mut density);
        assert_eq!(density[lat.elem(0, 0, 1)], 1.0, "frozen");
        assert!((0..6).all(|j| density[lat.elem(1, j, 1)] == 0.0));
        assert!((0..6).all(|j| density[lat.elem(4, j, 1)] == 1.0));
        assert_eq!(n, 6);
    }

    #[test]
    fn dust_beside_no_material_is_cleared_and_a_cut_cell_on_a_member_stays() {
        let lat = Lattice::new(3, [8, 8, 8]);
        let ne = lat.num_elems();
        let mut density = vec![0.0; ne];
        // A 3×3×3 block with a cut cell on one face, and a lone cut cell far from it.
        for k in 2..5 {
            for j in 2..5 {
                for i in 2..5 {
                    density[lat.elem(i, j, k)] = 1.0;
                }
            }
        }
        density[lat.elem(5, 3, 3)] = 0.3;
        density[lat.elem(7, 7, 7)] = 0.2;
        let n = clear_thin(&lat, &roles(ne, &[]), &mut density);
        assert_eq!(n, 1);
        assert_eq!(density[lat.elem(5, 3, 3)], 0.3);
        assert_eq!(density[lat.elem(7, 7, 7)], 0.0);
    }

    #[test]
    fn the_worklist_passes_clear_what_recomputing_every_element_clears() {
        // Random designs in 2D and 3D, with fractions, against the brute-force rule; the
        // clearing cascades (a thin cell cleared makes its cut neighbours dust, and so on).
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut rand = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut cascades = 0;
        for (trial, dims) in [[30, 20, 1], [14, 12, 10], [20, 9, 7], [25, 25, 1]]
            .into_iter()
            .cycle()
            .take(12)
            .enumerate()
        {
            let lat = Lattice::new(if dims[2] == 1 { 2 } else { 3 }, dims);
            let ne = lat.num_elems();
            let fill = 0.45 + 0.3 * (trial % 3) as f64 / 2.0;
            let density: Vec<f64> = (0..ne)
                .map(|_| match rand() {
                    x if x < fill => 1.0,
                    x if x < fill + 0.15 => rand() * 0.5,
                    _ => 0.0,
                })
                .collect();
            let r = roles(ne, &[0, ne / 2]);
            let (mut a, mut b) = (density.clone(), density.clone());
            let na = clear_thin(&lat, &r, &mut a);
            let nb = brute(&lat, &r, &mut b);
            assert_eq!(a, b, "trial {trial}");
            assert_eq!(na, nb);
            // Nothing thin or dust is left.
            assert!((0..ne).all(|e| !qualifies(&lat, &r, &a, e)));
            // The first pass alone leaves some behind on most trials: the cascade is exercised.
            let mut once = density.clone();
            let first: Vec<usize> = (0..ne).filter(|&e| qualifies(&lat, &r, &once, e)).collect();
            first.iter().for_each(|&e| once[e] = 0.0);
            if once != a {
                cascades += 1;
            }
        }
        assert!(cascades >= 6, "only {cascades} of 12 trials cascade");
    }
}

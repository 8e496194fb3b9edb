//! Near-mechanisms of a voxel design: what in a solid set makes the stiffness matrix nearly singular and multigrid slow.
//!
//! A voxel design is held together through shared element faces. Where it is not, the
//! stiffness has soft modes that no smoother damps and no coarse grid sees:
//!
//! * **face islands**: face-connected components (6-connectivity in 3D, 4 in 2D) beyond the
//!   first; held by the rest only through edges, corners or the ersatz void;
//! * **edge joints** (3D): two solid cells that share an edge, while both cells that share a
//!   face with each are void: they turn about the edge;
//! * **corner joints**: two solid cells that share only a corner (in 2D: diagonal cells with both
//!   others void; in 3D: the six other cells of their 2×2×2 block void): they turn about a point;
//! * **thin cells**: solid cells whose two neighbours along some axis are both void (or the
//!   grid's boundary): a member one cell thick, which bends with little energy.
//!
//! [`count`] is a diagnostic (logged per solve at debug level, reported by the solver bench),
//! not a rule: the design is what it is. It runs in one pass over the cells plus a union-find
//! for the islands.

use crate::fea::lattice::Lattice;

/// Counts of the near-mechanisms of one design; see the module doc.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counts {
    /// Solid cells.
    pub solid: usize,
    /// Face-connected components of the solid cells.
    pub face_components: usize,
    /// Cells outside the largest face-connected component.
    pub island_cells: usize,
    /// Pairs of solid cells joined by an edge only (3D).
    pub edge_joints: usize,
    /// Pairs of solid cells joined by a corner only.
    pub corner_joints: usize,
    /// Solid cells one cell thick along some axis.
    pub thin_cells: usize,
}

/// The near-mechanisms of the cells of `lat` flagged `solid`.
pub fn count(lat: &Lattice, solid: &[bool]) -> Counts {
    let [nx, ny, nz] = lat.elems;
    let at = |i: isize, j: isize, k: isize| -> bool {
        i >= 0
            && j >= 0
            && k >= 0
            && (i as usize) < nx
            && (j as usize) < ny
            && (k as usize) < nz
            && solid[lat.elem(i as usize, j as usize, k as usize)]
    };
    let mut c = Counts::default();
    let mut parent: Vec<usize> = (0..solid.len()).collect();
    let axes: &[[isize; 3]] = if lat.dim == 2 {
        &[[1, 0, 0], [0, 1, 0]]
    } else {
        &[[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    };
    for e in (0..solid.len()).filter(|&e| solid[e]) {
        c.solid += 1;
        let [i, j, k] = lat.elem_coords(e).map(|v| v as isize);
        let mut thin = false;
        for d in axes {
            let (fi, fj, fk) = (i + d[0], j + d[1], k + d[2]);
            if at(fi, fj, fk) {
                union(
                    &mut parent,
                    e,
                    lat.elem(fi as usize, fj as usize, fk as usize),
                );
            }
            // Counted once per cell, whichever axis is thin first; every axis still joins
            // its face neighbour (a `break` here once left the islands overcounted: 290 face
            // components on a rocker design that has 19).
            thin |= !at(fi, fj, fk) && !at(i - d[0], j - d[1], k - d[2]);
        }
        c.thin_cells += usize::from(thin);
        // Diagonal neighbours with larger index, each pair once.
        let ks: &[isize] = if lat.dim == 2 { &[0] } else { &[-1, 0, 1] };
        for &dk in ks {
            for dj in [-1isize, 0, 1] {
                for di in [-1isize, 0, 1] {
                    let nonzero = [di, dj, dk].iter().filter(|&&v| v != 0).count();
                    if nonzero < 2 || (dk, dj, di) <= (0, 0, 0) || !at(i + di, j + dj, k + dk) {
                        continue;
                    }
                    // The cells of the block spanned by the two that share a face with either.
                    let mut between = false;
                    for m in 1..7u8 {
                        let o = [
                            if m & 1 != 0 { di } else { 0 },
                            if m & 2 != 0 { dj } else { 0 },
                            if m & 4 != 0 { dk } else { 0 },
                        ];
                        if o == [di, dj, dk] || o == [0, 0, 0] {
                            continue;
                        }
                        if at(i + o[0], j + o[1], k + o[2]) {
                            between = true;
                            break;
                        }
                    }
                    if !between {
                        if nonzero == 2 && lat.dim == 3 {
                            c.edge_joints += 1;
                        } else {
                            c.corner_joints += 1;
                        }
                    }
                }
            }
        }
    }
    let mut sizes = std::collections::HashMap::new();
    for e in (0..solid.len()).filter(|&e| solid[e]) {
        *sizes.entry(find(&mut parent, e)).or_insert(0usize) += 1;
    }
    c.face_components = sizes.len();
    c.island_cells = c.solid - sizes.values().copied().max().unwrap_or(0);
    c
}

/// The cells kept by [`supported_pieces`], and what it dropped.
#[derive(Clone, Debug)]
pub struct Pieces {
    /// The cells of the face-connected pieces that hold a supported node.
    pub cells: Vec<bool>,
    /// Cells dropped, and in how many pieces.
    pub dropped: (usize, usize),
}

/// The face-connected pieces of `solid` that have a corner among the `supported` nodes (every
/// piece when `supported` is empty, so that the error about the support comes from its
/// selection).
pub fn supported_pieces(lat: &Lattice, solid: &[bool], supported: &[usize]) -> Pieces {
    let mut parent = face_union(lat, solid);
    let mut held = vec![false; solid.len()];
    let mut node_support = vec![false; lat.num_nodes()];
    supported.iter().for_each(|&n| node_support[n] = true);
    let nn = lat.nodes_per_elem();
    for e in (0..solid.len()).filter(|&e| solid[e]) {
        let [i, j, k] = lat.elem_coords(e);
        if lat.elem_nodes(i, j, k)[..nn]
            .iter()
            .any(|&n| node_support[n])
        {
            let r = find(&mut parent, e);
            held[r] = true;
        }
    }
    if supported.is_empty() {
        return Pieces {
            cells: solid.to_vec(),
            dropped: (0, 0),
        };
    }
    let mut cells = vec![false; solid.len()];
    let mut dropped_roots = std::collections::HashSet::new();
    let mut dropped = 0;
    for e in (0..solid.len()).filter(|&e| solid[e]) {
        let r = find(&mut parent, e);
        if held[r] {
            cells[e] = true;
        } else {
            dropped += 1;
            dropped_roots.insert(r);
        }
    }
    Pieces {
        cells,
        dropped: (dropped, dropped_roots.len()),
    }
}

/// Union-find parents joining face neighbours among the `solid` cells.
fn face_union(lat: &Lattice, solid: &[bool]) -> Vec<usize> {
    let mut parent: Vec<usize> = (0..solid.len()).collect();
    let [nx, ny, nz] = lat.elems;
    for e in (0..solid.len()).filter(|&e| solid[e]) {
        let [i, j, k] = lat.elem_coords(e);
        if i + 1 < nx && solid[e + 1] {
            union(&mut parent, e, e + 1);
        }
        if j + 1 < ny && solid[e + nx] {
            union(&mut parent, e, e + nx);
        }
        if lat.dim == 3 && k + 1 < nz && solid[e + nx * ny] {
            union(&mut parent, e, e + nx * ny);
        }
    }
    parent
}

fn find(parent: &mut [usize], mut a: usize) -> usize {
    while parent[a] != a {
        parent[a] = parent[parent[a]];
        a = parent[a];
    }
    a
}

fn union(parent: &mut [usize], a: usize, b: usize) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb)] = ra.min(rb);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(lat: &Lattice, cells: &[[usize; 3]]) -> Vec<bool> {
        let mut s = vec![false; lat.num_elems()];
        for &[i, j, k] in cells {
            s[lat.elem(i, j, k)] = true;
        }
        s
    }

    #[test]
    fn two_cubes_joined_by_an_edge_are_one_edge_joint_and_two_face_components() {
        let lat = Lattice::new(3, [4, 4, 4]);
        let s = grid(&lat, &[[1, 1, 1], [2, 2, 1]]);
        let c = count(&lat, &s);
        assert_eq!(
            (
                c.face_components,
                c.island_cells,
                c.edge_joints,
                c.corner_joints
            ),
            (2, 1, 1, 0)
        );
        // A third cell sharing a face with both closes the joint.
        let s = grid(&lat, &[[1, 1, 1], [2, 2, 1], [2, 1, 1]]);
        let c = count(&lat, &s);
        assert_eq!((c.face_components, c.edge_joints), (1, 0));
    }

    #[test]
    fn only_the_pieces_face_connected_to_a_support_are_kept() {
        let lat = Lattice::new(3, [6, 3, 3]);
        // A bar along x at j = k = 0, a cube joined to its end by an edge, a far cube alone.
        let mut cells: Vec<[usize; 3]> = (0..3).map(|i| [i, 0, 0]).collect();
        cells.push([3, 1, 0]);
        cells.push([5, 2, 2]);
        let s = grid(&lat, &cells);
        let support = [lat.node(0, 0, 0)];
        let p = supported_pieces(&lat, &s, &support);
        assert_eq!(p.dropped, (2, 2));
        assert!(p.cells[lat.elem(2, 0, 0)] && !p.cells[lat.elem(3, 1, 0)]);
        assert!(!p.cells[lat.elem(5, 2, 2)]);
        // A support on the edge-joined cube keeps it too.
        let p = supported_pieces(&lat, &s, &[lat.node(0, 0, 0), lat.node(4, 2, 1)]);
        assert_eq!(p.dropped, (1, 1));
    }

    #[test]
    fn two_cubes_joined_by_a_corner_are_one_corner_joint() {
        let lat = Lattice::new(3, [3, 3, 3]);
        let c = count(&lat, &grid(&lat, &[[0, 0, 0], [1, 1, 1]]));
        assert_eq!(
            (c.edge_joints, c.corner_joints, c.face_components),
            (0, 1, 2)
        );
        // In 2D a diagonal pair is a corner joint.
        let lat = Lattice::new(2, [3, 3, 1]);
        let c = count(&lat, &grid(&lat, &[[0, 0, 0], [1, 1, 0]]));
        assert_eq!((c.edge_joints, c.corner_joints), (0, 1));
    }

    #[test]
    fn a_solid_block_has_no_near_mechanism_and_a_plate_is_thin_everywhere() {
        let lat = Lattice::new(3, [4, 3, 5]);
        let c = count(&lat, &vec![true; lat.num_elems()]);
        assert_eq!(
            c,
            Counts {
                solid: 60,
                face_components: 1,
                ..Default::default()
            }
        );
        let plate: Vec<[usize; 3]> = (0..4)
            .flat_map(|i| (0..3).map(move |j| [i, j, 2]))
            .collect();
        let c = count(&lat, &grid(&lat, &plate));
        assert_eq!((c.thin_cells, c.face_components, c.edge_joints), (12, 1, 0));
    }

    #[test]
    fn a_bar_thin_across_its_first_axis_is_still_one_face_component() {
        // Thin along x, the first axis tested: its cells must still join along z.
        let lat = Lattice::new(3, [4, 3, 5]);
        let bar: Vec<[usize; 3]> = (0..5).map(|k| [1, 1, k]).collect();
        let c = count(&lat, &grid(&lat, &bar));
        assert_eq!(
            (c.solid, c.thin_cells, c.face_components, c.island_cells),
            (5, 5, 1, 0)
        );
    }
}

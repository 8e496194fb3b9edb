//! The delivered mesh checked against every pointwise constraint: its vertices and dense surface samples, with signed margins and worst points.
//!
//! A design's grid is certified cell by cell, but what goes to the printer is its mesh (an
//! isosurface of the nodal field, or any mesh a user gives), which can stand a little proud of
//! the cells. This module tests the mesh itself:
//!
//! * **Points.** Every vertex, plus samples on every triangle at most [`SAMPLE_SPACING`] voxels
//!   apart: the barycentric lattice `(i/n, j/n)`, `i + j <= n`, with `n = ceil(longest edge /
//!   spacing)`, so no point of a triangle is farther than `spacing` from a tested point. Beyond
//!   [`MAX_SAMPLES`] the spacing grows until the samples fit, or until only the corners are
//!   left (a mesh of more than a third of [`MAX_SAMPLES`] triangles; the row says which spacing
//!   was used). For a planar (2D) problem the mesh is the outline extruded to the part's thickness;
//!   it is projected onto the grid's plane (the cell centres' `z`, where the constraints are
//!   evaluated) before sampling: its top cap (which then covers the outline's region and edges;
//!   the bottom cap and the walls project onto it) is sampled, with every vertex, and duplicate
//!   points are removed.
//! * **Tests.** Each pointwise constraint's [`crate::prune::PointwiseConstraint::check_points`]:
//!   containment under motion at [`crate::prune::check::CHECK_POSES`] evenly spaced poses and by
//!   the exact trajectory test the pruner uses (rotations, translations); keep-in / keep-out by
//!   winding numbers of the region; Minkowski containment by the moved body's probe points
//!   inside the envelope (the mesh ⊕ body); fixture access by the direct head–fixture test at
//!   each point's footprint (2.5D). A row fails when any tested point fails.
//! * **Margins.** The signed margin is `−g*` (the constraint's continuous margin, positive when
//!   satisfied) at its worst tested point, over every point, or for containment under motion
//!   (whose margin follows the whole motion) over [`MARGIN_POINTS`] evenly strided points plus
//!   the first failing one. The worst point is reported whether the row passes or fails.
//!
//! The interior of the mesh is covered by the design's grid rows (its cells, or the voxelised
//! mesh); these rows cover its surface, which is what the grid cannot see.

use glam::DVec3;
use rayon::prelude::*;

use crate::geom::{GridSpec, TriMesh};
use crate::prune::{Mode, PointwiseConstraint};
use crate::workflow::check::{CheckRow, MARGIN_POINTS};
use crate::workflow::classify::Requirement;

/// Surface samples are at most this many voxels apart.
pub const SAMPLE_SPACING: f64 = 0.25;

/// At most about this many surface samples per mesh (the spacing grows beyond it).
pub const MAX_SAMPLES: usize = 400_000;

/// The points of a mesh that its check tests.
#[derive(Clone, Debug)]
pub struct MeshSamples {
    /// Vertices first, then surface samples (projected onto the grid's plane for 2D).
    pub points: Vec<DVec3>,
    /// The mesh's vertices.
    pub vertices: usize,
    /// The mesh's triangles.
    pub triangles: usize,
    /// The largest distance from a point of a triangle to a tested point (model units).
    pub spacing: f64,
}

impl MeshSamples {
    /// The vertices of `mesh` and samples on its triangles at most `SAMPLE_SPACING` voxels of
    /// `grid` apart (see the module documentation).
    pub fn new(mesh: &TriMesh, grid: &GridSpec) -> MeshSamples {
        // A 2D part's plate is projected first, and only its top cap sampled: the walls would
        // only repeat the outline's edges, the bottom cap the top.
        let projected;
        let (vertices, triangles) = (mesh.vertices.len(), mesh.triangles.len());
        let mesh = if grid.is_planar() {
            let z = grid.center(0, 0, 0).z;
            let mut m = mesh.clone();
            for p in &mut m.vertices {
                p.z = z;
            }
            // The top cap covers the outline's region once: the bottom cap projects onto it and
            // the walls onto its boundary edges.
            m.triangles.retain(|t| {
                let [a, b, c] = t.map(|i| m.vertices[i as usize]);
                (b - a).cross(c - a).z > 0.0
            });
            projected = m;
            &projected
        } else {
            mesh
        };
        let mut spacing = SAMPLE_SPACING * grid.spacing;
        let count = |s: f64| -> usize {
            (0..mesh.triangles.len())
                .into_par_iter()
                .map(|t| {
                    let n = divisions(mesh.corners(t), s);
                    (n + 1) * (n + 2) / 2
                })
                .sum()
        };
        let mut total = count(spacing);
        // Fewer than three samples per triangle (its corners) is not possible: stop there.
        let floor = 3 * mesh.triangles.len();
        while total > MAX_SAMPLES && total > floor {
            spacing *= ((total as f64 / MAX_SAMPLES as f64).sqrt()).max(1.1);
            total = count(spacing);
        }
        let mut points = mesh.vertices.clone();
        points.par_extend(
            (0..mesh.triangles.len())
                .into_par_iter()
                .flat_map_iter(|t| {
                    let [a, b, c] = mesh.corners(t);
                    let n = divisions([a, b, c], spacing);
                    (0..=n).flat_map(move |i| {
                        (0..=n - i).filter_map(move |j| {
                            let k = n - i - j;
                            // The corners are the vertices, already listed.
                            if i == n || j == n || k == n {
                                return None;
                            }
                            let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                            Some(a + (b - a) * u + (c - a) * v)
                        })
                    })
                }),
        );
        if grid.is_planar() {
            points.par_sort_unstable_by(|p, q| {
                p.to_array()
                    .map(f64::to_bits)
                    .cmp(&q.to_array().map(f64::to_bits))
            });
            points.dedup();
        }
        MeshSamples {
            points,
            vertices,
            triangles,
            spacing,
        }
    }
}

/// Subdivisions of a triangle's edges so that samples are at most `spacing` apart.
fn divisions(c: [DVec3; 3], spacing: f64) -> usize {
    let longest = (c[1] - c[0])
        .length()
        .max((c[2] - c[1]).length())
        .max((c[0] - c[2]).length());
    ((longest / spacing).ceil() as usize).max(1)
}

/// The row of requirement `r` (pointwise constraint `c`, pruned in `mode`) for the mesh whose
/// tested points are `s`.
pub fn mesh_row(
    r: &Requirement,
    c: &dyn PointwiseConstraint,
    mode: Mode,
    s: &MeshSamples,
) -> CheckRow {
    let mut row = CheckRow::new(r, "");
    let Some(chk) = c.check_points(&s.points) else {
        row.method = "no forward test of arbitrary points for this kind".into();
        return row;
    };
    row.method = format!("the delivered mesh: {}", chk.method);
    row.ok = Some(chk.ok);
    row.detail = format!(
        "{} of {} tested points fail: {} vertices and samples on {} triangles at most {:.4} apart (pruned in {} mode)",
        chk.failures,
        chk.points,
        s.vertices,
        s.triangles,
        s.spacing,
        serde_json::to_value(mode)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default()
    );
    let budget = if c.kind() == "containment_under_motion" {
        MARGIN_POINTS
    } else {
        usize::MAX
    };
    let stride = s.points.len().div_ceil(budget).max(1);
    let mut pts: Vec<DVec3> = s.points.iter().step_by(stride).copied().collect();
    if let Some(p) = chk.first_failure {
        pts.push(DVec3::from_array(p));
    }
    let margins: Vec<(f64, DVec3)> = pts
        .par_iter()
        .filter_map(|&x| c.margin(x).map(|g| (g, x)))
        .collect();
    match margins.iter().copied().max_by(|a, b| a.0.total_cmp(&b.0)) {
        Some((g, x)) => {
            row.value = Some(g);
            row.limit = Some(0.0);
            row.margin = Some(-g);
            row.unit = "length".into();
            row.worst_point = Some(match chk.first_failure {
                Some(f) if g <= 0.0 => f,
                _ => x.to_array(),
            });
            row.detail = format!(
                "{}; margin over {} of the points",
                row.detail,
                margins.len()
            );
        }
        None => {
            row.value = Some(chk.failures as f64);
            row.limit = Some(0.0);
            row.margin = Some(-(chk.failures as f64));
            row.unit = "points".into();
            row.worst_point = chk.first_failure;
        }
    }
    row
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Cuboid;

    /// A mesh with more triangles than a third of the sample budget (the corners alone exceed
    /// it): the spacing stops growing once every triangle is down to its corners, and every
    /// vertex is tested (this looped forever before).
    #[test]
    fn a_mesh_finer_than_the_sample_budget_is_sampled_at_its_vertices() {
        let n = 260usize;
        let grid = GridSpec::new(DVec3::ZERO, 1.0, [4, 4, 4]).unwrap();
        let vertices: Vec<DVec3> = (0..(n + 1) * (n + 1))
            .map(|i| {
                DVec3::new(
                    (i % (n + 1)) as f64 / n as f64,
                    (i / (n + 1)) as f64 / n as f64,
                    0.5,
                )
            })
            .collect();
        let mut triangles = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let v = (j * (n + 1) + i) as u32;
                let w = v + (n + 1) as u32;
                triangles.push([v, v + 1, w + 1]);
                triangles.push([v, w + 1, w]);
            }
        }
        assert!(3 * triangles.len() > MAX_SAMPLES);
        let mesh = TriMesh {
            vertices,
            triangles,
        };
        let s = MeshSamples::new(&mesh, &grid);
        assert_eq!(s.points.len(), mesh.vertices.len());
        assert!(s.spacing >= 2.0f64.sqrt() / n as f64);
    }

    #[test]
    fn every_point_of_every_triangle_is_within_the_spacing_of_a_sample() {
        let grid = GridSpec::new(DVec3::ZERO, 0.5, [8, 8, 8]).unwrap();
        let mesh = Cuboid::new(DVec3::splat(0.3), DVec3::new(3.1, 2.2, 1.7))
            .unwrap()
            .mesh();
        let s = MeshSamples::new(&mesh, &grid);
        assert!((s.spacing - 0.125).abs() < 1e-12);
        // Brute force: random points of random triangles against the nearest sample.
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let nearest = |set: &[DVec3], p: DVec3| {
            set.iter()
                .map(|q| (*q - p).length())
                .fold(f64::INFINITY, f64::min)
        };
        let mut worst_vertices_only = 0.0f64;
        for _ in 0..500 {
            let t = (next() * mesh.triangles.len() as f64) as usize % mesh.triangles.len();
            let [a, b, c] = mesh.corners(t);
            let (mut u, mut v) = (next(), next());
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            let p = a + (b - a) * u + (c - a) * v;
            let d = nearest(&s.points, p);
            assert!(d <= s.spacing, "point {p} is {d} from the nearest sample");
            worst_vertices_only = worst_vertices_only.max(nearest(&mesh.vertices, p));
        }
        // The vertices alone (a wrong sampler) leave points of the faces far from every sample.
        assert!(worst_vertices_only > 4.0 * s.spacing);
    }

    #[test]
    fn a_planar_plate_is_projected_onto_the_grid_plane_without_duplicates() {
        let grid = GridSpec::new(DVec3::ZERO, 0.5, [8, 8, 1]).unwrap();
        let mesh = Cuboid::new(DVec3::ZERO, DVec3::new(2.0, 1.0, 3.0))
            .unwrap()
            .mesh();
        let s = MeshSamples::new(&mesh, &grid);
        assert!(s.points.iter().all(|p| p.z == 0.25));
        let mut keys: Vec<[u64; 3]> = s
            .points
            .iter()
            .map(|p| p.to_array().map(f64::to_bits))
            .collect();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), s.points.len());
    }
}

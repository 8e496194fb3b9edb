//! Point membership, checked against itself: parity vs exact winding numbers, fast vs exact winding.

mod common;

use common::{CLOSED, OPEN, Rng, shared_mesh};
use feasible::geom::{MeshSolid, PmcMethod, Solid, load_mesh};
use glam::DVec3;

#[test]
fn parity_agrees_with_exact_winding_number_on_closed_meshes() {
    for name in CLOSED {
        let mesh = load_mesh(shared_mesh(name)).unwrap();
        let solid = MeshSolid::new(&mesh, PmcMethod::Auto).unwrap();
        assert_eq!(solid.method(), PmcMethod::Parity, "{name}");
        let b = solid.bounds();
        let mut rng = Rng(7);
        let mut pts: Vec<_> = (0..1500).map(|_| rng.point_in(b.min, b.max)).collect();
        let cached = solid.classify(&pts);
        let mut bad = 0;
        for (p, &c) in pts.iter().zip(&cached) {
            let w = solid.winding_number_exact(*p);
            // Closed mesh: the exact winding number is an integer away from the surface.
            assert!((w - w.round()).abs() < 1e-6, "{name}: w = {w}");
            let raw = solid.parity_contains(*p);
            assert_eq!(raw, c, "{name}: cell cache changed the answer at {p}");
            if raw != (w > 0.5) {
                bad += 1;
            }
        }
        assert_eq!(bad, 0, "{name}: parity and winding number disagree");
        // Lattice points (many on the planar faces of CAD parts) and vertices: the cache answers
        // as a full ray would. On the surface itself (within rounding) either answer is allowed.
        pts.clear();
        let n = 40;
        for i in 0..n * n * n {
            let t = DVec3::new((i % n) as f64, (i / n % n) as f64, (i / (n * n)) as f64);
            pts.push(b.min + b.size() * t / (n - 1) as f64);
        }
        pts.extend(mesh.vertices.iter().step_by(7));
        let mut on_surface = 0;
        for (p, &c) in pts.iter().zip(&solid.classify(&pts)) {
            if solid.parity_contains(*p) != c {
                let d = common::distance_to_mesh(&mesh, *p);
                assert!(
                    d < 1e-9 * b.size().length(),
                    "{name}: cache changed the answer at {p}"
                );
                on_surface += 1;
            }
        }
        eprintln!(
            "{name}: {on_surface} surface points of {} answered differently",
            pts.len()
        );
    }
}

#[test]
fn fast_winding_number_matches_exact_sum() {
    for name in OPEN.iter().chain(CLOSED.iter()) {
        let mesh = load_mesh(shared_mesh(name)).unwrap();
        let solid = MeshSolid::new(&mesh, PmcMethod::Winding).unwrap();
        let b = solid.bounds();
        let mut rng = Rng(11);
        let mut worst: f64 = 0.0;
        for _ in 0..300 {
            let p = rng.point_in(b.min, b.max);
            let e = (solid.winding_number(p) - solid.winding_number_exact(p)).abs();
            worst = worst.max(e);
        }
        assert!(worst < 5e-3, "{name}: fast winding number off by {worst}");
    }
}

/// The batched winding-number classification (octree cells decided from their centres) gives the
/// per-point answer, except where the exact winding number is within the far-field slack of 0.5.
#[test]
fn batched_winding_classification_matches_pointwise() {
    for name in OPEN.iter().chain(CLOSED.iter()) {
        let mesh = load_mesh(shared_mesh(name)).unwrap();
        let solid = MeshSolid::new(&mesh, PmcMethod::Winding).unwrap();
        let b = solid.bounds();
        let pad = 0.1 * b.size();
        let mut rng = Rng(23);
        let mut pts: Vec<_> = (0..30_000)
            .map(|_| rng.point_in(b.min - pad, b.max + pad))
            .collect();
        // A lattice too (aligned, repeated coordinates), and mesh vertices (on the surface).
        let n = 24;
        for i in 0..n * n * n {
            let t = DVec3::new((i % n) as f64, (i / n % n) as f64, (i / (n * n)) as f64);
            pts.push(b.min + b.size() * t / (n - 1) as f64);
        }
        pts.extend(mesh.vertices.iter().take(2000));
        let batched = solid.classify(&pts);
        let mut with_nan = pts.clone();
        with_nan.push(DVec3::new(f64::NAN, 0.0, 0.0));
        with_nan.push(DVec3::INFINITY);
        let labels = solid.classify(&with_nan);
        assert_eq!(
            &labels[..pts.len()],
            &batched[..],
            "{name}: a NaN query changed the others"
        );
        assert!(
            !labels[pts.len()] && !labels[pts.len() + 1],
            "{name}: non-finite inside"
        );
        let mut differ = 0;
        for (p, &got) in pts.iter().zip(&batched) {
            if got != (solid.winding_number(*p) > 0.5) {
                // On the surface (lattice points on planar faces, the vertices) either is right.
                if common::distance_to_mesh(&mesh, *p) < 1e-9 * b.size().length() {
                    continue;
                }
                differ += 1;
                let exact = solid.winding_number_exact(*p);
                assert!(
                    (exact - 0.5).abs() < 0.02,
                    "{name}: batched {got} at {p}, exact w = {exact}"
                );
            }
        }
        eprintln!(
            "{name}: {differ} of {} off-surface points differ from pointwise",
            pts.len()
        );
        // Off the surface, only points with w within the slack of 0.5 may differ: very few.
        assert!(
            differ * 10_000 < pts.len(),
            "{name}: {differ} of {} differ",
            pts.len()
        );
    }
}

/// Lattice points straddling the faces of an axis-aligned box put many octree-cell centres
/// exactly on a face: the batched winding number must still match the exact one everywhere.
#[test]
fn batched_winding_on_lattices_straddling_faces() {
    let b = feasible::geom::Cuboid::new(DVec3::ZERO, DVec3::new(4.0, 3.0, 2.0)).unwrap();
    let mesh = common::cuboid_mesh(&b);
    let solid = MeshSolid::new(&mesh, PmcMethod::Winding).unwrap();
    for h in [0.25, 0.5, 1.0 / 3.0] {
        let n = [24, 20, 16];
        let mut pts = Vec::new();
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    // Centres at (m + 0.5) h from -1: cells straddle the faces at 0, 2, 3 and 4.
                    let q = DVec3::new(i as f64, j as f64, k as f64) + 0.5;
                    pts.push(DVec3::splat(-1.0) + q * h);
                }
            }
        }
        let got = solid.classify(&pts);
        for (p, &g) in pts.iter().zip(&got) {
            if common::distance_to_mesh(&mesh, *p) < 1e-12 {
                continue;
            }
            let inside = p.cmpgt(DVec3::ZERO).all() && p.cmplt(DVec3::new(4.0, 3.0, 2.0)).all();
            assert_eq!(g, inside, "h = {h}: wrong at {p}");
        }
    }
}

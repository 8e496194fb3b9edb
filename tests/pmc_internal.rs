//! Point membership, checked against itself: parity vs exact winding numbers, fast vs exact winding.

mod common;

use common::{CLOSED, OPEN, Rng, shared_mesh};
use feasible::geom::{MeshSolid, PmcMethod, Solid, load_mesh};

#[test]
fn parity_agrees_with_exact_winding_number_on_closed_meshes() {
    for name in CLOSED {
        let mesh = load_mesh(shared_mesh(name)).unwrap();
        let solid = MeshSolid::new(&mesh, PmcMethod::Auto).unwrap();
        assert_eq!(solid.method(), PmcMethod::Parity, "{name}");
        let b = solid.bounds();
        let mut rng = Rng(7);
        let pts: Vec<_> = (0..1500).map(|_| rng.point_in(b.min, b.max)).collect();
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

#!/usr/bin/env python3
"""Reference point membership (PMC) for cross-validating `feasible mesh classify`.

For each point of POINTS.csv (x,y,z lines, optional header) writes one row of OUT.csv with
header `igl_w,igl_inside,cgal_inside`:
  igl_w        libigl fast winding number, igl.fast_winding_number(V, F, Q) (Barill et al. 2018)
  igl_inside   1 if igl_w > 0.5 else 0
  cgal_inside  CGAL Side_of_triangle_mesh: ON_BOUNDED_SIDE or ON_BOUNDARY -> 1,
               ON_UNBOUNDED_SIDE -> 0; -1 for every point when the mesh is not closed
               (CGAL's precondition; its answer there is undefined), unless --cgal-open.
With --dist a 4th column `surf_dist` (unsigned distance to the surface, libigl) is added, so a
test can check that every disagreement lies near the surface.

The mesh is loaded and welded as in refmesh.py (trimesh.load_scene, process=False; k-d tree
weld, default tol 1e-9 x bbox diagonal; degenerate triangles dropped). A note on the mesh
(closed or not, weld counts) goes to stderr.

Why: the Rust PMC (BVH ray parity, fast winding number) must agree with these two public
implementations on random points (>= 99.99% closed meshes, >= 99.5% open ones).
"""
import argparse
import sys

import numpy as np

import refmesh


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mesh", help=".obj/.stl/.glb/.gltf mesh")
    ap.add_argument("points", help="CSV of x,y,z (optional header)")
    ap.add_argument("out", help="output CSV")
    ap.add_argument("--weld-tol", type=float, default=None,
                    help="absolute weld distance (default 1e-9 x bbox diagonal)")
    ap.add_argument("--cgal-open", action="store_true",
                    help="run CGAL even on an open mesh (result undefined by CGAL)")
    ap.add_argument("--dist", action="store_true", help="add surf_dist column")
    a = ap.parse_args()

    V, F, info = refmesh.load_mesh(a.mesh, a.weld_tol)
    Q = refmesh.read_points(a.points)
    w = refmesh.igl_winding(V, F, Q)
    cgal = refmesh.CgalSide(V, F)
    if cgal.closed or a.cgal_open:
        c = cgal.classify(Q)
    else:
        c = np.full(len(Q), -1, dtype=np.int8)
    cols = [w, (w > 0.5).astype(np.int8), c]
    header, fmt = "igl_w,igl_inside,cgal_inside", ["%.17g", "%d", "%d"]
    if a.dist:
        cols.append(refmesh.igl_surface_distance(V, F, Q))
        header += ",surf_dist"
        fmt.append("%.17g")
    out = np.empty(len(Q), dtype=[(f"c{i}", col.dtype) for i, col in enumerate(cols)])
    for i, col in enumerate(cols):
        out[f"c{i}"] = col
    np.savetxt(a.out, out, fmt=fmt, delimiter=",", header=header, comments="")
    note = "" if cgal.closed else (" (CGAL forced on open mesh)" if a.cgal_open else " (CGAL skipped: -1)")
    print(f"{a.mesh}: {len(F)} triangles, {len(V)} vertices, closed for CGAL: {cgal.closed}{note}, "
          f"weld tol {info['weld_tol']:.3g}, {info['raw_vertices'] - len(V)} vertices merged, "
          f"{info['degenerate_dropped']} degenerate triangles dropped, {len(Q)} points", file=sys.stderr)


if __name__ == "__main__":
    main()

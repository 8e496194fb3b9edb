#!/usr/bin/env python3
"""libigl vs CGAL point membership on random points, per mesh: how far apart the references are.

For each MESH: N uniform random points (seeded) in its bounding box; libigl fast winding
number (inside = w > 0.5) vs CGAL Side_of_triangle_mesh (forced also on open meshes, where
CGAL's answer is undefined: shown for information), agreement %, and the largest distance to
the surface of a disagreeing point, relative to the bounding-box diagonal. Why: it sets the expectations (thresholds,
"disagreements lie near the surface") for the Rust cross-validation tests.
"""
import argparse
import time

import numpy as np

import refmesh


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("meshes", nargs="+")
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print("| mesh | triangles | closed (CGAL) | igl inside % | igl vs cgal agreement % | disagreements "
          "| max dist / diag | igl M pts/s | cgal M pts/s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in a.meshes:
        V, F, _ = refmesh.load_mesh(path)
        lo, hi = V.min(axis=0), V.max(axis=0)
        Q = np.random.default_rng(a.seed).uniform(lo, hi, (a.points, 3))
        t = time.perf_counter()
        w = refmesh.igl_winding(V, F, Q)
        ti = time.perf_counter() - t
        cg = refmesh.CgalSide(V, F)
        t = time.perf_counter()
        c = cg.classify(Q)
        tc = time.perf_counter() - t
        bad = (w > 0.5) != (c == 1)
        dmax = refmesh.igl_surface_distance(V, F, Q[bad]).max() / np.linalg.norm(hi - lo) if bad.any() else 0.0
        print(f"| {path.split('/')[-1]} | {len(F)} | {cg.closed} | {100 * np.mean(w > 0.5):.2f} "
              f"| {100 * (1 - bad.mean()):.4f} | {int(bad.sum())} | {dmax:.2e} "
              f"| {a.points / ti / 1e6:.3f} | {a.points / tc / 1e6:.3f} |")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Reference mesh properties for cross-validating `feasible mesh info` and our exporters.

Prints one JSON object for MESH (.obj/.stl/.glb/.gltf): triangle and vertex counts after
welding (loader and weld as in refmesh.py: trimesh.load_scene(process=False) + k-d tree weld,
default tol 1e-9 x bbox diagonal, degenerate triangles dropped), trimesh's closedness
(is_watertight: every edge in exactly two faces, consistently wound), winding consistency,
signed volume and area, body counts (bodies_vertex: trimesh.body_count, vertex-connected;
bodies_face: trimesh split on face adjacency), pinched (non-manifold) vertices (more than
one fan of triangles around them), CGAL does_self_intersect, and manifold3d's status, volume,
area and genus (Manifold from a Mesh64, f64 positions; volume/area null when manifold3d
rejects the mesh).

Why: our volumes must match manifold3d within 1e-9 relative, and what we export (STL/OBJ/GLB)
must read back closed with the same volume. --json prints compact single-line JSON (default
is indented).
"""
import argparse
import json

import numpy as np
import trimesh

import refmesh


def pinched_vertices(F):
    """Vertices whose incident triangles form more than one edge-connected fan."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    m = len(F)
    corner = lambda f, k: 3 * f + k  # noqa: E731  corner k of face f
    k = np.repeat(np.arange(3), m)
    fk = np.column_stack([np.tile(np.arange(m), 3), k, (k + 1) % 3])  # half-edge: face, from, to
    a, b = F[fk[:, 0], fk[:, 1]], F[fk[:, 0], fk[:, 2]]
    key = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    same = np.all(key[order][1:] == key[order][:-1], axis=1)
    i, j = order[:-1][same], order[1:][same]  # half-edges on the same undirected edge
    src, dst = [], []
    for v in (0, 1):  # join the corners of each edge endpoint across the two faces
        end = key[i, v]
        ci = corner(fk[i, 0], np.argmax(F[fk[i, 0]] == end[:, None], axis=1))
        cj = corner(fk[j, 0], np.argmax(F[fk[j, 0]] == end[:, None], axis=1))
        src.append(ci), dst.append(cj)
    src, dst = np.concatenate(src), np.concatenate(dst)
    g = coo_matrix((np.ones(len(src)), (src, dst)), shape=(3 * m, 3 * m))
    _, label = connected_components(g, directed=False)
    fans = np.unique(np.stack([F.ravel(), label], axis=1), axis=0)[:, 0]
    return int(np.sum(np.bincount(fans) > 1))


def cgal_self_intersecting(V, F):
    """CGAL PMP::does_self_intersect (exact; faces sharing only an edge/vertex don't count)."""
    from CGAL import CGAL_Polygon_mesh_processing as pmp

    return bool(pmp.does_self_intersect(refmesh.CgalSide(V, F).poly))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mesh")
    ap.add_argument("--json", action="store_true", help="compact one-line JSON")
    ap.add_argument("--weld-tol", type=float, default=None,
                    help="absolute weld distance (default 1e-9 x bbox diagonal)")
    a = ap.parse_args()

    V, F, info = refmesh.load_mesh(a.mesh, a.weld_tol)
    tm = trimesh.Trimesh(V, F, process=False)
    out = {
        "file": a.mesh,
        "triangles": int(len(F)),
        "vertices": int(len(V)),
        **info,
        "bbox_min": V.min(axis=0).tolist(),
        "bbox_max": V.max(axis=0).tolist(),
        "is_watertight": bool(tm.is_watertight),
        "is_winding_consistent": bool(tm.is_winding_consistent),
        "boundary_edges": int(len(trimesh.grouping.group_rows(tm.edges_sorted, require_count=1))),
        "pinched_vertices": pinched_vertices(F),
        "trimesh_volume": float(tm.volume),
        "trimesh_area": float(tm.area),
        "bodies_vertex": int(tm.body_count),
        "bodies_face": int(len(tm.split(only_watertight=False))),
        "cgal_self_intersecting": cgal_self_intersecting(V, F),
        "manifold3d": refmesh.manifold_props(V, F),
    }
    print(json.dumps(out, indent=None if a.json else 2))


if __name__ == "__main__":
    main()

"""Shared helpers for the Python reference scripts (imported, not run).

Everything here exists so that the reference computations see the *same* mesh the Rust side
sees: all geometry in a file merged into one triangle mesh, vertices welded by distance.

Loading: ``trimesh.load_scene(path, process=False, skip_materials=True)``; every Trimesh
geometry of the scene is placed by its node transform (glTF node transforms, winding flipped
for mirroring transforms) and concatenated. ``process=False`` so trimesh neither welds nor
drops faces on its own; ``skip_materials`` so an OBJ whose ``mtllib``/texture is missing (or
Pillow is absent) still loads (trimesh otherwise fails on spot.obj without Pillow).

Welding (``weld``): vertices within ``tol`` (Euclidean distance) are merged, transitively
(connected components of the "closer than tol" graph, via a k-d tree); the representative is
the lowest-index vertex, kept in first-appearance order. Triangles that then repeat an index
are dropped; unreferenced vertices are dropped. Default tol = 1e-9 x bounding-box diagonal.
This matches ``TriMesh::welded(tol)`` in src/geom/mesh.rs for any tol small against edge
lengths (that one is greedy instead of transitive, which differs only for chains of vertices
closer than tol). On the shared meshes any tol from 0 to 1e-4 x diagonal gives the same mesh.
"""

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

DEFAULT_REL_TOL = 1e-9


def load_raw(path):
    """All triangles of a mesh file (.obj/.stl/.glb/.gltf/.ply/.off) as one (V, F), unwelded."""
    scene = trimesh.load_scene(str(path), process=False, skip_materials=True)
    vs, fs, n = [], [], 0
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        geom = scene.geometry[name]
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        v = trimesh.transform_points(np.asarray(geom.vertices, dtype=np.float64), transform)
        f = np.asarray(geom.faces, dtype=np.int64)
        if np.linalg.det(transform[:3, :3]) < 0:
            f = f[:, ::-1]
        vs.append(v)
        fs.append(f + n)
        n += len(v)
    if not fs:
        raise ValueError(f"{path}: no triangles")
    return np.vstack(vs), np.vstack(fs)


def weld(V, F, tol):
    """Merge vertices closer than tol; drop degenerate triangles and unused vertices."""
    n = len(V)
    if tol >= 0 and n > 1:
        pairs = cKDTree(V).query_pairs(tol, output_type="ndarray")
    else:
        pairs = np.empty((0, 2), dtype=np.int64)
    if len(pairs):
        g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, label = connected_components(g, directed=False)
        first = np.full(label.max() + 1, n, dtype=np.int64)
        np.minimum.at(first, label, np.arange(n))
        rep = first[label]  # each vertex -> lowest-index vertex of its cluster
    else:
        rep = np.arange(n)
    F = rep[F]
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    used = np.unique(F)
    remap = np.full(n, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return np.ascontiguousarray(V[used]), np.ascontiguousarray(remap[F])


def load_mesh(path, tol=None):
    """Load + weld. Returns (V float64 (n,3), F int64 (m,3), info dict)."""
    V0, F0 = load_raw(path)
    diag = float(np.linalg.norm(np.ptp(V0[F0.ravel()], axis=0)))
    if tol is None:
        tol = DEFAULT_REL_TOL * diag
    V, F = weld(V0, F0, tol)
    info = {
        "loader": "trimesh.load_scene(process=False, skip_materials=True) + k-d tree weld",
        "weld_tol": tol,
        "raw_vertices": int(len(V0)),
        "raw_triangles": int(len(F0)),
        "degenerate_dropped": int(len(F0) - len(F)),
    }
    return V, F, info


def read_points(path):
    """x,y,z CSV (optional header line) -> float64 (n,3)."""
    with open(path) as f:
        first = f.readline()
    try:
        [float(x) for x in first.split(",")]
        skip = 0
    except ValueError:
        skip = 1
    return np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2, dtype=np.float64).reshape(-1, 3)


def write_points(path, Q):
    np.savetxt(path, Q, fmt="%.17g", delimiter=",")


# ---------------------------------------------------------------- libigl

def igl_winding(V, F, Q):
    """libigl fast winding number of a triangle mesh (Barill et al. 2018; BVH built per call).
    Binding name in libigl 2.6 (nanobind): igl.fast_winding_number(V, F, Q)."""
    import igl

    return igl.fast_winding_number(V, F, np.ascontiguousarray(Q, dtype=np.float64))


def igl_surface_distance(V, F, Q):
    import igl

    d2, _, _ = igl.point_mesh_squared_distance(np.ascontiguousarray(Q, dtype=np.float64), V, F)
    return np.sqrt(d2)


# ---------------------------------------------------------------- CGAL

class CgalSide:
    """CGAL::Side_of_triangle_mesh (AABB-tree ray shooting, exact predicates) on a Polyhedron_3,
    from the `cgal` PyPI SWIG bindings. The soup goes through PMP.orient_polygon_soup first:
    it duplicates non-manifold ("pinched") vertices, without which polygon_soup_to_polygon_mesh
    silently drops the faces around them (cow.obj: 4 faces lost, mesh no longer closed).
    CGAL requires a closed mesh; on an open one the answer is undefined (it does not raise: it
    returns some ray-parity answer), so callers gate on ``closed``."""

    def __init__(self, V, F):
        from CGAL import CGAL_Polygon_mesh_processing as pmp
        from CGAL.CGAL_Kernel import Point_3
        from CGAL.CGAL_Polyhedron_3 import Polyhedron_3

        pts = pmp.Point_3_Vector()
        for x, y, z in V.tolist():
            pts.append(Point_3(x, y, z))
        polys = pmp.Polygon_Vector()
        for tri in F.tolist():
            iv = pmp.Int_Vector()
            for i in tri:
                iv.append(i)
            polys.append(iv)
        self.soup_was_manifold = bool(pmp.orient_polygon_soup(pts, polys))
        self.poly = Polyhedron_3()
        pmp.polygon_soup_to_polygon_mesh(pts, polys, self.poly)
        self.closed = bool(self.poly.is_closed())
        self.facets = int(self.poly.size_of_facets())
        self._side = pmp.Side_of_triangle_mesh(self.poly)
        self._point = Point_3

    def classify(self, Q):
        """1 = ON_BOUNDED_SIDE or ON_BOUNDARY, 0 = ON_UNBOUNDED_SIDE."""
        side, P3 = self._side.bounded_side, self._point
        # CGAL's Bounded_side as int: ON_UNBOUNDED_SIDE=-1, ON_BOUNDARY=0, ON_BOUNDED_SIDE=1
        return np.fromiter((side(P3(x, y, z)) >= 0 for x, y, z in Q.tolist()), dtype=np.int8, count=len(Q))


# ---------------------------------------------------------------- manifold3d

def manifold_props(V, F):
    """Volume/area from manifold3d (Mesh64: f64 positions, so no float32 rounding)."""
    import manifold3d

    m = manifold3d.Manifold(manifold3d.Mesh64(np.ascontiguousarray(V, dtype=np.float64),
                                              np.ascontiguousarray(F, dtype=np.uint64)))
    status = str(m.status()).split(".")[-1]
    if status != "NoError":
        return {"status": status, "volume": None, "area": None}
    return {"status": status, "volume": m.volume(), "area": m.surface_area(),
            "genus": m.genus(), "num_tri": m.num_tri()}


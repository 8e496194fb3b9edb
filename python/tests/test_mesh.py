"""Mesh: membership against libigl's fast winding number, winding numbers, report, voxelize."""

import sys

import numpy as np
import pytest

import feasible
from conftest import DATA, REPO

sys.path.insert(0, str(REPO / "tests" / "reference"))
import refmesh  # noqa: E402  (the reference scripts' loader and weld)

igl = pytest.importorskip("igl")

CLOSED = ["fandisk.obj", "rocker-arm.obj", "spot.obj"]
OPEN = ["stanford-bunny.obj", "teapot.obj"]


def sample(V, n, seed):
    """n points uniform in the mesh's box grown by 10%."""
    lo, hi = V.min(axis=0), V.max(axis=0)
    pad = 0.1 * (hi - lo)
    return np.random.default_rng(seed).uniform(lo - pad, hi + pad, size=(n, 3))


def reference(name, n=20000, seed=1):
    V, F, _ = refmesh.load_mesh(DATA / "meshes" / name)
    Q = sample(V, n, seed)
    w = igl.fast_winding_number(V, F, Q)
    dist = refmesh.igl_surface_distance(V, F, Q)
    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    return V, F, Q, w, dist, diag


@pytest.mark.parametrize("name", CLOSED)
def test_contains_on_closed_meshes_equals_libigl_away_from_the_surface(name):
    V, F, Q, w, dist, diag = reference(name)
    mesh = feasible.Mesh.load(DATA / "meshes" / name)
    inside = mesh.contains(Q)
    assert inside.dtype == np.bool_ and inside.shape == (len(Q),)
    far = dist > 1e-4 * diag
    assert far.sum() > 0.99 * len(Q)
    assert np.array_equal(inside[far], (w > 0.5)[far])
    assert 0.02 < inside.mean() < 0.98
    # The same answer from an in-memory mesh and from parity named explicitly.
    same = feasible.Mesh(mesh.vertices, mesh.triangles)
    assert np.array_equal(same.contains(Q, method="parity"), inside)
    # A wrong method fails this comparison: the bounding box is not the solid.
    box = np.all((Q >= V.min(axis=0)) & (Q <= V.max(axis=0)), axis=1)
    assert not np.array_equal(box[far], (w > 0.5)[far])


@pytest.mark.parametrize("name", OPEN)
def test_contains_on_open_meshes_equals_libigl_where_the_winding_number_is_clear(name):
    V, F, Q, w, dist, diag = reference(name)
    mesh = feasible.Mesh.load(DATA / "meshes" / name)
    assert mesh.report()["closed"] is False
    inside = mesh.contains(Q)  # auto: winding numbers on an open mesh
    clear = (np.abs(w - 0.5) > 0.05) & (dist > 1e-4 * diag)
    assert clear.sum() > 0.95 * len(Q)
    assert np.array_equal(inside[clear], (w > 0.5)[clear])
    assert np.array_equal(mesh.contains(Q, method="winding"), inside)


@pytest.mark.parametrize("name", ["stanford-bunny.obj", "fandisk.obj"])
def test_winding_numbers_equal_libigl_away_from_the_surface(name):
    V, F, Q, w, dist, diag = reference(name, n=5000, seed=2)
    ours = feasible.Mesh.load(DATA / "meshes" / name).winding_number(Q)
    far = dist > 1e-2 * diag
    assert np.max(np.abs(ours[far] - w[far])) < 1e-2
    # Not a constant: the comparison can fail.
    assert np.ptp(w[far]) > 0.5


def test_report_counts_and_volume_match_the_mesh_file():
    mesh = feasible.Mesh.load(DATA / "meshes" / "fandisk.obj")
    r = mesh.report()
    assert r["closed"] is True
    assert len(mesh) == 12946 == r["triangles"]
    assert abs(r["signed_volume"] - 20.243375) < 1e-5


def test_voxelize_volume_converges_to_the_latch_volume():
    mesh = feasible.Mesh.load(DATA / "latch.obj")
    v = mesh.voxelize(0.5)
    occ = v.occupancy
    assert occ.dtype == np.bool_ and occ.shape == v.grid.dims
    assert abs(v.volume - 5300.0) < 1e-9
    # Cell centres: the occupancy agrees with contains at every centre.
    centres = v.grid.centers().reshape(-1, 3)
    assert np.array_equal(mesh.contains(centres), occ.reshape(-1))
    # Its boundary (marching tetrahedra, corners cut) is closed and holds about the same volume.
    surface = v.mesh().report()
    assert surface["closed"] is True and surface["manifold"] is True
    assert abs(surface["signed_volume"] - v.volume) < 0.01 * v.volume


def test_a_unit_cube_built_in_memory_classifies_and_saves(tmp_path):
    V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    F = np.array([
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
    ])
    cube = feasible.Mesh(V, F)
    pts = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [0.1, 0.9, 0.2], [np.nan, 0, 0]])
    assert cube.contains(pts).tolist() == [True, False, True, False]
    assert abs(abs(cube.report()["signed_volume"]) - 1.0) < 1e-12
    cube.save(tmp_path / "cube.stl")
    again = feasible.Mesh.load(tmp_path / "cube.stl")
    assert np.array_equal(again.contains(pts[:3]), cube.contains(pts[:3]))

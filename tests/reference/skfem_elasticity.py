#!/usr/bin/env python3
"""Reference linear elasticity on a voxel grid with scikit-fem (Q1 quads / trilinear hexes) and scipy's sparse direct solver.

Usage: skfem_elasticity.py SPEC.json [--solver direct|pyamg]  -> prints one JSON line:
  {"compliance": fᵀu, "dofs": n, "assemble_seconds": s, "solve_seconds": s, "max_displacement": m}
  With --solver pyamg: pyamg's smoothed-aggregation AMG (rigid-body modes as the near null space)
  (sparse LU on the coarsest level) as the preconditioner of CG to a relative residual of SPEC's "tolerance" (default 1e-8); adds
  "setup_seconds" (the AMG hierarchy, inside solve_seconds) and "iterations".

SPEC keys (same conventions as feasible's fea module):
  dims      [nx, ny] or [nx, ny, nz] cells; h: voxel size; origin: optional, default zeros
  E, nu     material; plane: "stress" | "strain" (2D); thickness (2D, default 1)
  fixed     list of {"box": [[min...], [max...]], "axes": [0, 1, ...]}  (grid nodes in the box)
  loads     list of {"box": [[min...], [max...]], "force": [...]}        (total force, shared equally)
  scales    optional path to a text file, one stiffness scale per cell in feasible's order
            (i + nx * (j + ny * k))
"""
import json
import sys
import time

import numpy as np
import scipy.sparse.linalg as spla
from skfem import Basis, BilinearForm, ElementHex0, ElementHex1, ElementQuad0, ElementQuad1, ElementVector, MeshHex, MeshQuad, asm, condense, solve
from skfem.helpers import ddot, eye, sym_grad, trace


def main():
    use_pyamg = "--solver" in sys.argv and sys.argv[sys.argv.index("--solver") + 1] == "pyamg"
    if use_pyamg:
        import pyamg  # before the clocks start: neither time counts the import
    spec = json.load(open(sys.argv[1]))
    dims = spec["dims"]
    dim = len(dims)
    h = float(spec["h"])
    origin = spec.get("origin", [0.0] * dim)
    axes = [origin[a] + h * np.arange(dims[a] + 1) for a in range(dim)]
    t0 = time.perf_counter()
    if dim == 2:
        mesh = MeshQuad.init_tensor(*axes)
        e1, e0 = ElementQuad1(), ElementQuad0()
    else:
        mesh = MeshHex.init_tensor(*axes)
        e1, e0 = ElementHex1(), ElementHex0()
    # Two Gauss points per direction integrate the Q1 stiffness on a voxel grid exactly (the
    # integrand has degree at most 2 in each coordinate); skfem's default order is 2-3x costlier.
    basis = Basis(mesh, ElementVector(e1), intorder=3)
    basis0 = basis.with_element(e0)
    E, nu = float(spec["E"]), float(spec["nu"])
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    thickness = 1.0
    if dim == 2:
        thickness = float(spec.get("thickness", 1.0))
        if spec.get("plane", "stress") == "stress":
            lam = 2 * lam * mu / (lam + 2 * mu)
    # Per-cell scale in skfem's element order, mapped by cell centroid.
    ncell = int(np.prod(dims))
    scales = np.ones(ncell)
    if spec.get("scales"):
        scales = np.loadtxt(spec["scales"]).reshape(-1)
    cent = mesh.p[:, mesh.t].mean(axis=1)
    idx = np.floor((cent - np.array(origin)[:, None]) / h).astype(int)
    lin = idx[0] + dims[0] * idx[1]
    if dim == 3:
        lin = lin + dims[0] * dims[1] * idx[2]
    s_elem = scales[lin]

    @BilinearForm
    def elasticity(u, v, w):
        eps_u = sym_grad(u)
        sig = 2.0 * mu * eps_u + lam * eye(trace(eps_u), eps_u.shape[0])
        return thickness * w["s"] * ddot(sig, sym_grad(v))

    K = asm(elasticity, basis, s=basis0.interpolate(s_elem))
    n = K.shape[0]
    f = np.zeros(n)
    p = mesh.p
    tol = 1e-6 * h

    def nodes_in(box):
        lo, hi = np.array(box[0], float), np.array(box[1], float)
        m = np.ones(p.shape[1], bool)
        for a in range(dim):
            m &= (p[a] >= lo[a] - tol) & (p[a] <= hi[a] + tol)
        return np.nonzero(m)[0]

    nd = basis.nodal_dofs  # shape (dim, nnodes)
    for load in spec.get("loads", []):
        nodes = nodes_in(load["box"])
        for a in range(dim):
            f[nd[a, nodes]] += float(load["force"][a]) / len(nodes)
    fixed = []
    for fx in spec.get("fixed", []):
        nodes = nodes_in(fx["box"])
        for a in fx["axes"]:
            fixed.append(nd[a, nodes])
    D = np.unique(np.concatenate(fixed))
    extra = {}
    t1 = time.perf_counter()
    if use_pyamg:
        A, b, x, I = condense(K, f, D=D)
        # Rigid-body modes at the free dofs: translations and infinitesimal rotations.
        modes = [np.zeros(n) for _ in range(3 if dim == 2 else 6)]
        for a in range(dim):
            modes[a][nd[a]] = 1.0
        rot = [(0, 1)] if dim == 2 else [(0, 1), (1, 2), (2, 0)]
        for m, (a, c) in zip(modes[dim:], rot):
            m[nd[a]] = -p[c]
            m[nd[c]] = p[a]
        B = np.stack([m[I] for m in modes], axis=1)
        ml = pyamg.smoothed_aggregation_solver(A.tocsr(), B=B, max_coarse=500, coarse_solver="splu")
        t_setup = time.perf_counter()
        res = []
        ui = ml.solve(b, tol=float(spec.get("tolerance", 1e-8)), accel="cg", maxiter=2000, residuals=res)
        u = np.zeros(n)
        u[I] = ui
        extra = {"setup_seconds": t_setup - t1, "iterations": len(res) - 1, "solver": "pyamg-sa-cg"}
    else:
        u = solve(*condense(K, f, D=D), solver=lambda A, b: spla.spsolve(A, b))
    t2 = time.perf_counter()
    umag = np.sqrt(sum(u[nd[a]] ** 2 for a in range(dim)))
    fl = f.copy()
    fl[D] = 0.0
    print(json.dumps({
        "compliance": float(fl @ u),
        "dofs": int(n),
        "assemble_seconds": t1 - t0,
        "solve_seconds": t2 - t1,
        "max_displacement": float(umag.max()),
        **extra,
    }))


if __name__ == "__main__":
    main()

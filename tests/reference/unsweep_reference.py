"""Brute-force unsweep reference with manifold3d (cross-validation for `feasible prune`).

Computes, for a rigid motion M = {tau(s) : s in [0, 1]} and a closed envelope mesh E,

    unsweep_N(M, E) = intersection over i = 0..N-1 of tau(s_i)^-1(E),   s_i = i / (N - 1),

with ``manifold3d.Manifold.batch_boolean(copies, OpType.Intersect)``, for each requested N.
This is the naive N-pose sampling that the exact (trajectory vs boundary) unsweep in Rust is
compared against: unsweep_N contains the exact unsweep and shrinks toward it as N grows, with
an error of first order in the angle step, so we also fit V(N) = V_inf + c / (N - 1) by least
squares over the given N's and report V_inf as the (Richardson-style) limit volume.

Motion conventions (the same as the Rust side): theta(s) = from + s (to - from) degrees,
right-hand rule about the unit axis (negative = clockwise seen from +axis), about the axis
line through ``pivot``; a screw adds a translation s * t (t = --translate, the total
translation, meant to be along the axis). A pose maps x to

    tau(s) x = R(theta(s)) (x - pivot) + pivot + s t,

(rotation first, then translation: the two commute when t is parallel to the axis; the JSON
reports ``translate_off_axis`` = |t - (t.a) a| so a misuse is visible). The copy of E for
pose i is tau(s_i)^-1(E), so the result is {x : tau(s_i) x in E for all i}.

``--scale S`` scales E uniformly about the origin *before* anything else (pivot and translate
are given in the scaled frame; ``--pivot-bbox`` is computed on the scaled mesh). It exists so
that a small mesh (rocker-arm: 0.3 x 0.5 x 1) can be run at the scale a Rust test uses; with
the default S = 1 the numbers are those of the file as is.

Loading/welding is refmesh.load_mesh (same mesh as the Rust side); the mesh goes to
manifold3d as Mesh64 (float64). Output OBJs (--out-dir) are written from to_mesh64 with
%.17g coordinates. Timing: ``boolean_s`` is batch_boolean plus forcing the lazy CSG result
(manifold3d evaluates on demand), ``total_s`` also includes building the N transformed copies
and reading back volume/genus (not writing the OBJ). Prints one JSON object on stdout.
"""

import argparse
import importlib.metadata
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import refmesh  # noqa: E402


def rotation(axis, deg):
    """Rodrigues: right-hand rotation by deg degrees about the unit vector axis."""
    a = np.asarray(axis, dtype=np.float64)
    x, y, z = a
    t = np.radians(deg)
    c, s = np.cos(t), np.sin(t)
    K = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def inverse_pose(axis, pivot, deg, shift):
    """3x4 matrix of tau^-1: y -> R^T (y - pivot - shift) + pivot."""
    Rt = rotation(axis, deg).T
    m = np.empty((3, 4))
    m[:, :3] = Rt
    m[:, 3] = pivot - Rt @ (pivot + shift)
    return m


def write_obj(path, V, F):
    with open(path, "w") as f:
        f.write("# unsweep_reference.py (manifold3d batch_boolean Intersect)\n")
        np.savetxt(f, V, fmt="v %.17g %.17g %.17g")
        np.savetxt(f, F + 1, fmt="f %d %d %d")


def watertight(V, F):
    import trimesh

    return bool(trimesh.Trimesh(V, F, process=False).is_watertight)


def unsweep(base, axis, pivot, a0, a1, t, n):
    t0 = time.perf_counter()
    if n < 2:
        raise ValueError("N must be >= 2")
    s = np.linspace(0.0, 1.0, n)
    copies = [base.transform(inverse_pose(axis, pivot, a0 + si * (a1 - a0), si * t)) for si in s]
    t1 = time.perf_counter()
    import manifold3d

    res = manifold3d.Manifold.batch_boolean(copies, manifold3d.OpType.Intersect)
    res.num_tri()  # force evaluation of the lazy boolean
    t2 = time.perf_counter()
    status = str(res.status()).split(".")[-1]
    vol = res.volume()
    genus = res.genus()
    bodies = len(res.decompose())
    t3 = time.perf_counter()
    row = {"n": n, "volume": vol, "boolean_s": t2 - t1, "total_s": t3 - t0, "status": status,
           "genus": genus, "bodies": bodies, "num_tri": res.num_tri(), "empty": bool(res.is_empty())}
    return res, row


def extrapolate(rows):
    """Least squares V(N) = V_inf + c h, h = 1/(N-1) (first order in the angle step)."""
    if len(rows) < 2:
        return None, None
    h = np.array([1.0 / (r["n"] - 1) for r in rows])
    v = np.array([r["volume"] for r in rows])
    A = np.stack([np.ones_like(h), h], axis=1)
    (vinf, c), *_ = np.linalg.lstsq(A, v, rcond=None)
    return float(vinf), float(c)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--envelope", required=True, help="closed envelope mesh E")
    p.add_argument("--axis", type=float, nargs=3, required=True)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--pivot", type=float, nargs=3)
    g.add_argument("--pivot-bbox", type=float, nargs=3, metavar=("FX", "FY", "FZ"),
                   help="pivot = bbox_min + F * bbox_extent of the (scaled) mesh, "
                        "e.g. 0 0.5 0.5 for (x_min, y_mid, z_mid)")
    p.add_argument("--from-deg", type=float, required=True)
    p.add_argument("--to-deg", type=float, required=True)
    p.add_argument("--translate", type=float, nargs=3, default=[0.0, 0.0, 0.0],
                   help="total screw translation t (pose s translated by s t)")
    p.add_argument("--n", type=int, nargs="+", required=True, help="numbers of poses (>= 2)")
    p.add_argument("--scale", type=float, default=1.0, help="scale E about the origin first")
    p.add_argument("--weld-tol", type=float, default=None)
    p.add_argument("--out-dir", help="write DIR/unsweep_N{N}.obj")
    p.add_argument("--json", action="store_true", help="(default) one JSON object on stdout")
    a = p.parse_args()

    import manifold3d

    T0 = time.perf_counter()
    V, F, info = refmesh.load_mesh(a.envelope, a.weld_tol)
    V = V * a.scale
    base = manifold3d.Manifold(manifold3d.Mesh64(np.ascontiguousarray(V), F.astype(np.uint64)))
    st = str(base.status()).split(".")[-1]
    if st != "NoError":
        print(json.dumps({"error": f"envelope not a manifold: {st}", "envelope": a.envelope}))
        return 1
    axis = np.asarray(a.axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    if a.pivot is not None:
        pivot = np.asarray(a.pivot, dtype=np.float64)
    else:
        lo, hi = V.min(axis=0), V.max(axis=0)
        pivot = lo + np.asarray(a.pivot_bbox) * (hi - lo)
    t = np.asarray(a.translate, dtype=np.float64)

    rows = []
    for n in a.n:
        res, row = unsweep(base, axis, pivot, a.from_deg, a.to_deg, t, n)
        if a.out_dir:
            os.makedirs(a.out_dir, exist_ok=True)
            m = res.to_mesh64()
            RV = np.asarray(m.vert_properties, dtype=np.float64)[:, :3]
            RF = np.asarray(m.tri_verts, dtype=np.int64)
            path = os.path.join(a.out_dir, f"unsweep_N{n}.obj")
            write_obj(path, RV, RF)
            row["obj"] = path
            row["watertight"] = watertight(RV, RF)
        rows.append(row)
        print(f"N={n}: volume {row['volume']:.9g}, boolean {row['boolean_s']:.3f} s", file=sys.stderr)

    vinf, c = extrapolate(rows)
    out = {
        "envelope": a.envelope,
        "scale": a.scale,
        "envelope_volume": base.volume(),
        "envelope_genus": base.genus(),
        "envelope_triangles": base.num_tri(),
        "mesh_info": info,
        "motion": {"axis": axis.tolist(), "pivot": pivot.tolist(), "from_deg": a.from_deg,
                   "to_deg": a.to_deg, "translate": t.tolist(),
                   "translate_off_axis": float(np.linalg.norm(t - (t @ axis) * axis))},
        "results": rows,
        "extrapolation": {"model": "V(N) = v_inf + c/(N-1), least squares", "v_inf": vinf, "c": c},
        "v_inf": vinf,
        "manifold3d": importlib.metadata.version("manifold3d"),
        "wall_s": time.perf_counter() - T0,
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

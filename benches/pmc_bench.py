#!/usr/bin/env python3
"""Point-membership (PMC) throughput, ours vs public libraries, side by side in one run.

Closed case: a UV sphere of ~100k triangles (trimesh.creation.uv_sphere, written to an OBJ in a
temp dir and read back through tests/reference/refmesh.py so every method sees the same
coordinates), N uniform random points (seeded) in its bounding box, timed with
  igl      libigl fast winding number, inside = w > 0.5 (multi-threaded; BVH built inside the call)
  cgal     CGAL Side_of_triangle_mesh (cgal PyPI SWIG bindings; one Python call per point)
  trimesh  trimesh.Trimesh.contains (ray tests; embree backend when embreex is installed)
  ours     `feasible mesh classify OBJ --points P.csv --method M --stats`, M = parity, winding;
           timed by the JSON line on stderr (build_seconds + classify_seconds, no CSV I/O)
Open case: the Stanford bunny (open scan), ours --method winding vs libigl.
Large and open cases (`--cases large,open,cad`, each against libigl in the same run, whole process):
  large  a closed, non-convex bumpy icosphere of 1,310,720 triangles (trimesh icosphere,
         8 subdivisions, radius 1 + 0.15 sin 6x sin 6y sin 6z), 10^6 points
  open   an open mesh of ~10^5 triangles: a bumpy icosphere of 6 subdivisions (81,920 triangles)
         with 40 random faces removed, 10^6 points
  cad    the CAD-like rocker arm (20,088 triangles) with 8 random faces removed, 2*10^5 points
The meshes are generated into a temp dir (nothing large is committed). For these, "whole" is the
wall time of the whole `feasible mesh classify` process (OBJ and CSV parsing, build, query,
output); libigl's time is its call on in-memory arrays (no file I/O).

References are timed on in-memory arrays; "build" is the cost of the first one-point query
(libigl builds its tree on every call, so its query time = full call - build). The table gives
M points/s on the query alone and on build + query, the ratio to libigl (build + query), and
the pairwise agreement of inside/outside labels. Without a feasible binary the references still
run and ours is reported as skipped.

Usage: benches/pmc_bench.py [--feasible target/release/feasible] [--points N] [--quick]
                            [--triangles T] [--bunny PATH] [--seed S] [--no-cgal]
                            [--cases sphere,bunny,large,open,cad] [--feasible-ref OLD_BINARY]
"""
import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "reference"))
import refmesh  # noqa: E402


def timed(fn, *args):
    t = time.perf_counter()
    r = fn(*args)
    return r, time.perf_counter() - t


def bench_refs(V, F, Q, use_cgal, use_trimesh):
    """-> {name: (labels, build_s, query_s, note)}"""
    res = {}
    _, build = timed(refmesh.igl_winding, V, F, Q[:1])
    w, total = timed(refmesh.igl_winding, V, F, Q)
    res["igl"] = ((w > 0.5).astype(np.int8), build, max(total - build, 1e-12), "")
    if use_cgal:
        t = time.perf_counter()
        side = refmesh.CgalSide(V, F)
        side.classify(Q[:1])
        build = time.perf_counter() - t
        if side.closed:
            c, query = timed(side.classify, Q)
            res["cgal"] = (c, build, query, "")
        else:
            skip("cgal: skipped (mesh not closed for CGAL)")
    if use_trimesh:
        tm = trimesh.Trimesh(V, F, process=False)
        t = time.perf_counter()
        tm.contains(Q[:1])
        build = time.perf_counter() - t
        c, query = timed(tm.contains, Q)
        backend = type(tm.ray).__module__.split(".")[-1]
        res["trimesh"] = (c.astype(np.int8), build, query, backend)
    return res


SKIPPED = []


def skip(msg):
    SKIPPED.append(msg)
    print(msg, file=sys.stderr)


def bench_ours(exe, mesh, csv, method, n):
    """-> (labels, build_s, query_s, note), or None (reason in SKIPPED) when it cannot run."""
    if not Path(exe).is_file():
        skip(f"ours ({method}): skipped, no binary at {exe}")
        return None
    cmd = [str(exe), "mesh", "classify", str(mesh), "--points", str(csv), "--method", method, "--stats"]
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True)
    wall = time.perf_counter() - t
    if p.returncode != 0:
        skip(f"ours ({method}): skipped, exit {p.returncode}: {p.stderr.decode()[-300:].strip()}")
        return None
    stats = [ln for ln in p.stderr.decode().splitlines() if ln.strip().startswith("{")]
    if not stats:
        skip(f"ours ({method}): skipped, no --stats JSON on stderr")
        return None
    s = json.loads(stats[-1])
    labels = np.frombuffer(p.stdout.translate(None, b" \t\r\n"), dtype=np.uint8).astype(np.int8) - ord("0")
    if len(labels) != n or labels.min(initial=0) < 0 or labels.max(initial=0) > 1:
        skip(f"ours ({method}): skipped, expected {n} 0/1 lines, got {len(labels)}")
        return None
    note = f"{s.get('method', method)}, wall {wall:.2f}s incl. CSV I/O"
    bench_ours.wall = wall
    return labels, float(s["build_seconds"]), float(s["classify_seconds"]), note


def report(case, tris, res, n):
    print(f"\n### {case}: {tris} triangles, {n} points\n")
    for msg in SKIPPED:
        print(f"- {msg}")
    if SKIPPED:
        print()
    SKIPPED.clear()
    print("| method | build s | query s | M pts/s query | M pts/s build+query | x igl | note |")
    print("|---|---|---|---|---|---|---|")
    igl_total = res["igl"][1] + res["igl"][2]
    for name, (_, b, q, note) in res.items():
        mq = f"{n / q / 1e6:.3f}" if q > 1e-3 else "-"  # too short to time
        print(f"| {name} | {b:.3f} | {q:.3f} | {mq} | {n / (b + q) / 1e6:.3f} "
              f"| {igl_total / (b + q):.2f} | {note} |")
    print("\n| pair | agreement % | disagreements |\n|---|---|---|")
    for a, b in itertools.combinations(res, 2):
        d = int(np.sum(res[a][0] != res[b][0]))
        print(f"| {a} vs {b} | {100 * (1 - d / n):.4f} | {d} |")


def bumpy_sphere(subdivisions):
    """A closed, non-convex sphere: trimesh's icosphere, radius 1 + 0.15 sin 6x sin 6y sin 6z."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    v = m.vertices
    r = 1 + 0.15 * np.sin(6 * v[:, 0]) * np.sin(6 * v[:, 1]) * np.sin(6 * v[:, 2])
    return v * r[:, None], np.asarray(m.faces)


def drop_faces(F, k, rng):
    keep = np.ones(len(F), bool)
    keep[rng.choice(len(F), k, replace=False)] = False
    return F[keep]


def whole_case(exe, name, tmp, V, F, n, rng, ref_exe=None):
    """Ours (auto method) as a whole process vs libigl (and `ref_exe`, an earlier build of ours,
    when given) on the same mesh and points."""
    stem = name.replace(" ", "_")
    obj = Path(tmp) / f"{stem}.obj"
    trimesh.Trimesh(V, F, process=False).export(obj)
    V, F, _ = refmesh.load_mesh(obj)
    Q = rng.uniform(V.min(axis=0), V.max(axis=0), (n, 3))
    csv = Path(tmp) / f"{stem}.csv"
    refmesh.write_points(csv, Q)
    # Alternate: ours, libigl, ours, libigl; the best of two of each.
    best = {}
    for _ in range(2):
        r = bench_ours(exe, obj, csv, "auto", n)
        if r:
            labels, b, q, note = r
            wall = bench_ours.wall
            if "ours" not in best or wall < best["ours"][3]:
                best["ours"] = (labels, b, q, wall, note.split(",")[0])
        r = bench_ours(ref_exe, obj, csv, "auto", n) if ref_exe else None
        if r:
            labels, b, q, _ = r
            wall = bench_ours.wall
            if "ref" not in best or wall < best["ref"][3]:
                best["ref"] = (labels, b, q, wall)
        t = time.perf_counter()
        w = refmesh.igl_winding(V, F, Q)
        dt = time.perf_counter() - t
        if "igl" not in best or dt < best["igl"][3]:
            best["igl"] = ((w > 0.5).astype(np.int8), 0.0, dt, dt, "")
    closed = refmesh_closed(V, F)
    print(f"\n### {name}: {len(F)} triangles ({'closed' if closed else 'open'}), {n} points\n")
    for msg in SKIPPED:
        print(f"- {msg}")
    SKIPPED.clear()
    if "ours" not in best:
        return
    lab_o, b, q, wall, method = best["ours"]
    lab_i, _, _, t_igl, _ = best["igl"]
    agree = 100 * np.mean(lab_o == lab_i)
    print("| | build s | query s | build+query s | whole process s | x libigl (build+query) | x libigl (whole) | agreement with libigl % |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| ours ({method}) | {b:.3f} | {q:.3f} | {b + q:.3f} | {wall:.3f} | {t_igl / (b + q):.1f} | {t_igl / wall:.1f} | {agree:.4f} |")
    if "ref" in best:
        lab_r, b, q, wall = best["ref"]
        print(f"| previous ({ref_exe}) | {b:.3f} | {q:.3f} | {b + q:.3f} | {wall:.3f} | {t_igl / (b + q):.1f} "
              f"| {t_igl / wall:.1f} | {100 * np.mean(lab_r == lab_i):.4f} |")
    print(f"| libigl fast_winding_number | - | - | {t_igl:.3f} | (in memory) | 1 | 1 | |")


def refmesh_closed(V, F):
    return bool(trimesh.Trimesh(V, F, process=False).is_watertight)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--feasible", default=str(ROOT / "target" / "release" / "feasible"))
    ap.add_argument("--points", type=int, default=None, help="default 10^6 (10^5 with --quick)")
    ap.add_argument("--quick", action="store_true", help="10^5 points")
    ap.add_argument("--triangles", type=int, default=100_000, help="sphere size (approx.)")
    ap.add_argument("--bunny", default=str(ROOT / "data" / "meshes" / "stanford-bunny.obj"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-cgal", action="store_true", help="skip CGAL (slowest reference)")
    ap.add_argument("--feasible-ref", default=None,
                    help="an earlier feasible binary, timed beside ours in the whole-process cases")
    ap.add_argument("--cases", default="sphere,bunny,large,open,cad",
                    help="comma-separated: sphere, bunny (side by side), large, open, cad (whole process)")
    a = ap.parse_args()
    cases = set(a.cases.split(","))
    n = a.points or (100_000 if a.quick else 1_000_000)
    rng = np.random.default_rng(a.seed)

    with tempfile.TemporaryDirectory() as tmp:
      if "sphere" in cases:
        # closed: UV sphere with 4c(c-2) triangles
        c = int(round(1 + np.sqrt(1 + a.triangles / 4)))
        obj = Path(tmp) / "sphere.obj"
        trimesh.creation.uv_sphere(radius=1.0, count=[c, c]).export(obj)
        V, F, _ = refmesh.load_mesh(obj)
        Q = rng.uniform(V.min(axis=0), V.max(axis=0), (n, 3))
        csv = Path(tmp) / "points.csv"
        refmesh.write_points(csv, Q)
        res = bench_refs(V, F, Q, not a.no_cgal, True)
        for m in ("parity", "winding"):
            r = bench_ours(a.feasible, obj, csv, m, n)
            if r:
                res[f"ours-{m}"] = r
        report("closed: UV sphere", len(F), res, n)

      if "bunny" in cases:
        # open: Stanford bunny, winding number only
        if Path(a.bunny).is_file():
            V, F, _ = refmesh.load_mesh(a.bunny)
            Q = rng.uniform(V.min(axis=0), V.max(axis=0), (n, 3))
            csv = Path(tmp) / "points.csv"
            refmesh.write_points(csv, Q)
            res = bench_refs(V, F, Q, False, False)
            r = bench_ours(a.feasible, a.bunny, csv, "winding", n)
            if r:
                res["ours-winding"] = r
            report(f"open: {os.path.basename(a.bunny)}", len(F), res, n)
        else:
            print(f"\nopen case skipped: no {a.bunny}")
      if "large" in cases:
        V, F = bumpy_sphere(8)
        whole_case(a.feasible, "large bumpy sphere", tmp, V, F, a.points or 1_000_000, rng, a.feasible_ref)
      if "open" in cases:
        V, F = bumpy_sphere(6)
        whole_case(a.feasible, "open bumpy sphere", tmp, V, drop_faces(F, 40, rng), a.points or 1_000_000, rng, a.feasible_ref)
      if "cad" in cases:
        V, F, _ = refmesh.load_mesh(ROOT / "data" / "meshes" / "rocker-arm.obj")
        whole_case(a.feasible, "open rocker arm", tmp, V, drop_faces(F, 8, rng), a.points or 200_000, rng, a.feasible_ref)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\n{os.cpu_count()} CPUs, load average {load:.1f} at the end; ours from {a.feasible}")


if __name__ == "__main__":
    main()

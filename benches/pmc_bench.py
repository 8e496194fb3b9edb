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

References are timed on in-memory arrays; "build" is the cost of the first one-point query
(libigl builds its tree on every call, so its query time = full call - build). The table gives
M points/s on the query alone and on build + query, the ratio to libigl (build + query), and
the pairwise agreement of inside/outside labels. Without a feasible binary the references still
run and ours is reported as skipped.

Usage: benches/pmc_bench.py [--feasible target/release/feasible] [--points N] [--quick]
                            [--triangles T] [--bunny PATH] [--seed S] [--no-cgal]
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


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--feasible", default=str(ROOT / "target" / "release" / "feasible"))
    ap.add_argument("--points", type=int, default=None, help="default 10^6 (10^5 with --quick)")
    ap.add_argument("--quick", action="store_true", help="10^5 points")
    ap.add_argument("--triangles", type=int, default=100_000, help="sphere size (approx.)")
    ap.add_argument("--bunny", default=str(ROOT / "data" / "meshes" / "stanford-bunny.obj"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-cgal", action="store_true", help="skip CGAL (slowest reference)")
    a = ap.parse_args()
    n = a.points or (100_000 if a.quick else 1_000_000)
    rng = np.random.default_rng(a.seed)

    with tempfile.TemporaryDirectory() as tmp:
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

        # open: Stanford bunny, winding number only
        if Path(a.bunny).is_file():
            V, F, _ = refmesh.load_mesh(a.bunny)
            Q = rng.uniform(V.min(axis=0), V.max(axis=0), (n, 3))
            refmesh.write_points(csv, Q)
            res = bench_refs(V, F, Q, False, False)
            r = bench_ours(a.feasible, a.bunny, csv, "winding", n)
            if r:
                res["ours-winding"] = r
            report(f"open: {os.path.basename(a.bunny)}", len(F), res, n)
        else:
            print(f"\nopen case skipped: no {a.bunny}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\n{os.cpu_count()} CPUs, load average {load:.1f} at the end; ours from {a.feasible}")


if __name__ == "__main__":
    main()

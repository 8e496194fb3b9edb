#!/usr/bin/env python3
"""The Python package against libigl, trimesh and the CLI, in one Python process, one run.

  contains  feasible.Mesh(V, F).contains(Q) on 10^6 points (a fresh Mesh each run, so the
            index build is included), against igl.fast_winding_number(V, F, Q) > 0.5 and
            trimesh.Trimesh(V, F).contains(Q) (embree when embreex is installed), and against
            the Rust library's own in-memory figure: `feasible mesh classify --stats`
            build_seconds + classify_seconds (no file I/O), same mesh, same points.
            Mesh: benches/pmc_bench.py's closed bumpy icosphere (--subdivisions 8: 1,310,720
            triangles); points uniform in its box (seeded).
  explore   feasible.Problem.load(P).explore() on data/explore/cantilever2d.toml against the
            CLI's `feasible explore P --out DIR` (whole process, and front.json's seconds),
            and the trace alone in both (the sum of the front points' own seconds).

Each timing is the best and the median of --repeat runs, the methods alternating, with a
pause of 0.3 s before each (libigl's and embree's worker threads spin for a while after a call,
and would take cores from the next method).

Usage: benches/python_bench.py [--feasible target/release/feasible] [--points N]
                               [--subdivisions S] [--repeat R] [--no-trimesh] [--cases contains,explore]
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import feasible

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benches"))
from pmc_bench import bumpy_sphere  # noqa: E402


def best(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, min(times)


def cli_classify(exe, obj, csv):
    p = subprocess.run([str(exe), "mesh", "classify", str(obj), "--points", str(csv), "--stats"],
                       capture_output=True, check=True)
    s = json.loads([ln for ln in p.stderr.decode().splitlines() if ln.startswith("{")][-1])
    return float(s["build_seconds"]) + float(s["classify_seconds"])


def contains_case(a, tmp):
    import igl
    import trimesh

    V, F = bumpy_sphere(a.subdivisions)
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    rng = np.random.default_rng(7)
    lo, hi = V.min(axis=0), V.max(axis=0)
    Q = rng.uniform(lo, hi, size=(a.points, 3))
    obj = tmp / "mesh.obj"
    trimesh.Trimesh(V, F, process=False).export(obj)
    csv = tmp / "points.csv"
    np.savetxt(csv, Q, fmt="%.17g", delimiter=",")
    # Read back what the CLI reads (OBJ text), so every method sees the same coordinates.
    back = feasible.Mesh.load(obj)
    V, F = back.vertices, back.triangles.astype(np.int64)

    ours_t, igl_t, cli_t, tm_t = [], [], [], []
    ours = ref = tm = None
    for _ in range(a.repeat):
        time.sleep(0.3)
        t = time.perf_counter()
        ours = feasible.Mesh(V, F).contains(Q)
        ours_t.append(time.perf_counter() - t)
        time.sleep(0.3)
        cli_t.append(cli_classify(a.feasible, obj, csv))
        time.sleep(0.3)
        t = time.perf_counter()
        ref = igl.fast_winding_number(V, F, Q) > 0.5
        igl_t.append(time.perf_counter() - t)
        if not a.no_trimesh:
            time.sleep(0.3)
            t = time.perf_counter()
            tm = trimesh.Trimesh(V, F, process=False).contains(Q)
            tm_t.append(time.perf_counter() - t)
    o, i, c = min(ours_t), min(igl_t), min(cli_t)
    med = lambda x: float(np.median(x))  # noqa: E731
    print(f"contains: {len(F)} triangles, {len(Q)} points, best (median) of {a.repeat}")
    print(f"  feasible.Mesh(V, F).contains   {o:.3f} s ({med(ours_t):.3f})  ({i / o:.1f}x libigl; "
          f"{o / c:.3f}x ({med(ours_t) / med(cli_t):.3f}x) the Rust library's in-memory build + "
          f"query {c:.3f} s ({med(cli_t):.3f}))")
    print(f"  igl.fast_winding_number > 0.5  {i:.3f} s ({med(igl_t):.3f})  (agreement {np.mean(ours == ref):.6f})")
    if tm_t:
        print(f"  trimesh contains               {min(tm_t):.3f} s ({med(tm_t):.3f})  ({min(tm_t) / o:.1f}x ours; "
              f"agreement {np.mean(ours == tm):.6f})")


def explore_case(a, tmp):
    path = ROOT / "data" / "explore" / "cantilever2d.toml"
    problem = feasible.Problem.load(path)
    py_t, cli_t, cli_inner, py_trace, cli_trace = [], [], [], [], []
    for r in range(a.repeat):
        time.sleep(0.3)
        t = time.perf_counter()
        front = problem.explore()
        py_t.append(time.perf_counter() - t)
        py_trace.append(float(np.sum(front.points["seconds"])))
        out = tmp / f"cli{r}"
        time.sleep(0.3)
        t = time.perf_counter()
        subprocess.run([str(a.feasible), "-q", "explore", str(path), "--out", str(out)], check=True)
        cli_t.append(time.perf_counter() - t)
        report = json.loads((out / "front.json").read_text())
        cli_inner.append(report["seconds"])
        # The cantilever has no limits: every traced point is delivered.
        cli_trace.append(sum(p["seconds"] for p in report["points"]))
    p, c, ci = min(py_t), min(cli_t), min(cli_inner)
    mp, mc = float(np.median(py_t)), float(np.median(cli_t))
    tp, tc = min(py_trace), min(cli_trace)
    mtp, mtc = float(np.median(py_trace)), float(np.median(cli_trace))
    print(f"explore: {path.name}, {len(front)} points, best (median) of {a.repeat}")
    print(f"  problem.explore()          {p:.3f} s ({mp:.3f})  ({p / c:.3f}x ({mp / mc:.3f}x) the CLI process, "
          f"{p / ci:.3f}x its own seconds)")
    print(f"  feasible explore (process) {c:.3f} s ({mc:.3f})  (front.json seconds {ci:.3f}, incl. "
          "pruning, plotting the front and writing designs)")
    print(f"  the trace alone (sum of the front points' seconds): Python {tp:.3f} s ({mtp:.3f}), "
          f"CLI {tc:.3f} s ({mtc:.3f}): {tp / tc:.3f}x ({mtp / mtc:.3f}x)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--feasible", type=Path, default=ROOT / "target" / "release" / "feasible")
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--subdivisions", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-trimesh", action="store_true")
    ap.add_argument("--cases", default="contains,explore")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        cases = a.cases.split(",")
        if "contains" in cases:
            contains_case(a, tmp)
        if "explore" in cases:
            explore_case(a, tmp)


if __name__ == "__main__":
    main()

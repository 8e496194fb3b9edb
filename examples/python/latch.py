"""The 2D hood latch from Python: prune, explore, plot the front and one design to a PNG.

    python examples/python/latch.py [--voxel 0.5] [--out latch-python.png]

Needs `pip install ./python matplotlib`. Uses data/latch2d.toml (the paper's latch: swing
clearance, clamp keep-out, pivot bore, pin and safety-stop loads, 2 g and 0.065 mm limits) at
a coarser voxel by default so that it runs in a few seconds; `--voxel 0.25` is the CLI's run.
"""

import argparse
import sys
import time
import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import feasible  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "data"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--voxel", type=float, default=0.5, help="cell edge in mm (the file has 0.25)")
    ap.add_argument("--out", type=Path, default=Path("latch-python.png"), help="the PNG to write")
    args = ap.parse_args()

    d = tomllib.loads((DATA / "latch2d.toml").read_text())
    d["domain"]["voxel"] = args.voxel
    problem = feasible.Problem.from_dict(d, base=DATA)

    t0 = time.perf_counter()
    maximal = problem.prune()
    t1 = time.perf_counter()
    print(f"maximal element: {maximal.occupancy.sum()} of {maximal.domain.sum()} cells, "
          f"area {maximal.volume:.2f} mm^2 ({t1 - t0:.2f} s)")

    last = [-1.0]

    def progress(phase: str, fraction: float) -> None:
        if fraction - last[0] >= 0.1 or fraction == 1.0:
            print(f"  {phase}: {100 * fraction:.0f}%", file=sys.stderr)
            last[0] = fraction

    front = problem.explore(start=maximal, progress=progress)
    t2 = time.perf_counter()
    pts = front.points
    print(f"front: {len(front)} points, {len(front.designs)} designs ({t2 - t1:.2f} s); "
          f"stopped: {front.stop_reason}")

    design = front.designs[-1]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax1.plot(pts["volume_fraction"], pts["compliance"], "o-", color="#2846a0")
    ax1.set_xlabel("volume fraction")
    ax1.set_ylabel("compliance (N mm)")
    ax1.set_title(f"{problem.name}: Pareto front")
    ax1.invert_xaxis()
    ax1.axvline(design.volume_fraction, color="grey", lw=0.8, ls="--")

    g = design.grid
    nx, ny, _ = g.dims
    x0, y0, _ = g.origin
    extent = (x0, x0 + nx * g.spacing, y0, y0 + ny * g.spacing)
    # Arrays are indexed [i, j, k] (x, y, z): transpose for imshow's rows = y.
    ax2.imshow(maximal.occupancy[:, :, 0].T, origin="lower", extent=extent, cmap="Greys", alpha=0.25)
    ax2.imshow(np.ma.masked_less(design.density[:, :, 0].T, 0.5), origin="lower", extent=extent,
               cmap="Blues", vmin=0, vmax=1.2)
    ax2.set_title(f"design at vf {design.volume_fraction:.3f} (grey: maximal element)")
    ax2.set_aspect("equal")
    ax2.set_xlabel("x (mm)")
    ax2.set_ylabel("y (mm)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

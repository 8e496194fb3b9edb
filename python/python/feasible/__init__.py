"""feasible: explore the feasible design space of a part under heterogeneous constraints.

Phase 1 (``Problem.prune``) intersects the maximal elements of the pointwise constraints;
phase 2 (``Problem.explore``) traces the Pareto front of compliance against volume inside it;
``Problem.check`` checks any design against every requirement; ``run`` does all of it and
writes the CLI's report. ``Mesh`` gives robust point membership (ray parity for closed meshes,
fast winding numbers for open ones), validation and voxelization.

Grid arrays (occupancy, density) have shape ``(nx, ny, nz)`` and are indexed ``[i, j, k]``
along x, y, z (2D problems: ``nz == 1``). Long calls release the GIL; Ctrl-C raises
``KeyboardInterrupt`` within one step and returns nothing. Errors: ``ProblemError`` (a
``ValueError``: the message names the file, the key and the fix), ``InfeasibleError``,
``NumericalError`` (an ``ArithmeticError``), ``OSError`` for files.
"""

from ._feasible import (
    Analysis,
    Design,
    Front,
    Grid,
    InfeasibleError,
    Maximal,
    Mesh,
    NumericalError,
    Problem,
    ProblemError,
    Voxels,
    __version__,
    run,
)

__all__ = [
    "Analysis",
    "Design",
    "Front",
    "Grid",
    "InfeasibleError",
    "Maximal",
    "Mesh",
    "NumericalError",
    "Problem",
    "ProblemError",
    "Voxels",
    "__version__",
    "run",
]

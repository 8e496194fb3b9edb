"""Type stubs of feasible (the extension module feasible._feasible, re-exported)."""

import os
from typing import Any, Callable, Optional, Union, final

import numpy as np
from numpy.typing import ArrayLike, NDArray

_Path = Union[str, "os.PathLike[str]"]
_Progress = Callable[[str, float], Any]
_DesignArg = Union[ArrayLike, _Path, "Mesh", "Voxels", "Maximal", "Design"]

__version__: str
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

class ProblemError(ValueError):
    """A problem, file or value is invalid: the message names the file, the key and the fix."""

class InfeasibleError(Exception):
    """The input is valid but has no solution."""

class NumericalError(ArithmeticError):
    """A numerical method failed."""

@final
class Grid:
    """A voxel grid: cell (i, j, k) spans origin + spacing * [i, i+1] x [j, j+1] x [k, k+1]."""

    @property
    def origin(self) -> tuple[float, float, float]:
        """The minimum corner of cell (0, 0, 0)."""
    @property
    def spacing(self) -> float:
        """The edge length of a cell."""
    @property
    def dims(self) -> tuple[int, int, int]:
        """(nx, ny, nz); 2D problems have nz = 1."""
    @property
    def planar(self) -> bool:
        """True for a 2D grid."""
    @property
    def cell_volume(self) -> float:
        """The volume (area in 2D) of one cell."""
    def centers(self) -> NDArray[np.float64]:
        """The cell centres, shape (nx, ny, nz, 3), indexed [i, j, k]."""

@final
class Mesh:
    """A triangle mesh: Mesh(vertices, triangles) or Mesh.load(path)."""

    def __new__(cls, vertices: ArrayLike, triangles: ArrayLike) -> "Mesh": ...
    @staticmethod
    def load(path: _Path) -> "Mesh":
        """Read a mesh file (OBJ, STL, glTF/GLB)."""
    def save(self, path: _Path) -> None:
        """Write the mesh; the format follows the extension."""
    @property
    def vertices(self) -> NDArray[np.float64]:
        """(n, 3) vertex positions."""
    @property
    def triangles(self) -> NDArray[np.uint32]:
        """(m, 3) vertex indices."""
    def contains(self, points: ArrayLike, method: str = "auto") -> NDArray[np.bool_]:
        """Which of the (n, 3) points are inside."""
    def winding_number(self, points: ArrayLike) -> NDArray[np.float64]:
        """The generalized winding number at each of the (n, 3) points."""
    def report(self) -> dict[str, Any]:
        """The validation report (as `feasible mesh info --json`)."""
    def voxelize(self, voxel: float, method: str = "auto") -> "Voxels":
        """Voxelize at cell centres on a grid of edge `voxel`."""
    def __len__(self) -> int: ...

@final
class Voxels:
    """Cells on a grid."""

    @property
    def occupancy(self) -> NDArray[np.bool_]:
        """bool (nx, ny, nz), indexed [i, j, k] along x, y, z."""
    @property
    def grid(self) -> Grid:
        """The grid."""
    @property
    def volume(self) -> float:
        """The occupied volume (area in 2D)."""
    def mesh(self) -> Mesh:
        """The closed, manifold boundary of the occupied cells."""
    def save(self, path: _Path) -> None:
        """Write a .grid file."""

@final
class Maximal:
    """The maximal element of a problem's pointwise constraints."""

    @property
    def occupancy(self) -> NDArray[np.bool_]:
        """bool (nx, ny, nz), indexed [i, j, k] along x, y, z."""
    @property
    def preserved(self) -> NDArray[np.bool_]:
        """The preserved cells, bool (nx, ny, nz)."""
    @property
    def domain(self) -> NDArray[np.bool_]:
        """The domain's cells before pruning, bool (nx, ny, nz)."""
    @property
    def grid(self) -> Grid:
        """The grid."""
    @property
    def volume(self) -> float:
        """The volume (area in 2D) of the maximal element."""
    @property
    def report(self) -> dict[str, Any]:
        """The dict of `feasible prune`'s report.json."""
    def mesh(self) -> Mesh:
        """The boundary of the maximal element's cells as exported (maximal.stl; 2D: at the thickness)."""
    def save(self, path: _Path) -> None:
        """Write maximal.grid."""

@final
class Analysis:
    """One linear elastic analysis."""

    @property
    def compliance(self) -> float:
        """The compliance, summed over the load cases."""
    @property
    def displacement(self) -> NDArray[np.float64]:
        """Nodal displacements of the first load case, (nodes, dim)."""
    @property
    def von_mises(self) -> NDArray[np.float64]:
        """Von Mises stress per element of the first load case."""
    @property
    def reactions(self) -> dict[str, list[float]]:
        """Reaction force per support of the first load case."""
    @property
    def case_names(self) -> list[str]:
        """The load cases' names."""
    def case_displacement(self, case: int) -> NDArray[np.float64]:
        """Nodal displacements of load case `case`, (nodes, dim)."""
    def case_von_mises(self, case: int) -> NDArray[np.float64]:
        """Von Mises stress per element of load case `case`."""
    @property
    def report(self) -> dict[str, Any]:
        """The dict of `feasible analyze`'s analysis.json."""

@final
class Design:
    """A kept design of a front."""

    @property
    def volume_fraction(self) -> float:
        """The volume fraction of the start set."""
    @property
    def density(self) -> NDArray[np.float64]:
        """Material fraction per cell, (nx, ny, nz)."""
    @property
    def occupancy(self) -> NDArray[np.bool_]:
        """The solid cells (density >= 0.5), (nx, ny, nz)."""
    @property
    def grid(self) -> Grid:
        """The grid."""
    def mesh(self) -> Mesh:
        """The smoothed, closed, manifold surface."""
    def save(self, path: _Path) -> None:
        """Write the design's .grid file."""

@final
class Front:
    """The traced Pareto front."""

    @property
    def points(self) -> dict[str, NDArray[Any]]:
        """The columns of pareto.csv."""
    @property
    def designs(self) -> list[Design]:
        """The kept designs."""
    @property
    def stop_reason(self) -> str:
        """Why the trace stopped."""
    @property
    def undelivered(self) -> list[dict[str, Any]]:
        """Traced points above the limits (not delivered)."""
    def to_csv(self, path: _Path) -> None:
        """Write pareto.csv."""
    def __len__(self) -> int: ...

@final
class Problem:
    """A problem: the TOML file's schema, from a file or a dict."""

    @staticmethod
    def load(path: _Path) -> "Problem":
        """Read a problem file."""
    @staticmethod
    def from_dict(d: dict[str, Any], base: Optional[_Path] = None) -> "Problem":
        """A problem from a dict with the TOML file's schema."""
    def to_toml(self) -> str:
        """The problem as TOML text."""
    @property
    def path(self) -> "os.PathLike[str]":
        """The file the problem came from (a pathlib.Path)."""
    @property
    def name(self) -> str:
        """The problem's name."""
    @property
    def dim(self) -> int:
        """The spatial dimension."""
    def plan(self) -> dict[str, Any]:
        """The plan, as a dict."""
    def prune(self, progress: Optional[_Progress] = None) -> Maximal:
        """Phase 1: the maximal element."""
    def analyze(self, design: Optional[_DesignArg] = None) -> Analysis:
        """A linear elastic analysis."""
    def explore(
        self, start: Optional[Union[Maximal, _Path, ArrayLike]] = None, progress: Optional[_Progress] = None
    ) -> Front:
        """Phase 2: the Pareto front."""
    def check(self, design: _DesignArg) -> dict[str, Any]:
        """Check a design against every requirement."""

def run(
    path_or_problem: Union[_Path, Problem], out: Optional[_Path] = None, progress: Optional[_Progress] = None
) -> dict[str, Any]:
    """The whole workflow, as `feasible run`."""

"""Every exception class from real bad input; bad dtypes and shapes; nothing crashes."""

import numpy as np
import pytest

import feasible
from conftest import DATA

CANTILEVER = DATA / "explore" / "cantilever2d.toml"


def cantilever_dict(**explore):
    return {
        "name": "cantilever",
        "material": "unit",
        "domain": {"box": {"min": [0, 0], "max": [60, 30]}, "voxel": 2.0},
        "support": [{"name": "wall", "region": {"face": "x-"}}],
        "load": [{"name": "tip", "region": {"point": [60, 15]}, "force": [0, -1]}],
        "explore": {"min_volume_fraction": 0.5, **explore},
    }


def test_exception_classes_are_the_documented_ones():
    assert issubclass(feasible.ProblemError, ValueError)
    assert issubclass(feasible.NumericalError, ArithmeticError)
    assert issubclass(feasible.InfeasibleError, Exception)


def test_an_unknown_key_is_a_problem_error_naming_the_key():
    d = cantilever_dict()
    d["domain"]["voxl"] = 1.0
    with pytest.raises(feasible.ProblemError, match="voxl"):
        feasible.Problem.from_dict(d)


def test_a_bad_value_is_the_files_message(tmp_path):
    d = cantilever_dict()
    d["domain"]["voxel"] = -1.0
    p = feasible.Problem.from_dict(d)
    with pytest.raises(feasible.ProblemError, match=r"\[domain\] voxel = -1 must be a positive number"):
        p.prune()
    # The same message from the file, naming the file.
    f = tmp_path / "bad.toml"
    f.write_text(p.to_toml())
    with pytest.raises(feasible.ProblemError, match=r"bad\.toml: \[domain\] voxel = -1"):
        feasible.Problem.load(f).prune()


def test_malformed_toml_is_a_problem_error(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("[domain\nvoxel = 1\n")
    with pytest.raises(feasible.ProblemError, match="broken.toml"):
        feasible.Problem.load(f)


def test_a_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.toml"):
        feasible.Problem.load(tmp_path / "nope.toml")
    with pytest.raises(FileNotFoundError, match="nope.obj"):
        feasible.Mesh.load(tmp_path / "nope.obj")
    with pytest.raises(OSError):
        feasible.Mesh.load(DATA / "meshes" / "cow.obj").save(tmp_path / "no" / "such" / "dir.stl")


def test_limits_no_design_meets_are_an_infeasible_error():
    p = feasible.Problem.from_dict(cantilever_dict(max_displacement=1e-9))
    with pytest.raises(feasible.InfeasibleError, match="max_displacement"):
        p.explore()


def test_a_load_on_a_floating_island_is_a_numerical_error():
    p = feasible.Problem.load(CANTILEVER)
    design = np.zeros((60, 30, 1), dtype=bool)
    design[:10] = True  # on the wall
    design[50:] = True  # holds the load, touches nothing
    with pytest.raises(feasible.NumericalError, match="not connected to any support"):
        p.analyze(design)
    # The connected design analyses.
    design[:] = True
    assert p.analyze(design).compliance > 0


def test_bad_dtypes_are_type_errors():
    mesh = feasible.Mesh.load(DATA / "latch.obj")
    with pytest.raises(TypeError, match="points"):
        mesh.contains(np.array([["a", "b", "c"]]))
    with pytest.raises(TypeError, match="points"):
        mesh.contains(np.zeros((2, 3), dtype=complex))
    with pytest.raises(TypeError, match="triangles"):
        feasible.Mesh(np.zeros((3, 3)), np.zeros((1, 3), dtype=float))
    with pytest.raises(TypeError, match="design"):
        feasible.Problem.load(CANTILEVER).analyze(np.full((60, 30, 1), "x"))
    with pytest.raises(TypeError, match="voxl"):
        feasible.Problem.from_dict({"domain": {"voxl": None}})
    with pytest.raises(TypeError):
        feasible.Problem.from_dict({1: 2})
    with pytest.raises(TypeError):
        feasible.run(3.5)
    # Integers are coordinates too.
    assert mesh.contains(np.array([[5, 30, 2]])).tolist() == [True]


def test_bad_shapes_and_values_are_value_errors():
    mesh = feasible.Mesh.load(DATA / "latch.obj")
    for bad in [np.zeros(3), np.zeros((4, 2)), np.zeros((2, 3, 1))]:
        with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
            mesh.contains(bad)
    with pytest.raises(ValueError, match="method"):
        mesh.contains(np.zeros((1, 3)), method="rays")
    with pytest.raises(ValueError, match="vertex index 3"):
        feasible.Mesh(np.zeros((3, 3)), np.array([[0, 1, 3]]))
    with pytest.raises(ValueError, match="vertex index -1"):
        feasible.Mesh(np.zeros((3, 3)), np.array([[0, 1, -1]]))
    with pytest.raises(ValueError, match="not finite"):
        feasible.Mesh(np.full((3, 3), np.inf), np.array([[0, 1, 2]]))
    with pytest.raises(ValueError, match="voxel"):
        mesh.voxelize(0.0)
    p = feasible.Problem.load(CANTILEVER)
    with pytest.raises(ValueError, match=r"expected shape \(60, 30, 1\)"):
        p.analyze(np.ones((30, 60, 1), dtype=bool))
    with pytest.raises(ValueError, match="not a finite"):
        p.analyze(np.full((60, 30), np.nan))
    # 2D designs may drop the single layer.
    assert p.analyze(np.ones((60, 30))).compliance == p.analyze().compliance


def test_degenerate_meshes_raise_instead_of_crashing():
    flat = feasible.Mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]))
    with pytest.raises(feasible.ProblemError):
        flat.contains(np.zeros((1, 3)))
    empty = feasible.Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    with pytest.raises(feasible.ProblemError):
        empty.contains(np.zeros((1, 3)))
    assert empty.report()["triangles"] == 0


def test_a_constraint_that_removes_a_preserved_region_is_an_infeasible_error():
    d = {
        "domain": {"box": {"min": [0, 0], "max": [10, 10]}, "voxel": 0.5},
        "constraint": [{"name": "clamp", "kind": "keep_out",
                        "region": {"box": {"min": [0, 0], "max": [5, 5]}}}],
        "preserve": [{"name": "bore", "region": {"box": {"min": [1, 1], "max": [2, 2]}}}],
    }
    with pytest.raises(feasible.InfeasibleError, match="clamp"):
        feasible.Problem.from_dict(d).prune()


def write_problem(folder, d):
    """The problem dict `d` as a TOML file in `folder` (the run reads a real file)."""
    f = folder / f"{d['name']}.toml"
    f.write_text(feasible.Problem.from_dict(d).to_toml())
    return f


def assert_run_raises(path, out, cls, match):
    """`feasible.run(path)` raises exactly `cls` naming the user's file, and leaves nothing."""
    with pytest.raises(cls, match=match) as e:
        feasible.run(path, out=out)
    # Not a subclass standing in for it (ProblemError is a ValueError, not an ArithmeticError).
    assert type(e.value) is cls, type(e.value)
    assert str(path) in str(e.value) and "partial" not in str(e.value), str(e.value)
    assert sorted(p.name for p in out.parent.iterdir()) == [path.name]


def test_run_raises_infeasible_error_for_a_removed_preserved_region(tmp_path):
    d = {
        "name": "bore",
        "material": "unit",
        "domain": {"box": {"min": [0, 0], "max": [10, 10]}, "voxel": 0.5},
        "support": [{"name": "wall", "region": {"face": "x-"}}],
        "load": [{"name": "tip", "region": {"point": [10, 5]}, "force": [0, -1]}],
        "constraint": [{"name": "clamp", "kind": "keep_out",
                        "region": {"box": {"min": [0, 0], "max": [5, 5]}}}],
        "preserve": [{"name": "bore", "region": {"box": {"min": [1, 1], "max": [2, 2]}}}],
    }
    path = write_problem(tmp_path, d)
    assert_run_raises(path, tmp_path / "out", feasible.InfeasibleError, "clamp.*removes.*preserved")


def test_run_raises_infeasible_error_when_no_design_meets_the_limits(tmp_path):
    d = cantilever_dict(max_displacement=1e-9)
    path = write_problem(tmp_path, d)
    assert_run_raises(path, tmp_path / "out", feasible.InfeasibleError, "max_displacement")


def test_run_raises_numerical_error_when_the_solver_cannot_converge(tmp_path):
    # One CG iteration on a multigrid hierarchy coarsened below the problem: no convergence.
    d = cantilever_dict()
    d["solver"] = {"method": "multigrid", "max_iterations": 1, "max_coarse_dofs": 10}
    path = write_problem(tmp_path, d)
    assert_run_raises(path, tmp_path / "out", feasible.NumericalError,
                      "did not reach the tolerance .* in 1 iterations")
    # With the default solver the same problem runs: the input, not the package, fails.
    del d["solver"]
    path = write_problem(tmp_path, d)
    assert feasible.run(path, out=tmp_path / "ok")["designs"]


def test_run_raises_os_errors_for_files(tmp_path):
    path = write_problem(tmp_path, cantilever_dict())
    with pytest.raises(FileNotFoundError, match="nope.toml"):
        feasible.run(tmp_path / "nope.toml", out=tmp_path / "out")
    (tmp_path / "a_file").write_text("")
    with pytest.raises(OSError, match="a_file"):
        feasible.run(path, out=tmp_path / "a_file" / "out")

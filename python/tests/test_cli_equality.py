"""The Python results equal the CLI's on the same problem files."""

import csv
import json

import numpy as np
import pytest

import feasible
from conftest import DATA, run_cli


def read_grid(path):
    """A .grid file (JSON, run lengths from a false run) as a bool array (nx, ny, nz), [i, j, k]."""
    g = json.loads(path.read_text())
    runs = np.asarray(g["occupied"], dtype=np.int64)
    values = np.arange(len(runs)) % 2 == 1
    flat = np.repeat(values, runs)
    nx, ny, nz = g["dims"]
    assert flat.size == nx * ny * nz
    return flat.reshape((nx, ny, nz), order="F"), g


@pytest.mark.parametrize("voxel_fixture", ["latch_coarse", "latch_fine"])
def test_the_maximal_element_equals_the_clis_bit_for_bit(voxel_fixture, request, tmp_path):
    path = request.getfixturevalue(voxel_fixture)
    run_cli("prune", path, "--out", tmp_path / "cli")
    cli_occ, g = read_grid(tmp_path / "cli" / "maximal.grid")
    cli_report = json.loads((tmp_path / "cli" / "report.json").read_text())

    m = feasible.Problem.load(path).prune()
    occ = m.occupancy
    assert occ.dtype == np.bool_ and occ.shape == tuple(g["dims"])
    assert np.array_equal(occ, cli_occ)
    assert m.grid.origin == tuple(g["origin"]) and m.grid.spacing == g["spacing"]
    assert m.volume == cli_report["maximal_volume"]
    # Something was pruned and something is left: the comparison can fail.
    assert 0 < occ.sum() < m.domain.sum()
    # The report is report.json's, less the timings.
    ours = m.report
    for key in ["domain_volume", "maximal_volume", "preserved_volume", "checks", "checks_ok",
                "grid", "surface", "section_png"]:
        assert ours[key] == cli_report[key], key
    strip = lambda cs: [{k: v for k, v in c.items() if k not in ("seconds", "points_per_second")} for c in cs]  # noqa: E731
    assert strip(ours["constraints"]) == strip(cli_report["constraints"])
    # The grid Python writes is the CLI's file.
    m.save(tmp_path / "py.grid")
    assert json.loads((tmp_path / "py.grid").read_text()) == g
    # The mesh is the one the CLI exports: the same maximal.stl, byte for byte, and the same
    # triangles and volume; a 2D part at the problem's one (unit) thickness, not one voxel.
    mesh = m.mesh()
    mesh.save(tmp_path / "py.stl")
    assert (tmp_path / "py.stl").read_bytes() == (tmp_path / "cli" / "maximal.stl").read_bytes()
    cli_mesh = feasible.Mesh.load(tmp_path / "cli" / "maximal.stl").report()
    ours_mesh = mesh.report()
    assert ours_mesh["triangles"] == cli_mesh["triangles"] == cli_report["surface"]["triangles"]
    assert ours_mesh["vertices"] == cli_mesh["vertices"]
    assert ours_mesh["signed_volume"] == pytest.approx(cli_mesh["signed_volume"], rel=1e-6)
    assert ours_mesh["signed_volume"] == pytest.approx(cli_report["surface"]["volume"], rel=1e-12)
    z = mesh.vertices[:, 2]
    assert z.max() - z.min() == pytest.approx(1.0, rel=1e-12)
    # The 0.5 isosurface of the cells: their area times the thickness, but for the corners it
    # cuts where cells touch only at a vertex (a plain one-voxel surface at 0.5 mm is half).
    assert ours_mesh["signed_volume"] == pytest.approx(m.volume * 1.0, rel=1e-2)
    # Axis order: cell [i, j, 0] is the cell whose centre is origin + (i + 1/2, j + 1/2) * h.
    centres = m.grid.centers()
    i, j = 7, 5
    assert np.allclose(centres[i, j, 0, :2], np.add(g["origin"][:2], (np.array([i, j]) + 0.5) * g["spacing"]))


TIMINGS = {"seconds", "solve_seconds", "setup_seconds"}


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def as_value(text):
    if text in ("true", "false"):
        return text == "true"
    return float(text) if text else float("nan")


def test_the_front_equals_the_clis_pareto_csv(latch_fine, tmp_path):
    run_cli("explore", latch_fine, "--out", tmp_path / "cli")
    rows = read_csv(tmp_path / "cli" / "pareto.csv")
    front = feasible.Problem.load(latch_fine).explore()
    pts = front.points
    assert list(pts) == list(rows[0].keys())
    assert len(front) == len(rows) >= 3
    for col in pts:
        if col in TIMINGS:
            continue
        want = np.array([as_value(r[col]) for r in rows])
        got = pts[col]
        if want.dtype == bool:
            assert np.array_equal(got, want), col
        else:
            assert np.allclose(got, want, rtol=1e-12, atol=0, equal_nan=True), col
    # to_csv writes the same file, less the wall times.
    front.to_csv(tmp_path / "py.csv")
    ours = read_csv(tmp_path / "py.csv")
    assert [{k: v for k, v in r.items() if k not in TIMINGS} for r in ours] == [
        {k: v for k, v in r.items() if k not in TIMINGS} for r in rows
    ]
    # The designs are the CLI's grids.
    cli_front = json.loads((tmp_path / "cli" / "front.json").read_text())
    assert len(front.designs) == len(cli_front["designs"]) >= 1
    for d, files in zip(front.designs, cli_front["designs"]):
        assert d.volume_fraction == files["volume_fraction"]
        cells, _ = read_grid(tmp_path / "cli" / files["grid"])
        assert np.array_equal(d.occupancy, cells)
        assert np.array_equal(d.density >= 0.5, cells)
        mesh = d.mesh()
        assert mesh.report()["closed"] and len(mesh) == files["triangles"]


def strip_rows(report):
    return [{k: v for k, v in r.items()} for r in report["rows"]]


def test_check_rows_equal_the_clis_for_a_file_an_array_and_a_mesh(latch_fine, tmp_path):
    run_cli("prune", latch_fine, "--out", tmp_path / "p")
    grid = tmp_path / "p" / "maximal.grid"
    stl = tmp_path / "p" / "maximal.stl"
    problem = feasible.Problem.load(latch_fine)
    for design, arg in [(grid, grid), (stl, feasible.Mesh.load(stl))]:
        p = run_cli("check", latch_fine, design, "--json", check=False)
        cli = json.loads(p.stdout)
        ours = problem.check(arg)
        assert strip_rows(ours) == strip_rows(cli)
        assert ours["all_ok"] == cli["all_ok"] and (p.returncode == 0) == cli["all_ok"]
    # The maximal set fails the mass limit (README): a row that fails, so the rows can differ.
    assert any(r["ok"] is False for r in strip_rows(cli))
    occ, _ = read_grid(grid)
    assert strip_rows(problem.check(occ)) == strip_rows(problem.check(grid))


def test_analyze_equals_the_clis_analysis_json(tmp_path):
    path = DATA / "explore" / "cantilever2d.toml"
    run_cli("analyze", path, "--out", tmp_path / "a")
    cli = json.loads((tmp_path / "a" / "analysis.json").read_text())
    a = feasible.Problem.load(path).analyze()
    assert a.compliance == cli["compliance"]
    assert a.report["cases"][0]["max_displacement"] == cli["cases"][0]["max_displacement"]
    u = a.displacement
    nx, ny = 60, 30
    assert u.shape == ((nx + 1) * (ny + 1), 2)
    # Node numbering i + (nx+1) j: the tip node (60, 15) moves down the most of the loaded edge.
    tip = 60 + 61 * 15
    assert u[tip, 1] < 0 and abs(u[tip, 1]) == pytest.approx(np.abs(u[:, 1]).max(), rel=0.05)
    # The wall carries the load: reaction = -applied.
    assert a.reactions["wall"] == pytest.approx([0.0, 1.0], abs=1e-6)
    assert a.von_mises.shape == (nx * ny,)
    assert a.von_mises.max() == pytest.approx(cli["cases"][0]["max_von_mises"], rel=1e-12)


def test_from_dict_gives_the_files_problem(latch_coarse):
    import tomllib

    d = tomllib.loads(latch_coarse.read_text())
    p = feasible.Problem.from_dict(d, base=latch_coarse.parent)
    assert np.array_equal(p.prune().occupancy, feasible.Problem.load(latch_coarse).prune().occupancy)
    # to_toml round-trips.
    again = feasible.Problem.from_dict(tomllib.loads(p.to_toml()), base=latch_coarse.parent)
    assert again.to_toml() == p.to_toml()
    plan = p.plan()
    assert isinstance(plan, dict) and plan


def test_run_writes_the_clis_folder_and_returns_its_report(latch_fine, tmp_path):
    report = feasible.run(latch_fine, out=tmp_path / "run")
    assert (tmp_path / "run" / "index.html").is_file()
    assert report == json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["all_ok"] in (True, False) and report["designs"]


def test_explore_from_a_maximal_a_prune_folder_or_an_array_is_the_same_front(latch_fine, tmp_path):
    problem = feasible.Problem.load(latch_fine)
    plain = problem.explore().points["compliance"]
    m = problem.prune()
    run_cli("prune", latch_fine, "--out", tmp_path / "p")
    for start in [m, tmp_path / "p", str(tmp_path / "p"), m.occupancy]:
        assert np.array_equal(problem.explore(start=start).points["compliance"], plain), type(start)
    # Another start gives another front: the comparison can fail.
    fewer = m.occupancy.copy()
    fewer[int(0.45 * fewer.shape[0]):] = False  # beyond x = 27 mm, past the pin's load
    assert fewer.sum() < m.occupancy.sum()
    other = problem.explore(start=fewer).points["compliance"]
    assert len(other) != len(plain) or not np.array_equal(other, plain)

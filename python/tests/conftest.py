"""Shared fixtures: the repository, the `feasible` CLI to compare with, small problem files."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "data"


def cli_path() -> Path:
    """The CLI binary: $FEASIBLE_CLI, else target/release/feasible, else target/debug/feasible."""
    env = os.environ.get("FEASIBLE_CLI")
    candidates = [Path(env)] if env else []
    candidates += [REPO / "target" / "release" / "feasible", REPO / "target" / "debug" / "feasible"]
    for c in candidates:
        if c.is_file():
            return c
    pytest.fail(
        "no feasible binary: run `cargo build --release --bin feasible` (or set FEASIBLE_CLI); "
        ".ci/test builds it"
    )


def run_cli(*args, check=True):
    """Run the CLI quietly; returns the CompletedProcess (stdout, stderr as text)."""
    p = subprocess.run([str(cli_path()), "-q", *map(str, args)], capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"feasible {' '.join(map(str, args))} failed:\n{p.stderr}")
    return p


def latch_problem(folder: Path, voxel: float) -> Path:
    """data/latch2d.toml at another voxel, written into `folder` with its envelope."""
    text = (DATA / "latch2d.toml").read_text()
    assert "voxel = 0.25" in text
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "latch2d.toml").write_text(text.replace("voxel = 0.25", f"voxel = {voxel}"))
    shutil.copy(DATA / "latch2d.obj", folder / "latch2d.obj")
    return folder / "latch2d.toml"


@pytest.fixture(scope="session")
def latch_coarse(tmp_path_factory) -> Path:
    """The 2D latch at voxel 1 mm (2 400 cells): prune, explore and check in well under a second."""
    return latch_problem(tmp_path_factory.mktemp("latch1"), 1.0)


@pytest.fixture(scope="session")
def latch_fine(tmp_path_factory) -> Path:
    """The 2D latch at voxel 0.5 mm (9 600 cells): an exploration of several seconds."""
    return latch_problem(tmp_path_factory.mktemp("latch05"), 0.5)

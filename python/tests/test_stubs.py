"""The stubs (feasible/__init__.pyi) match the module (mypy.stubtest) and everything has a docstring."""

import inspect
import subprocess
import sys

import feasible


def test_stubtest_finds_no_mismatch():
    p = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "feasible"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stdout + p.stderr


def test_every_public_item_has_a_docstring():
    missing = []
    for name in feasible.__all__:
        obj = getattr(feasible, name)
        if name.startswith("__"):
            continue
        if not (obj.__doc__ or "").strip():
            missing.append(name)
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if not (getattr(member, "__doc__", None) or "").strip():
                    missing.append(f"{name}.{attr}")
    assert not missing, missing

"""Ctrl-C (SIGINT from a timer) during an exploration; progress callbacks; the GIL released."""

import os
import signal
import threading
import time

import numpy as np
import pytest

import feasible
from conftest import DATA, latch_problem


@pytest.fixture
def python_sigint():
    """Python's own SIGINT handler, as in a terminal or a notebook, for the test's duration. A
    process started in the background by a non-interactive shell inherits SIGINT ignored, and
    Python then installs no handler, so the signal would do nothing (CI may start us so)."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def interrupter(delay, start_phase):
    """A progress callable that sends SIGINT `delay` s after the first step of `start_phase`."""
    state = {"seen": [], "timer": None, "fired": None}

    def fire():
        state["fired"] = time.perf_counter()
        os.kill(os.getpid(), signal.SIGINT)

    def progress(phase, fraction):
        state["seen"].append((phase, fraction))
        if phase == start_phase and state["timer"] is None:
            state["timer"] = threading.Timer(delay, fire)
            state["timer"].start()

    return progress, state


def test_sigint_during_explore_raises_keyboard_interrupt_within_a_second(tmp_path, python_sigint):
    # The latch at half the built-in voxel (154k cells): its exploration takes 20-40 s here (the
    # built-in one now finishes in under a second, before the signal).
    problem = feasible.Problem.load(latch_problem(tmp_path / "problem", 0.125))
    progress, state = interrupter(0.5, "explore")
    with pytest.raises(KeyboardInterrupt):
        problem.explore(progress=progress)
    t1 = time.perf_counter()
    state["timer"].cancel()
    assert state["fired"] is not None, "the exploration finished before the signal"
    assert t1 - state["fired"] < 1.0
    # It was stopped mid-trace: the explore phase had begun and not finished.
    explore = [f for phase, f in state["seen"] if phase == "explore"]
    assert explore and max(explore) < 1.0


def test_progress_reports_phases_in_order_and_ends_at_one(latch_fine):
    seen = []
    front = feasible.Problem.load(latch_fine).explore(progress=lambda p, f: seen.append((p, f)))
    phases = [p for p, _ in seen]
    assert phases[0] == "prune" and phases[-1] == "explore"
    assert phases.index("explore") > max(i for i, p in enumerate(phases) if p == "prune")
    fr = [f for p, f in seen if p == "explore"]
    assert fr[-1] == 1.0 and all(0.0 <= f <= 1.0 for f in fr)
    assert len(fr) > len(front) and len(set(fr)) > 2


def test_an_exception_in_the_progress_callback_stops_the_call_and_propagates(latch_coarse):
    calls = []

    def stop(phase, fraction):
        calls.append(phase)
        if phase == "explore":
            raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        feasible.Problem.load(latch_coarse).explore(progress=stop)
    assert calls.count("explore") == 1
    with pytest.raises(ZeroDivisionError):
        feasible.Problem.load(latch_coarse).prune(progress=lambda p, f: 1 / 0)


def test_long_calls_release_the_gil():
    """A Python thread keeps ticking while Mesh.contains runs (a call with no step callback, so
    without releasing the GIL the thread would not tick at all during it)."""
    mesh = feasible.Mesh.load(DATA / "meshes" / "stanford-bunny.obj")
    V = mesh.vertices
    Q = np.random.default_rng(3).uniform(V.min(axis=0), V.max(axis=0), size=(3_000_000, 3))
    mesh.contains(Q[:10])  # build the index first: time the query alone
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.005)

    t = threading.Thread(target=count)
    t.start()
    time.sleep(0.05)
    t0 = time.perf_counter()
    mesh.contains(Q)
    t1 = time.perf_counter()
    stop.set()
    t.join()
    during = [x for x in ticks if t0 < x < t1]
    assert t1 - t0 > 0.05, "the call is too short to tell"
    assert len(during) >= max(3, 0.2 * (t1 - t0) / 0.005), (len(during), t1 - t0)


def test_sigint_during_run_leaves_no_output_folder(tmp_path, python_sigint):
    problem = latch_problem(tmp_path / "problem", 0.125)
    out = tmp_path / "out" / "latch"
    out.parent.mkdir()
    progress, state = interrupter(0.5, "explore")
    with pytest.raises(KeyboardInterrupt):
        feasible.run(problem, out=out, progress=progress)
    t1 = time.perf_counter()
    state["timer"].cancel()
    assert state["fired"] is not None and t1 - state["fired"] < 1.0
    phases = {p for p, _ in state["seen"]}
    assert "prune" in phases and "check" not in phases
    assert not out.exists()
    assert list(out.parent.iterdir()) == []  # no .latch.partial either

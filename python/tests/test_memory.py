"""Memory does not grow over 200 repeated prune calls."""

import gc
import os

import feasible


def rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_memory_does_not_grow_over_200_prune_calls(latch_coarse):
    problem = feasible.Problem.load(latch_coarse)

    def prune_and_touch():
        m = problem.prune()
        _ = m.occupancy, m.report, m.grid, m.mesh().vertices
        return m.volume

    for _ in range(20):  # warm up allocator pools
        prune_and_touch()
    gc.collect()
    before = rss_bytes()
    volumes = {prune_and_touch() for _ in range(200)}
    gc.collect()
    growth = rss_bytes() - before
    assert len(volumes) == 1
    # One prune result (cells, report, surface) holds ~60 kB: 50 kept results grow RSS by 3 MiB,
    # so a leak of one per call would be ~12 MiB over 200 calls.
    assert growth < 8 * 2**20, f"RSS grew by {growth / 2**20:.1f} MiB over 200 prunes"

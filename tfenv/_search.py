"""Interval search on a sorted grid, shared by the thrust table, the terrain and the optimizer."""

from __future__ import annotations

from tfenv._jit import njit

__all__ = ["find_interval"]


@njit(nrt=False)
def find_interval(grid, x, lo, hi):
    """The largest i in [lo, hi - 1] with grid[i] <= x, for grid[lo] <= x and x < grid[hi] or
    hi = n - 1 (binary search): the interval of a sorted grid that holds x."""
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if grid[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo

"""Grids of the normalised path parameter sigma = (s - s_0) / L in [0, 1].

A grid is a sorted array (N+1,) of sigma with 0 and 1 at its ends, N stages. Here: the pilot grids
(uniform inside each knot interval), their bisection and coarsening, the path's knots added to a grid (core.jerk
uses it), and a grid from a request's ``gridpoints``.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInput
from ..paths import JointPath


def pilot_grid(knots: np.ndarray, stages: int) -> np.ndarray:
    """About ``stages`` stages, uniform inside each knot interval, at least one per interval.

    ``knots`` (K,) are the path's knots in sigma, 0 first and 1 last; every one is a grid point.
    """
    pieces = np.maximum(1, np.round(stages * np.diff(knots)).astype(int))
    inner = [
        np.linspace(a, b, n, endpoint=False) for a, b, n in zip(knots[:-1], knots[1:], pieces, strict=True)
    ]
    return np.concatenate(inner + [np.array([1.0])])


def bisect(grid: np.ndarray) -> np.ndarray:
    """``grid`` (N+1,) with the midpoint of every stage added: (2N+1,), containing ``grid``."""
    return np.union1d(grid, grid[:-1] + 0.5 * np.diff(grid))


def coarsen(grid: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """``grid`` with every other point removed, its ends and the ``knots`` kept: about half the
    stages, the inverse of ``bisect`` on a grid that ``bisect`` made."""
    keep = np.zeros(grid.size, bool)
    keep[::2] = True
    keep[[0, -1]] = True
    keep |= np.isin(grid, knots)
    return grid[keep]


def with_knots(grid: np.ndarray, knots: np.ndarray, closeness: float = 0.3) -> np.ndarray:
    """``grid`` with the knots added, dropping grid points closer to a knot than ``closeness``
    times their stage. A sliver stage next to a knot reads its path acceleration as
    (x_{i+1} - x_i) / (2 h), which magnifies rounding and toppra's 1e-8 safety margin on x by
    1 / h: seen as 16% over an acceleration limit on a 200-waypoint path."""
    j = np.clip(np.searchsorted(grid, knots), 1, grid.size - 1)
    spacing = grid[j] - grid[j - 1]
    drop = np.zeros(grid.size, bool)
    drop[j - 1] |= (knots - grid[j - 1]) < closeness * spacing
    drop[j] |= (grid[j] - knots) < closeness * spacing
    drop[0] = drop[-1] = False
    return np.union1d(grid[~drop], knots)


def grid_from_request(path: JointPath, gridpoints) -> np.ndarray | None:
    """The grid in sigma of a request's ``gridpoints``: a number of uniform points, or strictly
    increasing path positions (user s units) from the start to the end of ``path``; None if not
    given. Raises ``InvalidInput`` (field ``gridpoints``) otherwise."""
    if gridpoints is None:
        return None
    if np.ndim(gridpoints) == 0:
        n = int(gridpoints)
        if n < 2:
            raise InvalidInput("gridpoints must be at least 2", field=("gridpoints",))
        return np.linspace(0.0, 1.0, n)
    s = np.asarray(gridpoints, float)
    s0, s1 = path.interval
    if s.ndim != 1 or s.size < 2 or not np.all(np.diff(s) > 0):
        raise InvalidInput("gridpoints must be strictly increasing path positions", field=("gridpoints",))
    if abs(s[0] - s0) > 1e-12 * max(1, abs(s0)) or abs(s[-1] - s1) > 1e-12 * max(1, abs(s1)):
        raise InvalidInput(
            f"gridpoints must start at {s0:g} and end at {s1:g}, the path's interval", field=("gridpoints",)
        )
    sigma = (s - s0) / path.length
    sigma[0], sigma[-1] = 0.0, 1.0
    return sigma

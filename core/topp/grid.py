"""Grids of the normalised path parameter sigma = (s - s_0) / L in [0, 1].

A grid is a sorted array (N+1,) of sigma with 0 and 1 at its ends, N stages. Here: the pilot grids
(uniform inside each knot interval) and their bisection, the error density of a solution on a grid,
a grid graded by that density, the path's knots added to a grid, and a grid from a request's
``gridpoints``. Squared speeds x are in sigma units ((1/s)^2).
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


def error_density(sigma: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Relative weight (N,) of each stage in the discretisation error of a solution on ``sigma``.

    A stage of length h loses time because its one constant path acceleration u_i must satisfy the
    limits at both of its ends while the continuous optimum varies by about |u_{i+1} - u_i| across
    it; the lost squared speed costs time in proportion to the stage's duration squared. Measured
    against a converged reference, ``|du| dt^2`` tracks where the error of coarse grids is made,
    including switches between limits (large |du|) and slow phases near rest (large dt).
    """
    ds = np.diff(sigma)
    sd = np.sqrt(x)
    dt = 2 * ds / (sd[:-1] + sd[1:])
    u = np.diff(x) / (2 * ds)
    du = np.zeros_like(ds)
    jumps = np.abs(np.diff(u))
    du[:-1] += 0.5 * jumps
    du[1:] += 0.5 * jumps
    return du * dt**2 / ds**2


def graded_grid(sigma: np.ndarray, k: np.ndarray, stages: int, floor: float = 0.2, cap: float = 50.0):
    """A grid of ``stages`` stages on [0, 1] whose density follows sqrt(k) (k per stage of ``sigma``).

    With an error of k(s) h^2 per stage of length h, density sqrt(k) minimises the total error for
    a given number of stages. The density is kept between ``floor`` and ``cap`` times uniform so
    that no region is left coarse on the strength of a coarse estimate. Returns the grid and the
    predicted error factor E with total error ~ E / stages.
    """
    ds = np.diff(sigma)
    rho = np.sqrt(np.maximum(k, 0.0))
    total = float((rho * ds).sum())
    rho = np.ones_like(ds) if total <= 0 else rho / total
    rho = np.clip(rho, floor, cap)
    rho /= (rho * ds).sum()
    cdf = np.concatenate(([0.0], np.cumsum(rho * ds)))
    grid = np.interp(np.linspace(0.0, 1.0, stages + 1), cdf, sigma)
    grid[0], grid[-1] = 0.0, 1.0
    return np.unique(grid), float((k / rho * ds).sum())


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

"""Grids in r (the chord length along the path, 0..R) for the jerk-limited minimum time.

A grid follows a reference timing t(r) (TOPP-RA's, then a coarser solve's): its nodes are
equally spaced in that time, so stages last about equally long wherever the motion is slow or
fast (``timed_grid``). Every break of the path (where q''' jumps) is a node, and nodes closer to a
break than a third of their stage are dropped. At both ends the path acceleration is 0 and the
motion starts with a jerk ramp (at rest: the model's constant-jerk start, core.jerk.model), so
the first stages must be short against that ramp: they grow geometrically (ratio ``END_GROWTH``)
from ``END_FRACTION`` of the ramp's length, r_ramp = v a / j + a^3 / (6 j^2), v the end's path
speed, a and j the largest path acceleration and jerk the limits allow at the end
(min_j limit_j / |q'_j|), up to the grid's spacing, and at least ``END_FLOOR`` R
(at 1e8 rad/s^3 on a 1 rad path the ramp is 1e-16 rad, under the rounding of r near R; a first
stage of length d longer than its ramp costs ~ sqrt(d / a), 5e-6 of the duration at the floor).
"""

from __future__ import annotations

import numpy as np

from ..topp import with_knots

END_GROWTH = 1.25
END_FRACTION = 0.1
END_FLOOR = 1e-10
CLOSENESS = 1.0 / 3.0


def timed_grid(r_ref: np.ndarray, t_ref: np.ndarray, stages: int, breaks: np.ndarray,
               ramps: tuple[float | None, float | None]) -> np.ndarray:
    """About ``stages`` stages equally spaced in the reference time t_ref at r_ref (both (M,),
    increasing), with the ``breaks`` (r, both ends included) and, at the ends (``ramps``: the
    ramp length r_ramp at the start and at the end, None: none), geometric refinement. Returns
    the grid (N+1,) from 0 to R."""
    R = float(breaks[-1])
    t = np.linspace(t_ref[0], t_ref[-1], stages + 1)
    grid = np.interp(t, t_ref, r_ref)
    grid[0], grid[-1] = 0.0, R
    grid = np.unique(grid)
    extra = []
    for side, ramp in enumerate(ramps):
        if ramp is None:
            continue
        step = grid[1] - grid[0] if side == 0 else grid[-1] - grid[-2]
        d, pos, out = max(END_FRACTION * min(ramp, step), END_FLOOR * R), 0.0, []
        while pos + d < 0.5 * step:
            pos += d
            out.append(pos)
            d *= END_GROWTH
        extra.append(np.array(out) if side == 0 else R - np.array(out))
    grid = np.union1d(grid, np.concatenate(extra)) if extra else grid
    return with_breaks(grid, breaks)


def largest_within(r_ref: np.ndarray, t_ref: np.ndarray, cap: int, most: int, breaks: np.ndarray,
                   ramps: tuple[float | None, float | None]) -> int | None:
    """The largest ``stages`` (at most ``most``) whose ``timed_grid`` has at most ``cap`` stages;
    None when even one stage's has more (the breaks, and the nodes every grid has, are more than
    ``cap``: then no stage count the caller asks for fits). Bisection: a grid's size does not
    fall as ``stages`` grows (its timed nodes are a superset's at most a few nodes off)."""

    def size(n: int) -> int:
        return timed_grid(r_ref, t_ref, n, breaks, ramps).size - 1

    if most < 1 or size(1) > cap:
        return None
    lo, hi = 1, most  # size(lo) <= cap
    if size(hi) <= cap:
        return hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if size(mid) <= cap else (lo, mid)
    return lo


def with_breaks(grid: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """``grid`` with the ``breaks`` added, dropping nodes closer to a break than ``CLOSENESS`` of
    their stage (a sliver stage is a needless stage): core.topp's ``with_knots``."""
    return with_knots(grid, breaks, CLOSENESS)


def coarse(grid: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """Every other node of ``grid``, the breaks and both ends kept: about half the stages, a
    subset of the same grid family (the coarse solve of the accuracy estimate)."""
    keep = np.zeros(grid.size, bool)
    keep[::2] = True
    keep[-1] = True
    keep |= np.isin(grid, breaks)
    return grid[keep]


def ramp_length(dq: np.ndarray, acceleration, jerk, speed: float = 0.0) -> float:
    """r_ramp = v a / j + a^3 / (6 j^2) at an end with q' = dq (n,) per unit r, path speed v
    (``speed``, r units) and path acceleration 0 there: the distance a jerk ramp to the largest
    path acceleration covers (a = min_j A_j / |q'_j|, j likewise). At rest (v = 0) the stage
    from the end is the model's exact constant-jerk start; at a slow moving end the motion is
    nearly that ramp too, and its stages must be as short (a first stage of ``step`` from a speed
    of 1e-9 is a poor read of its acceleration, and the LP can be infeasible)."""
    with np.errstate(divide="ignore"):
        a = np.min(acceleration / np.abs(dq)) if acceleration is not None else np.inf
        j = np.min(jerk / np.abs(dq))
    if not np.isfinite(a):
        a = j ** (2 / 3)  # no acceleration limit: the scale of a unit-length jerk motion
    return float(speed * a / j + a**3 / (6 * j**2))

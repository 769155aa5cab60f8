"""The adaptive grid: how many stages, and where, for a duration within a tolerance of the optimum.

The duration on a uniform grid of N stages exceeds the true minimum time by roughly C / N (first
order). ``adaptive`` measures C with two coarse pilots, grades a grid by where the pilot's error is
made (core.topp.grid.error_density, graded_grid) and confirms the accuracy by solving that grid
with a quarter and all of its stages; ``first_order_error`` is the estimate from two solves.
``repair_stages`` then bisects the stages whose interior breaks a limit. Both solve through one
``GridSolver`` (core.topp.passes), whose record of solves the estimates are read from. Tolerances
are relative excesses of the duration (dimensionless); grids are sigma in [0, 1], x = sigma_dot^2.
"""

from __future__ import annotations

import numpy as np

from .grid import bisect, error_density, graded_grid, pilot_grid, with_knots
from .passes import GridSolver, stage_excess

DEFAULT_TOLERANCE = 5e-4  # target relative excess of the duration over the true minimum
PILOT_STAGES = 200
AIM = 0.5  # the graded grid is sized for AIM x tolerance ...
ACCEPT = 0.9  # ... and accepted when the measured estimate is below ACCEPT x tolerance
CHECK_RATIO = 4  # the accuracy check solves the graded grid with 1 / CHECK_RATIO of its stages
MAX_STAGES = 20_000
AGREE = 0.1  # two solves this close (x the accepted excess) agree, whichever is faster
MAX_REPAIRS = 6  # rounds of splitting stages whose interior breaks a limit ...
REPAIR_TOLERANCE = 5e-4  # ... by more than this (half of core.verify's tolerance)


def first_order_error(t_coarse: float, n_coarse: int, t_fine: float, n_fine: int) -> float:
    """Relative excess of the finer of two solves, if T(N) = T* + C / N; NaN if T grew with N.

    ``t_coarse`` / ``t_fine``: durations (s) of solves on ``n_coarse`` < ``n_fine`` stages.
    """
    drop = (t_coarse - t_fine) / t_fine
    if drop < -1e-7:  # finer and slower beyond rounding: not in the first-order regime, no estimate
        return float("nan")
    return max(drop, 0.0) / (n_fine / n_coarse - 1.0)


def _last_error(solver: GridSolver, accept: float) -> float:
    """``first_order_error`` of the solver's last solve against the one before it; where the finer
    was slower but by less than AGREE x ``accept`` (toppra's safeguards, TINY per stage, make a
    straight line 1e-5 slower at 6400 stages than at 100), the two agree: their difference."""
    (n_coarse, t_coarse), (n_fine, t_fine) = solver.iterations[-2:]
    error = first_order_error(t_coarse, n_coarse - 1, t_fine, n_fine - 1)
    change = abs(t_coarse - t_fine) / t_fine
    return change if np.isnan(error) and change <= AGREE * accept else error


def adaptive(solver: GridSolver, tolerance: float, max_stages: int, knots: np.ndarray):
    """Pilot solves, then graded grids refined until their measured error is below ``tolerance``.

    Two pilots, uniform within each knot interval with N/2 and N stages (the finer bisects the
    coarser), measure the first-order discretisation error e(N) ~ C / N by their difference;
    ``error_density`` of the finer pilot says where that error is made. The graded grid follows
    that density with the number of stages predicted to reach ``tolerance``; it is solved with a
    quarter and with all of its stages, and their difference, the same first-order estimate, must
    confirm the prediction. Otherwise the stages grow as the measured error says and the estimate
    is repeated against the previous grid; a pair of solves whose duration grew with the number of
    stages gives no estimate and doubles the stages. Every grid contains the path's knots, where
    the third derivative of the spline jumps. ``solver`` solves the run and records the solves,
    ``max_stages`` caps the stages, ``knots`` (K,) are the path's knots in sigma. Returns (grid
    (N+1,), squared speeds x (N+1,), estimated relative excess of the duration over the optimum,
    whether that estimate is within ``tolerance``).
    """
    accept = ACCEPT * tolerance
    coarse = pilot_grid(knots, PILOT_STAGES // 2)
    pilot = bisect(coarse)
    solver.solve(coarse)
    x_pilot = solver.solve(pilot)
    error = _last_error(solver, accept)
    while not np.isfinite(error) and 2 * (pilot.size - 1) <= max_stages:
        coarse, pilot = pilot, bisect(pilot)
        x_pilot = solver.solve(pilot)
        error = _last_error(solver, accept)
    if error <= accept or not np.isfinite(error):
        return pilot, x_pilot, error, bool(error <= accept)
    n_pilot = pilot.size - 1
    k = error_density(pilot, x_pilot)
    k *= error * n_pilot / max(float((k * np.diff(pilot)).sum()), 1e-300)  # uniform gives C / N
    _, factor = graded_grid(pilot, k, n_pilot)
    stages = int(np.clip(np.ceil(factor / (AIM * tolerance)), n_pilot, max_stages))
    stages += -stages % CHECK_RATIO  # so the check grid is a subset and its dynamics are reused
    previous = with_knots(graded_grid(pilot, k, stages // CHECK_RATIO)[0], knots)
    solver.solve(previous)
    while True:
        grid = with_knots(graded_grid(pilot, k, stages)[0], knots)
        x = solver.solve(grid)
        error = _last_error(solver, accept)
        if error <= accept or grid.size - 1 >= max_stages:
            return grid, x, error, bool(error <= accept)
        wanted = stages * error / (AIM * tolerance) if np.isfinite(error) else 2 * stages
        grown = int(min(max_stages, max(1.25 * stages, np.ceil(wanted))))
        previous, stages = grid, grown + (-grown % CHECK_RATIO)


def repair_stages(solver: GridSolver, sigma: np.ndarray, x: np.ndarray, max_stages: int,
                  rounds: int = MAX_REPAIRS):
    """Bisect the stages of a solution x (N+1,) on ``sigma`` whose interior breaks a limit by more
    than ``REPAIR_TOLERANCE`` (``stage_excess``), and their neighbours, and solve again; at most
    ``rounds`` rounds, and none that would exceed ``max_stages``. Returns (grid, x)."""
    for _ in range(rounds):
        over = stage_excess(solver.data, sigma, x) > REPAIR_TOLERANCE
        if not over.any() or sigma.size - 1 + over.sum() > max_stages:
            break
        # Bisect the stages that break a limit inside, and their neighbours.
        over[1:] |= over[:-1].copy()
        over[:-1] |= over[1:].copy()
        sigma = np.union1d(sigma, sigma[:-1][over] + 0.5 * np.diff(sigma)[over])
        x = solver.solve(sigma)
    return sigma, x

"""The adaptive grid: how many stages, and where, for a duration within a tolerance of the optimum.

``adaptive`` solves the run on a pilot grid (uniform inside each knot interval) and on its
bisections, one after the other, and reads the discretisation error of each solve off the drops of
the duration between them (``refinement_error``: with e(N) ~ C / N^p, the order p measured from
three successive solves, about 2 for the trapezoidal scheme on smooth stretches, 1 for the
Interpolation scheme). Once that error is within a few times the tolerance, ``repair_stages``
splits the stages whose interior breaks a limit, which a switch between limits needs several times
over, and ``coarsening_error`` estimates the repaired grid's own error from one solve with every
other point removed, and again. The repair removes most of the error of the switches, which the bisections
only halve (on the standard Panda path 1.3e-3 before it, 1.8e-4 after), so the estimate is of the
grid that is answered, not of the one before its repair. All solves go through one ``GridSolver``
(core.topp.passes), whose record of solves the estimates are read from. Tolerances are relative
excesses of the duration (dimensionless); grids are sigma in [0, 1], x = sigma_dot^2.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import ToppError
from .grid import bisect, coarsen, pilot_grid
from .passes import GridSolver, stage_excess

DEFAULT_TOLERANCE = 5e-4  # target relative excess of the duration over the true minimum
PILOT_STAGES = 200
PILOT_PER_INTERVAL = 3  # stages per knot interval below which a looser tolerance does not start coarser
ACCEPT = 0.9  # an estimate below ACCEPT x tolerance is accepted
MAX_STAGES = 80_000
AGREE = 0.1  # two solves this close (x the accepted excess) agree, whichever is faster
ORDER_RANGE = (0.5, 2.0)  # a measured order is used within these bounds (beyond 2: noise, not gain)
MAX_REPAIRS = 16  # rounds of splitting stages whose interior breaks a limit ...
REPAIR_TOLERANCE = 5e-4  # ... by more than this (half of core.verify's tolerance)
END_HALVINGS = 8  # of the first and last pilot stages
MAX_PIECES = 8  # a stage is split into at most this many in one round
UNCHANGED = 1e-6  # a stage whose x and u moved less than this (x their largest) keeps its excess
TRY_REPAIR = 4  # bisections stop once their error is within this x the accepted excess; then repair
MAX_DROP_RATIO = 32  # coarsening_error's second drop over its first: beyond, the first is chance


def refinement_error(durations: list[float], accept: float = 0.0) -> tuple[float, float]:
    """(relative excess of the last duration over the limit of the sequence, order used) for
    durations (s) of solves on grids each of which bisects the one before; NaN where the drops say
    nothing (one solve, or the last finer solve slower beyond ``AGREE`` x ``accept``).

    With e(N) ~ C / N^p, the last drop T_{-2} - T_{-1} = e_{-2} - e_{-1} is (2^p - 1) times the last
    solve's excess. p is the smaller of log2 of the ratios of the last three drops, at most 2: a
    feature the grid does not resolve yet (a short ramp inside the first stage) makes one ratio
    look like order 3.6 and then the next like 1; with fewer than three drops, p = 1 (first order,
    the larger estimate). Below ORDER_RANGE's floor the solves are not yet in their asymptotic
    regime and the estimate is made as if convergence were that slow; drops that grow or change
    sign give no estimate.
    """
    if len(durations) < 2:
        return float("nan"), float("nan")
    t_last = durations[-1]
    drops = -np.diff(durations[-4:]) / t_last
    drop = drops[-1]
    if drop < 0:  # finer and slower: toppra-style safeguards (TINY per stage) or no regime yet
        # Agreement needs a third solve whose drop to the second was as small: two solves alone
        # agreed at 7e-7 on a line 7e-5 above its optimum.
        agree = drops.size >= 2 and np.all(np.abs(drops[-2:]) <= AGREE * accept)
        return (float(np.abs(drops[-2:]).max()), float("nan")) if agree else (float("nan"), float("nan"))
    order = 1.0
    if drops.size == 3:
        if not np.all(drops > 0) or np.any(drops[:-1] < drops[1:]):
            return float("nan"), float("nan")  # the drops grow or change sign: not converging yet
        order = float(np.clip(np.log2(drops[:-1] / drops[1:]).min(), *ORDER_RANGE))
    return drop / (2.0**order - 1.0), order


class AdaptiveGrid(NamedTuple):
    """What ``adaptive`` ends with: the grid (N+1,), the squared speeds x (N+1,) and path
    accelerations u (N,) of its solve, the estimated relative excess of the duration over the
    optimum, whether that is within the tolerance, and the scheme of the grid's solve."""

    sigma: np.ndarray
    x: np.ndarray
    u: np.ndarray
    excess: float
    converged: bool
    scheme: str


def adaptive(solver: GridSolver, tolerance: float, max_stages: int, knots: np.ndarray) -> AdaptiveGrid:
    """Pilot solves and bisections, then the repair of their stages, until the repaired grid's
    ``coarsening_error`` is within ``tolerance``.

    The first grid has PILOT_STAGES / 2 stages (fewer for a tolerance looser than the default, on
    paths of few waypoints), uniform within each knot interval (every grid contains the path's
    knots, where the third derivative of the spline jumps), and its end stages halved END_HALVINGS
    times; each next grid bisects every stage of the one before, until ``refinement_error`` of
    the solves, or the last drop of the duration either way, is within TRY_REPAIR x ACCEPT x
    ``tolerance``. That grid's stages that break a limit inside are split (``repair_stages``) and
    the repaired grid's error estimated; while it is above ACCEPT x ``tolerance``, the next try is
    the bisection of the unrepaired grid with the repair's points added. Bisections stop at
    ``max_stages`` / 2 stages, a repair at ``max_stages``. ``solver`` solves the run and records the
    solves, ``knots`` (K,) are the path's knots in sigma.
    """
    accept = ACCEPT * tolerance
    # A looser tolerance starts coarser (the error falls about as 1 / N^2), down to an eighth, but
    # only while PILOT_PER_INTERVAL stages per knot interval remain; a path of more pieces than
    # PILOT_STAGES / (2 PILOT_PER_INTERVAL) starts where the default does. Coarser, two solves
    # agreed by chance (a 40-waypoint Panda path at 2e-3: 56 and 111 stages within 6.5e-3, both 23%
    # above the optimum), and the repair and estimates after them took 10,022 stages and 0.37 s,
    # where the default tolerance takes 4,545 and 0.14 s.
    first = max(PILOT_STAGES / 2 * np.sqrt(DEFAULT_TOLERANCE / tolerance), PILOT_PER_INTERVAL * (knots.size - 1))
    grid = pilot_grid(knots, int(np.clip(first, PILOT_STAGES / 8, PILOT_STAGES / 2)))
    # Stages halving towards both ends: from rest, a motion limited by speed alone (or nearly so)
    # jumps to its speed bound, and the end stages' 2 h / v of that jump was the whole error,
    # first order (a one-joint line with a velocity limit needed 3200 stages).
    h_start, h_end = grid[1] - grid[0], grid[-1] - grid[-2]
    halves = 0.5 ** np.arange(1, END_HALVINGS + 1)
    grid = np.union1d(grid, np.concatenate((h_start * halves, 1.0 - h_end * halves)))
    durations: list[float] = []
    while True:
        x, u = solver.solve(grid)
        if len(solver.schemes) > 1 and solver.schemes[-1] != solver.schemes[-2]:
            durations = []  # drops between the two schemes say nothing about either's error
        durations.append(solver.iterations[-1][1])
        error, _ = refinement_error(durations, accept)
        # Or the last two solves agree that closely either way: where finer grids are slower (the
        # coarser ones break limits inside their stages), the drops have no order to read, and a
        # blended planner path bisected to 15,000 stages before the repair that settles it.
        settled = len(durations) >= 2 and abs(durations[-1] - durations[-2]) <= TRY_REPAIR * accept * durations[-1]
        if error <= TRY_REPAIR * accept or settled or 2 * (grid.size - 1) > max_stages // 2:
            break
        grid = bisect(grid)
    while True:
        repaired, x, u = repair_stages(solver, grid, x, u, max_stages)
        scheme = solver.scheme
        error, no_better = coarsening_error(solver, repaired, knots, accept)
        following = np.union1d(bisect(grid), repaired)
        if error <= accept or no_better or following.size - 1 > max_stages // 2:
            return AdaptiveGrid(repaired, x, u, error, bool(error <= accept), scheme)
        grid = following
        x, u = solver.solve(grid)


def coarsening_error(solver: GridSolver, sigma: np.ndarray, knots: np.ndarray, accept: float) -> tuple[float, bool]:
    """Relative excess of the duration of the last solve, on ``sigma``, over the optimum, estimated
    from two more solves, on ``sigma`` with every other point removed and again (the ends and the
    ``knots`` kept): the first drop of the duration, relative, as if the error were first order (the
    switches' share is; the smooth stretches' is second order, so that this is 1.5-5x the excess
    on the Panda paths of tests/core/test_topp.py), or its geometric tail first / (ratio - 1) where
    the second drop is less than twice the first (the error falls more slowly than first order).
    The coarser grids keep the repair's refinement at a half and a quarter of its density, so the
    drops measure the repaired grid's own error.

    The second drop must be more than the first and at most MAX_DROP_RATIO times it: one pair of
    solves can agree by chance (a bang-bang line: 200 and 400 stages within 1e-8, both 1.5e-5
    above the optimum, 800 stages 3.8e-6). Where the finer grid is slower (its stages hold limits
    the coarser ones break inside), both drops must be within AGREE x ``accept``, as for
    ``refinement_error``. NaN where they are not, or a coarser grid has no solution or is solved by
    the other scheme (their durations differ by the schemes' errors, not by the grid's). With it,
    whether a finer grid would be slower still (then the answer is this grid's, converged or not).
    """
    scheme = solver.scheme
    durations = [solver.iterations[-1][1]]
    grid = sigma
    for _ in range(2):
        grid = coarsen(grid, knots)
        try:
            solver.solve(grid)
        except ToppError:
            return float("nan"), False
        if solver.scheme != scheme:
            return float("nan"), False
        durations.append(solver.iterations[-1][1])
    fine, half, quarter = durations
    first, second = (half - fine) / fine, (quarter - half) / fine
    if first < 0:
        if max(abs(first), abs(second)) <= AGREE * accept:
            return max(abs(first), abs(second)), False
        if second < 0:
            # Slower on every halving: the passes' safeguards (x lowered by 1e-8 per stage), whose
            # cost grows with the stages, outweigh the discretisation (a 1 mrad line: 2.2e-4 above
            # T* on 117 points, 3.8e-4 on 233, 5.7e-2 on 29697). About twice the first drop, and no
            # finer grid does better.
            return 2.0 * abs(first), True
        return float("nan"), False
    if not first < second <= MAX_DROP_RATIO * first:
        return float("nan"), False
    # Where the error falls by less than 2x per halving, the drops still to come add up to more than
    # the first: its geometric tail, first / (ratio - 1).
    return first * max(1.0, 1.0 / (second / first - 1.0)), False


def repair_stages(solver: GridSolver, sigma: np.ndarray, x: np.ndarray, u: np.ndarray, max_stages: int,
                  rounds: int = MAX_REPAIRS):
    """Bisect the stages of a solution x (N+1,), u (N,) on ``sigma`` whose interior breaks a limit
    by more than ``REPAIR_TOLERANCE`` (``stage_excess``), and their neighbours, and solve again; at
    most ``rounds`` rounds, and none that would exceed ``max_stages``. A switch between limits
    breaks them inside its stage in proportion to the stage's length, so it takes several rounds;
    each measures only the stages whose solution changed. Returns (grid, x, u)."""
    data = solver.data
    excess = stage_excess(data, sigma, x, u)
    for _ in range(rounds):
        over = ~(excess <= REPAIR_TOLERANCE)  # a NaN reading is not a pass
        if not over.any():
            break
        # Split the stages that break a limit inside, and their neighbours, into as many pieces as
        # the excess is over the tolerance (2 to MAX_PIECES): at a switch between limits the excess
        # is first order in the stage length, and the switch is as likely to sit in a neighbour
        # after the next solve.
        wanted = np.clip(np.ceil(np.nan_to_num(excess, nan=np.inf) / REPAIR_TOLERANCE), 2, MAX_PIECES).astype(int)
        pieces = np.where(over, wanted, 0)
        pieces[1:] = np.maximum(pieces[1:], pieces[:-1])
        pieces[:-1] = np.maximum(pieces[:-1], np.where(over, wanted, 0)[1:])
        if sigma.size - 1 + (pieces - 1).clip(0).sum() > max_stages:
            break
        split = pieces > 0
        frac = [np.arange(1, p) / p for p in pieces[split]]
        h = np.diff(sigma)
        inner = np.repeat(sigma[:-1][split], pieces[split] - 1) + np.repeat(h[split], pieces[split] - 1) * (
            np.concatenate(frac))
        finer = np.union1d(sigma, inner)
        x_new, u_new = solver.solve(finer)
        # A stage not split whose ends and start acceleration did not move keeps its excess.
        at = np.searchsorted(finer, sigma)
        kept = np.flatnonzero(~split)
        x_moved = np.abs(x_new[at] - x) > UNCHANGED * x.max()
        u_moved = np.abs(u_new[at[:-1]] - u) > UNCHANGED * np.abs(u).max()
        same = kept[~(x_moved[kept] | x_moved[kept + 1] | u_moved[kept])]
        known = np.full(finer.size - 1, np.nan)
        known[at[same]] = excess[same]
        todo = np.flatnonzero(np.isnan(known))
        known[todo] = stage_excess(data, finer, x_new, u_new, todo)
        sigma, x, u, excess = finer, x_new, u_new, known
    return sigma, x, u


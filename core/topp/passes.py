"""TOPP-RA's passes on a given grid, and what a solution on that grid does between its points.

``reachability_pass``: the backward pass (controllable sets K (N+1, 2) of x) and the greedy forward
pass (x (N+1,)) on toppra's seidel solver wrapper. ``solve_on_grid`` runs the Interpolation scheme
on a grid of sigma (N+1,) for a ``GridData``; ``GridSolver`` solves one corner-free run with its
boundary speeds, by the trapezoidal scheme (core.topp.stagewise) where it can and by Interpolation
where not, raises core's typed errors when there is no solution, and records each solve.
``stage_excess`` measures how far a solution breaks a limit inside its stages. x = sigma_dot^2 and
u = sigma_ddot in sigma units unless said otherwise; toppra sees r = R sigma units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import INTERPOLATION_ERROR, DynamicsBetween
from ..trajectory import PathTiming, never_ending
from ..verify import ratio_to_limit
from . import stagewise
from .constraints import VELOCITY_SUBSAMPLES, GridData, UnitPath, path_constraints
from .diagnose import check_moving, diagnose


def solve_on_grid(data: GridData, sigma: np.ndarray, x_start: float, x_end: float, compiled: bool = True):
    """Squared speeds x (N+1,) in sigma units on grid ``sigma``, or None if it fails, and the
    controllable sets K (N+1, 2) in sigma units (NaN from the stage where the backward pass failed).

    The compiled passes (core.topp.stagewise) where they are built and ``compiled``, else toppra's
    seidel wrapper on ``path_constraints`` with ``reachability_pass``: the same steps on the same LPs.
    """
    if compiled and stagewise.available():
        return stagewise.compiled_pass(data, sigma, x_start, x_end)
    from toppra.solverwrapper.cy_seidel_solverwrapper import seidelWrapper

    data.at(sigma)
    R = data.R
    solver = seidelWrapper(path_constraints(data), UnitPath(data.path.dof, R), R * sigma, solve_lp1d=True)
    x, K = reachability_pass(solver, x_start * R**2, x_end * R**2)
    return (None if x is None else x / R**2), K / R**2


def reachability_pass(solver, x_start: float, x_end: float):
    """TOPP-RA's two passes on toppra's stage-wise LP solver: controllable sets, then greedy forward.

    The same steps, constants and safeguards as toppra's
    ``ReachabilityAlgorithm.compute_parameterization`` with ``TOPPRA._forward_step`` (the result
    agrees to rounding, see tests/core/test_topp.py), without its per-stage Python overhead
    (array allocations, logging checks), which is about three quarters of its run time: the
    seidel LPs themselves take ~4 us per stage. Returns (x (N+1,), K (N+1, 2)), or (None, K).
    """
    from toppra.constants import MAX_TRIES, SMALL, TINY

    n_stages = solver.get_no_stages()
    deltas = solver.get_deltas()
    n_vars = solver.get_no_vars()
    solve = solver.solve_stagewise_optim
    nan = np.nan
    g_upper = np.zeros(n_vars)
    g_upper[0], g_upper[1] = 1e-9, -1.0
    g_lower = -g_upper
    K = np.zeros((n_stages + 1, 2))
    K[n_stages] = x_end, x_end
    solver.setup_solver()
    try:
        for i in range(n_stages - 1, -1, -1):
            k_min, k_max = K[i + 1, 0], K[i + 1, 1]
            x_max = solve(i, None, g_upper, nan, nan, k_min, k_max)[1]
            x_min = solve(i, None, g_lower, nan, nan, k_min, k_max)[1]
            if x_max != x_max or x_min != x_min:  # NaN: not controllable from here
                K[i] = nan
                return None, K
            K[i, 0], K[i, 1] = (x_min if x_min > 0 else 0.0), x_max
        if x_start + SMALL < K[0, 0] or K[0, 1] + SMALL < x_start:
            return None, K
        xs = np.empty(n_stages + 1)
        xs[0] = x_start
        g_forward = np.zeros(n_vars)
        g_forward[1] = -1.0
        tries, i = 0, 0
        while i < n_stages:
            g_forward[0] = -2.0 * deltas[i]
            u = solve(i, None, g_forward, xs[i], xs[i], K[i + 1, 0], K[i + 1, 1])[0]
            if u != u:  # slightly infeasible by rounding: retry from a slightly lower speed
                if tries < MAX_TRIES:
                    xs[i] = max(xs[i] - TINY, 0.999 * xs[i])
                    tries += 1
                    continue
                return None, K
            tries = 0
            x_next = xs[i] + 2.0 * deltas[i] * u
            x_next = max(x_next - TINY, 0.9999 * x_next)
            xs[i + 1] = min(K[i + 1, 1], max(K[i + 1, 0], x_next))
            i += 1
    finally:
        solver.close_solver()
    return xs, K


class GridSolver:
    """Solves one corner-free run on any grid, and records every solve.

    Holds the run's ``GridData`` (reused across grids) and its boundary speeds: ``sd_start`` /
    ``sd_end`` as the caller gave them (ds/dt, user s units per second), ``x_start`` / ``x_end``
    their squares in sigma units. ``iterations`` lists (grid points, duration in s) of every
    successful ``solve``, in order, and ``schemes`` the discretisation of each; the adaptive
    refinement reads its accuracy off the last few of one scheme.
    """

    def __init__(self, data: GridData, x_start: float, x_end: float, sd_start: float, sd_end: float) -> None:
        self.data = data
        self.x_start, self.x_end = x_start, x_end
        self.sd_start, self.sd_end = sd_start, sd_end
        self._iterations: list[tuple[int, float]] = []
        self.schemes: list[str] = []  # of each solve: "trapezoidal" or "interpolation"

    @property
    def iterations(self) -> list[tuple[int, float]]:
        return list(self._iterations)

    def solve(self, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Squared speeds x (N+1,) and the path acceleration at each stage's start u (N,), in sigma
        units, on grid ``sigma`` (N+1,): the trapezoidal scheme (core.topp.stagewise) where the
        compiled passes are built; where they are not, or the scheme finds no solution (its limits
        hold at the grid points with a linear u, a slightly different set from the Interpolation
        scheme's), the Interpolation scheme, read with constant u per stage.

        Raises the most specific ``Infeasible`` (or ``InvalidInput`` for a grid that cannot move)
        there is, or ``SolverFailed``, when neither finds a solution.
        """
        data = self.data
        found = stagewise.compiled_trapezoid(data, sigma, self.x_start, self.x_end) if stagewise.available() else None
        if found is not None:
            x, u = found
            u = _without_stops(sigma, x, u)
            scheme = "trapezoidal"
        else:
            scheme = "interpolation"
            x, K = solve_on_grid(data, sigma, self.x_start, self.x_end)
            if x is None:
                constraints = path_constraints(data)
                raise diagnose(data, constraints, K, sigma, self.x_start, self.x_end, self.sd_start, self.sd_end)
            u = np.diff(x) / (2.0 * np.diff(sigma))
        check_moving(data, sigma, x)
        self._iterations.append((sigma.size, PathTiming(sigma, x, u).duration))
        self.schemes.append(scheme)
        return x, u

    @property
    def scheme(self) -> str:
        """The discretisation of the last solve."""
        return self.schemes[-1]


def _without_stops(sigma: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``u`` with the constant reading on the stages where the linear one would not get through in
    finite time (``never_ending``), and where an end at rest has a path acceleration below half the
    constant reading's (the motion crawls into or out of rest: 3 grid points on a long path braked
    with u = -8e-9 at the last, 4.5x too slow). The constant reading always gets through."""
    h = np.diff(sigma)
    mean = np.diff(x) / (2.0 * h)
    u_end = 2.0 * mean - u
    flat = ((x[:-1] == 0) & (u < 0.5 * mean)) | ((x[1:] == 0) & (u_end > 0.5 * mean))
    return np.where(never_ending(h, x, u) | flat, mean, u)


def stage_excess(data: GridData, sigma: np.ndarray, x: np.ndarray, u: np.ndarray,
                 stages: np.ndarray | None = None) -> np.ndarray:
    """Largest |value| / limit - 1 inside each stage of a solution x (N+1,), u (N,) (the path
    acceleration at each stage's start, linear in s up to the end's, see core.trajectory.PathTiming)
    on ``sigma``: (N,), or for the stage indices ``stages`` only (K,).

    Both schemes hold acceleration and torque limits at the grid points (for the point's own u; a
    stage that takes the constant reading ends with another), and bound joint speeds at interior
    points; in between, the values follow the path's curvature, and on stages
    where that changes fast (dense or noisy waypoints, a joint turning, a switch between limits,
    where the trapezoidal scheme's linear u crosses from one bound to the other) they overshoot.
    Measured here with the stage's exact x(s) and u(s): acceleration at 1/4, 1/2 and 3/4 of the
    stage (its peak need not be in the middle: a sharp bend of a task-space path's joint spline put
    it 0.7% over with the middle 10% under), at the vertex of the quadratic through those three and
    at both ends, plus that quadratic's miss at the ends;
    torque at both ends (with the stage's own u, which differs from the next stage's where a stage
    takes the constant reading), at 1/3, 1/2 and 2/3 and at the predicted peak, plus the miss of the
    cubic through the ends and thirds at the middle (``_torque_ratio``); both at
    every path knot inside a stage (a caller's grid need not contain them; there the third
    derivative of the spline jumps and the torque has a kink, its peak: 0.11% over on a UR10
    planner path where the quarters read 0.047%); and speed halfway between the points the solve
    bounds it at.
    """
    stages = np.arange(sigma.size - 1) if stages is None else np.asarray(stages, int)
    lo, hi = sigma[stages], sigma[stages + 1]
    h = hi - lo
    x0, u0 = x[stages], u[stages]
    k = ((x[stages + 1] - x0) / h - 2.0 * u0) / h  # du/dsigma on each stage
    n = stages.size
    limits = data.limits
    if n == 0:
        return np.zeros(0)

    read = _Stages(lo, h, x0, u0, k)
    worst = np.zeros(n)
    if data.speed_limited:
        frac = (np.arange(VELOCITY_SUBSAMPLES + 1) + 0.5) / (VELOCITY_SUBSAMPLES + 1)
        j, at = read.spread(frac)
        s_at = data.s0 + data.length * at
        dq_at = data.path(s_at, 1) * data.length
        with np.errstate(divide="ignore", invalid="ignore"):
            # sqrt(x / x_max) is the largest speed ratio of the joints and the frame
            ratio = np.sqrt(np.maximum(read.state(j, at)[0], 0.0) / data.speed_x_bound(s_at, dq_at))
        worst = np.nan_to_num(ratio, nan=0.0).reshape(n, frac.size).max(axis=1)
    if limits.acceleration is None and limits.torque is None:
        return worst - 1.0
    knots = (data.path.breaks[1:-1] - data.s0) / data.length
    k_stage = np.clip(np.searchsorted(lo, knots, side="right") - 1, 0, n - 1)
    inside = (knots > lo[k_stage]) & (knots < hi[k_stage])
    if limits.acceleration is not None:
        # The quarters of every stage, then the knots inside.
        frac = np.array([0.25, 0.5, 0.75])
        stage, at = read.spread(frac)
        stage, at = np.concatenate((stage, k_stage[inside])), np.concatenate((at, knots[inside]))
        qdd = _accelerations(data, read, stage, at)
        # The acceleration's peak inside a stage: the vertex of the quadratic through its quarters,
        # for the joint it predicts nearest its limit, evaluated exactly (a caller's uniform grid of
        # 482 points on a 50-waypoint Panda path peaked at 0.9 of a stage, 0.14% over, unseen at the
        # quarters).
        vertex = _quadratic_vertices(qdd[: n * frac.size].reshape(n, frac.size, -1), limits.acceleration)
        peak = np.flatnonzero(np.isfinite(vertex))
        if peak.size:
            qdd = np.concatenate((qdd, _accelerations(data, read, peak, lo[peak] + h[peak] * vertex[peak])))
            stage = np.concatenate((stage, peak))
        # and both ends with the stage's own u (a stage that takes the constant reading ends with
        # another u than the next one starts with, so the solve's limits at the point do not cover it)
        ends, at = read.spread(np.array([0.0, 1.0]))
        at_ends = _accelerations(data, read, ends, at)
        qdd, stage = np.concatenate((qdd, at_ends)), np.concatenate((stage, ends))
        np.maximum.at(worst, stage, np.max(ratio_to_limit(qdd, limits.acceleration), axis=1))
        # The quadratic's miss at the ends, where it is known, is added: a stage too long for the
        # quarters to describe (one per knot interval of a 6-waypoint Panda path, 2.3% over unseen)
        # reads as over its limit and is split.
        f1, f2, f3 = (qdd[j : n * frac.size : frac.size] for j in range(3))
        predicted = np.stack((3 * f1 - 3 * f2 + f3, f1 - 3 * f2 + 3 * f3), axis=1)  # at 0 and 1
        miss = ratio_to_limit(predicted - at_ends.reshape(n, 2, -1), limits.acceleration)
        worst += np.max(miss, axis=(1, 2))
    if limits.torque is not None:
        np.maximum(worst, _torque_ratio(data, sigma, stages, x, read, k_stage[inside], knots[inside]), out=worst)
    return worst - 1.0


PEAK_MARGIN = 0.05  # a torque peak predicted this far (relative) below its limit is not evaluated
THIRDS = np.linalg.inv(np.vander(np.arange(4) / 3.0, 4, increasing=True))  # values at 0, 1/3, 2/3, 1 -> cubic


def _torque_ratio(data: GridData, sigma: np.ndarray, stages: np.ndarray, x: np.ndarray, read: _Stages,
                  knot_stages: np.ndarray, knot_at: np.ndarray) -> np.ndarray:
    """The largest torque ratio |tau| / limit inside each selected stage (``stage_excess``), with
    the error of the reading added where it can be measured.

    At the stage's ends the torque is m u + c x + g from the grid points' path dynamics (each with
    the stage's own u there: u steps where a stage takes the constant reading), at 1/3, 1/2 and 2/3
    the same with m, c, g interpolated from the grid points (``DynamicsBetween``) where the
    interpolation's estimated error is within INTERPOLATION_ERROR of the limits (it is added to the
    ratio), else one RNEA of the joint state each. The cubic through the ends and thirds predicts
    each joint's peaks (``_cubic_peaks``), and the one predicted nearest its limit is evaluated,
    the same way, where it lies inside the stage within PEAK_MARGIN of the limit; so is every path
    knot inside a stage, by RNEA (there the torque has a kink). The cubic's miss at the middle is
    added to the stage's ratio: a stage too long for four points to describe (a caller's 3-point
    grid on a Panda path: 0.70, 0.72, 0.34, 1.0 at the ends and thirds, the peak 1.21 at 0.91) reads
    as over its limit and is split.
    The quarters alone took three RNEA per stage and missed one or two breaches per grid."""
    limit = data.limits.torque
    data.at(sigma)  # the path dynamics of its grid points
    m, c, g = data.dyn
    lo, h = read.lo, read.h
    u_end = read.u0 + read.k * h
    start = m[stages] * read.u0[:, None] + c[stages] * x[stages][:, None] + g[stages]
    end = m[stages + 1] * u_end[:, None] + c[stages + 1] * x[stages + 1][:, None] + g[stages + 1]
    n = stages.size
    # Inside the stages by interpolated path dynamics where their error is known to be small, else RNEA.
    between = DynamicsBetween(sigma, data.dyn, (data.path.breaks - data.s0) / data.length, stages)
    vertex = np.clip(np.where(read.k < 0, -read.u0 / np.where(read.k < 0, read.k, -1.0), 0.0), 0.0, h)
    x_max = np.maximum(np.maximum(x[stages], x[stages + 1]), read.x0 + 2.0 * read.u0 * vertex + read.k * vertex**2)
    error = np.max(ratio_to_limit(between.error(np.maximum(np.abs(read.u0), np.abs(u_end)), x_max), limit), axis=1)
    interpolated = between.usable & (error <= INTERPOLATION_ERROR)
    error[~interpolated] = 0.0

    def torques(stage: np.ndarray, at: np.ndarray) -> np.ndarray:  # at sigma ``at`` inside the stages ``stage``
        tau = np.empty((stage.size, limit.size))
        by_value = interpolated[stage]
        if by_value.any():
            tau[by_value] = between.torques(stage[by_value], at[by_value], *read.state(stage[by_value], at[by_value]))
        if not by_value.all():
            tau[~by_value] = _torques(data, read, stage[~by_value], at[~by_value])
        return tau

    inner = torques(*read.spread(np.array([1 / 3, 0.5, 2 / 3]))).reshape(n, 3, -1)
    values = np.concatenate((start[:, None], inner[:, [0, 2]], end[:, None]), axis=1)  # (n, 4, joints)
    c0, c1, c2, c3 = np.einsum("ij,njk->ink", THIRDS, values)
    miss = np.max(ratio_to_limit(c0 + c1 / 2 + c2 / 4 + c3 / 8 - inner[:, 1], limit), axis=1)
    worst = np.maximum(np.max(ratio_to_limit(values, limit), axis=(1, 2)),
                       np.max(ratio_to_limit(inner[:, 1], limit), axis=1))
    peak = _cubic_peaks(values, limit, floor=1.0 - PEAK_MARGIN - miss)
    at = np.flatnonzero(np.isfinite(peak))
    extra_at = np.concatenate((lo[at] + h[at] * peak[at], knot_at))
    extra_of = np.concatenate((at, knot_stages))
    if extra_of.size:
        np.maximum.at(worst, extra_of, np.max(ratio_to_limit(torques(extra_of, extra_at), limit), axis=1))
    return worst + miss + error


def _cubic_peaks(values: np.ndarray, limit: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Per stage, where in (0, 1) the cubic through ``values`` (N, 4, n) at 0, 1/3, 2/3 and 1 of the
    stage has the extreme (a root of its derivative) whose |value| / ``limit`` (n,) is largest over
    the joints; NaN where no joint has one inside, or none is predicted at the stage's ``floor``
    (N,) or above."""
    c0, c1, c2, c3 = np.einsum("ij,njk->ink", THIRDS, values)  # each (N, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.maximum(c2 * c2 - 3.0 * c1 * c3, 0.0))
        flat = np.abs(c3) <= 1e-12 * (np.abs(c1) + np.abs(c2) + 1e-300)
        critical = [np.where(flat, -c1 / (2.0 * c2), (-c2 + sign * root) / (3.0 * c3)) for sign in (1.0, -1.0)]
    best_at = np.full(values.shape[0], np.nan)
    best = np.full(values.shape[0], -np.inf)
    for t in critical:
        usable = np.isfinite(t) & (t > 0.0) & (t < 1.0)
        t = np.where(usable, t, 0.5)
        ratio = np.where(usable, np.abs(c0 + t * (c1 + t * (c2 + t * c3))) / limit, -np.inf)
        joint = np.argmax(ratio, axis=1)
        rows = np.arange(ratio.shape[0])
        better = ratio[rows, joint] > best
        best = np.where(better, ratio[rows, joint], best)
        best_at = np.where(better, t[rows, joint], best_at)
    return np.where(best >= floor, best_at, np.nan)


@dataclass(frozen=True)
class _Stages:
    """Some stages of a solution read as core.trajectory.PathTiming reads them: each stage's start
    ``lo`` and length ``h`` in sigma, x and u at its start, and u's slope ``k`` in sigma (each (K,))."""

    lo: np.ndarray
    h: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    k: np.ndarray

    def state(self, stage: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x and u at sigma ``at`` inside the stages ``stage`` (indices into these stages)."""
        d = at - self.lo[stage]
        return self.x0[stage] + 2.0 * self.u0[stage] * d + self.k[stage] * d**2, self.u0[stage] + self.k[stage] * d

    def spread(self, frac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(stage, sigma) at the fractions ``frac`` of every stage, stage by stage."""
        return np.repeat(np.arange(self.lo.size), frac.size), (self.lo[:, None] + self.h[:, None] * frac).ravel()


def _accelerations(data: GridData, read: _Stages, stage: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Joint accelerations (K, n) q' u + q'' x at sigma ``at`` (K,) inside the stages ``stage`` of ``read``."""
    x_at, u_at = read.state(stage, at)
    s_at = data.s0 + data.length * at
    return data.path(s_at, 1) * data.length * u_at[:, None] + data.path(s_at, 2) * data.length**2 * x_at[:, None]


def _torques(data: GridData, read: _Stages, stage: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Joint torques (K, n) by RNEA at sigma ``at`` (K,) inside the stages ``stage`` of ``read``."""
    x_at, u_at = read.state(stage, at)
    s_at = data.s0 + data.length * at
    dq = data.path(s_at, 1) * data.length  # once, for both qd and qdd
    qdd = dq * u_at[:, None] + data.path(s_at, 2) * data.length**2 * x_at[:, None]
    qd = dq * np.sqrt(np.maximum(x_at, 0.0))[:, None]
    return data.robot.inverse_dynamics(data.path(s_at, 0), qd, qdd)


def _quadratic_vertices(values: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Per stage, where in (0, 1) the quadratic through ``values`` (N, 3, n) at 1/4, 1/2, 3/4 of the
    stage peaks, for the joint whose peak |value| / ``limit`` (n,) it predicts largest; NaN where no
    joint's peak lies inside the stage off the quarters."""
    f1, f2, f3 = values[:, 0], values[:, 1], values[:, 2]
    curvature = f1 - 2.0 * f2 + f3
    with np.errstate(divide="ignore", invalid="ignore"):
        where = 0.5 + 0.25 * (f1 - f3) / (2.0 * curvature)
        peak = np.abs(f2 - (f3 - f1) ** 2 / (8.0 * curvature)) / limit
    usable = np.isfinite(where) & (where > 0.0) & (where < 1.0) & (np.abs(curvature) > 1e-12 * (1.0 + np.abs(f2)))
    peak = np.where(usable, peak, -np.inf)
    joint = np.argmax(peak, axis=1)
    rows = np.arange(values.shape[0])
    return np.where(np.isfinite(peak[rows, joint]), where[rows, joint], np.nan)

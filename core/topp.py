"""Minimum-time path parameterisation with TOPP-RA (toppra's seidel stage-wise solver).

Given a ``JointPath`` q(s), ``Limits`` (joint velocity, acceleration and, with a ``RobotModel``,
torque) and boundary path speeds, ``time_optimal`` returns the fastest ``PathTrajectory`` along the
path. Internally the path parameter is normalised, sigma = (s - s_0) / L in [0, 1], so the solver
sees the same conditioning whatever the user's knots; results are reported in the user's s units.

Discretisation: toppra's Interpolation scheme (each stage's constant path acceleration must satisfy
the constraints at both ends of the stage), which keeps the continuous motion within the limits
up to O(stage length^2); Collocation would exceed them by 8-70% between grid points. Constraint
coefficients are computed once per grid point, vectorised where possible, and reused when the grid
is refined:

- velocity:     x <= min_j (v_j / |q'_j|)^2 at the grid points  (x = s_dot^2), and inside each
                stage at interior fractions lambda: x + 2 lambda h u <= min_j (v_j / |q'_j|)^2
- acceleration: |q'_j u + q''_j x| <= a_j                        (u = s_ddot)
- torque:       |m_j u + c_j x + g_j| <= tau_j, with m, c, g the path-projected dynamics.
- frame speed:  with ``limits.cartesian`` (a core.cartesian.FrameSpeedLimit, on CartesianLimits),
                |J_v(q) q'| sqrt(x) <= v_lin and |J_w(q) q'| sqrt(x) <= w_max: bounds on x of the
                same kind as the joint velocity limits, at the grid points and inside the stages.

Corners: a path with corners (``JointPath.corner_knots``, where q' jumps) is solved one
corner-free run at a time, at rest at the corners; see ``time_optimal``.

Grid: the result on a uniform grid exceeds the true minimum time by roughly C / N. Instead of a
large uniform grid, ``time_optimal`` measures C with two coarse pilots, grades a grid by where the
pilot's error is made (``error_density``, ``graded_grid``) and confirms the accuracy by solving
that grid with a quarter and all of its stages; see ``_adaptive``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from .errors import Infeasible, InvalidInput, SolverFailed, ToppError
from .limits import Limits
from .paths import JointPath, chord_length_knots
from .trajectory import PathTiming, PathTrajectory

logger = logging.getLogger(__name__)

DEFAULT_TOLERANCE = 5e-4  # target relative excess of the duration over the true minimum
PILOT_STAGES = 200
AIM = 0.5  # the graded grid is sized for AIM x tolerance ...
ACCEPT = 0.9  # ... and accepted when the measured estimate is below ACCEPT x tolerance
CHECK_RATIO = 4  # the accuracy check solves the graded grid with 1 / CHECK_RATIO of its stages
MAX_STAGES = 20_000
MAX_REPAIRS = 6  # rounds of splitting stages whose interior breaks a limit ...
REPAIR_TOLERANCE = 5e-4  # ... by more than this (half of core.verify's tolerance)
VELOCITY_SUBSAMPLES = 3  # interior points per stage at which the velocity bound is sampled
_X_CAP = 1e8  # bound on (dr/dt)^2, r the chord length along the path, where no limit binds


@dataclass
class TimeOptimalResult:
    trajectory: PathTrajectory
    iterations: list[tuple[int, float]] = field(default_factory=list)  # (grid points, duration)
    estimated_excess: float = 0.0  # relative, first-order estimate; NaN for a grid given by the caller
    converged: bool = False  # estimated_excess is known and within the tolerance

    @property
    def grid_size(self) -> int:
        return len(self.trajectory.timing.s)


class _GridData:
    """Path derivatives and constraint coefficients on a growing grid of sigma in [0, 1]."""

    def __init__(self, path: JointPath, limits: Limits, robot, joint_names: tuple[str, ...]) -> None:
        self.path, self.limits, self.robot, self.names = path, limits, robot, joint_names
        self.s0, self.length = path.interval[0], path.length
        # The solver works in r = R sigma, R the joint-space chord length of the waypoints, so that
        # |dq/dr| ~ 1 and (dr/dt)^2 ~ joint speed^2 whatever the path's size or knot units;
        # in sigma in [0, 1] a path of a few mrad had coefficients ~1e-3 that toppra's fixed
        # thresholds misread as infeasible.
        self.R = float(chord_length_knots(path.waypoints)[-1])
        self.x_cap = _X_CAP / self.R**2  # in sigma units
        self.sigma = np.empty(0)
        self.dq = np.empty((0, path.dof))
        self.ddq = np.empty((0, path.dof))
        self.dyn = [np.empty((0, path.dof)) for _ in range(3)]
        # Speed limit of a robot frame (core.cartesian.FrameSpeedLimit) and its x bound per point.
        self.cartesian = getattr(limits, "cartesian", None)
        self.x_frame = np.empty(0)
        # At the end of a run that stops at a corner: q', q'' (per sigma) of the next run there.
        self.end_other: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def speed_limited(self) -> bool:
        return self.limits.velocity is not None or self.cartesian is not None

    def speed_x_bound(self, s: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """x upper bound (K,) from the joint velocity and frame speed limits at path positions s
        (user units) with dq = dq/dsigma (K, n); inf where nothing limits the speed."""
        bound = np.full(s.shape, np.inf)
        if self.limits.velocity is not None:
            with np.errstate(divide="ignore", over="ignore"):
                bound = np.min((self.limits.velocity / np.abs(dq)) ** 2, axis=1)
        if self.cartesian is not None:
            bound = np.minimum(bound, self.cartesian.x_bound(self.path(s, 0), dq))
        return bound

    def at(self, sigma: np.ndarray) -> None:
        """Make the data match the sorted grid ``sigma``, computing only points not seen before."""
        new = np.setdiff1d(sigma, self.sigma, assume_unique=True)
        if new.size:
            s = self.s0 + self.length * new
            dq = self.path(s, 1) * self.length
            ddq = self.path(s, 2) * self.length**2
            parts = [dq, ddq]
            if self.limits.torque is not None:
                parts += list(self.robot.path_dynamics(self.path(s, 0), dq, ddq))
            allsig = np.concatenate((self.sigma, new))
            order = np.argsort(allsig, kind="stable")
            if self.cartesian is not None:
                x_frame = self.cartesian.x_bound(self.path(s, 0), dq)
                self.x_frame = np.concatenate((self.x_frame, x_frame))[order]
            self.sigma = allsig[order]
            self.dq = np.concatenate((self.dq, dq))[order]
            self.ddq = np.concatenate((self.ddq, ddq))[order]
            if self.limits.torque is not None:
                self.dyn = [np.concatenate((old, p))[order] for old, p in zip(self.dyn, parts[2:])]
        if self.sigma.shape != sigma.shape:  # drop points no longer in the grid
            keep = np.isin(self.sigma, sigma)
            self.sigma, self.dq, self.ddq = self.sigma[keep], self.dq[keep], self.ddq[keep]
            if self.cartesian is not None:
                self.x_frame = self.x_frame[keep]
            if self.limits.torque is not None:
                self.dyn = [d[keep] for d in self.dyn]

    def velocity_bound(self) -> np.ndarray:
        """x upper bound (N+1,) at each grid point from the joint velocity (and frame speed) limits."""
        v = self.limits.velocity
        bound = np.full(self.sigma.shape, self.x_cap)
        if v is not None:
            with np.errstate(divide="ignore", over="ignore"):
                bound = np.minimum(bound, np.min((v / np.abs(self.dq)) ** 2, axis=1))
        if self.cartesian is not None:
            bound = np.minimum(bound, self.x_frame)
        return bound

    def stage_velocity_bound(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Velocity limits inside the stages: x_i + 2 lambda_k h_i u_i <= x_max(s_i + lambda_k h_i).

        On a stage x is linear in s (constant path acceleration), so these rows, at the interior
        fractions lambda_k, bound the joint speeds between grid points as a linear constraint on
        (u_i, x_i); the bound at the grid points alone lets the speed overshoot wherever
        |q'_j| changes fast, e.g. near a joint's turning point, where that bound is unlimited.
        Returns lambda (k,) and x_max (N, k), or None without velocity (or frame speed) limits.
        """
        if not self.speed_limited:
            return None
        sigma = self.sigma
        frac = np.arange(1, VELOCITY_SUBSAMPLES + 1) / (VELOCITY_SUBSAMPLES + 1)
        inner = self.s0 + self.length * (sigma[:-1, None] + np.diff(sigma)[:, None] * frac).ravel()
        dq_inner = self.path(inner, 1) * self.length
        xmax = self.speed_x_bound(inner, dq_inner).reshape(-1, VELOCITY_SUBSAMPLES)
        return frac, np.minimum(xmax, self.x_cap)


def _toppra():
    import toppra  # noqa: F401  (imported lazily: it pulls in matplotlib)
    import toppra.algorithm
    import toppra.constraint
    from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

    return toppra, canlinear_colloc_to_interpolate


def _constraints(data: _GridData):
    """toppra constraints on the grid, in r = R sigma units (u_r = R u_sigma, x_r = R^2 x_sigma)."""
    toppra, to_interpolation = _toppra()
    LinearConstraint = toppra.constraint.LinearConstraint
    DiscretizationType = toppra.constraint.DiscretizationType
    n_grid = data.sigma.size
    R = data.R

    class BoxConstraint(LinearConstraint):
        """|a_i u + b_i x + c_i| <= bound on precomputed (N+1, n) coefficients, Interpolation scheme."""

        def __init__(self, a, b, c, bound):
            super().__init__()
            self.a, self.b, self.c = a, b, c
            n = a.shape[1]
            self.F = np.vstack((np.eye(n), -np.eye(n)))
            self.g = np.concatenate((bound, bound))
            self.identical = True
            self.dof = n
            self.set_discretization_type(DiscretizationType.Interpolation)

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            assert gridpoints.size == n_grid
            return to_interpolation(
                self.a, self.b, self.c, self.F, self.g, None, None, gridpoints, identical=True
            )

    class SpeedBound(LinearConstraint):
        def __init__(self, xmax):
            super().__init__()
            self.xbound = np.column_stack((np.zeros_like(xmax), xmax))

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            return None, None, None, None, None, None, self.xbound

    class StageSpeedBound(LinearConstraint):
        """Rows 2 lambda_k h_i u + x - x_max(i, k) <= 0 of each stage i (see stage_velocity_bound).

        Written with identical F = I and g = 0, the bound moved into c: toppra's seidel wrapper
        sets up per-stage F and g several times slower.
        """

        def __init__(self, frac, xmax):
            super().__init__()
            h = np.diff(data.sigma)
            k = frac.size
            self.a = np.zeros((n_grid, k))
            self.a[:-1] = 2.0 * R * h[:, None] * frac
            self.b = np.ones((n_grid, k))
            self.c = np.full((n_grid, k), -_X_CAP)
            self.c[:-1] = -xmax * R**2
            self.F = np.eye(k)
            self.g = np.zeros(k)
            self.identical = True

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            return self.a, self.b, self.c, self.F, self.g, None, None

    out = [SpeedBound(data.velocity_bound() * R**2)]
    inside = data.stage_velocity_bound()
    if inside is not None:
        out.append(StageSpeedBound(*inside))
    # A run ending at a corner stops there (x = 0), where a trajectory evaluated exactly at the
    # corner reads the next run's q' (core.paths): its last node must hold both sides, |q'_j u| <= a_j
    # for each (the q'' x term is zero), and |m_j u + g_j| <= tau_j with m of each side.
    other = data.end_other
    if data.limits.acceleration is not None:
        a = data.dq / R
        if other is not None:
            a = a.copy()
            a[-1] = np.where(a[-1] >= 0, 1.0, -1.0) * np.maximum(np.abs(a[-1]), np.abs(other[0] / R))
        out.append(BoxConstraint(a, data.ddq / R**2, np.zeros_like(data.dq), data.limits.acceleration))
    if data.limits.torque is not None:
        m, c, g = data.dyn
        out.append(BoxConstraint(m / R, c / R**2, g, data.limits.torque))
        if other is not None:
            m2, c2, g2 = (np.zeros_like(m) for _ in range(3))
            q_end = data.path(np.array([data.s0 + data.length]), 0)
            dyn = data.robot.path_dynamics(q_end, other[0][None], other[1][None])
            m2[-1], c2[-1], g2[-1] = (d[0] for d in dyn)
            out.append(BoxConstraint(m2 / R, c2 / R**2, g2, data.limits.torque))
    return out


class _UnitPath:
    """The path over r in [0, R], as toppra wants it (only the interval and dof are used)."""

    def __init__(self, dof: int, R: float) -> None:
        self.dof = dof
        self.path_interval = np.array([0.0, R])


def _solve_on_grid(data: _GridData, sigma: np.ndarray, x_start: float, x_end: float):
    """Squared speeds x (N+1,) in sigma units on grid ``sigma``, or None with K if it fails."""
    from toppra.solverwrapper.cy_seidel_solverwrapper import seidelWrapper

    data.at(sigma)
    constraints = _constraints(data)
    R = data.R
    solver = seidelWrapper(constraints, _UnitPath(data.path.dof, R), R * sigma, solve_lp1d=True)
    x, K = reachability_pass(solver, x_start * R**2, x_end * R**2)
    return (None if x is None else x / R**2), constraints, K / R**2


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


def _grid_from_request(path: JointPath, gridpoints) -> np.ndarray | None:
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


def time_optimal(
    path: JointPath,
    limits: Limits,
    robot=None,
    *,
    start_path_velocity: float = 0.0,
    end_path_velocity: float = 0.0,
    gridpoints: int | np.ndarray | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    max_stages: int = MAX_STAGES,
    joint_names: tuple[str, ...] | None = None,
) -> TimeOptimalResult:
    """The minimum-time trajectory along ``path``; see the module docstring.

    ``start_path_velocity`` / ``end_path_velocity``: ds/dt at the ends, in the path's s units per
    second. ``joint_names`` name the joints in error messages (default: the robot's, else indices).
    ``gridpoints``: a number of uniform grid points, or explicit path positions; by default
    the grid is chosen adaptively to ``tolerance``. Raises ``Infeasible`` when no trajectory
    satisfies the limits, with the limit, joint and path position where it fails.

    A path with corners (``path.corner_knots``, where q' jumps) stops at each of them: the
    corner-free runs are solved one after the other, each from rest at its starting corner to rest
    at its ending corner (the boundary speeds apply at the path's ends), which is the minimum time
    of the whole path since its speed is zero at the corners anyway. The grid contains every
    corner (a grid given by the caller gets them added); ``iterations`` lists the runs' solves one
    after the other, ``estimated_excess`` is the largest of the runs'.
    """
    if path.corners.size:
        return _time_optimal_corners(
            path, limits, robot, start_path_velocity, end_path_velocity, gridpoints, tolerance, max_stages, joint_names
        )
    return _time_optimal_smooth(
        path,
        limits,
        robot,
        start_path_velocity=start_path_velocity,
        end_path_velocity=end_path_velocity,
        gridpoints=gridpoints,
        tolerance=tolerance,
        max_stages=max_stages,
        joint_names=joint_names,
    )


def _time_optimal_corners(
    path: JointPath, limits, robot, sd_start, sd_end, gridpoints, tolerance, max_stages, joint_names
) -> TimeOptimalResult:
    """``time_optimal`` of a path with corners: one solve per run, at rest at the corners."""
    runs = path.runs()
    corners = path.corner_knots
    s0, s1 = path.interval
    grid = None
    if gridpoints is not None:
        fixed = _grid_from_request(path, gridpoints)
        grid = np.union1d(s0 + path.length * fixed, corners)
        grid[0], grid[-1] = s0, s1
    per_run = max(max_stages // len(runs), 4 * PILOT_STAGES)
    results = []
    for k, run in enumerate(runs):
        a, b = run.interval
        sub = None
        if grid is not None:
            sub = grid[(grid >= a) & (grid <= b)]
            sub[0], sub[-1] = a, b
            if sub.size < 3:  # one stage cannot start and end at rest
                sub = np.array([a, 0.5 * (a + b), b])
        try:
            results.append(
                _time_optimal_smooth(
                    run,
                    limits,
                    robot,
                    start_path_velocity=sd_start if k == 0 else 0.0,
                    end_path_velocity=sd_end if k == len(runs) - 1 else 0.0,
                    gridpoints=sub,
                    tolerance=tolerance,
                    max_stages=per_run,
                    joint_names=joint_names,
                    end_other=None if k == len(runs) - 1 else (path(b, 1), path(b, 2)),
                )
            )
        except ToppError as exc:
            # An end of this run that is a corner is a stop the path needs, not a boundary speed
            # the caller chose: say so, and point at the limits rather than at a path speed.
            s_err = exc.details.get("s")
            near = lambda c: s_err is not None and abs(s_err - c) <= 1e-9 * max(1.0, abs(c))  # noqa: E731
            corner = None
            if k > 0 and (exc.field == ("start_path_velocity",) or near(a)):
                corner = a
            elif k < len(runs) - 1 and (exc.field == ("end_path_velocity",) or near(b)):
                corner = b
            if corner is None:
                raise
            boundary = exc.field in (("start_path_velocity",), ("end_path_velocity",))
            raise type(exc)(
                f"{exc.message} (there the path has a corner, at s={corner:.6g}, where it must stop: "
                "its direction of motion changes)",
                field=("limits",) if boundary else exc.field,
                corner_s=float(corner),
                **exc.details,
            ) from None
    timings = [r.trajectory.timing for r in results]
    s = np.concatenate([timings[0].s] + [tm.s[1:] for tm in timings[1:]])
    x = np.concatenate([timings[0].x] + [tm.x[1:] for tm in timings[1:]])
    at_corner = np.searchsorted(s, corners)
    s[at_corner], x[at_corner] = corners, 0.0  # exactly the knot, exactly at rest
    s[0], s[-1] = s0, s1
    excess = [r.estimated_excess for r in results]
    iterations = [it for r in results for it in r.iterations]
    return TimeOptimalResult(
        PathTrajectory(path, PathTiming(s, x)),
        iterations,
        float("nan") if np.isnan(excess).any() else float(max(excess)),
        all(r.converged for r in results),
    )


def _time_optimal_smooth(
    path: JointPath,
    limits: Limits,
    robot=None,
    *,
    start_path_velocity: float = 0.0,
    end_path_velocity: float = 0.0,
    gridpoints: int | np.ndarray | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    max_stages: int = MAX_STAGES,
    joint_names: tuple[str, ...] | None = None,
    end_other: tuple[np.ndarray, np.ndarray] | None = None,
) -> TimeOptimalResult:
    """``time_optimal`` of a path without corners. ``end_other``: q', q'' (user s units) of the
    next run at this run's end, where it stops at a corner (see ``_constraints``)."""
    if limits.torque is not None and robot is None:
        raise InvalidInput("torque limits need a robot model", field=("limits", "torque"))
    if limits.velocity is None and limits.acceleration is None and limits.torque is None:
        raise InvalidInput(
            "no limit bounds the motion: give limits.velocity, limits.acceleration or limits.torque",
            field=("limits",),
        )
    for name, value in limits.limited().items():
        if value.shape != (path.dof,):
            raise InvalidInput(
                f"limits.{name} has {value.size} entries for a path of {path.dof} joints", field=("limits", name)
            )
    if robot is not None and robot.dof != path.dof:
        raise InvalidInput(
            f"the robot has {robot.dof} joints but the waypoints have {path.dof} columns", field=("waypoints",)
        )
    L = path.length
    for name, value in (("start_path_velocity", start_path_velocity), ("end_path_velocity", end_path_velocity)):
        if not (np.isfinite(value) and value >= 0):
            raise InvalidInput(f"{name} must be a finite number >= 0, got {value:g}", field=(name,))
        R = float(chord_length_knots(path.waypoints)[-1])
        if value / L * R > np.sqrt(_X_CAP):
            raise InvalidInput(
                f"{name} {value:g} is beyond any speed the solver represents ({np.sqrt(_X_CAP) * L / R:g})",
                field=(name,),
            )
    x_start, x_end = (start_path_velocity / L) ** 2, (end_path_velocity / L) ** 2

    if joint_names is None:
        joint_names = robot.joint_names if robot is not None else tuple(f"joint {j}" for j in range(path.dof))
    _check_position_range(path, limits, joint_names)
    data = _GridData(path, limits, robot, joint_names)
    if end_other is not None:
        data.end_other = (end_other[0] * L, end_other[1] * L**2)
    _check_boundary_speeds(data, x_start, x_end, start_path_velocity, end_path_velocity)

    def solve(sigma: np.ndarray) -> np.ndarray:
        x, constraints, K = _solve_on_grid(data, sigma, x_start, x_end)
        if x is None:
            raise _diagnose(data, constraints, K, sigma, x_start, x_end, start_path_velocity, end_path_velocity)
        stalled = np.flatnonzero((x[:-1] <= 0) & (x[1:] <= 0))
        if stalled.size:
            i = int(stalled[0])
            s_a, s_b = path.interval[0] + L * sigma[i], path.interval[0] + L * sigma[i + 1]
            if sigma.size == 2:
                raise InvalidInput(
                    "a grid of 2 points cannot start and end at rest (its one stage has zero speed "
                    "at both ends); use gridpoints >= 3",
                    field=("gridpoints",),
                )
            raise Infeasible(
                f"the limits allow no motion between s={s_a:.4g} and s={s_b:.4g} (the path speed is "
                "zero there); they are too small to move along this path",
                field=("limits",),
                limit="all",
                s=float(s_a),
            )
        iterations.append((sigma.size, PathTiming(sigma, x).duration))
        return x

    iterations: list[tuple[int, float]] = []
    fixed = _grid_from_request(path, gridpoints)
    if fixed is not None:
        sigma, x, excess, converged = fixed, solve(fixed), float("nan"), False
    else:
        knots = (path.knots - path.knots[0]) / L
        # Half the stage budget for accuracy, the rest to repair stages that break a limit inside.
        sigma, x, excess, converged = _adaptive(solve, iterations, tolerance, max_stages // 2, knots)
        for _ in range(MAX_REPAIRS):
            over = stage_excess(data, sigma, x) > REPAIR_TOLERANCE
            if not over.any() or sigma.size - 1 + over.sum() > max_stages:
                break
            # Bisect the stages that break a limit inside, and their neighbours.
            over[1:] |= over[:-1].copy()
            over[:-1] |= over[1:].copy()
            sigma = np.union1d(sigma, sigma[:-1][over] + 0.5 * np.diff(sigma)[over])
            x = solve(sigma)

    if converged and x.max() >= 0.5 * data.x_cap:
        converged = False  # the solver's speed cap, not a limit, decides part of the motion
    timing = PathTiming(path.interval[0] + L * sigma, x * L**2)
    logger.debug("time_optimal: grids and durations %s", iterations)
    return TimeOptimalResult(PathTrajectory(path, timing), iterations, excess, converged)


def stage_excess(data: _GridData, sigma: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Largest |value| / limit - 1 (N,) inside each stage of a solution.

    The Interpolation scheme holds acceleration and torque limits at both ends of every stage,
    and the solve bounds joint speeds at three interior points; in between, the values follow the
    path's curvature, and on stages where that changes fast (dense or noisy waypoints, a joint
    turning) they overshoot. Measured here with x(s) = x_i + 2 (s - s_i) u_i, exact on the
    stage: acceleration and torque (one RNEA of the joint state) at 1/4, 1/2 and 3/4 of the stage
    (the acceleration is quadratic in s there, but its peak need not be in the middle: a sharp
    bend of a task-space path's joint spline put it 0.7% over with the middle 10% under), and
    speed halfway between the points the solve bounds it at.
    """
    limits = data.limits
    h = np.diff(sigma)
    u = np.diff(x) / (2.0 * h)
    worst = np.zeros(h.size)
    if data.speed_limited:
        frac = (np.arange(VELOCITY_SUBSAMPLES + 1) + 0.5) / (VELOCITY_SUBSAMPLES + 1)
        at = data.s0 + data.length * (sigma[:-1, None] + h[:, None] * frac).ravel()
        x_at = (x[:-1, None] + 2.0 * (h * u)[:, None] * frac).ravel()
        dq_at = data.path(at, 1) * data.length
        with np.errstate(divide="ignore", invalid="ignore"):
            # sqrt(x / x_max) is the largest speed ratio of the joints and the frame
            ratio = np.sqrt(np.maximum(x_at, 0.0) / data.speed_x_bound(at, dq_at))
        worst = np.nan_to_num(ratio, nan=0.0).reshape(-1, frac.size).max(axis=1)
    if limits.acceleration is None and limits.torque is None:
        return worst - 1.0
    frac = np.array([0.25, 0.5, 0.75])
    inner = data.s0 + data.length * (sigma[:-1, None] + h[:, None] * frac).ravel()
    x_in = (x[:-1, None] + 2.0 * (h * u)[:, None] * frac).ravel()
    u_in = np.repeat(u, frac.size)
    dq = data.path(inner, 1) * data.length
    ddq = data.path(inner, 2) * data.length**2
    qdd = dq * u_in[:, None] + ddq * x_in[:, None]
    if limits.acceleration is not None:
        ratio = np.max(np.abs(qdd) / limits.acceleration, axis=1)
        worst = np.maximum(worst, ratio.reshape(-1, frac.size).max(axis=1))
    if limits.torque is not None:
        qd = dq * np.sqrt(np.maximum(x_in, 0.0))[:, None]
        tau = data.robot.inverse_dynamics(data.path(inner, 0), qd, qdd)
        ratio = np.max(np.abs(tau) / limits.torque, axis=1)
        worst = np.maximum(worst, ratio.reshape(-1, frac.size).max(axis=1))
    return worst - 1.0


def _bisect(grid: np.ndarray) -> np.ndarray:
    return np.union1d(grid, grid[:-1] + 0.5 * np.diff(grid))


def _pilot_grid(knots: np.ndarray, stages: int) -> np.ndarray:
    """About ``stages`` stages, uniform inside each knot interval, at least one per interval."""
    pieces = np.maximum(1, np.round(stages * np.diff(knots)).astype(int))
    inner = [np.linspace(a, b, n, endpoint=False) for a, b, n in zip(knots[:-1], knots[1:], pieces)]
    return np.concatenate(inner + [np.array([1.0])])


def _first_order_error(t_coarse: float, n_coarse: int, t_fine: float, n_fine: int) -> float:
    """Relative excess of the finer of two solves, if T(N) = T* + C / N; NaN if T grew with N."""
    drop = (t_coarse - t_fine) / t_fine
    if drop < -1e-7:  # finer and slower beyond rounding: not in the first-order regime, no estimate
        return float("nan")
    return max(drop, 0.0) / (n_fine / n_coarse - 1.0)


def _adaptive(solve, iterations, tolerance: float, max_stages: int, knots: np.ndarray):
    """Pilot solves, then graded grids refined until their measured error is below ``tolerance``.

    Two pilots, uniform within each knot interval with N/2 and N stages (the finer bisects the
    coarser), measure the first-order discretisation error e(N) ~ C / N by their difference;
    ``error_density`` of the finer pilot says where that error is made. The graded grid follows
    that density with the number of stages predicted to reach ``tolerance``; it is solved with a
    quarter and with all of its stages, and their difference, the same first-order estimate, must
    confirm the prediction. Otherwise the stages grow as the measured error says and the estimate
    is repeated against the previous grid; a pair of solves whose duration grew with the number of
    stages gives no estimate and doubles the stages. Every grid contains the path's knots, where
    the third derivative of the spline jumps. Returns (grid, squared speeds, estimated relative
    excess of the duration over the optimum, whether that estimate is within ``tolerance``).
    """
    accept = ACCEPT * tolerance
    coarse = _pilot_grid(knots, PILOT_STAGES // 2)
    pilot = _bisect(coarse)
    solve(coarse)
    x_pilot = solve(pilot)
    error = _first_order_error(iterations[-2][1], coarse.size - 1, iterations[-1][1], pilot.size - 1)
    while not np.isfinite(error) and 2 * (pilot.size - 1) <= max_stages:
        coarse, pilot = pilot, _bisect(pilot)
        x_pilot = solve(pilot)
        error = _first_order_error(iterations[-2][1], coarse.size - 1, iterations[-1][1], pilot.size - 1)
    if error <= accept or not np.isfinite(error):
        return pilot, x_pilot, error, bool(error <= accept)
    n_pilot = pilot.size - 1
    k = error_density(pilot, x_pilot)
    k *= error * n_pilot / max(float((k * np.diff(pilot)).sum()), 1e-300)  # uniform gives C / N
    _, factor = graded_grid(pilot, k, n_pilot)
    stages = int(np.clip(np.ceil(factor / (AIM * tolerance)), n_pilot, max_stages))
    stages += -stages % CHECK_RATIO  # so the check grid is a subset and its dynamics are reused
    previous = with_knots(graded_grid(pilot, k, stages // CHECK_RATIO)[0], knots)
    solve(previous)
    while True:
        grid = with_knots(graded_grid(pilot, k, stages)[0], knots)
        x = solve(grid)
        error = _first_order_error(iterations[-2][1], previous.size - 1, iterations[-1][1], grid.size - 1)
        if error <= accept or grid.size - 1 >= max_stages:
            return grid, x, error, bool(error <= accept)
        wanted = stages * error / (AIM * tolerance) if np.isfinite(error) else 2 * stages
        grown = int(min(max_stages, max(1.25 * stages, np.ceil(wanted))))
        previous, stages = grid, grown + (-grown % CHECK_RATIO)


def _check_boundary_speeds(data: _GridData, x_start, x_end, sd_start, sd_end) -> None:
    """A boundary path speed above the velocity limit there (toppra does not check the end)."""
    if not data.speed_limited:
        return
    data.at(np.array([0.0, 1.0]))
    xmax = data.velocity_bound()
    for name, xb, i, value in (("start_path_velocity", x_start, 0, sd_start), ("end_path_velocity", x_end, 1, sd_end)):
        x_joints = np.inf
        if data.limits.velocity is not None:
            with np.errstate(divide="ignore", over="ignore"):
                x_joints = float(np.min((data.limits.velocity / np.abs(data.dq[i])) ** 2))
        if data.cartesian is not None and xb > xmax[i] * (1 + 1e-9) and xb <= x_joints * (1 + 1e-9):
            vmax = np.sqrt(xmax[i]) * data.length
            raise Infeasible(
                f"{name} {value:g} exceeds the largest path speed the speed limits of frame "
                f"{data.cartesian.frame} allow at s={data.s0 + data.length * i:.4g} ({vmax:.4g})",
                field=(name,),
                limit="cartesian",
                s=float(data.s0 + data.length * i),
                value=float(value),
                bound=float(vmax),
            )
        if xb > xmax[i] * (1 + 1e-9):
            joint = int(np.argmin((data.limits.velocity / np.abs(data.dq[i])) ** 2))
            vmax = np.sqrt(xmax[i]) * data.length
            s = data.s0 + data.length * i
            raise Infeasible(
                f"{name} {value:g} exceeds the largest path speed the velocity limits allow at s={s:.4g} "
                f"({vmax:.4g}), set by the velocity limit of {data.names[joint]}",
                field=(name,),
                limit="velocity",
                joint=data.names[joint],
                s=float(s),
                value=float(value),
                bound=float(vmax),
            )


def _check_position_range(path: JointPath, limits: Limits, names: tuple[str, ...], samples: int = 2000) -> None:
    lo, hi = limits.position_lower, limits.position_upper
    if lo is None or hi is None:
        return
    s = np.linspace(*path.interval, samples)
    q = path(s)
    tol = 1e-9
    for bound, side in ((lo, "below"), (hi, "above")):
        bad = (q < bound - tol) if side == "below" else (q > bound + tol)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise Infeasible(
                f"the path leaves the position range of {names[j]} ({lo[j]:g} .. {hi[j]:g}) "
                f"at s={s[k]:.4g}: q={q[k, j]:.4g}",
                field=("waypoints",),
                limit="position",
                joint=names[j],
                s=float(s[k]),
                value=float(q[k, j]),
                bound=float(bound[j]),
            )


def _diagnose(data: _GridData, constraints, K, sigma, x_start, x_end, sd_start, sd_end) -> Exception:
    """The most specific error we can name for a failed solve."""
    toppra, _ = _toppra()
    R = data.R
    algo = toppra.algorithm.TOPPRA(constraints, _UnitPath(data.path.dof, R), gridpoints=R * sigma, solver_wrapper="seidel")
    s_of = lambda i: float(data.s0 + data.length * sigma[i])  # noqa: E731
    limits = data.limits

    # 1. Torque at rest. At x = 0 the admissible path accelerations are an interval [lo, hi]
    # (|m_j u + g_j| <= tau_j for every joint); it must be non-empty to hold the path, contain
    # some u > 0 to start from rest and some u < 0 to stop.
    if limits.torque is not None:
        m, _c, g = data.dyn
        tau = limits.torque
        last = sigma.size - 1

        def rest_interval(i: int):
            lo, hi, lo_j, hi_j = -np.inf, np.inf, None, None
            for j in range(m.shape[1]):
                if abs(m[i, j]) < 1e-12:
                    if abs(g[i, j]) > tau[j]:
                        return j, None, None, None
                    continue
                a, b = sorted(((-tau[j] - g[i, j]) / m[i, j], (tau[j] - g[i, j]) / m[i, j]))
                if a > lo:
                    lo, lo_j = a, j
                if b < hi:
                    hi, hi_j = b, j
            return lo, hi, lo_j, hi_j

        boundary = ([0] if x_start == 0 else []) + ([last] if x_end == 0 else [])
        for i in boundary + list(range(sigma.size)):
            lo, hi, lo_j, hi_j = rest_interval(i)
            if hi is None:
                return _torque_error(data, lo, s_of(i), g[i, lo], tau[lo])
            if lo > hi:  # cannot even hold still: name the joint most loaded by gravity
                j = lo_j if abs(g[i, lo_j]) / tau[lo_j] >= abs(g[i, hi_j]) / tau[hi_j] else hi_j
                return _torque_error(data, j, s_of(i), g[i, j], tau[j])
            if i in boundary and i == 0 and hi <= 0 and hi_j is not None:
                return _torque_error(data, hi_j, s_of(i), g[i, hi_j], tau[hi_j], "start moving along the path")
            if i in boundary and i == last and lo >= 0 and lo_j is not None:
                return _torque_error(data, lo_j, s_of(i), g[i, lo_j], tau[lo_j], "stop at the end of the path")

    # 2. Boundary speeds above what acceleration or torque limits allow at the ends (velocity
    # limits there were checked before solving, by _check_boundary_speeds).
    X = algo.compute_feasible_sets() / R**2
    for name, xb, i, value in (
        ("start_path_velocity", x_start, 0, sd_start),
        ("end_path_velocity", x_end, sigma.size - 1, sd_end),
    ):
        top = X[i, 1] if np.isfinite(X[i, 1]) else 0.0
        if xb > top * (1 + 1e-6) + 1e-12:
            vmax = np.sqrt(max(top, 0.0)) * data.length
            return Infeasible(
                f"{name} {value:g} exceeds the largest path speed the acceleration or torque limits "
                f"allow at s={s_of(i):.4g} ({vmax:.4g})",
                field=(name,),
                limit="acceleration or torque",
                s=s_of(i),
                value=float(value),
                bound=float(vmax),
            )

    # 3. Feasible at every point, but not controllable: cannot brake or reach in time.
    if K is not None and np.isnan(K).any():
        i = int(np.flatnonzero(np.isnan(K).any(axis=1)).max())
        return Infeasible(
            f"the limits cannot bring the path to end_path_velocity {sd_end:g}: "
            f"no admissible path speed at s={s_of(i):.4g}",
            field=("end_path_velocity",),
            limit="controllability",
            s=s_of(i),
        )
    if K is not None and x_start < K[0, 0]:
        vmin = np.sqrt(max(K[0, 0], 0.0)) * data.length
        return Infeasible(
            f"start_path_velocity {sd_start:g} is too slow: the limits can only follow the path from "
            f"s={s_of(0):.4g} at a path speed of at least {vmin:.4g}",
            field=("start_path_velocity",),
            limit="controllability",
            s=s_of(0),
            bound=float(vmin),
        )
    if K is not None and x_start > K[0, 1]:
        vmax = np.sqrt(max(K[0, 1], 0.0)) * data.length
        return Infeasible(
            f"start_path_velocity {sd_start:g} is too fast to stop or follow the path within the "
            f"limits; at most {vmax:.4g} is admissible",
            field=("start_path_velocity",),
            limit="controllability",
            s=s_of(0),
            bound=float(vmax),
        )
    return SolverFailed("toppra found no parameterisation (numerical failure)", status="toppra-failed")


def _torque_error(
    data: _GridData, j: int, s: float, load: float, tau: float, action: str = "hold the path"
) -> Infeasible:
    return Infeasible(
        f"torque limit of {data.names[j]} ({tau:g} N m) is too small to {action} at "
        f"s={s:.4g} (gravity load {abs(load):.4g} N m)",
        field=("limits", "torque"),
        limit="torque",
        joint=data.names[j],
        s=s,
        value=float(abs(load)),
        bound=float(tau),
    )

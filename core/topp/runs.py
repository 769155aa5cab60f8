"""``time_optimal``: the minimum-time trajectory along a path, one corner-free run at a time.

Checks the request (limits for the path's joints, finite boundary path speeds ds/dt in the user's s
units per second, a torque limit only with a robot), stops at every corner of the path and solves
each corner-free run through one ``GridSolver`` on the adaptive grid (core.topp.adaptive, which
then splits the stages that break a limit inside) or on the caller's grid; a linear path under
kinematic limits without a caller's grid is its closed form instead (core.topp.straight). The
result, ``TimeOptimalResult``, holds a ``PathTrajectory`` (s in user units, x = s_dot^2) and the
solves it took.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInput, SolverFailed, ToppError
from ..limits import Limits
from ..paths import INLINE_STOPS, JointPath, chord_length_knots
from ..trajectory import PathTiming, PathTrajectory
from . import straight
from .adaptive import DEFAULT_TOLERANCE, MAX_REPAIRS, MAX_STAGES, PILOT_STAGES, adaptive, repair_stages
from .constraints import X_CAP, GridData
from .constraints import max_velocity_curve as max_velocity_curve_of
from .diagnose import check_boundary_speeds, check_position_range
from .grid import grid_from_request, with_knots
from .passes import GridSolver

logger = logging.getLogger(__package__)  # "core.topp", as before the split
KNOT_ROUNDING = 1e-9  # a caller's grid point this close to a knot (x its stage) is the knot


@dataclass
class TimeOptimalResult:
    """What ``time_optimal`` returns: the trajectory and how its grid was found."""

    trajectory: PathTrajectory
    iterations: list[tuple[int, float]] = field(default_factory=list)  # (grid points, duration)
    estimated_excess: float = 0.0  # relative (adaptive.coarsening_error); NaN for a grid given by the caller
    converged: bool = False  # estimated_excess is known and within the tolerance
    # With max_velocity_curve=True: the largest path speed (user s units per s) at each grid point
    # that the point's limits admit with some path acceleration; 0 at corners, where the path stops.
    s_dot_max: np.ndarray | None = None
    # The discretisation of the final solves: "trapezoidal" (linear path acceleration per stage,
    # core.topp.stagewise), or "interpolation" (toppra's, constant per stage) where a run needed it;
    # straight.SCHEME where every run is a straight one's closed form (no grid solved).
    scheme: str = "trapezoidal"
    # The closed form at collinear waypoints whose knots change the path speed (JointPath.speed_corners):
    # the optimum of motions that stop there, as the path's model does, not the joints' optimum.
    stops_at_speed_corners: bool = False

    @property
    def grid_size(self) -> int:
        return len(self.trajectory.timing.s)

    @property
    def method(self) -> str:
        """What solved it: core.topp.straight's trapezoids, or TOPP-RA in its scheme."""
        return straight.METHOD if self.scheme == straight.SCHEME else f"toppra-{self.scheme}"

    @property
    def status(self) -> str | None:
        """The closed form's: "exact", or ``paths.INLINE_STOPS`` at speed corners; None for TOPP-RA."""
        if self.scheme != straight.SCHEME:
            return None
        return INLINE_STOPS if self.stops_at_speed_corners else "exact"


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
    max_velocity_curve: bool = False,
    closed_form: bool = True,
) -> TimeOptimalResult:
    """The minimum-time trajectory along ``path``; see core.topp.

    ``start_path_velocity`` / ``end_path_velocity``: ds/dt at the ends, in the path's s units per
    second. ``joint_names`` name the joints in error messages (default: the robot's, else indices).
    ``gridpoints``: a number of uniform grid points, or explicit path positions; by default
    the grid is chosen adaptively so that the duration is within ``tolerance`` (relative, > 0) of
    the minimum time, and ``converged`` says whether the estimate confirmed it. Raises ``Infeasible`` when no trajectory
    satisfies the limits, with the limit, joint and path position where it fails.
    ``max_velocity_curve``: also compute ``TimeOptimalResult.s_dot_max`` on the final grid.
    ``closed_form``: a linear path under velocity and acceleration limits without ``gridpoints`` is
    each straight run's exact trapezoid (core.topp.straight: ``estimated_excess`` 0, no grid
    solved); False solves it with TOPP-RA like any other path.

    A path with corners (``path.corner_knots``, where q' jumps) stops at each of them: the
    corner-free runs are solved one after the other, each from rest at its starting corner to rest
    at its ending corner (the boundary speeds apply at the path's ends), which is the minimum time
    of the whole path since its speed is zero at the corners anyway. The grid contains every
    corner (a grid given by the caller gets them added); ``iterations`` lists the runs' solves one
    after the other, ``estimated_excess`` is the largest of the runs'.
    """
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise InvalidInput(f"tolerance must be a finite number > 0, got {tolerance:g}", field=("tolerance",))
    if closed_form and gridpoints is None and straight.applies(path, limits):
        # no solver's speed cap to check (X_CAP): the closed form represents any speed
        data = _checked(path, limits, robot, start_path_velocity, end_path_velocity, joint_names, speed_cap=False)[0]
        timing = straight.trapezoids(path, limits, start_path_velocity, end_path_velocity)
        if timing is not None:  # else out of reach: TOPP-RA's diagnosis of the run says why
            stops = path.speed_corners.size > 0  # there the optimum of the motions that stop, no more
            return TimeOptimalResult(
                PathTrajectory(path, timing),
                iterations=[(timing.s.size, timing.duration)],
                estimated_excess=float("nan") if stops else 0.0,
                converged=not stops,
                s_dot_max=_s_dot_max(data, (timing.s - path.interval[0]) / path.length,
                                     np.isin(timing.s, path.corner_knots)) if max_velocity_curve else None,
                scheme=straight.SCHEME,
                stops_at_speed_corners=stops,
            )
    if path.corners.size:
        return _time_optimal_corners(
            path, limits, robot, start_path_velocity, end_path_velocity, gridpoints, tolerance, max_stages, joint_names,
            max_velocity_curve,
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
        max_velocity_curve=max_velocity_curve,
    )


def _time_optimal_corners(
    path: JointPath, limits, robot, sd_start, sd_end, gridpoints, tolerance, max_stages, joint_names,
    max_velocity_curve=False,
) -> TimeOptimalResult:
    """``time_optimal`` of a path with corners: one solve per run, at rest at the corners."""
    runs = path.runs()
    corners = path.corner_knots
    s0, s1 = path.interval
    grid = None
    if gridpoints is not None:
        fixed = grid_from_request(path, gridpoints)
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
                    max_velocity_curve=max_velocity_curve,
                )
            )
        except ToppError as exc:
            error = at_corner(exc, k, len(runs), a, b)
            if error is exc:
                raise
            raise error from None
    timings = [r.trajectory.timing for r in results]
    s = np.concatenate([timings[0].s] + [tm.s[1:] for tm in timings[1:]])
    x = np.concatenate([timings[0].x] + [tm.x[1:] for tm in timings[1:]])
    u = np.concatenate([tm.u_start for tm in timings])
    corner_index = np.searchsorted(s, corners)
    s[corner_index], x[corner_index] = corners, 0.0  # exactly the knot, exactly at rest
    s[0], s[-1] = s0, s1
    s_dot_max = None
    if max_velocity_curve:
        s_dot_max = np.concatenate([results[0].s_dot_max] + [r.s_dot_max[1:] for r in results[1:]])
        s_dot_max[corner_index] = 0.0
    excess = [r.estimated_excess for r in results]
    iterations = [it for r in results for it in r.iterations]
    return TimeOptimalResult(
        PathTrajectory(path, _timing(s, x, u)),
        iterations,
        float("nan") if np.isnan(excess).any() else float(max(excess)),
        all(r.converged for r in results),
        s_dot_max,
        "trapezoidal" if all(r.scheme == "trapezoidal" for r in results) else "interpolation",
    )


def _s_dot_max(data: GridData, sigma: np.ndarray, corners: np.ndarray | None = None) -> np.ndarray:
    """The maximum velocity curve (user s units per s) at grid points ``sigma``, 0 where ``corners``
    (a mask; the path stops there)."""
    data.at(sigma)  # the last solve may have been on another grid
    s_dot_max = data.length * np.sqrt(max_velocity_curve_of(data))
    if corners is not None:
        s_dot_max[corners] = 0.0
    return s_dot_max


def _timing(s: np.ndarray, x: np.ndarray, u: np.ndarray) -> PathTiming:
    """The PathTiming of a solution in user units; a reading that would not end (rounding of the
    rescaled or joined solution) is a typed failure, not a bare ValueError."""
    try:
        return PathTiming(s, x, u)
    except ValueError as exc:
        raise SolverFailed(f"the time-optimal solution cannot be read as a motion: {exc}", field=("gridpoints",),
                           status="unreadable") from None


def at_corner(exc: ToppError, k: int, runs: int, a: float, b: float) -> ToppError:
    """``exc`` of run ``k`` (of ``runs``, over [a, b]) of a path with corners as the path's error: an
    end of the run that is a corner is a stop the path needs, not a boundary speed the caller chose,
    so it says so and points at the limits rather than at a path speed. ``exc`` itself otherwise."""
    s_err = exc.details.get("s")
    corner = None
    if k > 0 and (exc.field == ("start_path_velocity",) or _at(s_err, a)):
        corner = a
    elif k < runs - 1 and (exc.field == ("end_path_velocity",) or _at(s_err, b)):
        corner = b
    if corner is None:
        return exc
    boundary = exc.field in (("start_path_velocity",), ("end_path_velocity",))
    return type(exc)(
        f"{exc.message} (there the path has a corner, at s={corner:.6g}, where it must stop: "
        "its direction of motion changes)",
        field=("limits",) if boundary else exc.field,
        corner_s=float(corner),
        **exc.details,
    )


def _at(s: float | None, corner: float) -> bool:
    """Whether an error's path position ``s`` (None if it has none) is ``corner``, to rounding."""
    return s is not None and abs(s - corner) <= 1e-9 * max(1.0, abs(corner))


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
    max_velocity_curve: bool = False,
) -> TimeOptimalResult:
    """``time_optimal`` of a path without corners. ``end_other``: q', q'' (user s units) of the
    next run at this run's end, where it stops at a corner (see ``path_constraints``)."""
    data, x_start, x_end = _checked(path, limits, robot, start_path_velocity, end_path_velocity, joint_names,
                                    end_other)
    L = path.length
    solver = GridSolver(data, x_start, x_end, start_path_velocity, end_path_velocity)
    fixed = grid_from_request(path, gridpoints)
    knots = (path.breaks - path.breaks[0]) / L  # where the pieces join: grid points
    if fixed is not None:
        # The caller's grid gets the knots too: a stage across a knot, where a blend's third
        # derivative steps (3e4 on a planner path), peaked 1.3% over between the repair check's
        # points (30 points on a blended planner path were a 422 after 401 of repair). The caller's
        # points are kept but for those a rounding away from a knot (uniform knots and gridpoints
        # 10 K + 1), which left a stage of 1 ulp, where du/ds was 2e16 and the joint jerk 8e14.
        fixed = with_knots(fixed, knots, closeness=KNOT_ROUNDING)
        # The caller's grid is a minimum: its stages that break a limit inside are split like the
        # automatic grid's, with room to split each of its stages once more than the stage budget.
        # A coarse grid (4 points on 50 waypoints) needs as many rounds as bisections to the room.
        room = max(max_stages, 2 * (fixed.size - 1))
        rounds = MAX_REPAIRS + int(np.ceil(np.log2(room / (fixed.size - 1))))
        sigma, x, u = repair_stages(solver, fixed, *solver.solve(fixed), room, rounds)
        excess, converged, scheme = float("nan"), False, solver.scheme
    else:
        sigma, x, u, excess, converged, scheme = adaptive(solver, tolerance, max_stages, knots)

    if converged and x.max() >= 0.5 * data.x_cap:
        converged = False  # the solver's speed cap, not a limit, decides part of the motion
    timing = _timing(path.interval[0] + L * sigma, x * L**2, u * L)
    iterations = solver.iterations
    logger.debug("time_optimal: grids and durations %s", iterations)
    s_dot_max = _s_dot_max(data, sigma) if max_velocity_curve else None
    return TimeOptimalResult(PathTrajectory(path, timing), iterations, excess, converged, s_dot_max, scheme)


def _checked(path: JointPath, limits: Limits, robot, start_path_velocity: float, end_path_velocity: float,
             joint_names: tuple[str, ...] | None, end_other=None,
             speed_cap: bool = True) -> tuple[GridData, float, float]:
    """The request's checks before any solve (typed errors naming the field): limits for the path's
    joints, a robot for torque limits, finite boundary speeds within the velocity limits (and, with
    ``speed_cap``, within the speed the grid solver represents, X_CAP), the path within the position
    limits. Returns the path's ``GridData`` and the squared boundary speeds in sigma units."""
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
        if speed_cap and value / L * R > np.sqrt(X_CAP):
            raise InvalidInput(
                f"{name} {value:g} is beyond any speed the solver represents ({np.sqrt(X_CAP) * L / R:g})",
                field=(name,),
            )
    x_start, x_end = (start_path_velocity / L) ** 2, (end_path_velocity / L) ** 2

    if joint_names is None:
        joint_names = robot.joint_names if robot is not None else tuple(f"joint {j}" for j in range(path.dof))
    check_position_range(path, limits, joint_names)
    data = GridData(path, limits, robot, joint_names, end_other)
    check_boundary_speeds(data, x_start, x_end, start_path_velocity, end_path_velocity)
    return data, x_start, x_end

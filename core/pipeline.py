"""The whole solve of one trajectory request: problem -> solver -> dense check -> refusal -> samples.

``solve(problem, budget)`` takes a ``TrajectoryProblem`` (a joint path, or the joint path that
follows a task-space plan, with its limits, objective and output sampling) and returns a
``Solution``: the trajectory, its output samples, the dense check (``core.verify``) and what the
solver reports. It owns the refusal policy: a trajectory that fails the dense check, steps in
position or velocity, leaves a task-space path's tolerance or would need more output samples than
the budget allows is never returned; each is raised as one of core's typed errors, naming the
field to change. Profiles (``core.profiles.solve``) follow the same shape.

Units: SI (rad or m, s, N m); arrays of samples are (K, n_joints).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from . import cartesian, jerk, optimal, paths, robots, topp, verify
from . import waypoints as waypoints_
from .budget import DEFAULT_BUDGET, Budget
from .errors import Infeasible, InvalidInput
from .limits import Limits
from .paths import JointPath
from .refusal import raise_limits_not_met
from .trajectory import Samples, Sampling, Trajectory

OBJECTIVES = ("time", "jerk", "energy")
# Of the time budget, what core.jerk may spend: the rest is for the answer's dense check and samples.
JERK_BUDGET_SHARE = 0.8
# solver.status of a jerk-limited answer on a path with JointPath.inline_corners: it stops there
INLINE_STOPS = paths.INLINE_STOPS


@dataclass
class TrajectoryProblem:
    """One trajectory to compute: the path, its limits, the objective and how to sample the answer.

    ``path`` is in joint space; for a task-space request it is ``plan.path`` (the IK points of
    ``plan``, a ``core.cartesian.CartesianPlan``). ``start_path_velocity`` / ``end_path_velocity``
    are ds/dt in the path's units; ``gridpoints`` the caller's grid size (None: automatic), a minimum
    for TOPP-RA; ``tolerance`` the relative excess over the minimum time TOPP-RA may leave (None:
    ``core.topp.DEFAULT_TOLERANCE``; the CasADi objectives refuse it);
    ``duration`` (s), ``time_factor`` and ``weights`` (n_joints,) belong to ``jerk`` / ``energy``.
    ``polyline`` (K, n): the planner's waypoints (continuous joints unwound, repeats dropped), a straight
    segment between each two; ``waypoint_index`` (K_given,): the path waypoint of each given one.
    """

    path: JointPath
    limits: Limits
    joint_names: tuple[str, ...]
    robot: robots.RobotModel | None = None
    objective: str = "time"
    duration: float | None = None
    time_factor: float | None = None
    weights: float | list[float] | None = None
    start_path_velocity: float = 0.0
    end_path_velocity: float = 0.0
    gridpoints: int | None = None
    tolerance: float | None = None
    sampling: Sampling = Sampling()
    plan: cartesian.CartesianPlan | None = None
    # Joint waypoints: the polyline the planner checked (its deviation is reported, and refused
    # beyond path_tolerance), the given waypoints' indices into the path's (repeats dropped).
    polyline: np.ndarray | None = None
    path_tolerance: float | None = None
    waypoint_index: np.ndarray | None = None
    dropped_waypoints: list[int] = field(default_factory=list)
    unwound: list[waypoints_.Unwound] = field(default_factory=list)
    # TOPP-RA: also compute the maximum velocity curve (Grid.s_dot_max), for a caller that shows the grid.
    max_velocity_curve: bool = False

    @property
    def dof(self) -> int:
        return self.path.dof


@dataclass(frozen=True)
class Grid:
    """The solver's discretisation: path positions ``s``, path speeds ``s_dot`` at them, path
    accelerations ``s_ddot`` (TOPP-RA: at each stage's start, one fewer, and ``s_ddot_end`` at its
    end, linear in s between; CasADi: per node), the node times ``time`` (s), and for the CasADi
    objectives the path jerk per stage ``s_dddot``. TOPP-RA, when the problem asks for it:
    ``s_dot_max``, the maximum velocity curve, the largest path speed at each grid point that its
    limits admit with some path acceleration (so s_dot <= s_dot_max), 0 at corners."""

    s: np.ndarray
    s_dot: np.ndarray
    s_ddot: np.ndarray
    s_dddot: np.ndarray | None = None
    time: np.ndarray | None = None
    s_dot_max: np.ndarray | None = None
    s_ddot_end: np.ndarray | None = None


@dataclass(frozen=True)
class SolverReport:
    """How the solver got there: ``iterations`` are (grid points, duration) of each solve;
    ``converged``: ``estimated_excess`` is known and within ``tolerance`` (TOPP-RA; None for CasADi)."""

    method: str
    gridpoints: int
    estimated_excess: float | None
    converged: bool
    iterations: list[tuple[int, float]]
    tolerance: float | None = None
    status: str | None = None  # CasADi objectives: IPOPT's return status
    nlp_iterations: int | None = None
    nlp_ms: float | None = None


@dataclass(frozen=True)
class ObjectiveFigures:
    """CasADi objectives and the jerk-limited time: the TOPP-RA minimum time (s), the objective
    figures of the answer and of the TOPP-RA solution stretched to the same duration (see
    core.optimal; None where no TOPP-RA solution is computed)."""

    minimum_time: float
    value: dict
    comparison: dict | None


@dataclass(frozen=True)
class FrameTrack:
    """A task-space answer: the frame's poses at the sample times and its deviation from the plan."""

    plan: cartesian.CartesianPlan
    positions: np.ndarray  # (K, 3) m
    orientations: np.ndarray  # (K, 4) quaternions [x, y, z, w]
    deviation: cartesian.Tracking
    pose_times: np.ndarray | None  # s, when each pose is reached


@dataclass(frozen=True)
class PathDeviation:
    """The largest Euclidean joint-space distance (rad) of the motion from the polyline through the
    waypoints (measured on the path, which the motion follows): the segment (waypoints k -> k + 1)
    nearest the worst point, and its path position s and time (s)."""

    max: float
    segment: int
    s: float
    time: float


@dataclass
class Solution:
    """A verified answer: ``check`` passed, so every limit of ``limits`` holds on dense samples."""

    objective: str
    joint_names: tuple[str, ...]
    trajectory: Trajectory
    samples: Samples
    check: verify.Check
    limits: Limits
    grid: Grid
    solver: SolverReport
    waypoint_times: np.ndarray
    figures: ObjectiveFigures | None = None
    frame: FrameTrack | None = None
    path_deviation: PathDeviation | None = None
    dropped_waypoints: list[int] = field(default_factory=list)
    unwound: list[waypoints_.Unwound] = field(default_factory=list)
    timing_ms: dict[str, float] = field(default_factory=dict)  # solve, verify

    @property
    def duration(self) -> float:
        return self.trajectory.duration


@dataclass
class _Solved:
    """What an objective's solver gives back, before the dense check."""

    trajectory: Trajectory
    grid: Grid
    solver: SolverReport
    figures: ObjectiveFigures | None = None
    hint: str | None = None  # what to change when the dense check fails (None: the TOPP-RA grid's hint)


def solve(problem: TrajectoryProblem, budget: Budget = DEFAULT_BUDGET) -> Solution:
    """Solve, verify densely and sample ``problem``; see the module docstring for the refusals."""
    if problem.objective not in OBJECTIVES:
        raise InvalidInput(
            f"objective '{problem.objective}' is not available in this version; use one of {list(OBJECTIVES)}",
            field=("objective",),
        )
    if problem.sampling.count is not None:  # known before the solve: refused before it
        budget.check_samples(0.0, problem.sampling, problem.dof, frame=problem.plan is not None)
    if problem.sampling.at_waypoints and problem.plan is not None:
        raise InvalidInput("sample_at_waypoints samples joint waypoints; a cartesian path has poses: use "
                           "sample_count or sample_period (pose_times says when each pose is reached)",
                           field=("sample_at_waypoints",))
    t_solve = time.perf_counter()
    solved = _solve_time(problem, budget) if problem.objective == "time" else _solve_optimal(problem, budget)
    solve_ms = (time.perf_counter() - t_solve) * 1e3
    trajectory, names = solved.trajectory, problem.joint_names
    plan = problem.plan
    path_times = trajectory.waypoint_times()  # of the path's waypoints (repeats dropped)
    waypoint_times = path_times if problem.waypoint_index is None else path_times[problem.waypoint_index]
    t_verify = time.perf_counter()
    report = verify.check(trajectory, problem.limits, problem.robot)
    if not report.feasible:
        raise_limits_not_met(
            report, names, solved.solver.gridpoints, user_grid=problem.gridpoints is not None,
            frame=plan.frame if plan is not None else None, hint=solved.hint,
        )
    # After the check: a refused motion is refused as such, not as too many samples (whose advice,
    # followed, only led to the refusal)
    budget.check_samples(trajectory.duration, problem.sampling, problem.dof, frame=plan is not None,
                         waypoints=path_times.size)
    # measured on the dense check's samples, not evaluated again
    deviation = cartesian.tracking(plan, trajectory, report.times, report.positions) if plan is not None else None
    path_deviation = (
        _path_deviation(problem, trajectory) if problem.polyline is not None else None
    )
    verify_ms = (time.perf_counter() - t_verify) * 1e3
    if deviation is not None:
        cartesian.check_tracking(plan, deviation)
    if path_deviation is not None and problem.path_tolerance is not None:
        _check_path_tolerance(path_deviation, problem.path_tolerance, problem.path.interpolation)
    # At waypoints: one sample per path waypoint, so that times increase strictly (a controller
    # refuses a repeated time_from_start); a dropped repeat is its twin's sample.
    samples = trajectory.evaluate_with_torques(
        problem.sampling.times(trajectory.duration, path_times), problem.robot
    )
    frame = None
    if plan is not None:
        positions, rotations = robots.frame_placements(plan.robot, samples.positions, plan.frame_id)
        frame = FrameTrack(
            plan, positions, cartesian.quaternions(rotations), deviation,
            cartesian.path_times(plan, trajectory, plan.task.knots),
        )
    return Solution(
        objective=problem.objective,
        joint_names=names,
        trajectory=trajectory,
        samples=samples,
        check=report,
        limits=problem.limits,
        grid=solved.grid,
        solver=solved.solver,
        waypoint_times=waypoint_times,
        figures=solved.figures,
        frame=frame,
        path_deviation=path_deviation,
        dropped_waypoints=problem.dropped_waypoints,
        unwound=problem.unwound,
        timing_ms={"solve": solve_ms, "verify": verify_ms},
    )


DEVIATION_FLOOR = 1e-12  # rad: below it a path is on its polyline (where the largest is, is rounding)
# Points per path piece before the largest distance is refined: 64, fewer (down to 8) where the
# pieces are many, so that a path of thousands of short pieces is measured on ~20,000 points.
DEVIATION_SAMPLES = 64
DEVIATION_POINTS = 20_000


def _path_deviation(problem: TrajectoryProblem, trajectory: Trajectory) -> PathDeviation:
    """``PathDeviation`` of ``trajectory``. Its positions are the path's, so the distance is
    measured on the path: DEVIATION_SAMPLES points per piece (fewer on many pieces), then the
    largest refined by a bounded scalar search between its neighbours (it was measured on the
    dense check's samples, about 10 per grid stage: 405,000 on a 400-waypoint path, 0.1-0.3 s)."""
    path, polyline = problem.path, problem.polyline
    breaks = path.breaks
    per_piece = int(np.clip(DEVIATION_POINTS // (breaks.size - 1), 8, DEVIATION_SAMPLES))
    steps = np.arange(per_piece) / per_piece
    s = np.append((breaks[:-1, None] + np.diff(breaks)[:, None] * steps).ravel(), breaks[-1])
    distance, segment, k = paths.polyline_deviation_along(polyline, path.knots, path(s), s)
    if distance <= DEVIATION_FLOOR:
        return PathDeviation(0.0, 0, float(s[0]), 0.0)
    refined = optimize.minimize_scalar(
        lambda at: -paths.polyline_deviation(polyline, path(np.array([at]))).distance,
        bounds=(s[max(k - 1, 0)], s[min(k + 1, s.size - 1)]), method="bounded",
        options={"xatol": 1e-10 * path.length},
    )
    s_max = float(s[k])
    if -refined.fun > distance:
        s_max = float(refined.x)
        distance, segment, _ = paths.polyline_deviation(polyline, path(np.array([s_max])))
    if problem.waypoint_index is not None:  # in the given waypoints' numbering: the last copy of its start
        segment = int(np.searchsorted(problem.waypoint_index, segment + 1)) - 1
    return PathDeviation(float(distance), int(segment), s_max, float(trajectory.timing.time_at(np.array([s_max]))[0]))


def _check_path_tolerance(deviation: PathDeviation, tolerance: float, interpolation: str) -> None:
    """The planner checked the straight segments: a motion that leaves them by more is refused (the
    middle of a blend on a slight turn sits on its tolerance, so rounding above it is not a breach)."""
    if deviation.max > tolerance * (1 + 1e-9):
        k = deviation.segment
        advice = ("a larger path_tolerance" if interpolation == "blended" else
                  "interpolation blended or linear (which stay within it), or a larger path_tolerance")
        raise Infeasible(
            f"the path leaves the straight segment from waypoint {k} to {k + 1} by {deviation.max:.3g} rad at "
            f"t={deviation.time:.4g} s, beyond path_tolerance {tolerance:g} rad: use {advice}",
            field=("path_tolerance",),
            limit="path_tolerance",
            segment=k,
            value=deviation.max,
            bound=tolerance,
            time=deviation.time,
        )


def _solve_time(problem: TrajectoryProblem, budget: Budget) -> _Solved:
    """Objective "time": TOPP-RA on the adaptive grid; with jerk limits, sequential LP (core.jerk),
    on a path with corners run by run: one S-curve per straight run under kinematic limits
    (core.jerk.straight), else core.jerk on each (core.jerk.runs); CasADi (core.optimal) with a
    caller's gridpoints or on a task-space path with corners."""
    # A duration or weights sent with "time" would be silently dropped: the caller meant another
    # objective. time_factor is let through unused (DESIGN.md's example sends it with "time").
    for name in ("duration", "weights"):
        if getattr(problem, name) is not None:
            raise InvalidInput(
                f"{name} applies to the objectives jerk and energy; objective time finds the minimum "
                f"duration itself: remove {name}, or choose objective jerk or energy",
                field=(name,),
            )
    limits = problem.limits
    if limits.jerk is not None:
        # Stops at corners: each run between them is a motion of its own (core.jerk.runs). A caller's
        # gridpoints keeps the CasADi grid it sizes; a task-space plan with corners (its IK path's, not
        # a polyline's) stays CasADi's, untried run by run.
        corners = problem.path.corners.size > 0
        if corners and problem.plan is None and problem.gridpoints is None:
            if jerk.straight.applies(problem.path, limits, problem.start_path_velocity, problem.end_path_velocity):
                return _solve_straight_runs(problem)
            return _solve_jerk_limited(problem, budget)
        if corners:
            return _solve_optimal(problem, budget)
        return _solve_jerk_limited(problem, budget)
    if problem.tolerance is not None and problem.gridpoints is not None:  # one would be silently dropped
        raise InvalidInput(
            "tolerance sizes the automatic grid and gridpoints gives a grid of its own: give one of them",
            field=("tolerance",),
        )
    tolerance = topp.DEFAULT_TOLERANCE if problem.tolerance is None else problem.tolerance
    result = topp.time_optimal(
        problem.path,
        limits,
        problem.robot if limits.torque is not None else None,
        start_path_velocity=problem.start_path_velocity,
        end_path_velocity=problem.end_path_velocity,
        gridpoints=problem.gridpoints,
        tolerance=tolerance,
        joint_names=problem.joint_names,
        max_velocity_curve=problem.max_velocity_curve,
    )
    timing = result.trajectory.timing
    return _Solved(
        result.trajectory,
        Grid(timing.s, timing.s_dot, timing.u_start, time=timing.t, s_dot_max=result.s_dot_max,
             s_ddot_end=timing.u_end),
        SolverReport(
            method=result.method,
            gridpoints=result.grid_size,
            estimated_excess=None if np.isnan(result.estimated_excess) else result.estimated_excess,
            converged=result.converged,
            iterations=[tuple(it) for it in result.iterations],
            tolerance=tolerance,
            status=result.status,
        ),
    )


def _solve_jerk_limited(problem: TrajectoryProblem, budget: Budget) -> _Solved:
    """Objective "time" with limits.jerk: core.jerk (sequential LP) on a path without corners, or run
    by run on one with corners (no gridpoints: those go to core.optimal)."""
    _refuse_tolerance(problem, "the jerk-limited minimum time")
    common = dict(
        start_path_velocity=problem.start_path_velocity,
        end_path_velocity=problem.end_path_velocity,
        joint_names=problem.joint_names,
        budget_s=None if budget.time_s is None else JERK_BUDGET_SHARE * budget.time_s,
        max_gridpoints=budget.max_gridpoints,
    )
    by_runs = problem.path.corners.size > 0
    if by_runs:
        result = jerk.time_optimal_jerk_runs(problem.path, problem.limits, problem.robot, **common)
    else:
        result = jerk.time_optimal_jerk(problem.path, problem.limits, problem.robot,
                                        stages=None if problem.gridpoints is None else problem.gridpoints - 1, **common)
    traj, robot = result.trajectory, problem.robot
    weights = np.ones(problem.dof)
    value = optimal.figures(traj, robot, weights)
    comparison = None  # run by run there is no TOPP-RA solution of the whole path to compare
    if result.topp is not None:
        comparison = optimal.figures(result.topp, robot, weights)
        comparison["method"] = "toppra minimum time (no jerk limits)"
    status = "converged" if result.converged else "not-converged"
    if by_runs and problem.path.inline_corners.size:
        status = INLINE_STOPS
    return _Solved(
        traj,
        Grid(traj.s, traj.s_dot, traj.s_ddot, traj.s_dddot, traj.t),
        SolverReport(
            method=jerk.METHOD,
            gridpoints=result.grid_size,
            estimated_excess=None if np.isnan(result.estimated_excess) else result.estimated_excess,
            converged=result.converged,
            iterations=[tuple(it) for it in result.iterations],
            status=status,
            nlp_iterations=result.lp_iterations,
            nlp_ms=result.lp_seconds * 1e3,
        ),
        ObjectiveFigures(result.minimum_time, {k: v for k, v in value.items() if k != "duration"}, comparison),
        "use looser limits.jerk, or gridpoints (a CasADi solve on that grid)" if by_runs
        else f"use more gridpoints than {result.grid_size}, or looser limits.jerk",
    )


def _solve_straight_runs(problem: TrajectoryProblem) -> _Solved:
    """Objective "time" with limits.jerk on a linear path with corners and kinematic limits: the
    S-curve of each straight run (core.jerk.straight), and the runs' minimum time without the jerk
    limit in closed form (so no comparison)."""
    _refuse_tolerance(problem, "the jerk-limited minimum time")
    result = jerk.straight.time_optimal_straight(problem.path, problem.limits)
    traj = result.trajectory
    value = optimal.figures(traj, problem.robot, np.ones(problem.dof))
    return _Solved(
        traj,
        Grid(traj.s, traj.s_dot, traj.s_ddot, traj.s_dddot, traj.t),
        SolverReport(
            method=jerk.straight.METHOD,
            gridpoints=traj.t.size,
            # each run's closed-form optimum; at an inline corner the optimum of motions that stop there
            estimated_excess=0.0 if result.exact else None,
            converged=result.exact,
            iterations=[(traj.t.size, traj.duration)],
            status="exact" if result.exact else INLINE_STOPS,
        ),
        ObjectiveFigures(float(result.jerk_free_durations.sum()),
                         {k: v for k, v in value.items() if k != "duration"}, None),
        "give gridpoints to solve it on a grid instead (a CasADi solve)",
    )


def _refuse_tolerance(problem: TrajectoryProblem, solver: str) -> None:
    """tolerance is TOPP-RA's: with another solver it would be silently dropped, so it is refused."""
    if problem.tolerance is not None:
        raise InvalidInput(
            f"tolerance applies to the TOPP-RA minimum-time solve (objective time without limits.jerk), not to "
            f"{solver}: remove it (gridpoints sets their grid)",
            field=("tolerance",),
        )


def _solve_optimal(problem: TrajectoryProblem, budget: Budget) -> _Solved:
    """Objectives "jerk", "energy" and jerk-limited "time": core.optimal (CasADi / IPOPT)."""
    _refuse_tolerance(problem, f"the CasADi objectives "
                      f"({'jerk-limited time' if problem.objective == 'time' else problem.objective})")
    result = optimal.optimise(
        problem.path,
        problem.limits,
        problem.robot,
        problem.objective,
        duration=problem.duration,
        time_factor=problem.time_factor,
        weights=problem.weights,
        start_path_velocity=problem.start_path_velocity,
        end_path_velocity=problem.end_path_velocity,
        stages=None if problem.gridpoints is None else problem.gridpoints - 1,
        budget_s=budget.time_s,
        joint_names=problem.joint_names,
    )
    traj = result.trajectory
    # The CasADi grid is a stage count and its margins were already tightened: more stages (or
    # more time, which moves every limit away) is what helps, not a smoother path.
    hint = f"use more gridpoints than {result.grid_size}" + (
        ", or a larger time_factor or duration" if problem.objective != "time" else ", or looser limits.jerk"
    )
    return _Solved(
        traj,
        Grid(traj.s, traj.s_dot, traj.s_ddot, traj.s_dddot, traj.t),
        SolverReport(
            method="casadi-ipopt-piecewise-constant-path-jerk",
            gridpoints=result.grid_size,
            estimated_excess=result.estimated_excess,
            converged=result.converged,
            iterations=[tuple(it) for it in result.rounds],
            status=result.status,
            nlp_iterations=result.nlp_iterations,
            nlp_ms=result.nlp_seconds * 1e3,
        ),
        ObjectiveFigures(
            result.minimum_time, {k: v for k, v in result.value.items() if k != "duration"}, result.comparison
        ),
        hint,
    )

"""The entry point: ``optimise(path, limits, robot, objective, ...)``, its checks of the request,
its total time T (s), per-joint weights (n,), and its result ``OptimalResult`` (the trajectory,
T_min in s, IPOPT's status, iterations and seconds, (grid points, duration in s) per solve, the
``figures`` of the result and of TOPP-RA stretched to its duration, and its ``accuracy``). Before
any solve its predicted cost is checked against the time budget (``cost.check``). The solve
itself is ``rounds.Problem.solve``; the accuracy estimate ``accuracy.estimate``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from ..errors import Infeasible, InvalidInput
from ..jerk.straight import time_optimal_straight
from ..limits import Limits
from ..paths import JointPath
from ..profiles.single import minimum_durations
from ..topp import time_optimal
from ..trajectory import JerkTimedTrajectory
from . import accuracy, build, cost
from .accuracy import Accuracy
from .figures import figures
from .rounds import Problem, Solved
from .solve import Tally

OBJECTIVES = ("jerk", "energy", "time")
DEFAULT_TIME_FACTOR = 1.5
DEFAULT_STAGES = 60
MIN_STAGES, MAX_STAGES = 4, 2000


@dataclass
class OptimalResult:
    """What ``optimise`` answers: the trajectory (N+1 nodes, s(t) cubic per stage) and its report."""

    trajectory: JerkTimedTrajectory
    objective: str
    minimum_time: float  # s, TOPP-RA (no jerk limits)
    status: str  # IPOPT return status of the last solve
    nlp_iterations: int  # IPOPT iterations, all solves
    nlp_seconds: float  # IPOPT wall time, all solves
    nlp_cpu_seconds: float  # IPOPT process CPU time, all solves
    rounds: list[tuple[int, float]] = field(default_factory=list)  # (grid points, duration) per solve
    value: dict = field(default_factory=dict)  # figures of the result (see ``figures``)
    comparison: dict = field(default_factory=dict)  # figures of TOPP-RA stretched to the duration
    accuracy: Accuracy = field(default_factory=lambda: Accuracy(None))  # estimated excess (``accuracy``)
    predicted_seconds: float | None = None  # the cost predicted before solving (``cost.Prediction``)

    @property
    def estimated_excess(self) -> float | None:
        """Relative excess of the objective over its optimum (``accuracy``); None: unknown."""
        return self.accuracy.excess

    @property
    def converged(self) -> bool:
        return self.accuracy.converged

    @property
    def grid_size(self) -> int:
        return self.trajectory.t.size


def weight_vector(weights, dof: int) -> np.ndarray:
    """Per-joint weights (dof,), finite and >= 0, not all zero; default 1 for every joint."""
    if weights is None:
        return np.ones(dof)
    w = np.asarray(weights, float)
    per_joint = w.ndim == 1
    if w.ndim == 0:
        w = np.full(dof, float(w))
    if w.shape != (dof,):
        raise InvalidInput(
            f"weights must be a number or one number per joint ({dof}), got {w.size}", field=("weights",)
        )
    for j, v in enumerate(w):
        if not (np.isfinite(v) and v >= 0):
            raise InvalidInput(
                f"weights[{j}] must be finite and >= 0, got {v:g}",
                field=("weights", j) if per_joint else ("weights",),
            )
    if not w.any():
        raise InvalidInput("at least one weight must be positive", field=("weights",))
    return w


def optimise(
    path: JointPath,
    limits: Limits,
    robot=None,
    objective: str = "jerk",
    *,
    duration: float | None = None,
    time_factor: float | None = None,
    weights=None,
    start_path_velocity: float = 0.0,
    end_path_velocity: float = 0.0,
    stages: int | None = None,
    budget_s: float | None = None,
    joint_names: tuple[str, ...] | None = None,
    group: bool = True,
    estimate: bool = True,
) -> OptimalResult:
    """Solve ``objective`` along ``path``; see the package docstring.

    ``duration`` (s) or ``time_factor`` (x T_min) fix T for ``jerk`` and ``energy``; ``stages`` is
    N (default ``DEFAULT_STAGES``); ``budget_s`` bounds the CPU time of each IPOPT solve (s).
    ``group``: short path pieces are grouped into segments (``group_pieces``), with one segment
    per piece where that gives no feasible trajectory; False: one segment per piece only (the
    exact layout, about 3 stages per piece; for comparisons). ``estimate``: measure the answer's
    accuracy (``accuracy.estimate``: a second solve on half the stages); False: ``accuracy`` unknown.

    With ``budget_s`` (the time budget of the request, s, from this call on), a problem whose
    predicted cost (``cost.Prediction``: its solve and the estimate's) exceeds it is refused before
    any IPOPT solve (BudgetExceeded at gridpoints), and the steps that come after the first solve
    are skipped where they are predicted to pass it (the one-segment-per-piece fallback) or to pass
    ``build.WALL_SHARE`` of it (the estimate's solve, predicted from what the first solve took).
    """
    started = time.perf_counter()
    deadline = None if budget_s is None else started + float(budget_s)
    N = _checked_stages(objective, limits, robot, stages)
    w = weight_vector(weights, path.dof)
    if joint_names is None:
        joint_names = robot.joint_names if robot is not None else tuple(f"joint {j}" for j in range(path.dof))
    topp = time_optimal(
        path,
        limits,
        robot if limits.torque is not None else None,
        start_path_velocity=start_path_velocity,
        end_path_velocity=end_path_velocity,
        joint_names=joint_names,
    ).trajectory
    T = _total_time(objective, duration, time_factor, topp.duration)
    if T is not None and limits.jerk is not None and start_path_velocity == 0 and end_path_velocity == 0:
        _check_jerk_time(T, duration is not None, topp.duration, path, limits, joint_names)
    problem = Problem.create(
        path, limits, robot, objective, T, topp, w, start_path_velocity, end_path_velocity, N, budget_s, group
    )
    solves = [problem.prediction()]
    if estimate:
        solves.append(accuracy.half_problem(problem).prediction())
    prediction = cost.Prediction(tuple(solves))
    least = replace(problem, stages=MIN_STAGES).prediction()[0].stages
    cost.check(prediction, budget_s, objective, problem.stages, spent=time.perf_counter() - started, least=least)
    # Every IPOPT solve, the estimate's included, ends within the share of the budget they may take,
    # so that the dense check and the answer still fit (past the budget the pool kills the job: a 504).
    optional = None if budget_s is None else started + build.WALL_SHARE * float(budget_s)
    tally = Tally(stop_at=optional)
    solving = time.perf_counter()
    solved = problem.solve(tally, deadline)
    answer_seconds = time.perf_counter() - solving
    value = figures(solved.trajectory, robot, w)
    acc = (accuracy.estimate(problem, solved, value, robot, tally, optional, answer_seconds=answer_seconds)
           if estimate else accuracy.Accuracy(None, reason="not asked"))
    result = _result(problem, robot, solved, value, acc, tally)
    result.predicted_seconds = prediction.seconds
    return result


def _checked_stages(objective: str, limits: Limits, robot, stages: int | None) -> int:
    """N, once the objective, its robot and limits, and the stage count are valid (else InvalidInput)."""
    if objective not in OBJECTIVES:
        raise InvalidInput(f"objective '{objective}' is not one of {list(OBJECTIVES)}", field=("objective",))
    if objective == "energy" and robot is None:
        raise InvalidInput("objective energy needs a robot model: give 'robot'", field=("robot",))
    if objective == "time" and limits.jerk is None:
        raise InvalidInput(
            "the CasADi time objective is for jerk limits; without limits.jerk use core.topp.time_optimal",
            field=("limits", "jerk"),
        )
    N = DEFAULT_STAGES if stages is None else int(stages)
    if not MIN_STAGES <= N <= MAX_STAGES:
        raise InvalidInput(
            f"the number of stages (gridpoints - 1) must be in [{MIN_STAGES}, {MAX_STAGES}], got {N}",
            field=("gridpoints",),
        )
    return N


def _total_time(objective: str, duration: float | None, time_factor: float | None, t_min: float) -> float | None:
    """T (s): ``duration``, else ``time_factor`` x t_min; None for ``time`` (minimised). Infeasible below t_min."""
    if objective == "time":
        return None
    if duration is not None:
        T, where = float(duration), ("duration",)
    else:
        factor = DEFAULT_TIME_FACTOR if time_factor is None else float(time_factor)
        T, where = factor * t_min, ("time_factor",)
    if not (np.isfinite(T) and T >= t_min):
        raise Infeasible(
            f"the total time {T:.6g} s is below the minimum time {t_min:.6g} s that the limits allow "
            f"along this path (TOPP-RA); give duration >= {t_min:.6g} or time_factor >= 1",
            field=where,
            limit="duration",
            duration=T,
            minimum_time=t_min,
        )
    return T


class RestToRest(NamedTuple):
    """``rest_to_rest_time``: the bound (s), and the joint (index) and net displacement of the
    largest of its terms."""

    seconds: float
    joint: int
    distance: float


def rest_to_rest_time(path: JointPath, limits: Limits) -> RestToRest:
    """A lower bound on the duration of any motion along ``path`` at rest at its ends and corners
    (speed and acceleration 0) that keeps the joint jerk limits and the velocity and acceleration
    limits: over the path's runs (between corners), the sum of the largest over the joints of the
    rest-to-rest S-curve time of the joint's net displacement in the run (the least time of any
    one-joint motion between those rests, ``core.profiles.single.minimum_durations``); on a linear
    path, whose runs are straight, the least time itself: the path's S-curve of each run
    (``core.jerk.straight``; with the joints' bounds coupled it can only be longer). The joint is
    the largest one-joint term's. ``limits.jerk`` must be set."""
    total, worst = 0.0, (0.0, 0, 0.0)
    for run in path.runs():
        d = np.abs(run.waypoints[-1] - run.waypoints[0])
        times = minimum_durations("s-curve", d, limits)
        j = int(np.argmax(times))
        total += float(times[j])
        worst = max(worst, (float(times[j]), j, float(d[j])))
    if path.interpolation == "linear":
        total = max(total, float(time_optimal_straight(path, limits).run_durations.sum()))
    return RestToRest(total, worst[1], worst[2])


def _check_jerk_time(T: float, given: bool, t_min: float, path: JointPath, limits: Limits, joint_names) -> None:
    """Infeasible (at duration if ``given``, else time_factor) where the fixed total time ``T`` is
    below ``rest_to_rest_time``: no motion keeps the jerk limits in it, and IPOPT took the whole
    budget to stop (a 3-waypoint Panda path, jerk 5 rad/s^3, the default 1.5 x the 0.19 s minimum
    time without jerk limits: 447 iterations, a 504; its jerk-limited minimum time is 1.51 s). The
    suggested values are rounded up, so that following them is not refused again; on a linear
    path, where the bound is the least time itself, NEAR_LEAST above it."""
    least, j, moved = rest_to_rest_time(path, limits)
    if T >= least:
        return
    runs = len(path.runs())
    where = f" over its {runs} runs between corners" if runs > 1 else ""
    linear = path.interpolation == "linear"
    advised = least * (1.0 + NEAR_LEAST) if linear else least
    duration, factor = _round_up(advised, 6), _round_up(advised / t_min, 4)
    why = ("each straight run from rest to rest under the path's velocity, acceleration and jerk limits"
           if linear else f"{joint_names[j]} moves {moved:.4g} from rest to rest with |jerk| <= {limits.jerk[j]:g}")
    near = f" ({100 * NEAR_LEAST:g}% over it: the solver keeps a margin from the limits)" if linear else ""
    raise Infeasible(
        f"the total time {T:.6g} s is below {least:.6g} s, the least in which the motion can keep the jerk "
        f"limits{where} ({why}); "
        f"the jerk-limited minimum time (objective time with limits.jerk) is at least that: give duration >= "
        f"{duration:.6g} or time_factor >= {factor:.4g}{near}",
        field=("duration",) if given else ("time_factor",),
        limit="jerk",
        joint=None if linear else joint_names[j],  # on a line the joints' limits bind together
        duration=T,
        least_duration=least,
        minimum_time=t_min,
        least_time_factor=least / t_min,
    )


# Above the straight runs' least time, the advice's margin: the CasADi model holds its limits at
# core.optimal.rounds.MARGINS (0.995-0.999), and at that time itself, or 0.5% over it, IPOPT found
# three linear paths infeasible; 1% over, all three solved (a reviewer, 2026-12-25).
NEAR_LEAST = 0.01


def _round_up(x: float, digits: int) -> float:
    """x rounded up to ``digits`` significant digits."""
    if x <= 0 or not np.isfinite(x):
        return x
    scale = 10.0 ** (digits - 1 - int(np.floor(np.log10(x))))
    return float(np.ceil(x * scale) / scale)


def _result(problem: Problem, robot, solved: Solved, value: dict, acc: accuracy.Accuracy,
            tally: Tally) -> OptimalResult:
    """The result with its figures and those of TOPP-RA stretched to its duration."""
    objective, w = problem.objective, problem.weights
    traj, status = solved.trajectory, solved.status
    comparison = figures(problem.topp, robot, w, duration=traj.duration if objective != "time" else None)
    comparison["method"] = (
        "toppra, stretched uniformly in time to the duration"
        if objective != "time"
        else "toppra minimum time (no jerk limits)"
    )
    return OptimalResult(
        traj, objective, problem.t_min, status, tally.iterations, tally.seconds, tally.cpu_seconds, tally.rounds,
        value, comparison, acc,
    )


def min_jerk(path: JointPath, limits: Limits, robot=None, **kw) -> OptimalResult:
    """``optimise(..., "jerk")``: least integrated squared joint jerk in the total time."""
    return optimise(path, limits, robot, "jerk", **kw)


def min_energy(path: JointPath, limits: Limits, robot, **kw) -> OptimalResult:
    """``optimise(..., "energy")``: least integrated squared joint torque in the total time."""
    return optimise(path, limits, robot, "energy", **kw)


def min_time_jerk_limited(path: JointPath, limits: Limits, robot=None, **kw) -> OptimalResult:
    """``optimise(..., "time")``: the minimum time with ``limits.jerk`` (and every other limit)."""
    return optimise(path, limits, robot, "time", **kw)

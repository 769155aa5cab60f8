"""The jerk-limited minimum time along a path with corners, run by run.

With a jerk limit a path stops at a corner with zero path acceleration (its direction turns there,
and a joint's acceleration q' s_ddot must be continuous), so its runs between corners are
independent motions, at rest where they meet, and the fastest motion of the path is the fastest
of each run in turn: ``time_optimal_jerk`` on every run (the first keeps the path's start speed,
the last its end speed), the answers joined at the corners. (At ``JointPath.inline_corners`` a
motion need not stop so; the answer says it is not the optimum there.)

The budget: a run is not refused on core.jerk's own prediction (25 + 25 LPs, several times what a
short run takes: 0.77 s predicted for 0.1-0.18 s runs of a UR10 polyline); each may run until the
deadline, and once one has been timed, a path whose remaining runs would not fit at the pace so
far is refused before they run.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..errors import BudgetExceeded, OutOfTime, ToppError
from ..limits import Limits
from ..paths import JointPath
from ..refusal import raise_limits_not_met
from ..topp import at_corner
from ..trajectory import StageJerkTrajectory
from ..verify import Check
from .solve import CONVERGED, JerkResult, time_optimal_jerk

ADVICE = "use fewer waypoints, interpolation blended (no stops), a larger limits.jerk, or no limits.jerk"


def time_optimal_jerk_runs(
    path: JointPath,
    limits: Limits,
    robot=None,
    *,
    start_path_velocity: float = 0.0,
    end_path_velocity: float = 0.0,
    joint_names=None,
    budget_s: float | None = None,
    max_gridpoints: int | None = None,
) -> JerkResult:
    """``time_optimal_jerk`` of each run of ``path`` (which has corners), joined. The result's
    ``estimated_excess`` is the runs' weighted by their durations (NaN at an inline corner),
    ``converged`` whether each run's is and that within core.jerk's bound; ``minimum_time`` is the
    runs' TOPP-RA minimum times summed (``topp`` None: no solution of the whole path), ``iterations``
    and the LP counts the runs' in turn. Raises ``BudgetExceeded`` (at ``waypoints``) when the runs
    still to go would not fit ``budget_s`` at the pace so far, ``OutOfTime`` (at ``waypoints``)
    when a run runs out of it, core.refusal's limits-not-met where a run's own dense check still
    fails (the others are not solved; its times the path's), and a run's other errors as the
    path's, naming the run's waypoints (``core.topp.at_corner``: an end of the run that is a
    corner says so)."""
    started = time.perf_counter()
    runs = path.runs()
    names = tuple(joint_names) if joint_names is not None else tuple(f"joint{j}" for j in range(path.dof))
    results: list[JerkResult] = []
    offset = 0.0  # the run's start time in the path's motion
    for k, run in enumerate(runs):
        elapsed = time.perf_counter() - started
        if budget_s is not None:
            if elapsed >= budget_s:
                raise _out_of_time(len(runs), k, elapsed, budget_s)
            if k and elapsed + elapsed / k * (len(runs) - k) > budget_s:
                raise _over_budget(len(runs), k, elapsed + elapsed / k * (len(runs) - k), budget_s)
        try:
            result = time_optimal_jerk(
                run, limits, robot,
                start_path_velocity=start_path_velocity if k == 0 else 0.0,
                end_path_velocity=end_path_velocity if k == len(runs) - 1 else 0.0,
                joint_names=names,
                budget_s=None if budget_s is None else budget_s - elapsed,
                max_gridpoints=max_gridpoints,
                refuse_predicted=False,
            )
        except OutOfTime as exc:
            raise _out_of_time(len(runs), k, time.perf_counter() - started, budget_s) from exc
        except ToppError as exc:
            start, end = run.interval
            raise _in_run(at_corner(exc, k, len(runs), start, end), path, k) from None
        if result.check is not None and not result.check.feasible:
            raise_limits_not_met(_later(result.check, offset), names, result.grid_size, user_grid=False,
                                 hint=f"use looser limits.jerk, or gridpoints (a CasADi solve on that grid); in the "
                                      f"run between waypoints {_ends(path, k)}")
        results.append(result)
        offset += result.trajectory.duration
    return _joined(path, results)


def _later(report: Check, offset: float) -> Check:
    """A run's dense check with its times in the path's motion (the run starts ``offset`` s in)."""
    worst = {q: dataclasses.replace(w, time=w.time + offset) for q, w in report.worst.items()}
    times = None if report.times is None else report.times + offset
    return dataclasses.replace(report, worst=worst, times=times)


def _bounds(path: JointPath, k: int) -> tuple[int, int]:
    """The path waypoints run ``k`` goes between."""
    return int(path.run_bounds[k]), int(path.run_bounds[k + 1])


def _ends(path: JointPath, k: int) -> str:
    """The path waypoints run ``k`` goes between, as 'a and b'."""
    return "{} and {}".format(*_bounds(path, k))


def _in_run(exc: ToppError, path: JointPath, k: int) -> ToppError:
    """``exc`` of run ``k`` as the path's error: the message names the run's waypoints, and so does
    ``details.run_waypoints``."""
    return type(exc)(f"{exc.message} (in the run between waypoints {_ends(path, k)})", field=exc.field,
                     run_waypoints=list(_bounds(path, k)), **exc.details)


def _over_budget(runs: int, done: int, predicted: float, budget_s: float) -> BudgetExceeded:
    return BudgetExceeded(
        f"the jerk-limited minimum time of this path's {runs} runs between corners (a linear path stops at "
        f"each) is predicted to take {predicted:.3g} s at the pace of the {done} solved first, over its share of "
        f"the time budget, {budget_s:.3g} s: {ADVICE}, or a larger time budget (TOPP_SOLVE_TIMEOUT_S)",
        field=("waypoints",),
        budget="time",
        predicted_s=predicted,
        time_budget_s=budget_s,
        runs=runs,
        runs_solved=done,
    )


def _out_of_time(runs: int, done: int, elapsed: float, budget_s: float) -> OutOfTime:
    return OutOfTime(
        f"the jerk-limited minimum time of this path's {runs} runs between corners ran out of its share of the "
        f"time budget, {budget_s:.3g} s, after {done} of them ({elapsed:.3g} s): {ADVICE}, or a larger time budget "
        "(TOPP_SOLVE_TIMEOUT_S)",
        field=("waypoints",),
        budget="time",
        time_budget_s=budget_s,
        runs=runs,
        runs_solved=done,
    )


def _joined(path: JointPath, results: list[JerkResult]) -> JerkResult:
    """One trajectory of the runs' along ``path``: their nodes in turn, each corner's once (both
    runs are at rest there with zero path acceleration)."""
    t, s, s_dot, s_ddot, s_dddot = [], [], [], [], []
    offset = 0.0
    for k, result in enumerate(results):
        traj = result.trajectory
        first = 0 if k == 0 else 1  # the corner node ends the run before
        t.append(offset + traj.t[first:])
        s.append(traj.s[first:])
        s_dot.append(traj.s_dot[first:])
        s_ddot.append(traj.s_ddot[first:])
        s_dddot.append(traj.s_dddot)
        offset += traj.duration
    trajectory = StageJerkTrajectory(path, *(np.concatenate(a) for a in (t, s, s_dot, s_ddot, s_dddot)))
    durations = np.array([r.trajectory.duration for r in results])
    excess = float(np.dot([r.estimated_excess for r in results], durations) / durations.sum())
    if path.inline_corners.size:  # the runs stop there; the path's optimum need not (core.jerk.straight)
        excess = float("nan")
    converged = all(r.converged for r in results) and excess <= CONVERGED
    return JerkResult(
        trajectory,
        float(sum(r.minimum_time for r in results)),
        None,
        excess,
        bool(converged),
        [it for r in results for it in r.iterations],
        sum(r.lp_iterations for r in results),
        sum(r.lp_seconds for r in results),
    )

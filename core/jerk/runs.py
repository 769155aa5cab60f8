"""The jerk-limited minimum time along a path with corners, run by run.

With a jerk limit a path stops at a corner with zero path acceleration (its direction turns there,
and a joint's acceleration q' s_ddot must be continuous), so its runs between corners are
independent motions, at rest where they meet, and the fastest motion of the path is the fastest
of each run in turn: ``time_optimal_jerk`` on every run (the first keeps the path's start speed,
the last its end speed), the answers joined at the corners. Each run may take what is left of the
budget (core.jerk's own prediction, 25 + 25 LPs, is several times what a short run takes: 0.77 s
predicted for 0.1-0.18 s runs of a UR10 polyline), and once one has been timed, a path whose runs
still to go would take longer at the pace so far is refused before they run.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import BudgetExceeded, OutOfTime
from ..limits import Limits
from ..paths import JointPath
from ..topp import time_optimal
from ..trajectory import StageJerkTrajectory
from .solve import CONVERGED, JerkResult, time_optimal_jerk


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
    ``estimated_excess`` is the runs' weighted by their durations (NaN where the path turns
    straight back: see ``JointPath.reversals``), ``converged`` whether each run's is and that
    within core.jerk's bound; ``iterations`` and the LP counts are the runs' in turn,
    ``topp`` and ``minimum_time`` TOPP-RA's on the whole path (first: where even the jerk-free
    problem has no solution, its error). Raises ``BudgetExceeded`` (at ``waypoints``) when the runs
    are predicted over ``budget_s``, ``OutOfTime`` when one runs out of it."""
    started = time.perf_counter()
    topp = time_optimal(
        path, limits, robot if limits.torque is not None else None, start_path_velocity=start_path_velocity,
        end_path_velocity=end_path_velocity, joint_names=joint_names,
    ).trajectory
    runs = path.runs()
    results: list[JerkResult] = []
    runs_started = time.perf_counter()
    for k, run in enumerate(runs):
        left = None if budget_s is None else budget_s - (time.perf_counter() - started)
        if left is not None and results:
            pace = (time.perf_counter() - runs_started) / k  # s per run so far
            if pace * (len(runs) - k) > left:
                raise _over_budget(len(runs), k, pace, budget_s)
        try:
            results.append(time_optimal_jerk(
                run, limits, robot,
                start_path_velocity=start_path_velocity if k == 0 else 0.0,
                end_path_velocity=end_path_velocity if k == len(runs) - 1 else 0.0,
                joint_names=joint_names,
                budget_s=left,
                max_gridpoints=max_gridpoints,
            ))
        except OutOfTime:
            raise
        except BudgetExceeded as exc:
            if exc.details.get("budget") != "time":
                raise
            # the run's own prediction, from its pilot, is over all that is left: the path's, at that pace
            raise _over_budget(len(runs), k, exc.details.get("predicted_s", float("nan")), budget_s) from exc
    return _joined(path, topp, results)


def _over_budget(runs: int, done: int, seconds_per_run: float, budget_s: float) -> BudgetExceeded:
    predicted = seconds_per_run * runs
    return BudgetExceeded(
        f"the jerk-limited minimum time of this path's {runs} runs between corners (a linear path stops at "
        f"each) is predicted to take {predicted:.3g} s at {seconds_per_run:.3g} s a run, over the time budget of "
        f"{budget_s:.3g} s: use fewer waypoints, interpolation blended (no stops), a larger limits.jerk, or no "
        f"limits.jerk",
        field=("waypoints",),
        budget="time",
        predicted_s=predicted,
        time_budget_s=budget_s,
        runs=runs,
        runs_solved=done,
    )


def _joined(path: JointPath, topp, results: list[JerkResult]) -> JerkResult:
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
    if path.reversals.size:  # the runs' optimum stops there; the path's may turn decelerating (core.jerk.straight)
        excess = float("nan")
    converged = all(r.converged for r in results) and excess <= CONVERGED
    return JerkResult(
        trajectory,
        topp.duration,
        topp,
        excess,
        bool(converged),
        [it for r in results for it in r.iterations],
        sum(r.lp_iterations for r in results),
        sum(r.lp_seconds for r in results),
    )

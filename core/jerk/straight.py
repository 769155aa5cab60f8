"""The jerk-limited minimum time along a path of straight runs between corners, under velocity,
acceleration and jerk limits only: exact, one S-curve per run.

With a jerk limit a path stops at a corner with zero path acceleration (its direction turns there,
and a joint's acceleration q' s_ddot must be continuous), so the runs between corners are
independent rest-to-rest motions. On a straight run q(s) = q_a + (s - s_a) q', q' constant, a
joint's velocity, acceleration and jerk are q'_j times the path's, so its limits are the path's:
V = min_j v_j / |q'_j|, A and J alike, and the fastest motion is the one-dimensional
time-optimal rest-to-rest S-curve over the run's length (``core.profiles.single``, checked against
Ruckig in the tests). Torque and frame speed limits do not scale so (core.optimal has them), nor
does a moving end start at rest.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..limits import Limits
from ..paths import JointPath
from ..profiles.single import scurve_minimum, scurve_phases
from ..trajectory import StageJerkTrajectory

METHOD = "s-curve-per-straight-run"
PHASE_FLOOR = 1e-12  # of its run's duration: a phase this short (rounding of a phase not needed) is left out


class StraightRuns(NamedTuple):
    """The answer: the trajectory (a node at every phase change, the corners at rest) and each
    run's duration (R,) in s."""

    trajectory: StageJerkTrajectory
    run_durations: np.ndarray


def applies(path: JointPath, limits: Limits, start_path_velocity: float, end_path_velocity: float) -> bool:
    """Whether ``time_optimal_straight`` solves this jerk-limited minimum time exactly: a linear path
    with corners (every run straight), velocity, acceleration and jerk limits only, at rest at both ends."""
    return (path.interpolation == "linear" and path.corners.size > 0 and limits.jerk is not None
            and limits.torque is None and limits.cartesian is None
            and start_path_velocity == 0.0 and end_path_velocity == 0.0)


def _path_bound(limit: np.ndarray | None, slopes: np.ndarray) -> float | None:
    """The path's bound min_j limit_j / |q'_j| over the moving joints; None where none binds."""
    if limit is None:
        return None
    moving = slopes > 0
    bound = float(np.min(np.asarray(limit, float)[moving] / slopes[moving])) if moving.any() else np.inf
    return bound if np.isfinite(bound) else None


def time_optimal_straight(path: JointPath, limits: Limits) -> StraightRuns:
    """The exact jerk-limited minimum time along ``path`` (``applies`` must hold)."""
    t, s, s_dot, s_ddot, s_dddot = [0.0], [float(path.knots[0])], [0.0], [0.0], []
    durations = []
    for run in path.runs():
        start, end = run.interval
        # Within a run the slopes agree to LINEAR_CORNER_TOLERANCE; the largest of each joint bounds it.
        slopes = np.abs(np.diff(run.waypoints, axis=0) / np.diff(run.knots)[:, None]).max(axis=0)
        jerk = _path_bound(limits.jerk, slopes)
        accel, speed = _path_bound(limits.acceleration, slopes), _path_bound(limits.velocity, slopes)
        length = end - start
        duration = scurve_minimum(length, jerk, accel, speed)
        phases = scurve_phases(length, duration, jerk, accel)
        t_start = t_run = t[-1]
        x, v, a = start, 0.0, 0.0
        for h, j in zip(phases.durations, phases.jerks, strict=True):
            if h <= PHASE_FLOOR * duration:
                continue
            x, v, a = x + v * h + a * h**2 / 2 + j * h**3 / 6, v + a * h + j * h**2 / 2, a + j * h
            t_run += h
            t.append(t_run)
            s.append(x)
            s_dot.append(v)
            s_ddot.append(a)
            s_dddot.append(j)
        s[-1], s_dot[-1], s_ddot[-1] = end, 0.0, 0.0  # on the corner at rest (rounding of the phases)
        durations.append(t_run - t_start)
    trajectory = StageJerkTrajectory(path, t, s, s_dot, s_ddot, s_dddot)
    return StraightRuns(trajectory, np.asarray(durations))

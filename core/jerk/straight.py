"""The jerk-limited minimum time along a path of straight runs between corners, under velocity,
acceleration and jerk limits only: one S-curve per run, exact where the path does not reverse.

With a jerk limit a path stops at a corner with zero path acceleration (its direction turns there,
and a joint's acceleration q' s_ddot must be continuous), so the runs between corners are
independent rest-to-rest motions. On a straight run q(s) = q_a + (s - s_a) q', q' constant, a
joint's velocity, acceleration and jerk are q'_j times the path's, so its limits are the path's:
V = min_j v_j / |q'_j|, A and J alike, and the fastest motion is the one-dimensional
time-optimal rest-to-rest S-curve over the run's length (``core.profiles.single``, checked against
Ruckig in the tests). Where the path turns straight back (``JointPath.inline_corners``) the
joints' accelerations do not step if the path's changes sign there, so a motion may turn
decelerating and is faster than one that stops at rest (1-D [0, 1, 0] at v 1, a 2, j 10: 3.207 s
turning at -2 rad/s^2 against 3.4 s), and at collinear waypoints whose knots change the path
speed it need not stop at all: there the answer is this restricted optimum, not the optimum. Torque and
frame speed limits do not scale so (core.optimal has them), nor does a moving end start at rest.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..limits import Limits
from ..paths import JointPath
from ..profiles.single import minimum_durations, scurve_minimum, scurve_phases
from ..trajectory import StageJerkTrajectory

METHOD = "s-curve-per-straight-run"


class StraightRuns(NamedTuple):
    """The answer: the trajectory (a node at every phase change, the corners at rest), each run's
    duration (R,) and its minimum time without the jerk limit (R,), in s, and whether that is the
    optimum (no inline corner: see the module docstring)."""

    trajectory: StageJerkTrajectory
    run_durations: np.ndarray
    jerk_free_durations: np.ndarray
    exact: bool


def applies(path: JointPath, limits: Limits, start_path_velocity: float, end_path_velocity: float) -> bool:
    """Whether ``time_optimal_straight`` solves this jerk-limited minimum time exactly: a linear path
    with corners (every run straight), velocity, acceleration and jerk limits only, at rest at both ends."""
    return (path.interpolation == "linear" and path.corners.size > 0 and limits.jerk is not None
            and limits.torque is None and limits.cartesian is None
            and start_path_velocity == 0.0 and end_path_velocity == 0.0)


def time_optimal_straight(path: JointPath, limits: Limits) -> StraightRuns:
    """The jerk-limited minimum time along ``path`` stopping at rest at every corner (``applies`` must
    hold): the optimum unless the path has inline corners (``StraightRuns.exact``)."""
    t, s, s_dot, s_ddot, s_dddot = [0.0], [float(path.knots[0])], [0.0], [0.0], []
    durations, jerk_free = [], []
    bounds = limits.along_line(path.run_slopes)
    for k, run in enumerate(path.runs()):
        start, end = run.interval
        speed, accel, jerk = (float(b[k]) if np.isfinite(b[k]) else None for b in bounds)
        length = end - start
        duration = scurve_minimum(length, jerk, accel, speed)
        phases = scurve_phases(length, duration, jerk, accel)
        t_start = t_run = t[-1]
        x, v, a = start, 0.0, 0.0
        for h, j in zip(phases.durations, phases.jerks, strict=True):
            x, v, a = x + v * h + a * h**2 / 2 + j * h**3 / 6, v + a * h + j * h**2 / 2, a + j * h
            if t_run + h == t_run:  # a phase the profile does not need, or below the rounding of t:
                s[-1], s_dot[-1], s_ddot[-1] = x, v, a  # its change of state is the node's
                continue
            t_run += h
            t.append(t_run)
            s.append(x)
            s_dot.append(v)
            s_ddot.append(a)
            s_dddot.append(j)
        s[-1], s_dot[-1], s_ddot[-1] = end, 0.0, 0.0  # on the corner at rest (rounding of the phases)
        durations.append(t_run - t_start)
        jerk_free.append(_jerk_free_time(length, accel, speed))
    trajectory = StageJerkTrajectory(path, t, s, s_dot, s_ddot, s_dddot)
    return StraightRuns(trajectory, np.asarray(durations), np.asarray(jerk_free), not path.inline_corners.size)


def _jerk_free_time(length: float, accel: float | None, speed: float | None) -> float:
    """The run's minimum time without the jerk limit, rest to rest (what TOPP-RA converges to): the
    trapezoid (a triangle where the speed is not reached), d / V without an acceleration limit."""
    if accel is not None:
        limits = Limits(velocity=None if speed is None else np.array([speed]), acceleration=np.array([accel]))
        return float(minimum_durations("trapezoidal", np.array([length]), limits)[0])
    return length / speed if speed is not None else 0.0

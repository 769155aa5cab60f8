"""The minimum time along a straight run under velocity and acceleration limits, in closed form.

On a run of a linear path q(s) = q_a + (s - s_a) q' with q' constant and q'' = 0, so joint j's
velocity and acceleration are q'_j s_dot and q'_j s_ddot: its limits are the path's own, V = min_j
v_j / |q'_j| and A alike (``Limits.along_line``), and the fastest motion from path speed v0 to v1
over the run's length is the one-dimensional trapezoid: accelerate at A, cruise at V, brake at A
(a triangle where V is not reached). That is the optimum TOPP-RA's grids converge to at first order
(C/N); here it is exact and costs three stages. Torque and frame speed limits do not scale so, and
stay TOPP-RA's. A linear path stops at each of its corners (its direction turns there), so its
runs are independent and a planner's polyline is one trapezoid per run, all computed at once. At a
reversal the stop is the optimum's too; at collinear waypoints whose knots change the path speed
(``JointPath.speed_corners``) the path's model stops where the joints need not, and the answer is
the optimum of the motions that stop there (core.topp.runs says so).
"""

from __future__ import annotations

import numpy as np

from ..limits import Limits
from ..paths import JointPath
from ..trajectory import PathTiming

METHOD = "trapezoid-per-straight-run"
SCHEME = "closed-form"  # TimeOptimalResult.scheme of an answer made here


def applies(path: JointPath, limits: Limits) -> bool:
    """Whether ``trapezoids`` gives this path's minimum time: a linear path (straight runs between
    its corners), an acceleration limit (without one the speed would step at the ends), no torque
    or frame speed limit (a jerk limit is not TOPP-RA's: ignored, as TOPP-RA ignores it)."""
    return (path.interpolation == "linear" and limits.acceleration is not None
            and limits.torque is None and limits.cartesian is None)


def trapezoids(path: JointPath, limits: Limits, start_speed: float, end_speed: float) -> PathTiming | None:
    """The minimum-time timing of the linear path ``path`` (``applies`` must hold), at rest at its
    corners, from path speed ``start_speed`` to ``end_speed`` (ds/dt, within the velocity limit:
    core.topp.diagnose checks that): nodes where the path acceleration changes, up to three stages
    a run. None where a run's end speed is out of reach of its start speed at the acceleration
    limit, or a run moves no joint (TOPP-RA's diagnosis names the limit)."""
    speed, accel = limits.along_line(path.run_slopes)[:2]
    ends = path.knots[path.run_bounds]
    a, b = ends[:-1], ends[1:]
    length = b - a
    x0, x1 = np.zeros(length.size), np.zeros(length.size)
    x0[0], x1[-1] = start_speed**2, end_speed**2
    if not np.isfinite(accel).all() or np.any(np.abs(x1 - x0) > 2.0 * accel * length * (1 + 1e-12)):
        return None
    # The peak: the speed limit, or where accelerating from x0 meets braking into x1; never below
    # an end's speed (they are within the limit to rounding).
    x_peak = np.maximum(np.minimum(accel * length + (x0 + x1) / 2.0, speed**2), np.maximum(x0, x1))
    rise, fall = (x_peak - x0) / (2.0 * accel), (x_peak - x1) / (2.0 * accel)
    # a phase shorter than this is rounding (of its length, or of s itself): its node is dropped
    smallest = np.maximum(1e-12 * length, 4.0 * np.finfo(float).eps * np.maximum(np.abs(a), np.abs(b)))
    nodes = np.column_stack((a, a + rise, b - fall))
    kept = np.column_stack((np.ones(a.size, bool), (rise > smallest) & (length - rise > smallest),
                            (fall > smallest) & (length - rise - fall > smallest)))
    x = np.column_stack((x0, x_peak, x_peak))
    return PathTiming(np.append(nodes[kept], b[-1]), np.append(x[kept], x1[-1]))

"""Dense verification of a trajectory against limits, independent of the method that made it.

``check`` samples the trajectory with its own sampling: ``per_piece`` points in every smooth piece
(``Trajectory.breakpoints``; for a TOPP-RA solution, every grid stage, however short in time, at
its start and at equal steps inside it, and just before its end, where a derivative that steps
at the breakpoint has its left value; ``PER_PIECE`` unless the trajectory's ``check_per_piece``
says more: the CasADi objectives' long stages get 40), the final time, and ``MIN_SAMPLES``
uniform in time when PER_PIECE a piece gives fewer samples than that.
It recomputes joint torques by inverse dynamics when a robot is given (``evaluate_densely``: of
the samples, or, for a motion along a path, tau = m s_ddot + c s_dot^2 + g with the path dynamics
m, c, g by RNEA at its own stages' ends and interpolated between them where the interpolation's
estimated error is within core.dynamics.INTERPOLATION_ERROR of the limit, 1e-5, a hundredth of
``TOLERANCE``, each reading moved away from zero by that estimate; RNEA of the samples
elsewhere), and
reports for each limited quantity the largest ratio |value| / limit over all samples and joints. Position limits are
reported as |q - centre| / half-range, so 1 means on a position bound (``Worst.limit`` is then
the nearer bound itself).

With a frame speed limit (``limits.cartesian``, a core.cartesian.FrameSpeedLimit) the linear and
angular speeds of the frame, |J_v(q) qd| and |J_w(q) qd| from Pinocchio's frame Jacobian at the
samples, are reported as ``cartesian_linear_velocity`` and
``cartesian_angular_velocity``; their ``Worst.joint`` is -1 (not a joint quantity).

A trajectory that can locate its derivatives' extremes exactly (``peaks(order)``: times, joints,
values, as a piecewise polynomial can from its coefficients) has them added to the samples'
values, so no peak between two samples is missed.

Continuity, which a controller needs and no limit above can see: at every interior breakpoint
the samples just before and at it give the step of each joint's position and velocity, reported
as ``position_jump`` (ratio to ``POSITION_JUMP``) and ``velocity_jump`` (ratio to ``TOLERANCE``
x the velocity limit, or x the joint's peak speed where velocity is not limited).

A trajectory is ``feasible`` when every ratio is at most 1 + ``TOLERANCE`` (1e-3 relative).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .limits import Limits
from .trajectory import Trajectory

TOLERANCE = 1e-3
PER_PIECE = 10
MIN_SAMPLES = 1000
MAX_SAMPLES = 400_000
POSITION_JUMP = 1e-6  # rad or m: a step of position this large at a breakpoint is a defect, not rounding
JUMPS = ("position_jump", "velocity_jump")
ORDERS = {"velocity": 1, "acceleration": 2, "jerk": 3}  # derivative order of a limited quantity
# how each ratio falls when a motion is slowed to k times its duration (t -> k t): as 1 / k^order
SLOWING_ORDERS = {**ORDERS, "cartesian_linear_velocity": 1, "cartesian_angular_velocity": 1}


@dataclass(frozen=True)
class Worst:
    """Where a quantity comes closest to (or beyond) its limit."""

    ratio: float
    time: float
    joint: int
    value: float
    limit: float


@dataclass(frozen=True)
class Check:
    """The dense check's verdict; ``times`` (K,) and ``positions`` (K, n) are its samples, for a
    caller that measures more on them (core.pipeline's tracking of a task-space path) without
    evaluating again."""

    feasible: bool
    max_ratio: dict[str, float]
    worst: dict[str, Worst] = field(default_factory=dict)
    samples: int = 0
    tolerance: float = TOLERANCE
    times: np.ndarray | None = field(default=None, repr=False, compare=False)
    positions: np.ndarray | None = field(default=None, repr=False, compare=False)


def ratio_to_limit(values: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """|value| / limit, elementwise (limits broadcast over the last axis, joints): 1 is on the limit."""
    return np.abs(values) / limit


def label(names, joint: int, frame=None) -> str:
    """The name of a ``Worst`` sample's joint, or the frame for a frame quantity (joint -1)."""
    return names[joint] if joint >= 0 else str(frame)


def _worst(values: np.ndarray, limit: np.ndarray, time: np.ndarray) -> Worst:
    ratios = ratio_to_limit(values, limit)
    k, j = np.unravel_index(int(np.argmax(ratios)), ratios.shape)
    return Worst(float(ratios[k, j]), float(time[k]), int(j), float(values[k, j]), float(limit[j]))


def check_times(trajectory: Trajectory, per_piece: int | None = None, uniform: int = MIN_SAMPLES) -> np.ndarray:
    """The sample times of ``check``: ``per_piece`` per smooth piece (default: the trajectory's
    ``check_per_piece``, else PER_PIECE) and the end; ``uniform`` uniform in time where the
    trajectory has fewer than ``uniform`` samples at PER_PIECE a piece (decided at PER_PIECE, so
    that a denser ``per_piece`` only adds samples: k / 40 of a piece contains k / 10)."""
    if per_piece is None:
        per_piece = trajectory.check_per_piece or PER_PIECE
    duration = trajectory.duration
    pieces = trajectory.breakpoints()
    if pieces.size < 2 or PER_PIECE * (pieces.size - 1) < uniform:
        times = [np.linspace(0.0, duration, uniform)]
    else:
        times = [np.array([duration])]
    if pieces.size >= 2:
        per_piece = max(1, min(per_piece, MAX_SAMPLES // (pieces.size - 1)))
        steps = np.arange(per_piece) / per_piece
        times.append((pieces[:-1, None] + np.diff(pieces)[:, None] * steps).ravel())
        # and just before each interior breakpoint: a derivative that steps there (cubic segments'
        # acceleration, quintic segments' jerk) has its piece's extreme value on that side
        times.append(np.nextafter(pieces[1:-1], -np.inf))
    return np.unique(np.concatenate(times))


def _jumps(trajectory: Trajectory, t: np.ndarray, data, limits: Limits) -> dict[str, Worst]:
    """Steps of position and velocity across interior breakpoints: the samples just before and at
    each (both are among the check's times), as ratios to POSITION_JUMP and to TOLERANCE x the
    velocity limit (or x the peak speed of that joint where velocity is not limited)."""
    pieces = trajectory.breakpoints()
    inner = pieces[1:-1] if pieces.size >= 2 else pieces[:0]
    right = np.searchsorted(t, inner)
    left = np.searchsorted(t, np.nextafter(inner, -np.inf))
    keep = (right < t.size) & (left < t.size) & (left < right)
    right, left = right[keep], left[keep]
    keep = (t[right] == inner[keep]) & (t[left] == np.nextafter(inner[keep], -np.inf))
    right, left = right[keep], left[keep]
    if right.size == 0:
        return {}
    speed = limits.velocity if limits.velocity is not None else np.max(np.abs(data.velocities), axis=0)
    scales = {
        "position_jump": np.full(data.positions.shape[1], POSITION_JUMP),
        "velocity_jump": TOLERANCE * np.maximum(speed, 1e-12),
    }
    out = {}
    for name, values in (("position_jump", data.positions), ("velocity_jump", data.velocities)):
        w = _worst(values[right] - values[left], scales[name], t[right])
        out[name] = w
    return out


def check(
    trajectory: Trajectory,
    limits: Limits,
    robot=None,
    *,
    per_piece: int | None = None,
    uniform: int = MIN_SAMPLES,
) -> Check:
    """Verify ``trajectory`` against ``limits`` on dense samples; see the module docstring."""
    t = check_times(trajectory, per_piece, uniform)
    n = t.size
    need_torque = limits.torque is not None and robot is not None
    data = trajectory.evaluate_densely(t, robot if need_torque else None, jerk=limits.jerk is not None,
                                       torque_limit=limits.torque)

    worst: dict[str, Worst] = {}
    for name, values in (
        ("velocity", data.velocities),
        ("acceleration", data.accelerations),
        ("jerk", data.jerks),
        ("torque", data.torques),
    ):
        limit = getattr(limits, name)
        if limit is not None and values is not None:
            worst[name] = _worst(values, limit, t)
            if name in ORDERS and hasattr(trajectory, "peaks"):  # exact extremes between the samples
                peak_t, peak_j, peak_v = trajectory.peaks(ORDERS[name])
                ratios = ratio_to_limit(peak_v, limit[peak_j])
                k = int(np.argmax(ratios)) if ratios.size else -1
                if k >= 0 and ratios[k] > worst[name].ratio:
                    worst[name] = Worst(float(ratios[k]), float(peak_t[k]), int(peak_j[k]), float(peak_v[k]),
                                        float(limit[peak_j[k]]))

    if limits.position_lower is not None and limits.position_upper is not None:
        lo, hi = limits.position_lower, limits.position_upper
        bounded = np.isfinite(lo) & np.isfinite(hi)
        if bounded.any():
            centre = np.zeros_like(lo)
            half = np.full_like(lo, np.inf)
            centre[bounded] = (lo[bounded] + hi[bounded]) / 2
            half[bounded] = (hi[bounded] - lo[bounded]) / 2
            w = _worst(data.positions - centre, half, t)
            bound = hi[w.joint] if w.value >= 0 else lo[w.joint]  # report the nearer bound, in rad
            worst["position"] = Worst(w.ratio, w.time, w.joint, w.value + centre[w.joint], float(bound))

    frame_limit = limits.cartesian
    if frame_limit is not None:
        speeds = frame_limit.speeds(data.positions, data.velocities)
        for col, (name, bound) in enumerate(
            (("cartesian_linear_velocity", frame_limit.linear), ("cartesian_angular_velocity", frame_limit.angular))
        ):
            if bound is not None:
                w = _worst(speeds[:, col : col + 1], np.array([bound], float), t)
                worst[name] = Worst(w.ratio, w.time, -1, w.value, w.limit)

    worst.update(_jumps(trajectory, t, data, limits))
    max_ratio = {name: w.ratio for name, w in worst.items()}
    feasible = all(r <= 1.0 + TOLERANCE for r in max_ratio.values())
    return Check(feasible=feasible, max_ratio=max_ratio, worst=worst, samples=n, times=t, positions=data.positions)

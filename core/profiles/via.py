"""Multi-segment motions through K via points ``waypoints`` (K, n) rad with segment durations (K-1,) s.

Methods (``VIA_METHODS``):

- ``parabolic-blends`` (Craig, "linear function with parabolic blends" for via points): straight
  lines between the via points, joined by parabolic blends of acceleration magnitude |a| (per joint)
  centred in time on the interior via points, so the motion passes near, not through, them.
  Interior via k: line slopes v_{k-1,k} = (theta_k - theta_{k-1}) / T_{k-1}; blend acceleration
  a_k = sgn(v_{k,k+1} - v_{k-1,k}) |a|, blend time t_k = |v_{k,k+1} - v_{k-1,k}| / |a|.
  First segment (the whole blend counted inside it): a_1 = sgn(theta_2 - theta_1) |a|,
  t_1 = T_1 - sqrt(T_1^2 - 2 |theta_2 - theta_1| / |a|), slope (theta_2 - theta_1) / (T_1 - t_1/2);
  the last segment mirrors it. Linear times: T_1 - t_1 - t_2/2 (first), T_k - t_k/2 - t_{k+1}/2
  (interior), T_last - t_n - t_{n-1}/2 (last); each must be >= 0, which bounds |a| from below.
  ``through_points``: every interior via k is replaced by two pseudo via points at t_k -+ delta_k,
  delta_k = min(T_{k-1}, T_k) / 4, on the line through theta_k with the via velocity (given, or the
  heuristic below), so theta_k lies on the linear part between them and is passed exactly at t_k
  (which needs the blends at the pseudo points to last at most 2 delta_k).
- ``cubic-spline``: the cubic spline through the via points with continuous velocity and
  acceleration, clamped to the end velocities (0: rest at both ends).
- ``cubic-heuristic``: one cubic per segment with the via velocities given, or from the heuristic:
  0 where the slope of the straight lines changes sign, otherwise the mean of the two slopes.
  Velocity is continuous at the via points, acceleration in general not.
- ``quintic``: one quintic per segment with via velocities (given or heuristic) and via
  accelerations (given or 0): continuous velocity and acceleration.

Segment durations can instead be derived from default joint velocities v_j: T_i = max_j |D_ij| / v_j,
and for parabolic blends plus v_j / (2 |a_j|) in the first and last segment (where the blend is
inside the segment), so the slowest joint cruises at v_j on the line.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import CubicSpline

from ..errors import Infeasible, InvalidInput
from ..limits import Limits
from .common import JointParam, Profile
from .polynomial import JointPieces, PiecewisePolynomial, hermite, merge

VIA_METHODS = ("parabolic-blends", "cubic-spline", "cubic-heuristic", "quintic")


def heuristic_velocities(waypoints: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """Via velocities (K-2, n): 0 where the slope changes sign (or is 0), else the mean of the slopes."""
    slopes = np.diff(waypoints, axis=0) / durations[:, None]
    before, after = slopes[:-1], slopes[1:]
    return np.where(before * after > 0, 0.5 * (before + after), 0.0)


def derive_durations(
    waypoints: np.ndarray, default_velocity: JointParam, blend: np.ndarray | None
) -> np.ndarray:
    """Segment durations (K-1,) from default joint velocities; see the module docstring."""
    d = np.abs(np.diff(waypoints, axis=0))  # (K-1, n)
    v = default_velocity.values
    times = d / v
    if blend is not None:
        ends = [0, d.shape[0] - 1]
        times[ends] += np.where(d[ends] > 0, v / (2 * blend), 0.0)
    durations = times.max(axis=1)
    for i, T in enumerate(durations):
        if T <= 0:
            raise InvalidInput(
                f"waypoints {i} and {i + 1} are equal: no joint moves in segment {i}, so no duration follows "
                "from default_velocity; remove the repeated waypoint or give segment_durations",
                field=("waypoints", i + 1),
            )
    return durations


def _blend_plan(theta: np.ndarray, T: np.ndarray, a: float):
    """Blend times (K,), linear times (K-1,), line slopes (K-1,), signed blend accelerations (K,)
    of one joint; a linear time of -inf marks an end segment the blend cannot cover at all."""
    K = theta.size
    D = np.diff(theta)
    slope = D / T
    tb, acc, lin_fix = np.zeros(K), np.zeros(K), {}
    for seg, point, sgn in ((0, 0, 1.0), (K - 2, K - 1, -1.0)):
        if D[seg] == 0:
            continue
        d = abs(D[seg])
        disc = T[seg] ** 2 - 2 * d / a
        if disc < -1e-12 * T[seg] ** 2:
            lin_fix[seg] = -math.inf
            disc = 0.0
        tb[point] = 2 * d / a / (T[seg] + math.sqrt(max(disc, 0.0)))  # T - sqrt(T^2 - 2d/a), stably
        slope[seg] = D[seg] / (T[seg] - tb[point] / 2)
        acc[point] = sgn * math.copysign(a, D[seg])
    dv = np.diff(slope)
    tb[1:-1] = np.abs(dv) / a
    acc[1:-1] = np.sign(dv) * a
    w = np.full(K - 1, 0.5)
    left, right = w.copy(), w.copy()
    left[0], right[-1] = 1.0, 1.0
    lin = T - left * tb[:-1] - right * tb[1:]
    for seg, value in lin_fix.items():
        lin[seg] = value
    return tb, lin, slope, acc


def _blend_pieces(theta, times, tb, slope, acc) -> JointPieces:
    K = theta.size
    end = times[-1]
    anchor = np.arange(K - 1)
    anchor[0] = 1  # the first line passes through via 1; the others through their start via
    line = lambda i, t: theta[anchor[i]] + slope[i] * (t - times[anchor[i]])  # noqa: E731
    starts, coeffs = [0.0], [[theta[0], 0.0, acc[0] / 2]]
    for i in range(K - 1):
        t0 = times[i] + (tb[i] if i == 0 else tb[i] / 2)
        starts.append(t0)
        coeffs.append([line(i, t0), slope[i], 0.0])
        if i + 1 < K - 1:
            tk = times[i + 1] - tb[i + 1] / 2
            starts.append(tk)
            coeffs.append([line(i, tk), slope[i], acc[i + 1] / 2])
    an, tn = acc[-1], tb[-1]
    starts.append(end - tn)
    coeffs.append([theta[-1] + an * tn**2 / 2, -an * tn, an / 2])
    starts = list(np.maximum.accumulate(np.minimum(starts, end)))  # linear times within rounding of 0
    return JointPieces.from_lists(starts, coeffs, end)


def _pseudo_points(waypoints, durations, velocities):
    """Waypoints (2K-2, n) and durations with every interior via replaced by two pseudo vias."""
    K = waypoints.shape[0]
    times = np.concatenate(([0.0], np.cumsum(durations)))
    delta = np.minimum(durations[:-1], durations[1:]) / 4  # (K-2,)
    pts, ts = [waypoints[0]], [0.0]
    for k in range(1, K - 1):
        for s in (-1.0, 1.0):
            pts.append(waypoints[k] + s * delta[k - 1] * velocities[k - 1])
            ts.append(times[k] + s * delta[k - 1])
    pts.append(waypoints[-1])
    ts.append(times[-1])
    return np.array(pts), np.diff(ts), np.array(ts), delta


def _blend_margins(plan, delta) -> np.ndarray:
    """With pseudo vias, how far (s) each blend at a pseudo via stays inside its +-delta window
    (2(K-2),); all >= 0 (like the linear times) when the plan is valid."""
    if delta is None:
        return np.zeros(0)
    return np.repeat(delta, 2) - plan[0][1:-1] / 2


def _minimum_blend(theta, T, a, delta) -> float:
    """Smallest blend acceleration that leaves every margin >= 0 (bisection; margins grow with |a|)."""
    scale = 1e-12 * T.max()

    def ok(x):
        plan = _blend_plan(theta, T, x)
        through = _blend_margins(plan, delta)
        return plan[1].min() >= -scale and (through.size == 0 or through.min() >= -scale)

    lo, hi = a, a
    for _ in range(200):
        hi *= 2
        if ok(hi):
            break
    else:
        return math.inf
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
        if hi / lo - 1 < 1e-12:
            break
    return hi


def via_points(
    method: str,
    waypoints: np.ndarray,
    limits: Limits,
    names,
    segment_durations: np.ndarray | None = None,
    *,
    default_velocity: JointParam | None = None,
    blend_acceleration: JointParam | None = None,
    through_points: bool = False,
    start_velocity: np.ndarray | None = None,
    goal_velocity: np.ndarray | None = None,
    start_acceleration: np.ndarray | None = None,
    goal_acceleration: np.ndarray | None = None,
    via_velocities: np.ndarray | None = None,
    via_accelerations: np.ndarray | None = None,
) -> Profile:
    """The motion through ``waypoints`` (K, n), K >= 3; see the module docstring.

    Durations: ``segment_durations`` (K-1,) s, or derived from ``default_velocity`` (rad/s).
    Raises InvalidInput for inconsistent input, Infeasible (naming the segment and the minimum
    acceleration) when a blend acceleration leaves no linear part.
    """
    if method not in VIA_METHODS:
        raise InvalidInput(f"unknown method '{method}'; use one of {list(VIA_METHODS)}", field=("method",))
    W = np.asarray(waypoints, float)
    K, n = W.shape
    if K < 3:
        raise InvalidInput("via-points needs at least 3 waypoints; for two, use a point-to-point profile",
                           field=("waypoints",))
    blend = None
    if method == "parabolic-blends":
        if blend_acceleration is None:
            if limits.acceleration is None:
                raise InvalidInput("parabolic-blends needs blend_acceleration (or limits.acceleration to use)",
                                   field=("blend_acceleration",))
            blend_acceleration = JointParam.from_limit(limits.acceleration, ("limits", "acceleration"))
        blend = blend_acceleration.values
    if segment_durations is None:
        if default_velocity is None:
            raise InvalidInput("give segment_durations, or default_velocity to derive them from",
                               field=("segment_durations",))
        durations = derive_durations(W, default_velocity, blend)
    else:
        durations = np.asarray(segment_durations, float)
        if durations.shape != (K - 1,):
            raise InvalidInput(f"segment_durations has {durations.size} entries; {K} waypoints need {K - 1}",
                               field=("segment_durations",))
        for i, T in enumerate(durations):
            if not (np.isfinite(T) and T > 0):
                raise InvalidInput(f"segment_durations[{i}] must be a positive number of seconds, got {T:g}",
                                   field=("segment_durations", i))
    times = np.concatenate(([0.0], np.cumsum(durations)))
    zeros = np.zeros(n)
    v0 = zeros if start_velocity is None else np.asarray(start_velocity, float)
    vf = zeros if goal_velocity is None else np.asarray(goal_velocity, float)
    heuristic = via_velocities is None
    vias = heuristic_velocities(W, durations) if heuristic else np.asarray(via_velocities, float)
    segments = [{"start": float(times[i]), "end": float(times[i + 1])} for i in range(K - 1)]
    extra: dict = {"via_times": times}
    notes: list[str] = []

    if method == "parabolic-blends":
        return _parabolic_blends(W, durations, blend_acceleration, through_points, vias, heuristic, names, extra)
    if method == "cubic-spline":
        spline = CubicSpline(times, W, axis=0, bc_type=((1, v0), (1, vf)))
        coeffs = spline.c[::-1].transpose(1, 2, 0)  # (K-1, n, 4), ascending local powers
        extra["via_velocities"] = spline(times, 1)
        extra["via_accelerations"] = spline(times, 2)
        notes.append("cubic spline: velocity and acceleration are continuous at the via points; the jerk steps "
                     "there, and the acceleration at both ends is in general not 0")
    else:
        V = np.vstack((v0, vias, vf))
        extra["via_velocities"] = V
        if method == "cubic-heuristic":
            coeffs = hermite(durations, np.stack((W[:-1], V[:-1]), -1), np.stack((W[1:], V[1:]), -1))
            notes.append("cubic segments: velocity is continuous at the via points, acceleration in general not "
                         "(the jerk is impulsive there)")
        else:
            a0 = zeros if start_acceleration is None else np.asarray(start_acceleration, float)
            af = zeros if goal_acceleration is None else np.asarray(goal_acceleration, float)
            A = np.vstack((a0, np.zeros((K - 2, n)) if via_accelerations is None else via_accelerations, af))
            extra["via_accelerations"] = A
            coeffs = hermite(durations, np.stack((W[:-1], V[:-1], A[:-1]), -1), np.stack((W[1:], V[1:], A[1:]), -1))
            notes.append("quintic segments: velocity and acceleration are continuous at the via points")
        if heuristic:
            notes.append("via velocities from the heuristic: 0 where the slope changes sign, else the mean of the "
                         "neighbouring slopes")
    return Profile(PiecewisePolynomial(times, coeffs), segments, notes, extra)


def _parabolic_blends(W, durations, blend: JointParam, through, vias, heuristic, names, extra) -> Profile:
    K, n = W.shape
    delta = None
    points, T, times = W, durations, extra["via_times"]
    if through:
        points, T, times, delta = _pseudo_points(W, durations, vias)
        extra["pseudo_points"] = {"times": times, "positions": points}
    pieces, plans = [], []
    for j in range(n):
        a = float(blend.values[j])
        theta = points[:, j]
        plan = _blend_plan(theta, T, a)
        tb, lin, slope, acc = plan
        margin = _blend_margins(plan, delta)
        scale = 1e-12 * T.max()
        if lin.min() < -scale or (margin.size and margin.min() < -scale):
            amin = _minimum_blend(theta, T, a, delta)
            segment, via = None, None
            if lin.min() < -scale:
                seg = int(np.argmin(lin))
                if not through:
                    segment, where = seg, f"segment {seg}"
                elif seg % 2 == 0:  # pseudo segments alternate: original segment, around a via
                    segment, where = seg // 2, f"segment {seg // 2}"
                else:
                    via, where = seg // 2 + 1, f"the part between the pseudo via points of via {seg // 2 + 1}"
                detail = f"leaves no linear part in {where} (its blends need more than its duration)"
            else:
                via = int(np.argmin(margin)) // 2 + 1
                detail = (f"makes a blend at a pseudo via point of via {via} longer than its window of "
                          f"{2 * delta[via - 1]:.6g} s, so via {via} would not lie on the linear part")
            raise Infeasible(
                f"blend acceleration {a:g} of {names[j]} {detail}; the smallest blend acceleration of {names[j]} "
                f"that leaves a linear part everywhere is {amin:.6g} rad/s^2",
                field=blend.at(j), joint=names[j], value=a, minimum=amin,
                **{k: v for k, v in (("segment", segment), ("via", via)) if v is not None},
            )
        plans.append((tb, np.maximum(lin, 0.0), acc))
        pieces.append(_blend_pieces(theta, times, tb, slope, acc))
    # per point and joint (K', n), per segment and joint (K'-1, n), per point and joint (K', n)
    tb, lin, acc = (np.ascontiguousarray(np.array([p[k] for p in plans]).T) for k in range(3))
    segments = [
        {"start": float(times[i]), "end": float(times[i + 1]), "linear_time": lin[i]} for i in range(T.size)
    ]
    extra["blends"] = [{"time": float(times[k]), "duration": tb[k], "acceleration": acc[k]} for k in range(times.size)]
    notes = ["parabolic blends: the acceleration steps at every blend boundary, so the jerk is impulsive there"]
    if through:
        notes.append("through_points: each interior via point k is replaced by pseudo via points at t_k -+ delta_k "
                     "(delta_k = a quarter of the shorter neighbouring segment) on the line through it with the via "
                     "velocity" + (" (heuristic)" if heuristic else "") + "; the motion passes exactly through it at "
                     "t_k; segments and blends refer to the pseudo via points")
    else:
        notes.append("parabolic blends pass near, not through, the interior via points (the blends cut the "
                     "corners); set through_points to pass through them exactly")
    return Profile(merge(pieces, 2), segments, notes, extra)

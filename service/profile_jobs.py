"""Worker job of POST /v1/profiles: request -> core.profiles -> dense check -> samples -> bytes.

Runs in the solver worker processes like ``jobs.solve_trajectory`` and shares its encoding helpers.
Which request fields apply to which profile is decided here, so that a field that would be
silently ignored is a 422 naming it instead.
"""

from __future__ import annotations

import time

import numpy as np

from core import profiles, verify
from core.errors import BudgetExceeded, Infeasible, InvalidInput
from core.limits import Limits
from core.profiles import JointParam
from schemas.profiles import ProfileRequest

from .jobs import (
    ROS_MEDIA_TYPE, Caps, JobResult, check_json, check_sample_cap, encode, raise_if_discontinuous,
    ros_joint_trajectory, samples_json,
)

OPTIONAL = (
    "method", "start", "goal", "waypoints", "duration", "segment_durations", "default_velocity",
    "start_velocity", "goal_velocity", "start_acceleration", "goal_acceleration", "blend_acceleration",
    "cruise_velocity", "via_velocities", "via_accelerations",
)
_POINT = {"start", "goal", "duration"}
APPLIES = {
    "linear": _POINT,
    "cubic": _POINT | {"start_velocity", "goal_velocity"},
    "quintic": _POINT | {"start_velocity", "goal_velocity", "start_acceleration", "goal_acceleration"},
    "trapezoidal": _POINT | {"blend_acceleration", "cruise_velocity"},
    "bang-bang": _POINT,
    "s-curve": _POINT,
    "parabolic-blends": {"blend_acceleration", "through_points", "via_velocities"},
    "cubic-spline": {"start_velocity", "goal_velocity"},
    "cubic-heuristic": {"start_velocity", "goal_velocity", "via_velocities"},
    "quintic-via": {"start_velocity", "goal_velocity", "start_acceleration", "goal_acceleration",
                    "via_velocities", "via_accelerations"},
}
_VIA = {"method", "waypoints", "segment_durations", "default_velocity"}
# The profiles whose acceleration is continuous, from rest to rest: the others step it (inside the
# motion, or from and to rest at the ends), so their jerk is impulsive and no jerk limit can hold.
JERK_LIMITED = {"quintic", "s-curve", "quintic-via"}


def _kind(req: ProfileRequest) -> str:
    if req.profile != "via-points":
        return req.profile
    if req.method is None:
        raise InvalidInput("via-points needs a method: parabolic-blends, cubic-spline, cubic-heuristic or quintic",
                           field=("method",))
    return "quintic-via" if req.method == "quintic" else req.method


def _check_fields(req: ProfileRequest, kind: str) -> None:
    allowed = APPLIES[kind] | (_VIA if req.profile == "via-points" else set())
    for name in OPTIONAL + ("through_points",):
        value = getattr(req, name)
        if value not in (None, False) and name not in allowed:
            what = f"the {req.profile} profile" if req.profile != "via-points" else f"via-points method {req.method}"
            raise InvalidInput(f"{name} does not apply to {what}; remove it", field=(name,))
    if req.profile == "via-points":
        if req.waypoints is None:
            raise InvalidInput("via-points needs waypoints (K x n, K >= 3)", field=("waypoints",))
        if kind == "parabolic-blends" and req.via_velocities is not None and not req.through_points:
            raise InvalidInput("via_velocities apply to parabolic-blends only with through_points",
                               field=("via_velocities",))
    else:
        for name in ("start", "goal"):
            if getattr(req, name) is None:
                raise InvalidInput(f"the {req.profile} profile needs {name} (one position per joint)", field=(name,))
        if (req.blend_acceleration is not None or req.cruise_velocity is not None) and req.duration is None:
            field = "blend_acceleration" if req.blend_acceleration is not None else "cruise_velocity"
            raise InvalidInput(f"{field} sets the trapezoid for a given duration: give duration too, or omit "
                               f"{field} for the minimum duration under the limits", field=(field,))
        if req.blend_acceleration is not None and req.cruise_velocity is not None:
            raise InvalidInput("give blend_acceleration or cruise_velocity, not both: with the duration either one "
                               "fixes the trapezoid", field=("cruise_velocity",))
    lim = req.limits
    if kind == "linear" and lim.acceleration is not None:
        raise InvalidInput("a linear profile has impulsive acceleration at its ends and cannot respect "
                           "limits.acceleration; use trapezoidal, cubic or quintic, or remove it",
                           field=("limits", "acceleration"))
    if kind not in JERK_LIMITED and lim.jerk is not None:
        raise InvalidInput(f"the acceleration of {kind} steps (impulsive jerk), so it cannot respect limits.jerk; "
                           "use s-curve or quintic, or remove limits.jerk", field=("limits", "jerk"))


def _param(value, n: int, name: str) -> JointParam | None:
    """A per-joint request value as a JointParam (the shape checked, values already positive)."""
    if value is None:
        return None
    if isinstance(value, list):
        if len(value) != n:
            raise InvalidInput(f"{name} must be a number or one number per joint ({n}), got {len(value)}",
                               field=(name,))
        return JointParam(np.asarray(value, float), (name,), True)
    return JointParam(np.full(n, float(value)), (name,), False)


def _array(value) -> np.ndarray | None:
    return None if value is None else np.asarray(value, float)


def build_profile(req: ProfileRequest) -> tuple[profiles.Profile, Limits, tuple[str, ...]]:
    """The core profile of a request, its limits and joint names."""
    kind = _kind(req)
    _check_fields(req, kind)
    n = len(req.start) if req.profile != "via-points" else len(req.waypoints[0])
    names = tuple(f"joint{j + 1}" for j in range(n))
    lim = req.limits
    limits = Limits.create(n, names, velocity=lim.velocity, acceleration=lim.acceleration, jerk=lim.jerk)
    ends = dict(
        start_velocity=_array(req.start_velocity), goal_velocity=_array(req.goal_velocity),
        start_acceleration=_array(req.start_acceleration), goal_acceleration=_array(req.goal_acceleration),
    )
    if req.profile != "via-points":
        profile = profiles.point_to_point(
            req.profile, np.asarray(req.start, float), np.asarray(req.goal, float), limits, names, req.duration,
            blend_acceleration=_param(req.blend_acceleration, n, "blend_acceleration"),
            cruise_velocity=_param(req.cruise_velocity, n, "cruise_velocity"), **ends,
        )
    else:
        profile = profiles.via_points(
            req.method, np.asarray(req.waypoints, float), limits, names, _array(req.segment_durations),
            default_velocity=_param(req.default_velocity, n, "default_velocity"),
            blend_acceleration=_param(req.blend_acceleration, n, "blend_acceleration"),
            through_points=req.through_points, via_velocities=_array(req.via_velocities),
            via_accelerations=_array(req.via_accelerations), **ends,
        )
    return profile, limits, names


def _raise_out_of_range(req: ProfileRequest) -> None:
    field = ("duration",) if req.profile != "via-points" else ("segment_durations",)
    raise InvalidInput(
        "the profile's values leave the floating-point range: the distances, velocities or durations "
        "are too large or too small for each other",
        field=field,
    )


def _check_boundaries(req: ProfileRequest, profile: profiles.Profile) -> None:
    """The motion is where the request put it at the via times (start / goal, the waypoints but
    the interior ones of plain parabolic blends), to 1e-9 relative, and has the requested end
    velocities, to 1e-6 of its speed scale plus the end acceleration times the rounding of a time
    (a stiff blend's final velocity is off by its acceleration times a ulp of the duration).
    Numbers too large or small for each other lose this in floating point, which the limit check
    cannot see."""
    trajectory = profile.trajectory
    if req.profile != "via-points":
        times, points = np.array([0.0, trajectory.duration]), np.array([req.start, req.goal], float)
    else:
        times, points = np.asarray(profile.extra["via_times"], float), np.asarray(req.waypoints, float)
    position_scale = np.maximum(1.0, np.abs(points).max(axis=0))  # per joint (n,)
    rest = np.zeros(points.shape[1])
    ends = np.array([req.start_velocity or rest, req.goal_velocity or rest], float)
    slopes = np.abs(np.diff(points, axis=0)) / np.diff(times)[:, None]
    speed_scale = np.maximum(1.0, np.maximum(np.abs(ends).max(axis=0), slopes.max(axis=0)))  # per joint (n,)
    if req.method == "parabolic-blends" and not req.through_points:  # the blends cut the interior vias
        times, points = times[[0, -1]], points[[0, -1]]
    samples = trajectory.evaluate(times, jerk=False)
    lost = not np.all(np.abs(samples.positions - points) <= 1e-9 * position_scale)
    if req.profile != "linear":  # the linear profile's velocity is D/T up to its ends (impulsive)
        rounding = 4 * np.finfo(float).eps * trajectory.duration
        bound = 1e-6 * speed_scale + np.abs(samples.accelerations[[0, -1]]) * rounding
        lost |= not np.all(np.abs(samples.velocities[[0, -1]] - ends) <= bound)
    if lost:
        _raise_out_of_range(req)


def _raise_limits_exceeded(req: ProfileRequest, report: verify.Check, limits: Limits, names, duration: float) -> None:
    """A profile that breaks a limit is not returned: say which, where, and what duration would do."""
    raise_if_discontinuous(report, names)
    over = [(q, w) for q, w in report.worst.items() if w.ratio > 1 + report.tolerance]
    if not over:  # not a number somewhere: overflow inside the evaluation
        _raise_out_of_range(req)
    quantity, worst = max(over, key=lambda item: item[1].ratio)
    details = dict(limit=quantity, joint=names[worst.joint], time=worst.time, value=worst.value,
                   bound=worst.limit, ratio=worst.ratio)
    if req.profile == "via-points":
        hint, field = "lengthen segment_durations (or lower default_velocity)", ("segment_durations",)
        if req.segment_durations is None:
            field = ("default_velocity",)
    else:
        hint, field = "lengthen the duration, or omit it for the minimum duration under the limits", ("duration",)
        try:
            start, goal = np.asarray(req.start, float), np.asarray(req.goal, float)
            ends = ("start_velocity", "goal_velocity", "start_acceleration", "goal_acceleration")
            if not any(getattr(req, f) for f in ends):
                minimum = float(profiles.minimum_durations(req.profile, goal - start, limits).max())
                details["minimum_duration"] = minimum
                hint = f"the minimum duration of this profile under the limits is {minimum:.6g} s"
        except InvalidInput:
            pass
    raise Infeasible(
        f"the {req.method or req.profile} profile over {duration:.6g} s exceeds the {quantity} limit of "
        f"{names[worst.joint]} ({abs(worst.value):.6g} against {worst.limit:.6g}) at t={worst.time:.4g} s; {hint}",
        field=field, **details,
    )


def solve_profile(req: ProfileRequest, caps: Caps, want_ros: bool) -> JobResult:
    """POST /v1/profiles: build the profile, verify it densely, sample and encode the body."""
    t_start = time.perf_counter()
    try:
        profile, limits, names = build_profile(req)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError):
        # valid numbers whose combination leaves the floating-point range (e.g. 1e300 rad in 1e-6 s)
        _raise_out_of_range(req)
    solve_ms = (time.perf_counter() - t_start) * 1e3
    trajectory = profile.trajectory
    if not (np.isfinite(trajectory.coefficients).all() and np.isfinite(trajectory.breaks).all()):
        _raise_out_of_range(req)
    _check_boundaries(req, profile)
    n_coefficients = trajectory.coefficients.size
    if n_coefficients > caps.max_output_values:
        raise BudgetExceeded(
            f"the profile has {trajectory.coefficients.shape[0]} polynomial pieces for {trajectory.dof} joints "
            f"({n_coefficients} coefficients); the cap is {caps.max_output_values}: use fewer waypoints",
            field=("waypoints",), budget="coefficients", cap=caps.max_output_values,
        )
    check_sample_cap(trajectory.duration, req.sample_period, trajectory.dof, caps)

    t_verify = time.perf_counter()
    report = verify.check(trajectory, limits)
    verify_ms = (time.perf_counter() - t_verify) * 1e3
    if not report.feasible:
        _raise_limits_exceeded(req, report, limits, names, trajectory.duration)
    samples = trajectory.sample(req.sample_period)
    if not all(np.isfinite(getattr(samples, q)).all() for q in ("positions", "velocities", "accelerations", "jerks")):
        _raise_out_of_range(req)

    if want_ros:
        body, media = ros_joint_trajectory(names, samples), ROS_MEDIA_TYPE
    else:
        body = {
            "profile": req.profile,
            **({"method": req.method} if req.method else {}),
            "duration": trajectory.duration,
            "joint_names": list(names),
            "breakpoints": trajectory.breaks,
            "coefficients": trajectory.coefficients,
            "segments": profile.segments,
            **profile.extra,
            "samples": samples_json(samples),
            "check": check_json(report, names),
            "notes": profile.notes,
        }
        media = "application/json"
    encoded = encode(body)
    return JobResult(encoded, media, solve_ms, verify_ms, (time.perf_counter() - t_start) * 1e3)

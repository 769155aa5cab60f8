"""The profile catalogue and the whole solve of one profile: what each profile accepts and can respect.

``PROFILES`` names the request's profiles (the point-to-point ones and ``via-points``, whose
``METHODS`` are in core.profiles.via). ``APPLIES`` says which optional fields each profile (or via
method) uses, so that a field that would be silently ignored is an InvalidInput naming it, and
``JERK_LIMITED`` which of them can hold a jerk limit at all.

``solve(problem, budget)`` builds the profile of a ``ProfileProblem``, checks that floating point
kept its boundary conditions, verifies it densely (core.verify) and samples it; a profile that
breaks a limit is raised as Infeasible with the duration that would do. Units: rad (or m), s;
per-joint values are one number for all joints or one per joint (n_joints,).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import verify
from ..budget import DEFAULT_BUDGET, Budget
from ..errors import BudgetExceeded, Infeasible, InvalidInput
from ..limits import Limits
from ..refusal import raise_if_discontinuous
from ..robots import default_joint_names
from ..trajectory import Samples, Sampling
from .common import JointParam, Profile
from .single import POINT_TO_POINT, minimum_durations, point_to_point
from .via import VIA_METHODS, via_points

PROFILES = (*POINT_TO_POINT, "via-points")
METHODS = VIA_METHODS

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


@dataclass(frozen=True)
class ProfileProblem:
    """A profile as requested: positions in rad (or m), durations in s, per-joint values as given
    (a number for all joints or a list, so errors point where the caller wrote them).
    ``limits``: velocity / acceleration / jerk as given (None: not limited)."""

    profile: str
    method: str | None = None
    start: list[float] | None = None
    goal: list[float] | None = None
    waypoints: list[list[float]] | None = None
    duration: float | None = None
    segment_durations: list[float] | None = None
    default_velocity: float | list[float] | None = None
    start_velocity: list[float] | None = None
    goal_velocity: list[float] | None = None
    start_acceleration: list[float] | None = None
    goal_acceleration: list[float] | None = None
    blend_acceleration: float | list[float] | None = None
    cruise_velocity: float | list[float] | None = None
    through_points: bool = False
    via_velocities: list[list[float]] | None = None
    via_accelerations: list[list[float]] | None = None
    limits: dict = field(default_factory=dict)
    joint_names: list[str] | None = None
    sample_period: float = 0.01

    @property
    def kind(self) -> str:
        """The catalogue entry: the profile, or for via-points its method (quintic: quintic-via)."""
        if self.profile != "via-points":
            return self.profile
        if self.method is None:
            raise InvalidInput("via-points needs a method: parabolic-blends, cubic-spline, cubic-heuristic or quintic",
                               field=("method",))
        return "quintic-via" if self.method == "quintic" else self.method

    @property
    def dof(self) -> int:
        return len(self.start) if self.profile != "via-points" else len(self.waypoints[0])


@dataclass
class ProfileSolution:
    """A verified profile: its trajectory passed the dense check against ``limits``."""

    problem: ProfileProblem
    profile: Profile
    joint_names: tuple[str, ...]
    limits: Limits
    samples: Samples
    check: verify.Check
    timing_ms: dict[str, float]


def check_fields(problem: ProfileProblem, kind: str) -> None:
    """Every field given applies to the profile, and the profile can respect the limits given."""
    allowed = APPLIES[kind] | (_VIA if problem.profile == "via-points" else set())
    for name in OPTIONAL + ("through_points",):
        value = getattr(problem, name)
        if value not in (None, False) and name not in allowed:
            what = (f"the {problem.profile} profile" if problem.profile != "via-points"
                    else f"via-points method {problem.method}")
            raise InvalidInput(f"{name} does not apply to {what}; remove it", field=(name,))
    if problem.profile == "via-points":
        if problem.waypoints is None:
            raise InvalidInput("via-points needs waypoints (K x n, K >= 3)", field=("waypoints",))
        if kind == "parabolic-blends" and problem.via_velocities is not None and not problem.through_points:
            raise InvalidInput("via_velocities apply to parabolic-blends only with through_points",
                               field=("via_velocities",))
    else:
        for name in ("start", "goal"):
            if getattr(problem, name) is None:
                raise InvalidInput(f"the {problem.profile} profile needs {name} (one position per joint)",
                                   field=(name,))
        if (problem.blend_acceleration is not None or problem.cruise_velocity is not None) and problem.duration is None:
            name = "blend_acceleration" if problem.blend_acceleration is not None else "cruise_velocity"
            raise InvalidInput(f"{name} sets the trapezoid for a given duration: give duration too, or omit "
                               f"{name} for the minimum duration under the limits", field=(name,))
        if problem.blend_acceleration is not None and problem.cruise_velocity is not None:
            raise InvalidInput("give blend_acceleration or cruise_velocity, not both: with the duration either one "
                               "fixes the trapezoid", field=("cruise_velocity",))
    if kind == "linear" and problem.limits.get("acceleration") is not None:
        raise InvalidInput("a linear profile has impulsive acceleration at its ends and cannot respect "
                           "limits.acceleration; use trapezoidal, cubic or quintic, or remove it",
                           field=("limits", "acceleration"))
    if kind not in JERK_LIMITED and problem.limits.get("jerk") is not None:
        raise InvalidInput(f"the acceleration of {kind} steps (impulsive jerk), so it cannot respect limits.jerk; "
                           "use s-curve or quintic, or remove limits.jerk", field=("limits", "jerk"))


def _param(value, n: int, name: str) -> JointParam | None:
    """A per-joint value as a JointParam (the shape checked, values already positive)."""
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


def build(problem: ProfileProblem) -> tuple[Profile, Limits, tuple[str, ...]]:
    """The profile of a problem, its limits and joint names."""
    kind = problem.kind
    check_fields(problem, kind)
    n = problem.dof
    names = default_joint_names(n) if problem.joint_names is None else tuple(problem.joint_names)
    if len(names) != n:
        raise InvalidInput(f"joint_names has {len(names)} names for {n} joints", field=("joint_names",))
    lim = problem.limits
    limits = Limits.create(n, names, velocity=lim.get("velocity"), acceleration=lim.get("acceleration"),
                           jerk=lim.get("jerk"))
    ends = dict(
        start_velocity=_array(problem.start_velocity), goal_velocity=_array(problem.goal_velocity),
        start_acceleration=_array(problem.start_acceleration), goal_acceleration=_array(problem.goal_acceleration),
    )
    if problem.profile != "via-points":
        profile = point_to_point(
            problem.profile, np.asarray(problem.start, float), np.asarray(problem.goal, float), limits, names,
            problem.duration,
            blend_acceleration=_param(problem.blend_acceleration, n, "blend_acceleration"),
            cruise_velocity=_param(problem.cruise_velocity, n, "cruise_velocity"), **ends,
        )
    else:
        profile = via_points(
            problem.method, np.asarray(problem.waypoints, float), limits, names, _array(problem.segment_durations),
            default_velocity=_param(problem.default_velocity, n, "default_velocity"),
            blend_acceleration=_param(problem.blend_acceleration, n, "blend_acceleration"),
            through_points=problem.through_points, via_velocities=_array(problem.via_velocities),
            via_accelerations=_array(problem.via_accelerations), **ends,
        )
    return profile, limits, names


def _out_of_range(problem: ProfileProblem) -> InvalidInput:
    name = "duration" if problem.profile != "via-points" else "segment_durations"
    return InvalidInput(
        "the profile's values leave the floating-point range: the distances, velocities or durations "
        "are too large or too small for each other",
        field=(name,),
    )


def _check_boundaries(problem: ProfileProblem, profile: Profile) -> None:
    """The motion is where the request put it at the via times (start / goal, the waypoints but
    the interior ones of plain parabolic blends), to 1e-9 relative, and has the requested end
    velocities, to 1e-6 of its speed scale plus the end acceleration times the rounding of a time
    (a stiff blend's final velocity is off by its acceleration times a ulp of the duration).
    Numbers too large or small for each other lose this in floating point, which the limit check
    cannot see."""
    trajectory = profile.trajectory
    if problem.profile != "via-points":
        times, points = np.array([0.0, trajectory.duration]), np.array([problem.start, problem.goal], float)
    else:
        times, points = np.asarray(profile.extra["via_times"], float), np.asarray(problem.waypoints, float)
    position_scale = np.maximum(1.0, np.abs(points).max(axis=0))  # per joint (n,)
    rest = np.zeros(points.shape[1])
    ends = np.array([problem.start_velocity or rest, problem.goal_velocity or rest], float)
    slopes = np.abs(np.diff(points, axis=0)) / np.diff(times)[:, None]
    speed_scale = np.maximum(1.0, np.maximum(np.abs(ends).max(axis=0), slopes.max(axis=0)))  # per joint (n,)
    if problem.method == "parabolic-blends" and not problem.through_points:  # the blends cut the interior vias
        times, points = times[[0, -1]], points[[0, -1]]
    samples = trajectory.evaluate(times, jerk=False)
    lost = not np.all(np.abs(samples.positions - points) <= 1e-9 * position_scale)
    if problem.profile != "linear":  # the linear profile's velocity is D/T up to its ends (impulsive)
        rounding = 4 * np.finfo(float).eps * trajectory.duration
        bound = 1e-6 * speed_scale + np.abs(samples.accelerations[[0, -1]]) * rounding
        lost |= not np.all(np.abs(samples.velocities[[0, -1]] - ends) <= bound)
    if lost:
        raise _out_of_range(problem)


def _limits_exceeded(problem: ProfileProblem, report: verify.Check, limits: Limits, names, duration: float):
    """A profile that breaks a limit is not returned: say which, where, and what duration would do."""
    raise_if_discontinuous(report, names)
    over = [(q, w) for q, w in report.worst.items() if w.ratio > 1 + report.tolerance]
    if not over:  # not a number somewhere: overflow inside the evaluation
        return _out_of_range(problem)
    quantity, worst = max(over, key=lambda item: item[1].ratio)
    details = dict(limit=quantity, joint=names[worst.joint], time=worst.time, value=worst.value,
                   bound=worst.limit, ratio=worst.ratio)
    if problem.profile == "via-points":
        hint, where = "lengthen segment_durations (or lower default_velocity)", ("segment_durations",)
        if problem.segment_durations is None:
            where = ("default_velocity",)
    else:
        hint, where = "lengthen the duration, or omit it for the minimum duration under the limits", ("duration",)
        try:
            start, goal = np.asarray(problem.start, float), np.asarray(problem.goal, float)
            ends = ("start_velocity", "goal_velocity", "start_acceleration", "goal_acceleration")
            if not any(getattr(problem, f) for f in ends):
                minimum = float(minimum_durations(problem.profile, goal - start, limits).max())
                details["minimum_duration"] = minimum
                hint = f"the minimum duration of this profile under the limits is {minimum:.6g} s"
        except InvalidInput:
            pass
    return Infeasible(
        f"the {problem.method or problem.profile} profile over {duration:.6g} s exceeds the {quantity} limit of "
        f"{names[worst.joint]} ({abs(worst.value):.6g} against {worst.limit:.6g}) at t={worst.time:.4g} s; {hint}",
        field=where, **details,
    )


def solve(problem: ProfileProblem, budget: Budget = DEFAULT_BUDGET) -> ProfileSolution:
    """Build, verify densely and sample a profile; see the module docstring for the refusals."""
    t_start = time.perf_counter()
    try:
        profile, limits, names = build(problem)
    except (ArithmeticError, np.linalg.LinAlgError):
        # valid numbers whose combination leaves the floating-point range (e.g. 1e300 rad in 1e-6 s)
        raise _out_of_range(problem) from None
    solve_ms = (time.perf_counter() - t_start) * 1e3
    trajectory = profile.trajectory
    if not (np.isfinite(trajectory.coefficients).all() and np.isfinite(trajectory.breaks).all()):
        raise _out_of_range(problem)
    _check_boundaries(problem, profile)
    n_coefficients = trajectory.coefficients.size
    if n_coefficients > budget.max_output_values:
        raise BudgetExceeded(
            f"the profile has {trajectory.coefficients.shape[0]} polynomial pieces for {trajectory.dof} joints "
            f"({n_coefficients} coefficients); the cap is {budget.max_output_values}: use fewer waypoints",
            field=("waypoints",), budget="coefficients", cap=budget.max_output_values,
        )
    budget.check_samples(trajectory.duration, Sampling(period=problem.sample_period), trajectory.dof)

    t_verify = time.perf_counter()
    report = verify.check(trajectory, limits)
    verify_ms = (time.perf_counter() - t_verify) * 1e3
    if not report.feasible:
        raise _limits_exceeded(problem, report, limits, names, trajectory.duration)
    samples = trajectory.sample(problem.sample_period)
    if not all(np.isfinite(getattr(samples, q)).all() for q in ("positions", "velocities", "accelerations", "jerks")):
        raise _out_of_range(problem)
    return ProfileSolution(problem, profile, names, limits, samples, report, {"solve": solve_ms, "verify": verify_ms})


"""Wire format of POST /v1/profiles: classical joint-space time scalings (pydantic v2).

Shapes, counts and finiteness are checked here, each error pointing at its field; which fields
apply to which profile is core's (core.profiles.catalogue). Units: rad (or m), s. A per-joint value
is one number for all joints or a list with one number per joint.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, FiniteFloat, ValidationInfo, field_validator

from core.profiles import METHODS, PROFILES

from .common import Answer, OutputFormat, PerJoint, PositiveFinite, SamplePeriod, Strict
from .trajectories import CheckReport, Samples

JointValues = Annotated[list[FiniteFloat], Field(min_length=1)]


class ProfileLimits(Strict):
    velocity: PerJoint | None = Field(None, description="rad/s; bounds |qd| of every joint")
    acceleration: PerJoint | None = Field(None, description="rad/s^2; bounds |qdd|")
    jerk: PerJoint | None = Field(
        None, description="rad/s^3; bounds |qddd|; the s-curve's jerk. Only quintic, s-curve and via quintic"
    )


def _joint_count(info: ValidationInfo) -> int | None:
    """n from start or waypoints, when they are valid (absent from info.data otherwise)."""
    if info.data.get("start") is not None:
        return len(info.data["start"])
    if info.data.get("waypoints") is not None:
        return len(info.data["waypoints"][0])
    return None


class ProfileRequest(Strict):
    profile: Literal[PROFILES] = Field(  # type: ignore[valid-type]
        ..., description="linear, cubic, quintic, trapezoidal, bang-bang, s-curve (start -> goal), or via-points"
    )
    method: Literal[METHODS] | None = Field(  # type: ignore[valid-type]
        None, description="via-points only: parabolic-blends, cubic-spline, cubic-heuristic or quintic"
    )
    start: JointValues | None = Field(None, description="rad; start positions (n,), point-to-point profiles")
    goal: JointValues | None = Field(None, description="rad; goal positions (n,), point-to-point profiles")
    waypoints: list[JointValues] | None = Field(
        None, min_length=3, description="rad; via-points: K x n positions, K >= 3, passed in order"
    )
    duration: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = Field(
        None, description="s; point-to-point duration. Omitted: the minimum duration under limits (slowest joint)"
    )
    segment_durations: list[PositiveFinite] | None = Field(
        None, description="s; via-points: K-1 durations, one per segment between consecutive waypoints"
    )
    default_velocity: PerJoint | None = Field(
        None,
        description="rad/s; via-points without segment_durations: each segment lasts as long as the slowest joint "
        "needs at this speed (parabolic-blends: plus v/(2 a) in the first and last segment)",
    )
    start_velocity: JointValues | None = Field(
        None, description="rad/s (n,); cubic, quintic, via-points except parabolic-blends; default 0"
    )
    goal_velocity: JointValues | None = Field(
        None, description="rad/s (n,); cubic, quintic, via-points except parabolic-blends; default 0"
    )
    start_acceleration: JointValues | None = Field(None, description="rad/s^2 (n,); quintic, via quintic; default 0")
    goal_acceleration: JointValues | None = Field(None, description="rad/s^2 (n,); quintic, via quintic; default 0")
    blend_acceleration: PerJoint | None = Field(
        None,
        description="rad/s^2, magnitude; trapezoidal with a duration (>= 4|D|/T^2), parabolic-blends (default: "
        "limits.acceleration)",
    )
    cruise_velocity: PerJoint | None = Field(
        None, description="rad/s, magnitude; trapezoidal with a duration, in (|D|/T, 2|D|/T]"
    )
    through_points: bool = Field(
        False,
        description="true / false; parabolic-blends: pass exactly through the interior waypoints "
        "(pseudo via points)",
    )
    via_velocities: list[JointValues] | None = Field(
        None,
        description="rad/s; (K-2) x n velocities at the interior waypoints: cubic-heuristic, quintic, and "
        "parabolic-blends with through_points. Default: the heuristic (0 where the slope changes sign, else the mean)",
    )
    via_accelerations: list[JointValues] | None = Field(
        None, description="rad/s^2; (K-2) x n accelerations at the interior waypoints, quintic; default 0"
    )
    limits: ProfileLimits = Field(
        default_factory=ProfileLimits,
        description="velocity rad/s, acceleration rad/s^2, jerk rad/s^3 (per joint): bound the motion, and set "
        "the minimum duration when duration is omitted",
    )
    joint_names: list[str] | None = Field(
        None, min_length=1, description="names of the joints, unique, in column order (default joint1, joint2, ...)"
    )
    sample_period: SamplePeriod = 0.01
    format: OutputFormat = "json"

    @field_validator("limits", mode="before")
    @classmethod
    def _no_limits(cls, value):
        return {} if value is None else value  # "limits": null as in DESIGN.md's example: no limits

    @field_validator("joint_names")
    @classmethod
    def _unique_names(cls, names):
        dup = next((n for k, n in enumerate(names or ()) if n in names[:k]), None)
        if dup is not None:
            raise ValueError(f"joint '{dup}' is listed twice")
        return names

    @field_validator("goal")
    @classmethod
    def _goal_matches(cls, goal, info: ValidationInfo):
        start = info.data.get("start")
        if goal is not None and start is not None and len(goal) != len(start):
            raise ValueError(f"goal has {len(goal)} positions, start has {len(start)}")
        return goal

    @field_validator("waypoints")
    @classmethod
    def _rectangular(cls, rows):
        if rows is not None:
            for k, row in enumerate(rows):
                if len(row) != len(rows[0]):
                    raise ValueError(f"waypoints[{k}] has {len(row)} positions, waypoints[0] has {len(rows[0])}")
        return rows

    @field_validator("segment_durations")
    @classmethod
    def _durations_match(cls, durations, info: ValidationInfo):
        waypoints = info.data.get("waypoints")
        if durations is not None and waypoints is not None and len(durations) != len(waypoints) - 1:
            raise ValueError(
                f"segment_durations has {len(durations)} entries; {len(waypoints)} waypoints need {len(waypoints) - 1}"
            )
        return durations

    @field_validator("start_velocity", "goal_velocity", "start_acceleration", "goal_acceleration")
    @classmethod
    def _one_per_joint(cls, values, info: ValidationInfo):
        n = _joint_count(info)
        if values is not None and n is not None and len(values) != n:
            raise ValueError(f"{info.field_name} has {len(values)} values, one per joint ({n}) needed")
        return values

    @field_validator("via_velocities", "via_accelerations")
    @classmethod
    def _one_per_interior_waypoint(cls, rows, info: ValidationInfo):
        waypoints = info.data.get("waypoints")
        if rows is None or waypoints is None:
            return rows
        if len(rows) != len(waypoints) - 2:
            raise ValueError(
                f"{info.field_name} has {len(rows)} rows; {len(waypoints)} waypoints have "
                f"{len(waypoints) - 2} interior ones"
            )
        for k, row in enumerate(rows):
            if len(row) != len(waypoints[0]):
                raise ValueError(
                    f"{info.field_name}[{k}] has {len(row)} values, one per joint ({len(waypoints[0])}) needed"
                )
        return rows


PerJointOut = list[float]


class ProfileSegment(Answer):
    """One segment of the motion; the phase data that applies to its profile, per joint (signed)."""

    start: float = Field(description="s")
    end: float = Field(description="s")
    velocity: PerJointOut | None = Field(None, description="linear: rad/s, D/T")
    switch_time: float | None = Field(None, description="bang-bang: s, T/2")
    peak_velocity: PerJointOut | None = Field(None, description="bang-bang, s-curve: rad/s")
    acceleration: PerJointOut | None = Field(None, description="bang-bang: rad/s^2")
    blend_time: PerJointOut | None = Field(None, description="trapezoidal: s")
    linear_time: PerJointOut | None = Field(None, description="trapezoidal, parabolic-blends: s")
    cruise_velocity: PerJointOut | None = Field(None, description="trapezoidal: rad/s")
    blend_acceleration: PerJointOut | None = Field(None, description="trapezoidal: rad/s^2")
    phase_durations: list[list[float]] | None = Field(None, description="s-curve: s, the seven phases per joint")
    peak_acceleration: PerJointOut | None = Field(None, description="s-curve: rad/s^2")
    jerk: PerJointOut | None = Field(None, description="s-curve: rad/s^3")


class MinimumDuration(Answer):
    duration: float = Field(description="s; the minimum duration under the limits (slowest joint)")
    joint_durations: list[float] = Field(description="s; each joint's own minimum")
    limiting_joint: str = Field(description="the joint that sets it")


class Blend(Answer):
    time: float = Field(description="s; centre of the blend (a via point or pseudo via point)")
    duration: list[float] = Field(description="s, per joint")
    acceleration: list[float] = Field(description="rad/s^2, per joint (signed)")


class PseudoPoints(Answer):
    times: list[float] = Field(description="s")
    positions: list[list[float]] = Field(description="rad; points x joints")


class ProfileResponse(Answer):
    """200 answer. Per-joint phase data in ``segments`` is signed (direction of motion)."""

    profile: str = Field(description="the requested profile")
    method: str | None = Field(None, description="via-points: the requested method")
    duration: float = Field(description="s")
    joint_names: list[str] = Field(description="joint1, joint2, ...: column order of the samples")
    breakpoints: list[float] = Field(description="s; M+1 times where the polynomial pieces join")
    coefficients: list[list[list[float]]] = Field(
        description="M x n x (degree+1): piece i, joint j, ascending powers of the local time t - breakpoints[i]"
    )
    segments: list[ProfileSegment] = Field(description="start and end (s) of each segment, with its phase data")
    minimum: MinimumDuration | None = Field(None, description="without a duration: how the minimum was found")
    via_times: list[float] | None = Field(None, description="via-points: s; when each waypoint is passed")
    via_velocities: list[list[float]] | None = Field(None, description="via-points: rad/s at each waypoint")
    via_accelerations: list[list[float]] | None = Field(None, description="via-points: rad/s^2 at each waypoint")
    blends: list[Blend] | None = Field(None, description="parabolic-blends: each blend")
    pseudo_points: PseudoPoints | None = Field(None, description="parabolic-blends with through_points")
    samples: Samples = Field(description="the profile every sample_period s")
    check: CheckReport = Field(description="dense verification against the limits")
    notes: list[str] = Field(description="remarks, e.g. the linear profile's impulsive acceleration")
    timing_ms: dict[str, float] = Field(description="ms: solve, verify, worker, total")

"""Wire format of POST /v1/trajectories: request and response models (pydantic v2).

Shapes and finiteness are checked here; everything that needs the robot model (joint count,
joint names, model limits) is checked when the request is turned into core objects.
Units: rad or m, s, N m. A per-joint limit is one number for all joints or a list with one
number per joint.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, FiniteFloat, ValidationInfo, field_validator, model_validator

from core.paths import INTERPOLATIONS
from core.pipeline import OBJECTIVES
from core.topp import DEFAULT_TOLERANCE

from .common import Answer, IntegralFloatAsInt, OutputFormat, PerJoint, PositiveFinite, SamplePeriod, Strict

MAX_DURATION_S = 1e4  # s; bound of duration
MAX_TIME_FACTOR = 1e3  # bound of time_factor
MIN_TOLERANCE, MAX_TOLERANCE = 1e-5, 0.1  # bounds of tolerance (relative excess over the minimum time)


RobotName = Annotated[str, Field(min_length=1, description="built-in robot name, see GET /v1/robots")]


class RobotRef(Strict):
    """A built-in model by ``name`` or a model from ``urdf`` text, optionally reduced to ``joints``."""

    name: str | None = Field(None, description="built-in robot name, see GET /v1/robots")
    urdf: str | None = Field(None, description="URDF text; meshes are not loaded")
    joints: list[str] | None = Field(
        None, min_length=1, description="joints the path moves, in waypoint column order; others locked at 0"
    )

    @model_validator(mode="after")
    def _one_source(self) -> RobotRef:
        if (self.name is None) == (self.urdf is None):
            raise ValueError("give exactly one of 'name' (a built-in robot) or 'urdf' (URDF text)")
        return self


class CartesianSpeedLimits(Strict):
    linear_velocity: PositiveFinite | None = Field(None, description="m/s; speed of the frame's origin")
    angular_velocity: PositiveFinite | None = Field(None, description="rad/s; angular speed of the frame")


class CartesianPose(Strict):
    position: list[FiniteFloat] = Field(..., min_length=3, max_length=3, description="[x, y, z] in m, base frame")
    orientation: list[FiniteFloat] = Field(
        ..., min_length=4, max_length=4,
        description="unit quaternion [x, y, z, w] (ROS order), base frame; a norm within 1e-3 of 1 is normalised",
    )


class CartesianTolerance(Strict):
    position: Annotated[float, Field(ge=1e-6, le=0.1, allow_inf_nan=False)] = Field(
        1e-4, description="m; largest distance of the executed frame from the commanded position"
    )
    orientation: Annotated[float, Field(ge=1e-5, le=0.5, allow_inf_nan=False)] = Field(
        1e-3, description="rad; largest rotation of the executed frame from the commanded orientation"
    )


class CartesianPath(Strict):
    """A task-space path of one frame of the robot model, turned into joints by inverse kinematics."""

    frame: str = Field(..., min_length=1, description="frame (link) of the robot model, e.g. panda_hand, tool0")
    poses: list[CartesianPose] = Field(..., min_length=2, description="two or more poses, in order")
    interpolation: Literal["screw", "decoupled"] = Field(
        "decoupled",
        description="between poses: decoupled (straight line, slerp; the default) or screw (constant twist in SE(3))",
    )
    tolerance: CartesianTolerance = Field(
        default_factory=CartesianTolerance,
        description="how far the executed frame may be from the commanded path: position m (default 1e-4), "
        "orientation rad (default 1e-3)",
    )


class RosDuration(Strict):
    sec: int = Field(..., description="s, whole seconds")
    nanosec: int = Field(..., ge=0, lt=1_000_000_000, description="ns (count), the rest of the time")


class JointTrajectoryPoint(Strict):
    """A point of a ROS trajectory_msgs/JointTrajectory; only ``positions`` are read (the path), the
    other fields are accepted and listed in the answer's ignored_fields."""

    positions: list[FiniteFloat] = Field(..., min_length=1, description="rad (or m), one per joint_names entry")
    velocities: list[float] | None = Field(None, description="rad/s; ignored: the service computes the timing")
    accelerations: list[float] | None = Field(None, description="rad/s^2; ignored")
    effort: list[float] | None = Field(None, description="N m; ignored")
    time_from_start: RosDuration | None = Field(None, description="ignored")


class JointTrajectory(Strict):
    """A ROS trajectory_msgs/JointTrajectory as the path: its points' positions are the waypoints."""

    header: dict[str, Any] | None = Field(None, description="ignored (stamp, frame_id)")
    joint_names: list[str] = Field(
        ..., min_length=1,
        description="unique; with a robot they choose its joints, in any order (the answer keeps this order)",
    )
    points: list[JointTrajectoryPoint] = Field(..., min_length=2, description="two or more points, in order")

    @field_validator("joint_names")
    @classmethod
    def _unique(cls, names: list[str]) -> list[str]:
        dup = next((n for k, n in enumerate(names) if n in names[:k]), None)
        if dup is not None:
            raise ValueError(f"joint '{dup}' is listed twice")
        return names

    @field_validator("points")
    @classmethod
    def _widths(cls, points: list[JointTrajectoryPoint], info: ValidationInfo) -> list[JointTrajectoryPoint]:
        names = info.data.get("joint_names")
        if names is not None:
            for k, point in enumerate(points):
                if len(point.positions) != len(names):
                    raise ValueError(
                        f"points[{k}].positions has {len(point.positions)} entries, joint_names has {len(names)}"
                    )
        return points


class TrajectoryLimits(Strict):
    velocity: PerJoint | Literal["model"] | None = Field(
        None, description="rad/s, or \"model\" (the URDF velocity limits); default: the model's velocity limits"
    )
    acceleration: PerJoint | Literal["model"] | None = Field(
        None,
        description="rad/s^2, or \"model\" (the manufacturer's published limits, GET /v1/robots/{name}); with a "
        "robot and neither acceleration nor torque given, the model's acceleration and effort limits apply",
    )
    jerk: PerJoint | Literal["model"] | None = Field(
        None,
        description="rad/s^3, or \"model\" (published limits); holds in every objective (solved with CasADi / "
        "IPOPT when given)",
    )
    torque: PerJoint | Literal["model"] | None = Field(
        None, description="N m, or \"model\" for the model's effort limits; needs a robot"
    )
    cartesian: CartesianSpeedLimits | None = Field(
        None, description="with cartesian only: speed limits of its frame, linear_velocity m/s, angular_velocity rad/s"
    )


ScalingFactor = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]


class TrajectoryRequest(Strict):
    # The wire type (a name or a RobotRef, as OpenAPI shows it); _robot turns a name into a RobotRef,
    # so a validated request always holds a RobotRef or None.
    robot: RobotName | RobotRef | None = Field(
        None,
        description="built-in name, {\"name\", \"joints\"} or {\"urdf\", \"joints\"}; omitted: kinematic limits only",
        examples=["panda"],
    )
    waypoints: list[list[FiniteFloat]] | None = Field(
        None, min_length=2,
        description="K x n joint positions (rad or m), K >= 2 (a repeat of the one before, within 1e-9 rad, is "
        "dropped); or give joint_trajectory or cartesian instead",
    )
    knots: list[FiniteFloat] | None = Field(
        None,
        description="path units; strictly increasing path parameters of the waypoints; default: cumulative chord "
        "length (rad)",
    )
    interpolation: Literal[INTERPOLATIONS] = Field(  # type: ignore[valid-type]
        "cubic",
        description="path through the waypoints: not-a-knot cubic spline (default), natural, clamped; "
        "quintic: C4 quintic spline with zero q'' and q''' at the ends (continuous q''', for jerk); linear: "
        "straight segments, stopping at corners; blended: straight segments with C2 blends at the corners, "
        "each passing within path_tolerance rad (default 0.01) of its waypoint",
    )
    limits: TrajectoryLimits = Field(
        default_factory=TrajectoryLimits,
        description="velocity rad/s, acceleration rad/s^2, jerk rad/s^3, torque N m (per joint), "
        "cartesian (frame speeds)",
    )
    max_velocity_scaling_factor: ScalingFactor = Field(
        1.0,
        description="dimensionless, in (0, 1]; MoveIt's meaning: multiplies the velocity limits (given or from the "
        "model) and the frame speed limits",
    )
    max_acceleration_scaling_factor: ScalingFactor = Field(
        1.0,
        description="dimensionless, in (0, 1]; MoveIt's meaning: multiplies the acceleration limits (given or from "
        "the model); jerk and torque limits are not scaled",
    )
    objective: Literal[OBJECTIVES] = Field(  # type: ignore[valid-type]
        "time",
        description="time: minimum time (TOPP-RA; CasADi with limits.jerk); jerk: least integrated squared "
        "joint jerk in the total time; energy: least integrated squared joint torque (needs robot)",
    )
    weights: PerJoint | None = Field(
        None,
        description="dimensionless, >= 0; jerk / energy: per-joint weights of the squared jerk or torque (default 1); "
        "not used by time",
    )
    # Upper bounds keep the NLP's stage arithmetic finite (1.7e308 s overflowed into a 500).
    duration: Annotated[float, Field(gt=0, le=MAX_DURATION_S, allow_inf_nan=False)] | None = Field(
        None,
        description=f"s, at most {MAX_DURATION_S:g}; jerk / energy: the total time (used over time_factor); "
        "not used by time",
    )
    time_factor: Annotated[float, Field(ge=1, le=MAX_TIME_FACTOR, allow_inf_nan=False)] | None = Field(
        None,
        description=f"dimensionless, in [1, {MAX_TIME_FACTOR:g}]; jerk / energy: total time as a multiple of the "
        "TOPP-RA minimum time (default 1.5); not used by time",
    )
    start_path_velocity: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        0.0,
        description="path units/s (knot units per s; cartesian: m of pose distance per s); ds/dt at the start "
        "(0: at rest)",
    )
    end_path_velocity: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        0.0,
        description="path units/s (knot units per s; cartesian: m of pose distance per s); ds/dt at the end "
        "(0: at rest)",
    )
    gridpoints: Annotated[int, Field(ge=2), IntegralFloatAsInt] | None = Field(
        None,
        description="count; TOPP-RA: a uniform grid of at least this many points, the path's knots added, its "
        "stages that break a limit inside split (default: an adaptive grid within tolerance of the optimum, or on a "
        "linear path under velocity and acceleration limits the closed form, which a gridpoints replaces); CasADi "
        "objectives: stages + 1, stages in [4, 2000] (default 61)",
    )
    tolerance: Annotated[float, Field(ge=MIN_TOLERANCE, le=MAX_TOLERANCE, allow_inf_nan=False)] | None = Field(
        None,
        description=f"dimensionless, in [{MIN_TOLERANCE:g}, {MAX_TOLERANCE:g}]; objective time without limits.jerk "
        f"(TOPP-RA): the relative excess of the duration over the true minimum time the caller accepts (default "
        f"{DEFAULT_TOLERANCE:g}); the automatic grid is refined until its estimated excess is within it "
        "(solver.converged); a larger tolerance usually answers on fewer points (below about 2e-3 the grid is set by "
        "the limits between its points); the closed form of a linear path under kinematic limits is exact (see "
        "solver.status) whatever it is",
    )
    sample_period: SamplePeriod | None = Field(
        None, description="s; output sampling period (default 0.01 when no other sampling rule is given)"
    )
    sample_count: Annotated[int, Field(ge=2), IntegralFloatAsInt] | None = Field(
        None, description="count >= 2; samples evenly spaced in time, both ends included (instead of sample_period)"
    )
    sample_at_waypoints: bool = Field(
        False,
        description="true: one sample per given waypoint, at its time (MoveIt's RobotTrajectory shape), instead of "
        "sample_period",
    )
    format: OutputFormat = "json"
    ros_effort: bool = Field(
        False,
        description="format ros: fill effort with the torques (joint_trajectory_controller refuses effort unless it "
        "commands effort; default: empty)",
    )
    include_grid: bool = Field(False, description="true: add the solver's grid to the answer")
    path_tolerance: Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)] | None = Field(
        None,
        description="rad; joint waypoints: refuse a path that leaves the polyline through the waypoints by more "
        "(Euclidean joint-space distance); default: reported only (blended: 0.01, its blends' tolerance: each "
        "passes within it of its waypoint, and so of the polyline)",
    )
    joint_trajectory: JointTrajectory | None = Field(
        None,
        description="a ROS JointTrajectory as the path, instead of waypoints (its positions; other fields ignored)",
    )
    cartesian: CartesianPath | None = Field(
        None, description="task-space path of a frame instead of waypoints (m, unit quaternions); needs robot"
    )
    initial_configuration: list[FiniteFloat] | None = Field(
        None, min_length=1,
        description="with cartesian: joint positions the motion starts from (rad or m); "
        "its frame pose must be poses[0]",
    )

    @field_validator("robot", mode="before")
    @classmethod
    def _robot(cls, value: Any) -> Any:
        if value is None or isinstance(value, RobotRef):
            return value
        if isinstance(value, str):
            if not value:
                raise ValueError("robot name must not be empty")
            return RobotRef(name=value)
        if isinstance(value, dict):
            return RobotRef.model_validate(value)
        raise ValueError("robot must be a built-in name, {\"name\", \"joints\"} or {\"urdf\", \"joints\"}")

    @field_validator("waypoints")
    @classmethod
    def _rectangular(cls, rows: list[list[float]] | None) -> list[list[float]] | None:
        if rows is None:
            return rows
        width = len(rows[0])
        if width == 0:
            raise ValueError("waypoints[0] is empty: each waypoint needs one position per joint")
        for k, row in enumerate(rows):
            if len(row) != width:
                raise ValueError(f"waypoints[{k}] has {len(row)} positions, waypoints[0] has {width}")
        return rows

    @field_validator("cartesian")
    @classmethod
    def _one_path(cls, value: CartesianPath | None, info: ValidationInfo) -> CartesianPath | None:
        if value is not None and info.data.get("waypoints") is not None:
            raise ValueError("give either waypoints (a joint path) or cartesian (a task-space path), not both")
        if value is not None and info.data.get("joint_trajectory") is not None:
            raise ValueError("give either joint_trajectory (a joint path) or cartesian (a task-space path), not both")
        return value

    @field_validator("joint_trajectory")
    @classmethod
    def _one_joint_path(cls, value: JointTrajectory | None, info: ValidationInfo) -> JointTrajectory | None:
        if value is not None and info.data.get("waypoints") is not None:
            raise ValueError("give one path: waypoints or joint_trajectory, not both")
        return value

    @field_validator("sample_count", "sample_at_waypoints")
    @classmethod
    def _one_sampling_rule(cls, value, info: ValidationInfo):
        rules = ("sample_period", "sample_count")
        earlier = [n for n in rules if n != info.field_name and info.data.get(n) is not None]
        if value not in (None, False) and earlier:
            raise ValueError(f"give one sampling rule: {earlier[0]} or {info.field_name}, not both")
        return value

    @model_validator(mode="after")
    def _a_path(self) -> TrajectoryRequest:
        if self.waypoints is None and self.cartesian is None and self.joint_trajectory is None:
            raise ValueError(
                "give waypoints (a joint path), joint_trajectory (a ROS one) or cartesian (a task-space path)"
            )
        return self

    @field_validator("knots")
    @classmethod
    def _knots_match(cls, knots: list[float] | None, info: ValidationInfo) -> list[float] | None:
        # a field validator, not a model validator, so the error points at /knots
        waypoints = info.data.get("waypoints")  # absent when the waypoints themselves are invalid
        if knots is not None and waypoints is not None and len(knots) != len(waypoints):
            raise ValueError(f"knots has {len(knots)} entries but there are {len(waypoints)} waypoints")
        return knots


class Samples(Answer):
    time: list[float] = Field(description="s; by the sampling rule (sample_period: the exact final time last)")
    positions: list[list[float]] = Field(description="rad (or m); samples x joints")
    velocities: list[list[float]] = Field(description="rad/s; samples x joints")
    accelerations: list[list[float]] = Field(description="rad/s^2; samples x joints")
    jerks: list[list[float]] = Field(description="rad/s^3; samples x joints")
    torques: list[list[float]] | None = Field(None, description="N m; samples x joints, with a robot model (RNEA)")


class Grid(Answer):
    s: list[float] = Field(description="grid of path positions (knot units)")
    s_dot: list[float] = Field(description="path units/s; path speed at each grid point")
    s_ddot: list[float] = Field(
        description="path units/s^2; TOPP-RA: path acceleration at the start of each stage (one fewer), linear "
        "in s up to s_ddot_end; CasADi objectives: path acceleration at each grid point"
    )
    s_ddot_end: list[float] | None = Field(
        None, description="path units/s^2; TOPP-RA: path acceleration at the end of each stage"
    )
    s_dddot: list[float] | None = Field(None, description="CasADi objectives: constant path jerk on each stage")
    time: list[float] | None = Field(None, description="s; time of each grid point")
    s_dot_max: list[float] | None = Field(
        None,
        description="TOPP-RA: path units/s; the maximum velocity curve, the largest path speed at each grid point "
        "for which the limits admit some path acceleration (s_dot <= s_dot_max; 0 at a corner, where the path stops)",
    )


class ObjectiveFigures(Answer):
    squared_jerk: float | None = Field(
        None, description="integral of sum_j w_j qddd_j^2 dt (rad^2/s^5); null when the jerk is impulsive"
    )
    energy: float | None = Field(None, description="integral of sum_j w_j tau_j^2 dt (N^2 m^2 s), with a robot")
    squared_jerk_inside_stages: float | None = Field(
        None, description="comparison: the TOPP-RA solution's integrated squared jerk between its impulses"
    )
    method: str | None = Field(None, description="comparison: the method compared with")
    duration: float | None = Field(None, description="comparison: s; the duration it was stretched to")


class WorstSample(Answer):
    ratio: float = Field(description="|value| / limit")
    time: float = Field(description="s")
    joint: str = Field(description="joint name (cartesian speeds: the frame)")
    value: float = Field(description="the sampled value, in the quantity's unit")
    limit: float = Field(description="the limit, in the quantity's unit")


class CheckReport(Answer):
    feasible: bool = Field(description="every ratio within the tolerance; always true in a 200")
    max_ratio: dict[str, float] = Field(description="largest |value| / limit over the dense samples, per quantity")
    worst: dict[str, WorstSample] = Field(description="the worst sample of each quantity")
    samples: int = Field(description="number of dense samples: ten in every piece of the trajectory")
    tolerance: float = Field(description="feasible when every ratio <= 1 + tolerance")


class SolverReport(Answer):
    method: str = Field(
        description="toppra-trapezoidal (objective time; toppra-interpolation where a run needed toppra's "
        "Interpolation scheme), trapezoid-per-straight-run (objective time on a linear path under velocity and "
        "acceleration limits only, no gridpoints: each straight run's optimum in closed form), "
        "scp-lp-path-parameter-constant-jerk (time with limits.jerk on a path without corners, or run by run "
        "between the corners of one without gridpoints), "
        "s-curve-per-straight-run (time with limits.jerk on a linear path "
        "with corners, velocity, acceleration and jerk limits only, at rest at both ends, no gridpoints: the "
        "optimum in closed form, but see estimated_excess) or casadi-ipopt-piecewise-constant-path-jerk (the others)"
    )
    gridpoints: int = Field(
        description="grid points (TOPP-RA: the final grid, a caller's gridpoints and its repairs) or nodes, stages + 1 "
        "(CasADi) of the answer"
    )
    estimated_excess: float | None = Field(
        description="estimated relative excess over the optimum. TOPP-RA: of the duration over the true minimum "
        "time. CasADi objectives: of objective_value (jerk: squared_jerk, energy: energy; jerk-limited time: the "
        "duration) over the optimum of the same problem, measured on the answer: a second solve on about half the "
        "stages (discretisation error of order 2: |J(N/2) - J(N)| / 3) plus the first-order cost of the limit "
        "margins (IPOPT's multipliers); null when that second solve could not be run (it failed, the stages "
        "cannot be halved, or no time was left). Jerk-limited time on a path without corners: of the duration, "
        "from the fine and coarse grids' solves (order 1: |T_c - T_f| / (N_f / N_c - 1) / T_f; after a refinement "
        "from the last three grids, at least the sum of the drops to come where they fall more slowly) plus what "
        "the margin rounds or a slowing cost; null when out of time on the fine grid (the coarse grid's answer). "
        "trapezoid-per-straight-run: 0 (each run's closed-form optimum), null at collinear waypoints whose knots "
        "change the path speed (the optimum of the motions that stop there, as the path's model does). "
        "s-curve-per-straight-run: 0 (each run's closed-form optimum), null at an inline corner (straight back, "
        "or collinear waypoints whose knots change the path speed: the optimum of the motions that stop there "
        "with zero acceleration, not the optimum). Run by run between corners: the runs' estimates weighted by "
        "their durations, null at an inline corner"
    )
    converged: bool = Field(
        description="estimated_excess is known and within the tolerance (TOPP-RA: the request's tolerance, default "
        f"{DEFAULT_TOLERANCE:g}; CasADi objectives: 1e-2)"
    )
    tolerance: float | None = Field(
        description="TOPP-RA: the relative excess over the minimum time accepted (the request's tolerance, default "
        f"{DEFAULT_TOLERANCE:g}); null for the CasADi objectives"
    )
    iterations: list[tuple[int, float]] = Field(description="(grid points, duration) of each solve; run by run "
                                                "between corners: each run's solves in turn, with the run's duration")
    status: str | None = Field(None, description="CasADi objectives: IPOPT return status; jerk-limited time by "
                               "core.jerk: converged or not-converged; trapezoid-per-straight-run: exact, or "
                               "stops-at-inline-corners (collinear waypoints whose knots change the path speed); "
                               "s-curve-per-straight-run: exact, or "
                               "stops-at-inline-corners (see estimated_excess); the latter also for core.jerk "
                               "run by run")
    nlp_iterations: int | None = Field(None, description="CasADi objectives: IPOPT iterations")
    nlp_ms: float | None = Field(None, description="CasADi objectives: ms in IPOPT")


class CartesianDeviation(Answer):
    position: float = Field(description="m; largest distance of the executed frame from the commanded position")
    orientation: float = Field(description="rad; largest rotation of the executed frame from the commanded one")
    position_time: float = Field(description="s; where the position deviation is largest")
    orientation_time: float = Field(description="s; where the orientation deviation is largest")
    samples: int = Field(description="dense samples compared (those of check)")


class CartesianReport(Answer):
    frame: str = Field(description="the frame of the request")
    interpolation: str = Field(description="decoupled or screw")
    positions: list[list[float]] = Field(description="m; the frame's position at each sample time (forward kinematics)")
    orientations: list[list[float]] = Field(description="quaternion [x, y, z, w] of the frame at each sample time")
    max_deviation: CartesianDeviation = Field(
        description="largest distance from the commanded path over the dense check"
    )
    tolerance: dict[str, float] = Field(description="position (m) and orientation (rad) tolerances")
    ik_points: int = Field(description="inverse-kinematics points of the joint path (its knots)")
    pose_s: list[float] = Field(description="path position s of each pose (m of pose distance, the knot units)")
    pose_times: list[float] | None = Field(description="s; when each pose is reached")
    corners: list[int] = Field(
        default_factory=list,
        description="indices of the poses where the path turns (a corner): the frame stops there",
    )


class AppliedLimit(Answer):
    value: list[float | None] = Field(description="the limit of each joint after scaling (null: not limited)")
    source: list[Literal["request", "model", "default"]] = Field(
        description="per joint: given in the request, asked of the model (\"model\"), or the model's value applied "
        "because the request gave none (default)"
    )
    scale: float | None = Field(None, description="velocity and acceleration: the scaling factor applied")


class AppliedPositionLimit(Answer):
    lower: list[float | None] = Field(description="rad (or m); null: unbounded")
    upper: list[float | None] = Field(description="rad (or m); null: unbounded")
    source: list[Literal["model"]] = Field(description="position limits always come from the model")


class AppliedFrameLimit(Answer):
    value: float = Field(description="m/s or rad/s, after scaling")
    source: Literal["request"] = Field(description="frame speed limits are given in the request")
    scale: float = Field(description="max_velocity_scaling_factor")


class LimitsApplied(Answer):
    """Every limit the dense check holds the answer to; check.feasible means all of them hold."""

    velocity: AppliedLimit | None = Field(None, description="rad/s")
    acceleration: AppliedLimit | None = Field(None, description="rad/s^2")
    jerk: AppliedLimit | None = Field(None, description="rad/s^3")
    torque: AppliedLimit | None = Field(None, description="N m")
    position: AppliedPositionLimit | None = Field(None, description="rad (or m)")
    cartesian: dict[Literal["linear_velocity", "angular_velocity"], AppliedFrameLimit] | None = Field(
        None, description="frame speed limits of a task-space path"
    )


class PathDeviationReport(Answer):
    max: float = Field(description="rad; largest Euclidean joint-space distance from the polyline of the waypoints")
    segment: int = Field(description="k: the segment from waypoint k to k + 1 nearest the worst point")
    s: float = Field(description="path position of the worst point (path units)")
    time: float = Field(description="s; when the motion is there")


class UnwoundStep(Answer):
    waypoint: int = Field(description="index of the waypoint moved by whole turns")
    joint: str = Field(description="the continuous joint")
    shift: float = Field(description="rad; added to the given position (a multiple of 2 pi)")


class TrajectoryResponse(Answer):
    objective: str = Field(description="time, jerk or energy")
    duration: float = Field(description="s")
    joint_names: list[str] = Field(description="column order of the samples")
    samples: Samples = Field(description="the trajectory at the times of the sampling rule")
    grid: Grid | None = Field(None, description="with include_grid: the solver's discretisation, read exactly")
    limits_applied: LimitsApplied = Field(
        description="every limit in force, in joint_names order, with its source; a quantity not limited is absent"
    )
    check: CheckReport = Field(description="dense verification, independent of the solver")
    solver: SolverReport = Field(description="how the solver got there")
    timing_ms: dict[str, float] = Field(description="solve, verify, worker (in the solver process), total")
    waypoint_times: list[float] = Field(description="s; when each waypoint is passed (cartesian: each IK point)")
    cartesian: CartesianReport | None = Field(None, description="with a cartesian request: what the frame does")
    path_deviation: PathDeviationReport | None = Field(
        None, description="joint waypoints: how far the motion leaves the straight segments between them"
    )
    dropped_waypoints: list[int] | None = Field(
        None, description="joint waypoints: indices of waypoints dropped as repeats of the one before (within 1e-9 rad)"
    )
    ignored_fields: list[str] | None = Field(
        None, description="joint_trajectory: the ROS fields accepted and not used (the service computes the timing)"
    )
    unwound: list[UnwoundStep] | None = Field(
        None, description="continuous joints moved by whole turns so that each step takes the short way"
    )
    minimum_time: float | None = Field(None, description="CasADi objectives and jerk-limited time: s; TOPP-RA minimum "
                                       "time (no jerk limits; s-curve-per-straight-run: its closed form, per run)")
    objective_value: ObjectiveFigures | None = Field(None, description="CasADi objectives: figures of this trajectory")
    comparison: ObjectiveFigures | None = Field(
        None,
        description="CasADi objectives: the same figures for the TOPP-RA solution stretched to the same duration "
        "(squared_jerk null: its jerk is impulsive; squared_jerk_inside_stages is the part between the impulses); "
        "absent for s-curve-per-straight-run and run by run between corners (no TOPP-RA solve of the whole path)",
    )


class RosTime(Answer):
    sec: int = Field(description="s, whole seconds")
    nanosec: int = Field(description="ns (count), the rest")


class RosHeader(Answer):
    stamp: RosTime = Field(description="zero: the trajectory starts when the controller receives it")
    frame_id: str = Field(description="empty")


class RosPoint(Answer):
    positions: list[float] = Field(description="rad (or m), in joint_names order")
    velocities: list[float] = Field(description="rad/s")
    accelerations: list[float] = Field(description="rad/s^2")
    effort: list[float] = Field(description="N m with ros_effort (and a robot model), else empty")
    time_from_start: RosTime = Field(description="when the point is reached")


class RosJointTrajectory(Answer):
    """The answer as ROS trajectory_msgs/JointTrajectory (format ros, or the Accept header)."""

    header: RosHeader
    joint_names: list[str] = Field(description="column order of the points")
    points: list[RosPoint] = Field(description="one per sample")

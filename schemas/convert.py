"""Between the wire and the core: request models -> core problems, core solutions -> wire bodies.

Requests: ``trajectory_problem`` builds a ``core.pipeline.TrajectoryProblem`` (robot, joint path or
task-space plan, limits completed from the model) and ``profile_problem`` a
``core.profiles.ProfileProblem``. Answers: ``trajectory_body``, ``profile_body`` and ``ros_body``
return plain dicts with numpy arrays, holding exactly the fields of the response models in
schemas.trajectories / schemas.profiles (a test validates encoded bodies against them with unknown
keys forbidden), so the encoder writes them with orjson and no per-request pydantic pass.
"""

from __future__ import annotations

import numpy as np

from core import cartesian, robots, verify
from core import waypoints as waypoints_
from core.errors import InvalidInput
from core.limits import Limits
from core.pipeline import Solution, TrajectoryProblem
from core.profiles import ProfileProblem, ProfileSolution
from core.trajectory import Samples, Sampling

from .profiles import ProfileRequest
from .trajectories import RobotRef, TrajectoryRequest

ROS_MEDIA_TYPE = "application/x-ros-joint-trajectory+json"


# --- Requests ------------------------------------------------------------------------------------


def robot_model(ref: RobotRef | None, joints=None, joints_field=("robot", "joints")) -> robots.RobotModel | None:
    """The model of ``ref``; ``joints`` (the names of a ROS JointTrajectory) select its joints."""
    if ref is None:
        return None
    if joints is not None and ref.joints is not None:
        raise InvalidInput("joint_trajectory.joint_names choose the robot's joints: remove robot.joints",
                           field=("robot", "joints"))
    if joints is None:
        joints, joints_field = (tuple(ref.joints) if ref.joints is not None else None), ("robot", "joints")
    if ref.urdf is not None:
        return robots.from_urdf(ref.urdf, joints, joints_field)
    return robots.load_builtin(ref.name, joints, joints_field)


def ignored_fields(req: TrajectoryRequest) -> list[str]:
    """The fields of a ROS JointTrajectory that the service accepts and does not use."""
    jt = req.joint_trajectory
    if jt is None:
        return []
    out = ["joint_trajectory.header"] if jt.header is not None else []
    given = set().union(*(p.model_fields_set for p in jt.points)) - {"positions"}
    return out + [f"joint_trajectory.points[].{name}" for name in sorted(given)]


def sampling(req: TrajectoryRequest) -> Sampling:
    return Sampling(req.sample_period, req.sample_count, req.sample_at_waypoints)


def limits(req: TrajectoryRequest, robot: robots.RobotModel | None, dof: int, names) -> Limits:
    """The request's limits completed from the model (see ``Limits.for_robot``)."""
    lim = req.limits
    frame = lim.cartesian
    return Limits.for_robot(
        robot,
        dof,
        names,
        velocity=lim.velocity,
        acceleration=lim.acceleration,
        jerk=lim.jerk,
        torque=lim.torque,
        velocity_scale=req.max_velocity_scaling_factor,
        acceleration_scale=req.max_acceleration_scaling_factor,
        frame_speed=frame is not None and (frame.linear_velocity is not None or frame.angular_velocity is not None),
    )


def trajectory_problem(req: TrajectoryRequest) -> TrajectoryProblem:
    """The core problem of POST /v1/trajectories: joint waypoints or a task-space path."""
    if req.cartesian is not None:
        return _cartesian_problem(req)
    for name, value in (
        ("initial_configuration", req.initial_configuration),
        ("limits.cartesian", req.limits.cartesian),
    ):
        if value is not None:
            raise InvalidInput(f"{name} belongs to a cartesian path; give cartesian or remove it",
                               field=tuple(name.split(".")))
    jt = req.joint_trajectory
    if jt is not None:
        robot = robot_model(req.robot, tuple(jt.joint_names), ("joint_trajectory", "joint_names"))
        waypoints = np.array([p.positions for p in jt.points], float)

        def field_of(k, j):
            return ("joint_trajectory", "points", k, "positions", j)
    else:
        robot = robot_model(req.robot)
        waypoints = np.asarray(req.waypoints, dtype=float)

        def field_of(k, j):
            return ("waypoints", k, j)
    dof = waypoints.shape[1]
    if robot is not None and dof != robot.dof:
        raise InvalidInput(
            f"each waypoint needs {robot.dof} positions, one per joint {list(robot.joint_names)}; got {dof}",
            field=field_of(0, 0)[:-1],
        )
    if robot is not None:
        names = robot.joint_names
    else:
        names = tuple(jt.joint_names) if jt is not None else robots.default_joint_names(dof)
    planned = waypoints_.planner_path(
        waypoints, req.knots, req.interpolation, req.path_tolerance, names, robot, field_of
    )
    return _problem(req, planned.path, limits(req, robot, dof, names), tuple(names), robot, planned=planned)


def _cartesian_problem(req: TrajectoryRequest) -> TrajectoryProblem:
    """A task-space request: poses of a frame, followed by inverse kinematics (core.cartesian.plan)."""
    spec = req.cartesian
    if req.robot is None:
        raise InvalidInput("a cartesian path needs a robot model: give 'robot'", field=("robot",))
    if req.initial_configuration is None:
        raise InvalidInput(
            "a cartesian path needs initial_configuration, the joint positions the motion starts from "
            "(it chooses the inverse-kinematics branch)",
            field=("initial_configuration",),
        )
    if req.path_tolerance is not None:
        raise InvalidInput(
            "path_tolerance applies to joint waypoints; a cartesian path has its own (cartesian.tolerance)",
            field=("path_tolerance",),
        )
    for name in ("knots", "interpolation"):
        if name in req.model_fields_set and getattr(req, name) is not None:
            raise InvalidInput(
                f"{name} applies to joint waypoints; a cartesian path sets its own (cartesian.interpolation)",
                field=(name,),
            )
    robot = robot_model(req.robot)
    rotations = np.array(
        [cartesian.rotation_from_quaternion(p.orientation, ("cartesian", "poses", k, "orientation"))
         for k, p in enumerate(spec.poses)]
    )
    plan = cartesian.plan(
        robot,
        spec.frame,
        np.array([p.position for p in spec.poses], float),
        rotations,
        spec.interpolation,
        np.asarray(req.initial_configuration, float),
        spec.tolerance.position,
        spec.tolerance.orientation,
    )
    limits_ = limits(req, robot, robot.dof, robot.joint_names)
    speed = req.limits.cartesian
    if speed is not None and (speed.linear_velocity is not None or speed.angular_velocity is not None):
        limits_ = limits_.with_frame_speed(cartesian.FrameSpeedLimit(
            robot, spec.frame, plan.frame_id, speed.linear_velocity, speed.angular_velocity
        ))
    return _problem(req, plan.path, limits_, robot.joint_names, robot, plan)


def _problem(req: TrajectoryRequest, path, limits_, names, robot, plan=None, planned=None) -> TrajectoryProblem:
    joint_path = {} if planned is None else dict(
        polyline=planned.polyline, path_tolerance=planned.path_tolerance, waypoint_index=planned.index,
        dropped_waypoints=planned.dropped, unwound=planned.unwound,
    )
    return TrajectoryProblem(
        path=path,
        limits=limits_,
        joint_names=tuple(names),
        robot=robot,
        objective=req.objective,
        duration=req.duration,
        time_factor=req.time_factor,
        weights=req.weights,
        start_path_velocity=req.start_path_velocity,
        end_path_velocity=req.end_path_velocity,
        gridpoints=req.gridpoints,
        tolerance=req.tolerance,
        sampling=sampling(req),
        plan=plan,
        max_velocity_curve=req.include_grid,
        **joint_path,
    )


def profile_problem(req: ProfileRequest) -> ProfileProblem:
    """The core problem of POST /v1/profiles: the request's values as they were given."""
    values = req.model_dump(exclude={"limits", "sample_period", "format"})
    return ProfileProblem(**values, limits=req.limits.model_dump(), sample_period=req.sample_period)


# --- Answers -------------------------------------------------------------------------------------


def samples_body(samples: Samples) -> dict:
    out = {
        "time": samples.time,
        "positions": samples.positions,
        "velocities": samples.velocities,
        "accelerations": samples.accelerations,
        "jerks": samples.jerks,
    }
    if samples.torques is not None:
        out["torques"] = samples.torques
    return out


def check_body(report: verify.Check, names, frame=None) -> dict:
    return {
        "feasible": report.feasible,
        "max_ratio": report.max_ratio,
        "worst": {
            q: {"ratio": w.ratio, "time": w.time, "joint": verify.label(names, w.joint, frame), "value": w.value,
                "limit": w.limit}
            for q, w in report.worst.items()
        },
        "samples": report.samples,
        "tolerance": report.tolerance,
    }


def trajectory_body(solution: Solution, req: TrajectoryRequest) -> dict:
    """The JSON answer of POST /v1/trajectories (schemas.trajectories.TrajectoryResponse, without
    ``timing_ms``, which the service adds)."""
    grid, solver = solution.grid, solution.solver
    names, frame = solution.joint_names, solution.frame
    body = {
        "objective": solution.objective,
        "duration": solution.duration,
        "joint_names": list(names),
        "samples": samples_body(solution.samples),
        "waypoint_times": solution.waypoint_times,
        "solver": {
            "method": solver.method,
            "gridpoints": solver.gridpoints,
            "estimated_excess": solver.estimated_excess,
            "converged": solver.converged,
            "tolerance": solver.tolerance,
            "iterations": [list(it) for it in solver.iterations],
            **{k: v for k, v in (("status", solver.status), ("nlp_iterations", solver.nlp_iterations),
                                 ("nlp_ms", solver.nlp_ms)) if v is not None},
        },
        "limits_applied": solution.limits.applied(),
        "check": check_body(solution.check, names, frame.plan.frame if frame is not None else None),
    }
    if req.include_grid:
        body["grid"] = {k: v for k, v in (("s", grid.s), ("s_dot", grid.s_dot), ("s_ddot", grid.s_ddot),
                                          ("s_ddot_end", grid.s_ddot_end), ("s_dddot", grid.s_dddot),
                                          ("time", grid.time),
                                          ("s_dot_max", grid.s_dot_max)) if v is not None}
    if solution.path_deviation is not None:
        d = solution.path_deviation
        body["path_deviation"] = {"max": d.max, "segment": d.segment, "s": d.s, "time": d.time}
        body["dropped_waypoints"] = solution.dropped_waypoints
    if req.joint_trajectory is not None:
        body["ignored_fields"] = ignored_fields(req)
    if solution.unwound:
        body["unwound"] = [{"waypoint": u.waypoint, "joint": u.joint, "shift": u.shift} for u in solution.unwound]
    if solution.figures is not None:
        body["minimum_time"] = solution.figures.minimum_time
        body["objective_value"] = solution.figures.value
        if solution.figures.comparison is not None:
            body["comparison"] = solution.figures.comparison
    if frame is not None:
        body["cartesian"] = _frame_body(frame)
    return body


def _frame_body(frame) -> dict:
    """Response field "cartesian": the frame's pose at the sample times, the largest deviation."""
    plan, deviation = frame.plan, frame.deviation
    return {
        "frame": plan.frame,
        "interpolation": plan.task.interpolation,
        "positions": frame.positions,
        "orientations": frame.orientations,
        "max_deviation": {
            "position": deviation.position,
            "orientation": deviation.orientation,
            "position_time": deviation.position_time,
            "orientation_time": deviation.orientation_time,
            "samples": deviation.samples,
        },
        "tolerance": {"position": plan.position_tolerance, "orientation": plan.orientation_tolerance},
        "ik_points": int(plan.path.knots.size),
        "pose_s": plan.task.knots,
        "pose_times": frame.pose_times,
        "corners": plan.task.corners(),
    }


def profile_body(solution: ProfileSolution) -> dict:
    """The JSON answer of POST /v1/profiles (schemas.profiles.ProfileResponse, without ``timing_ms``)."""
    profile, trajectory, problem = solution.profile, solution.profile.trajectory, solution.problem
    return {
        "profile": problem.profile,
        **({"method": problem.method} if problem.method else {}),
        "duration": trajectory.duration,
        "joint_names": list(solution.joint_names),
        "breakpoints": trajectory.breaks,
        "coefficients": trajectory.coefficients,
        "segments": profile.segments,
        **profile.extra,
        "samples": samples_body(solution.samples),
        "check": check_body(solution.check, solution.joint_names),
        "notes": profile.notes,
    }


def ros_body(names, samples: Samples, effort: bool = True) -> dict:
    """trajectory_msgs/JointTrajectory as JSON: header, joint_names and points with time_from_start;
    ``effort`` the torques (when known), else empty (a joint_trajectory_controller refuses a
    trajectory with effort unless it commands effort)."""
    nanos = np.round(samples.time * 1e9).astype(np.int64)
    points = []
    for k in range(len(samples)):
        point = {
            "positions": samples.positions[k].tolist(),
            "velocities": samples.velocities[k].tolist(),
            "accelerations": samples.accelerations[k].tolist(),
            "effort": samples.torques[k].tolist() if effort and samples.torques is not None else [],
            "time_from_start": {"sec": int(nanos[k] // 1_000_000_000), "nanosec": int(nanos[k] % 1_000_000_000)},
        }
        points.append(point)
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "joint_names": list(names),
            "points": points}

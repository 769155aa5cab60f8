"""Work that runs inside the solver worker processes.

Each job takes a validated request model, builds the core objects (robot, path, limits), calls the
core solver, verifies the result densely with ``core.verify`` and encodes the response body, so
the event loop only moves bytes. Everything here is plain functions of picklable arguments.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import orjson

from core import cartesian, optimal, robots, topp, verify
from core.errors import BudgetExceeded, InvalidInput, SolverFailed
from core.limits import Limits
from core.paths import INTERPOLATIONS, JointPath
from core.trajectory import Samples, Trajectory, sample_times
from schemas.trajectories import RobotRef, TrajectoryRequest

ROS_MEDIA_TYPE = "application/x-ros-joint-trajectory+json"


@dataclass(frozen=True)
class Caps:
    max_samples: int
    max_output_values: int = 1_000_000
    time_budget_s: float | None = None  # the request's solve budget; bounds IPOPT's CPU time


@dataclass(frozen=True)
class JobResult:
    body: bytes  # JSON object; the route appends timing_ms to it
    media_type: str
    solve_ms: float
    verify_ms: float
    total_ms: float  # in the worker


def warm_up() -> None:
    """Worker initializer: import the solver stack and load the built-in models once."""
    # toppra warns on every infeasible problem; here that is a client's 422, not a server warning.
    logging.getLogger("toppra").setLevel(logging.ERROR)
    topp._toppra()
    optimal.load_backend()
    for name in robots.builtin_names():
        robots.load_builtin(name)


def build_robot(ref: RobotRef | None) -> robots.RobotModel | None:
    if ref is None:
        return None
    joints = tuple(ref.joints) if ref.joints is not None else None
    if ref.urdf is not None:
        return robots.from_urdf(ref.urdf, joints)
    return robots.load_builtin(ref.name, joints)


def build_limits(req: TrajectoryRequest, robot: robots.RobotModel | None, dof: int, names) -> Limits:
    """The request's limits completed from the model (see ``Limits.for_robot``)."""
    lim = req.limits
    from_model = lim.torque == "model"
    return Limits.for_robot(
        robot,
        dof,
        names,
        velocity=lim.velocity,
        acceleration=lim.acceleration,
        jerk=lim.jerk,
        torque=None if from_model else lim.torque,
        torque_from_model=from_model,
    )


@dataclass
class Problem:
    """The core objects of one request: robot (or None), joint names, path and limits."""

    robot: robots.RobotModel | None
    names: tuple[str, ...]
    path: JointPath
    limits: Limits
    cartesian: cartesian.CartesianPlan | None = None  # a task-space request: its poses and IK

    @property
    def dof(self) -> int:
        return self.path.dof


@dataclass
class Solved:
    """What an objective's solver gives back: the trajectory and the objective's response fields."""

    trajectory: Trajectory
    grid_size: int  # discretisation size, for the limits-not-met message
    fields: dict  # response fields of this objective ("grid", "solver", ...)
    hint: str | None = None  # what to change when the dense check fails (None: the TOPP-RA grid's hint)


def build_problem(req: TrajectoryRequest) -> Problem:
    """Robot, joint path and limits of a trajectory request (joint waypoints or a cartesian path)."""
    if req.cartesian is not None:
        return build_cartesian_problem(req)
    for name, value in (("initial_configuration", req.initial_configuration), ("limits.cartesian", req.limits.cartesian)):
        if value is not None:
            raise InvalidInput(f"{name} belongs to a cartesian path; give cartesian or remove it",
                               field=tuple(name.split(".")))
    robot = build_robot(req.robot)
    waypoints = np.asarray(req.waypoints, dtype=float)
    dof = waypoints.shape[1]
    if robot is not None and dof != robot.dof:
        raise InvalidInput(
            f"each waypoint needs {robot.dof} positions, one per joint {list(robot.joint_names)}; got {dof}",
            field=("waypoints", 0),
        )
    names = robot.joint_names if robot is not None else tuple(f"joint{j + 1}" for j in range(dof))
    if req.interpolation not in INTERPOLATIONS:
        raise InvalidInput(
            f"interpolation '{req.interpolation}' is not available yet; use one of {list(INTERPOLATIONS)}",
            field=("interpolation",),
        )
    limits = build_limits(req, robot, dof, names)
    path = JointPath(waypoints, req.knots, req.interpolation)
    return Problem(robot, tuple(names), path, limits)


def build_cartesian_problem(req: TrajectoryRequest) -> Problem:
    """The joint path of a task-space request: poses of a frame, followed by inverse kinematics."""
    spec = req.cartesian
    if req.robot is None:
        raise InvalidInput("a cartesian path needs a robot model: give 'robot'", field=("robot",))
    if req.initial_configuration is None:
        raise InvalidInput(
            "a cartesian path needs initial_configuration, the joint positions the motion starts from "
            "(it chooses the inverse-kinematics branch)",
            field=("initial_configuration",),
        )
    for name in ("knots", "interpolation"):
        if name in req.model_fields_set and getattr(req, name) is not None:
            raise InvalidInput(
                f"{name} applies to joint waypoints; a cartesian path sets its own (cartesian.interpolation)",
                field=(name,),
            )
    robot = build_robot(req.robot)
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
    names = robot.joint_names
    limits = build_limits(req, robot, robot.dof, names)
    speed = req.limits.cartesian
    if speed is not None and (speed.linear_velocity is not None or speed.angular_velocity is not None):
        frame_limit = cartesian.FrameSpeedLimit(
            robot, spec.frame, plan.frame_id, speed.linear_velocity, speed.angular_velocity
        )
        limits = cartesian.CartesianLimits.extend(limits, frame_limit)
    return Problem(robot, tuple(names), plan.path, limits, plan)


def cartesian_json(problem: Problem, trajectory: Trajectory, samples: Samples, deviation) -> dict:
    """Response field "cartesian": the frame's pose at the sample times, the largest deviation."""
    plan = problem.cartesian
    positions, rot = robots.frame_placements(plan.robot, samples.positions, plan.frame_id)
    pose_times = cartesian.path_times(plan, trajectory, plan.task.knots)
    return {
        "frame": plan.frame,
        "interpolation": plan.task.interpolation,
        "positions": positions,
        "orientations": cartesian.quaternions(rot),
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
        "pose_times": pose_times,
        "corners": plan.task.corners(),
    }


def solve_time(req: TrajectoryRequest, problem: Problem, budget_s: float | None = None) -> Solved:
    """Objective "time": TOPP-RA on the adaptive grid; with jerk limits, CasADi (core.optimal)."""
    # A duration or weights sent with "time" would be silently dropped: the caller meant another
    # objective. time_factor is let through unused (DESIGN.md's example sends it with "time").
    for name in ("duration", "weights"):
        if getattr(req, name) is not None:
            raise InvalidInput(
                f"{name} applies to the objectives jerk and energy; objective time finds the minimum "
                f"duration itself: remove {name}, or choose objective jerk or energy",
                field=(name,),
            )
    limits = problem.limits
    if limits.jerk is not None:
        return solve_optimal(req, problem, "time", budget_s)
    result = topp.time_optimal(
        problem.path,
        limits,
        problem.robot if limits.torque is not None else None,
        start_path_velocity=req.start_path_velocity,
        end_path_velocity=req.end_path_velocity,
        gridpoints=req.gridpoints,
        joint_names=problem.names,
    )
    timing = result.trajectory.timing
    fields = {
        "grid": {"s": timing.s, "s_dot": timing.s_dot, "s_ddot": timing.s_ddot},
        "waypoint_times": result.trajectory.waypoint_times(),
        "solver": {
            "method": "toppra-seidel-interpolation",
            "gridpoints": result.grid_size,
            "estimated_excess": None if np.isnan(result.estimated_excess) else result.estimated_excess,
            "converged": result.converged,
            "iterations": [list(it) for it in result.iterations],
        },
    }
    return Solved(result.trajectory, result.grid_size, fields)


def solve_optimal(req: TrajectoryRequest, problem: Problem, objective: str, budget_s: float | None = None) -> Solved:
    """Objectives "jerk", "energy" and jerk-limited "time": core.optimal (CasADi / IPOPT)."""
    result = optimal.optimise(
        problem.path,
        problem.limits,
        problem.robot,
        objective,
        duration=req.duration,
        time_factor=req.time_factor,
        weights=req.weights,
        start_path_velocity=req.start_path_velocity,
        end_path_velocity=req.end_path_velocity,
        stages=None if req.gridpoints is None else req.gridpoints - 1,
        budget_s=budget_s,
        joint_names=problem.names,
    )
    traj = result.trajectory
    value = {k: v for k, v in result.value.items() if k != "duration"}
    fields = {
        "grid": {"s": traj.s, "s_dot": traj.s_dot, "s_ddot": traj.s_ddot, "s_dddot": traj.s_dddot, "time": traj.t},
        "waypoint_times": traj.waypoint_times(),
        "minimum_time": result.minimum_time,
        "objective_value": value,
        "comparison": result.comparison,
        "solver": {
            "method": "casadi-ipopt-piecewise-constant-path-jerk",
            "gridpoints": result.grid_size,
            "estimated_excess": None,
            "converged": True,
            "iterations": [list(it) for it in result.rounds],
            "status": result.status,
            "nlp_iterations": result.nlp_iterations,
            "nlp_ms": result.nlp_seconds * 1e3,
        },
    }
    # The CasADi grid is a stage count and its margins were already tightened: more stages (or
    # more time, which moves every limit away) is what helps, not a smoother path.
    hint = f"use more gridpoints than {result.grid_size}" + (
        ", or a larger time_factor or duration" if objective != "time" else ", or looser limits.jerk"
    )
    return Solved(traj, result.grid_size, fields, hint)


def solve_jerk(req: TrajectoryRequest, problem: Problem, budget_s: float | None = None) -> Solved:
    return solve_optimal(req, problem, "jerk", budget_s)


def solve_energy(req: TrajectoryRequest, problem: Problem, budget_s: float | None = None) -> Solved:
    return solve_optimal(req, problem, "energy", budget_s)


OBJECTIVES = {"time": solve_time, "jerk": solve_jerk, "energy": solve_energy}


def solve_trajectory(req: TrajectoryRequest, caps: Caps, want_ros: bool) -> JobResult:
    """POST /v1/trajectories: build the problem, solve for the objective, verify, sample, encode."""
    t_start = time.perf_counter()
    problem = build_problem(req)
    solver = OBJECTIVES.get(req.objective)
    if solver is None:
        raise InvalidInput(
            f"objective '{req.objective}' is not available in this version; use one of {list(OBJECTIVES)}",
            field=("objective",),
        )
    t_solve = time.perf_counter()
    # IPOPT's CPU limit is the request's whole budget (a constant, so solvers built for it are
    # reused); the pool's wall-clock timeout, which the CPU time never outruns, answers 504 first.
    solved = solver(req, problem, caps.time_budget_s)
    solve_ms = (time.perf_counter() - t_solve) * 1e3
    trajectory, names, robot = solved.trajectory, problem.names, problem.robot
    check_sample_cap(trajectory.duration, req.sample_period, problem.dof, caps, frame=problem.cartesian is not None)

    t_verify = time.perf_counter()
    report = verify.check(trajectory, problem.limits, robot)
    frame = problem.cartesian.frame if problem.cartesian is not None else None
    deviation = None
    if problem.cartesian is not None:
        deviation = cartesian.tracking(problem.cartesian, trajectory, verify.check_times(trajectory))
    verify_ms = (time.perf_counter() - t_verify) * 1e3
    if not report.feasible:
        raise_limits_not_met(
            report, names, solved.grid_size, user_grid=req.gridpoints is not None, frame=frame, hint=solved.hint
        )
    if deviation is not None:
        cartesian.check_tracking(problem.cartesian, deviation)
    samples = trajectory.sample(req.sample_period, robot)

    if want_ros:
        body = ros_joint_trajectory(names, samples)
        media = ROS_MEDIA_TYPE
    else:
        body = {
            "objective": req.objective,
            "duration": trajectory.duration,
            "joint_names": list(names),
            "samples": samples_json(samples),
            **solved.fields,
            "check": check_json(report, names, frame),
        }
        if problem.cartesian is not None:
            body["cartesian"] = cartesian_json(problem, trajectory, samples, deviation)
        media = "application/json"
    encoded = encode(body)
    total_ms = (time.perf_counter() - t_start) * 1e3
    return JobResult(encoded, media, solve_ms, verify_ms, total_ms)


# Per sample, a joint carries 5 values (position ... torque); a frame pose carries 7 (xyz, quaternion).
FRAME_POSE_JOINTS = 2  # joint-equivalents a cartesian response adds per sample, rounded up


def check_sample_cap(duration: float, sample_period: float, dof: int, caps: Caps, frame: bool = False) -> None:
    """Refuse an output over the sample cap before building it (BudgetExceeded on sample_period).

    The output cap counts samples x joints, plus FRAME_POSE_JOINTS per sample for a frame's poses."""
    # Count before building: a tiny sample_period would otherwise allocate the samples it is refused for.
    ratio = duration / sample_period
    n_out = len(sample_times(duration, sample_period)) if ratio < 2 * caps.max_samples else ratio + 1
    width = dof + (FRAME_POSE_JOINTS if frame else 0)
    cap = min(caps.max_samples, caps.max_output_values // width)
    if n_out > cap:
        raise BudgetExceeded(
            f"sample_period {sample_period:g} s gives {n_out:.3g} samples over {duration:.4g} s; "
            f"the cap is {cap} for {dof} joints{' and a frame pose' if frame else ''}: use sample_period >= {duration / (cap - 1):.3g}",
            field=("sample_period",),
            budget="samples",
            cap=cap,
        )


def raise_if_discontinuous(report: verify.Check, names) -> None:
    """A step of position or velocity at a breakpoint is a solver defect, not a limit to relax:
    refused as solver-failed with status discontinuous, naming the joint and the time."""
    steps = [(q, w) for q, w in report.worst.items() if q in verify.JUMPS and w.ratio > 1.0 + report.tolerance]
    if not steps:
        return
    quantity, worst = max(steps, key=lambda item: item[1].ratio)
    what = quantity.removesuffix("_jump")
    raise SolverFailed(
        f"the computed motion is discontinuous: the {what} of {names[worst.joint]} steps by {worst.value:.3g} "
        f"at t={worst.time:.6g} s (allowed {worst.limit:.3g}); this is a defect of the solver, please report it",
        status="discontinuous",
        limit=quantity,
        joint=names[worst.joint],
        time=worst.time,
        value=worst.value,
    )


def raise_limits_not_met(
    report: verify.Check, names, grid_size: int, user_grid: bool, frame=None, hint: str | None = None
) -> None:
    """A trajectory that fails the dense check is never returned: say where and by how much.
    ``hint``: the solver's advice (CasADi objectives: more stages or more time), pointing at gridpoints."""
    raise_if_discontinuous(report, names)
    quantity, worst = max(
        ((q, w) for q, w in report.worst.items() if w.ratio > 1.0 + report.tolerance), key=lambda item: item[1].ratio
    )
    field = ("gridpoints",) if user_grid else ("waypoints",) if frame is None else ("cartesian",)
    if hint is not None:
        field = ("gridpoints",)
    elif user_grid:
        hint = "use more gridpoints, or omit gridpoints for the automatic grid"
    elif frame is None:
        hint = "the path bends too sharply for the grid budget: smooth it or use fewer waypoints"
    else:
        hint = (
            "the joint path that follows the poses bends too sharply for the grid budget (corners between "
            "poses, or close to a singularity): round the corners with intermediate poses"
        )
    raise SolverFailed(
        f"the trajectory found on {grid_size} grid points exceeds the {quantity} limit of "
        f"{_label(names, worst.joint, frame)} by {100 * (worst.ratio - 1):.3g}% at t={worst.time:.4g} s "
        f"(dense check tolerance {100 * report.tolerance:g}%); {hint}",
        field=field,
        status="limits-not-met",
        limit=quantity,
        joint=_label(names, worst.joint, frame),
        time=worst.time,
        ratio=worst.ratio,
        gridpoints=grid_size,
    )


def encode(body: dict) -> bytes:
    """JSON bytes of a response body; numpy arrays are written directly (orjson)."""
    return orjson.dumps(body, option=orjson.OPT_SERIALIZE_NUMPY)


def samples_json(samples: Samples) -> dict:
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


def _label(names, joint: int, frame) -> str:
    """The joint of a Worst sample, or the frame for a frame quantity (joint -1)."""
    return names[joint] if joint >= 0 else str(frame)


def check_json(report: verify.Check, names, frame=None) -> dict:
    return {
        "feasible": report.feasible,
        "max_ratio": report.max_ratio,
        "worst": {
            q: {"ratio": w.ratio, "time": w.time, "joint": _label(names, w.joint, frame), "value": w.value,
                "limit": w.limit}
            for q, w in report.worst.items()
        },
        "samples": report.samples,
        "tolerance": report.tolerance,
    }


def ros_joint_trajectory(names, samples: Samples) -> dict:
    """trajectory_msgs/JointTrajectory as JSON: joint_names and points with time_from_start."""
    nanos = np.round(samples.time * 1e9).astype(np.int64)
    points = []
    for k in range(len(samples)):
        point = {
            "positions": samples.positions[k].tolist(),
            "velocities": samples.velocities[k].tolist(),
            "accelerations": samples.accelerations[k].tolist(),
            "effort": samples.torques[k].tolist() if samples.torques is not None else [],
            "time_from_start": {"sec": int(nanos[k] // 1_000_000_000), "nanosec": int(nanos[k] % 1_000_000_000)},
        }
        points.append(point)
    return {"header": {"frame_id": ""}, "joint_names": list(names), "points": points}

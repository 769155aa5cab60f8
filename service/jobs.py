"""Work that runs inside the solver worker processes: convert, solve, convert, encode.

Each job takes a validated request model and returns the encoded answer, so the event loop only
moves bytes; the domain (what is solved, verified and refused) is core's. Everything here is
plain functions of picklable arguments.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass

import orjson

from core import optimal, pipeline, profiles, robots, topp
from core.budget import Budget
from schemas import convert
from schemas.profiles import ProfileRequest
from schemas.trajectories import TrajectoryRequest

ROS_MEDIA_TYPE = convert.ROS_MEDIA_TYPE
logger = logging.getLogger(__name__)
# One small jerk-limited request solved at a worker's start (see warm_up).
WARM_UP_JERK = {"robot": "panda", "limits": {"jerk": 50.0},
                "waypoints": [[0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0], [0.2, 0.1, 0.1, -1.4, 0.1, 1.6, 0.1]]}
WARM_UP_SECONDS = 5.0  # its time budget (it takes ~0.3 s)


@dataclass(frozen=True)
class JobResult:
    body: bytes  # JSON object; the route appends timing_ms to it
    media_type: str
    solve_ms: float
    verify_ms: float
    total_ms: float  # in the worker
    worker_pid: int  # for the request's log line


def warm_up() -> None:
    """Worker initializer: import the solver stack, load the built-in models once, and solve one
    small jerk-limited request (best effort: a failure is logged, the worker starts)."""
    # toppra warns on every infeasible problem; here that is a client's 422, not a server warning.
    logging.getLogger("toppra").setLevel(logging.ERROR)
    topp.load_backend()
    optimal.load_backend()
    for name in robots.builtin_names():
        robots.load_builtin(name)
    # A worker's first jerk-limited requests ran their LPs ~1.5x slower (first calls into
    # scipy.sparse, HiGHS and numpy; a 3-waypoint request 266 ms, then 150), and the budget's
    # prediction is read from a request's first LPs.
    try:
        solve_trajectory(TrajectoryRequest.model_validate(WARM_UP_JERK), Budget(time_s=WARM_UP_SECONDS),
                         want_ros=False)
    except Exception:  # an optional speed-up: never a reason for the pool not to start
        logger.warning("the jerk-limited warm-up solve failed", exc_info=True)


def encode(body: dict) -> bytes:
    """JSON bytes of a response body; numpy arrays are written directly (orjson)."""
    return orjson.dumps(body, option=orjson.OPT_SERIALIZE_NUMPY)


def solve_trajectory(req: TrajectoryRequest, budget: Budget, want_ros: bool) -> JobResult:
    """POST /v1/trajectories."""
    started = time.perf_counter()
    solution = pipeline.solve(convert.trajectory_problem(req), budget)
    if want_ros:
        body, media = convert.ros_body(solution.joint_names, solution.samples, req.ros_effort), ROS_MEDIA_TYPE
    else:
        body, media = convert.trajectory_body(solution, req), "application/json"
    return _result(body, media, solution.timing_ms, started)


def solve_profile(req: ProfileRequest, budget: Budget, want_ros: bool) -> JobResult:
    """POST /v1/profiles."""
    started = time.perf_counter()
    solution = profiles.solve(convert.profile_problem(req), budget)
    if want_ros:
        body, media = convert.ros_body(solution.joint_names, solution.samples), ROS_MEDIA_TYPE
    else:
        body, media = convert.profile_body(solution), "application/json"
    return _result(body, media, solution.timing_ms, started)


def _result(body: dict, media: str, timing_ms: dict, started: float) -> JobResult:
    encoded = encode(body)
    return JobResult(encoded, media, timing_ms["solve"], timing_ms["verify"], (time.perf_counter() - started) * 1e3,
                     os.getpid())

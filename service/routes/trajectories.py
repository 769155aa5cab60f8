"""POST /v1/trajectories: a trajectory along a joint or task-space path (objectives time, jerk, energy)."""

from __future__ import annotations

import time

from fastapi import APIRouter, Request
from fastapi.responses import Response

from schemas.common import Problem
from schemas.trajectories import TrajectoryRequest, TrajectoryResponse

from .. import jobs
from ..deps import MetricsDep, PoolDep, SettingsDep
from ..errors import CapExceeded

router = APIRouter(prefix="/v1", tags=["trajectories"])

PROBLEM_RESPONSES = {
    status: {"model": Problem, "content": {"application/problem+json": {}}, "description": text}
    for status, text in (
        (413, "request body over the cap"),
        (422, "invalid input, infeasible, solver failed or a cap exceeded (see the problem type)"),
        (503, "all workers busy; retry after Retry-After seconds"),
        (504, "the solve exceeded its time budget"),
    )
}


def _enforce_caps(req: TrajectoryRequest, settings) -> None:
    if req.cartesian is not None and len(req.cartesian.poses) > settings.max_waypoints:
        raise CapExceeded(
            f"{len(req.cartesian.poses)} poses exceed the cap of {settings.max_waypoints}",
            pointer="/cartesian/poses", cap=settings.max_waypoints,
        )
    if req.waypoints is not None and len(req.waypoints) > settings.max_waypoints:
        raise CapExceeded(
            f"{len(req.waypoints)} waypoints exceed the cap of {settings.max_waypoints}",
            pointer="/waypoints", cap=settings.max_waypoints,
        )
    if req.waypoints is not None and len(req.waypoints[0]) > settings.max_joints:
        raise CapExceeded(
            f"{len(req.waypoints[0])} joints exceed the cap of {settings.max_joints}",
            pointer="/waypoints/0", cap=settings.max_joints,
        )
    if req.gridpoints is not None and req.gridpoints > settings.max_gridpoints:
        raise CapExceeded(
            f"gridpoints {req.gridpoints} exceeds the cap of {settings.max_gridpoints}",
            pointer="/gridpoints", cap=settings.max_gridpoints,
        )


def _accepts_ros(accept: str) -> bool:
    """Whether an Accept header asks for the ROS shape (a media range with q > 0)."""
    for media_range in accept.split(","):
        media, *params = (part.strip() for part in media_range.split(";"))
        if media.lower() == jobs.ROS_MEDIA_TYPE:
            q = next((p[2:] for p in params if p.lower().startswith("q=")), "1")
            try:
                return float(q) > 0
            except ValueError:
                return False
    return False


@router.post(
    "/trajectories",
    response_model=TrajectoryResponse,
    responses={200: {"content": {jobs.ROS_MEDIA_TYPE: {}}}, **PROBLEM_RESPONSES},
    summary="Trajectory along a joint or task-space path (minimum time, least jerk or energy, jerk-limited "
    "minimum time), verified on dense samples",
)
async def create_trajectory(
    body: TrajectoryRequest, request: Request, pool: PoolDep, settings: SettingsDep, metrics: MetricsDep
) -> Response:
    started = time.perf_counter()
    _enforce_caps(body, settings)
    want_ros = body.format == "ros" or _accepts_ros(request.headers.get("accept", ""))
    caps = jobs.Caps(
        max_samples=settings.max_samples,
        max_output_values=settings.max_output_values,
        time_budget_s=settings.solve_timeout_s,
    )
    result = await pool.run(jobs.solve_trajectory, body, caps, want_ros, timeout=settings.solve_timeout_s)
    metrics.solve_seconds.labels("/v1/trajectories").observe(result.total_ms / 1e3)
    total_ms = (time.perf_counter() - started) * 1e3
    content = result.body
    if not want_ros:  # timing of the whole request is only known here: append it to the object
        timing = {"solve": result.solve_ms, "verify": result.verify_ms, "worker": result.total_ms, "total": total_ms}
        content = content[:-1] + b',"timing_ms":' + jobs.encode(timing) + b"}"
    return Response(
        content=content,
        media_type=result.media_type,
        headers={"Server-Timing": f"solve;dur={result.solve_ms:.2f}, worker;dur={result.total_ms:.2f}, total;dur={total_ms:.2f}"},
    )

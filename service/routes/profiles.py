"""POST /v1/profiles: classical joint-space time scalings, verified on dense samples."""

from __future__ import annotations

import time

from fastapi import APIRouter, Request
from fastapi.responses import Response

from schemas.profiles import ProfileRequest, ProfileResponse

from .. import jobs, profile_jobs
from ..deps import MetricsDep, PoolDep, SettingsDep
from ..errors import CapExceeded
from .trajectories import PROBLEM_RESPONSES, _accepts_ros

router = APIRouter(prefix="/v1", tags=["profiles"])


def _enforce_caps(req: ProfileRequest, settings) -> None:
    if req.waypoints is not None and len(req.waypoints) > settings.max_waypoints:
        raise CapExceeded(
            f"{len(req.waypoints)} waypoints exceed the cap of {settings.max_waypoints}",
            pointer="/waypoints", cap=settings.max_waypoints,
        )
    joints, where = (len(req.start), "/start") if req.start is not None else (
        (len(req.waypoints[0]), "/waypoints/0") if req.waypoints is not None else (0, ""))
    if joints > settings.max_joints:
        raise CapExceeded(f"{joints} joints exceed the cap of {settings.max_joints}", pointer=where,
                          cap=settings.max_joints)


@router.post(
    "/profiles",
    response_model=ProfileResponse,
    responses={200: {"content": {jobs.ROS_MEDIA_TYPE: {}}}, **PROBLEM_RESPONSES},
    summary="Classical time scaling (cubic, quintic, trapezoidal, S-curve, via points, ...), verified densely",
)
async def create_profile(
    body: ProfileRequest, request: Request, pool: PoolDep, settings: SettingsDep, metrics: MetricsDep
) -> Response:
    started = time.perf_counter()
    _enforce_caps(body, settings)
    want_ros = body.format == "ros" or _accepts_ros(request.headers.get("accept", ""))
    caps = jobs.Caps(max_samples=settings.max_samples, max_output_values=settings.max_output_values)
    result = await pool.run(profile_jobs.solve_profile, body, caps, want_ros, timeout=settings.solve_timeout_s)
    metrics.solve_seconds.labels("/v1/profiles").observe(result.total_ms / 1e3)
    total_ms = (time.perf_counter() - started) * 1e3
    content = result.body
    if not want_ros:  # the request's total time is only known here: append it to the object
        timing = {"solve": result.solve_ms, "verify": result.verify_ms, "worker": result.total_ms, "total": total_ms}
        content = content[:-1] + b',"timing_ms":' + jobs.encode(timing) + b"}"
    return Response(
        content=content,
        media_type=result.media_type,
        headers={"Server-Timing": f"solve;dur={result.solve_ms:.2f}, worker;dur={result.total_ms:.2f}, total;dur={total_ms:.2f}"},
    )

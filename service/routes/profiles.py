"""POST /v1/profiles: classical joint-space time scalings, verified on dense samples."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response

from schemas.profiles import ProfileRequest, ProfileResponse

from .. import jobs, profile_jobs
from ..deps import MetricsDep, PoolDep, SettingsDep
from ..errors import CapExceeded
from .solving import SOLVE_RESPONSES, run_job, wants_ros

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
    responses=SOLVE_RESPONSES,
    summary="Classical time scaling (cubic, quintic, trapezoidal, S-curve, via points, ...), verified densely",
)
async def create_profile(
    body: ProfileRequest, request: Request, pool: PoolDep, settings: SettingsDep, metrics: MetricsDep
) -> Response:
    _enforce_caps(body, settings)
    caps = jobs.Caps(max_samples=settings.max_samples, max_output_values=settings.max_output_values)
    return await run_job(
        "/v1/profiles", profile_jobs.solve_profile, body, wants_ros(body, request), caps, pool, settings, metrics
    )

"""POST /v1/profiles: classical joint-space time scalings, verified on dense samples."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response

from core.budget import Budget
from schemas.profiles import ProfileRequest, ProfileResponse

from .. import jobs
from ..deps import MetricsDep, PoolDep, SettingsDep
from .solving import SOLVE_RESPONSES, run_job, wants_ros

router = APIRouter(prefix="/v1", tags=["profiles"])


def check_sizes(req: ProfileRequest, budget: Budget) -> None:
    """The request's counts against the caps, before it takes a worker."""
    if req.waypoints is not None:
        budget.check_count("waypoints", len(req.waypoints), ("waypoints",))
    if req.start is not None:
        budget.check_count("joints", len(req.start), ("start",))
    elif req.waypoints is not None:
        budget.check_count("joints", len(req.waypoints[0]), ("waypoints", 0))


@router.post(
    "/profiles",
    response_model=ProfileResponse,
    responses=SOLVE_RESPONSES,
    summary="Classical time scaling (cubic, quintic, trapezoidal, S-curve, via points, ...), verified densely",
)
async def create_profile(
    body: ProfileRequest, request: Request, pool: PoolDep, settings: SettingsDep, metrics: MetricsDep
) -> Response:
    budget = settings.budget()
    check_sizes(body, budget)
    return await run_job(
        request, "/v1/profiles", jobs.solve_profile, body, wants_ros(body, request), budget, pool, settings, metrics
    )

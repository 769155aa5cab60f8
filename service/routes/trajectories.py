"""POST /v1/trajectories: a trajectory along a joint or task-space path (objectives time, jerk, energy)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response

from schemas.trajectories import TrajectoryRequest, TrajectoryResponse

from .. import jobs
from ..deps import MetricsDep, PoolDep, SettingsDep
from ..errors import CapExceeded
from .solving import SOLVE_RESPONSES, run_job, wants_ros

router = APIRouter(prefix="/v1", tags=["trajectories"])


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


@router.post(
    "/trajectories",
    response_model=TrajectoryResponse,
    responses=SOLVE_RESPONSES,
    summary="Trajectory along a joint or task-space path (minimum time, least jerk or energy, jerk-limited "
    "minimum time), verified on dense samples",
)
async def create_trajectory(
    body: TrajectoryRequest, request: Request, pool: PoolDep, settings: SettingsDep, metrics: MetricsDep
) -> Response:
    _enforce_caps(body, settings)
    caps = jobs.Caps(
        max_samples=settings.max_samples,
        max_output_values=settings.max_output_values,
        time_budget_s=settings.solve_timeout_s,
    )
    return await run_job(
        "/v1/trajectories", jobs.solve_trajectory, body, wants_ros(body, request), caps, pool, settings, metrics
    )

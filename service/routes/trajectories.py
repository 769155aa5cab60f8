"""POST /v1/trajectories: a trajectory along a joint or task-space path (objectives time, jerk, energy)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response

from core.budget import Budget
from schemas.trajectories import TrajectoryRequest, TrajectoryResponse

from .. import jobs, observe
from ..deps import MetricsDep, PoolDep, SettingsDep
from .solving import SOLVE_RESPONSES, run_job, wants_ros

router = APIRouter(prefix="/v1", tags=["trajectories"])


def check_sizes(req: TrajectoryRequest, budget: Budget) -> None:
    """The request's counts against the caps, before it takes a worker."""
    if req.cartesian is not None:
        budget.check_count("poses", len(req.cartesian.poses), ("cartesian", "poses"))
    if req.waypoints is not None:
        budget.check_count("waypoints", len(req.waypoints), ("waypoints",))
        budget.check_count("joints", len(req.waypoints[0]), ("waypoints", 0))
    if req.joint_trajectory is not None:
        budget.check_count("waypoints", len(req.joint_trajectory.points), ("joint_trajectory", "points"))
        budget.check_count("joints", len(req.joint_trajectory.joint_names), ("joint_trajectory", "joint_names"))
    if req.gridpoints is not None:
        budget.check_count("gridpoints", req.gridpoints, ("gridpoints",))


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
    observe.record_of(request.scope).objective = body.objective
    budget = settings.budget()
    check_sizes(body, budget)
    return await run_job(request, "/v1/trajectories", jobs.solve_trajectory, body, wants_ros(body, request), budget,
                         pool, settings, metrics)

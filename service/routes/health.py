"""Liveness (with the versions running), readiness and Prometheus metrics."""

from __future__ import annotations

from importlib import metadata
from typing import Literal

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, PlainTextResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from pydantic import BaseModel, Field

from ..deps import MetricsDep, PoolDep

router = APIRouter(tags=["operations"])

# The solver libraries an answer depends on, by the name of their distribution (Pinocchio's is "pin").
LIBRARIES = {"toppra": "toppra", "pinocchio": "pin", "casadi": "casadi", "numpy": "numpy"}


def distribution_version(name: str) -> str | None:
    """The installed version of a distribution, read from its metadata (nothing is imported)."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


SERVICE_VERSION = distribution_version("topp-service") or "unknown"
VERSIONS = {"version": SERVICE_VERSION,
            "libraries": {name: distribution_version(dist) for name, dist in LIBRARIES.items()}}


class Health(BaseModel):
    status: Literal["ok"] = Field(description="the process answers")
    version: str = Field(description="version of topp-service")
    libraries: dict[str, str | None] = Field(
        description="versions of the solver libraries: toppra, pinocchio, casadi, numpy (null: not installed)"
    )


class Readiness(BaseModel):
    status: Literal["ready", "degraded", "starting", "stopping"] = Field(
        description="ready: every worker up; degraded: some up (still 200); starting: none up yet (or all being "
        "replaced); stopping: the server is shutting down"
    )
    workers: int = Field(description="solver workers up")
    busy: int = Field(description="workers running a job")


@router.get("/healthz", summary="The process answers; the versions of the service and its solver libraries",
            response_model=Health)
async def healthz() -> dict:
    return {"status": "ok", **VERSIONS}


@router.get(
    "/readyz",
    summary="At least one solver worker is up and the server is not shutting down",
    response_model=Readiness,
    responses={200: {"description": "at least one worker up (status ready or degraded)"},
               503: {"model": Readiness, "description": "no worker up yet, or the server is shutting down"}},
)
async def readyz(request: Request, pool: PoolDep) -> JSONResponse:
    live = pool.live
    if getattr(request.app.state, "shutting_down", False) or pool.closed:
        status = "stopping"
    elif live == 0:
        status = "starting"
    else:
        status = "ready" if live == pool.size else "degraded"
    body = {"status": status, "workers": live, "busy": pool.busy}
    return JSONResponse(body, status_code=200 if status in ("ready", "degraded") else 503)


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=PlainTextResponse,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}},
                     "description": "Prometheus text exposition format"}},
)
async def metrics(m: MetricsDep) -> PlainTextResponse:
    return PlainTextResponse(generate_latest(m.registry), media_type=CONTENT_TYPE_LATEST)

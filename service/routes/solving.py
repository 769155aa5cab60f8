"""What the solving routes share: their documented error responses, content negotiation, and
running a job in the worker pool and answering with its bytes plus the request's timing."""

from __future__ import annotations

import time

from fastapi import Request
from fastapi.responses import Response

from core.budget import Budget
from schemas.common import Problem
from schemas.trajectories import RosJointTrajectory

from .. import jobs, observe
from ..jobs import JobResult

PROBLEM_RESPONSES = {
    status: {"model": Problem, "content": {"application/problem+json": {}}, "description": text}
    for status, text in (
        (413, "request body over the cap"),
        (422, "invalid input, infeasible, solver failed or a cap exceeded (see the problem type)"),
        (503, "all workers busy; retry after Retry-After seconds"),
        (504, "the solve exceeded its time budget"),
    )
}
SOLVE_RESPONSES = {
    200: {"content": {jobs.ROS_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/RosJointTrajectory"}}}},
    **PROBLEM_RESPONSES,
}


def ros_components() -> dict:
    """OpenAPI component schemas of the ROS answer (FastAPI only collects response_model's)."""
    schema = RosJointTrajectory.model_json_schema(ref_template="#/components/schemas/{model}")
    return {**schema.pop("$defs", {}), "RosJointTrajectory": schema}


def accepts_ros(accept: str) -> bool:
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


def wants_ros(body, request: Request) -> bool:
    return body.format == "ros" or accepts_ros(request.headers.get("accept", ""))


def answer_content(result: jobs.JobResult, want_ros: bool, total_ms: float) -> bytes:
    """The answer's bytes: the job's body, a JSON one with ``timing_ms`` appended (the request's
    total time, ``total_ms``, is only known to the caller)."""
    if want_ros:
        return result.body
    timing = {"solve": result.solve_ms, "verify": result.verify_ms, "worker": result.total_ms, "total": total_ms}
    return result.body[:-1] + b',"timing_ms":' + jobs.encode(timing) + b"}"


async def solve(job, body, want_ros: bool, budget: Budget, pool, timeout: float) -> tuple[JobResult, bytes, float]:
    """Run ``job(body, budget, want_ros)`` in the pool within ``timeout`` s: its result, its answer's bytes
    (JSON answers with ``timing_ms`` appended) and the time from the call to the answer (ms)."""
    started = time.perf_counter()
    result = await pool.run(job, body, budget, want_ros, timeout=timeout)
    total_ms = (time.perf_counter() - started) * 1e3
    return result, answer_content(result, want_ros, total_ms), total_ms


async def run_job(
    request: Request, route: str, job, body, want_ros: bool, budget: Budget, pool, settings, metrics
) -> Response:
    """Run ``job(body, budget, want_ros)`` in the pool within the solve budget; answer its bytes."""
    result, content, total_ms = await solve(job, body, want_ros, budget, pool, settings.solve_timeout_s)
    metrics.solve_seconds.labels(route).observe(result.total_ms / 1e3)
    record = observe.record_of(request.scope)
    record.solve_ms, record.worker_pid = result.solve_ms, result.worker_pid
    return Response(
        content=content,
        media_type=result.media_type,
        headers={
            "Server-Timing": f"solve;dur={result.solve_ms:.2f}, worker;dur={result.total_ms:.2f}, "
            f"total;dur={total_ms:.2f}"
        },
    )

"""POST /v1/trajectories/batch: many trajectory requests in one, fanned out over the worker pool.

Each item is answered as POST /v1/trajectories would answer it alone: validated on its own
(TrajectoryRequest), its sizes checked against the budget, solved in the pool with the solve
budget; its result is that status and answer, or that problem with pointers relative to the item.
One bad item never fails the rest. The batch as a whole is bounded: at most TOPP_MAX_BATCH items
(more is a 422 of the batch), at most as many items in the pool at once as it has workers (so a
batch queues behind itself, not in the pool's queue, which other clients share), TOPP_BATCH_TIMEOUT_S
(an item not answered by then is 504 batch-timeout) and TOPP_MAX_BATCH_BYTES of answers in request
order (the item that would cross it and every one after it are 422 cap-exceeded).
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass

import orjson
from fastapi import APIRouter, Request
from fastapi.responses import Response
from pydantic import ValidationError

from core.errors import BudgetExceeded, ToppError
from schemas.batch import BatchRequest, BatchResponse
from schemas.trajectories import TrajectoryRequest

from .. import errors, jobs, observe
from ..deps import MetricsDep, PoolDep, SettingsDep
from ..workers import PoolError, SolveTimeout
from .solving import PROBLEM_RESPONSES, solve
from .trajectories import check_sizes

logger = logging.getLogger(__name__)

router = APIRouter(prefix="/v1", tags=["trajectories"])

ROUTE = "/v1/trajectories/batch"
ITEM_INSTANCE = "/v1/trajectories"  # an item's problem is the one it would have had alone
# Past the batch's bound a job still waiting for a worker is given up; one running has been given
# only what was left of the bound as its budget, and ends by itself just before.
QUEUE_SLACK_S = 0.5


@dataclass
class ItemResult:
    status: int
    body: bytes | None = None  # a 200's answer, as POST /v1/trajectories sends it
    problem: errors.ProblemAnswer | None = None

    @property
    def size(self) -> int:
        """Bytes of the item's answer (its body or its problem), uncompressed."""
        return len(self.body) if self.body is not None else len(orjson.dumps(self.problem.body))

    def encode(self, request: Request | None) -> bytes:
        """The item's result; a problem gets the request's id and is counted (once) in its log line and metrics
        (``request`` None: neither, as ``topp-service solve`` answers)."""
        if self.body is not None:
            return b'{"status":200,"body":' + self.body + b"}"
        result = {"status": self.status, "problem": errors.stamp(self.problem.body, request)}
        retry_after = (self.problem.headers or {}).get("Retry-After")
        if retry_after is not None:
            result["retry_after"] = int(retry_after)
        return orjson.dumps(result)


def check_count(count: int, cap: int) -> None:
    """Refuse a batch of more than ``cap`` requests (TOPP_MAX_BATCH)."""
    if count > cap:
        raise BudgetExceeded(f"{count} requests exceed the cap of {cap} (TOPP_MAX_BATCH)",
                             field=("requests",), budget="batch", cap=cap)


def _problem(exc: Exception) -> ItemResult:
    answer = errors.problem_of_error(exc, ITEM_INSTANCE)
    return ItemResult(answer.status, problem=answer)


class ByteCap:
    """The answers are kept in request order while their bytes add up within ``cap``. An item is known
    to be past the cap as soon as the answers known before it and its own exceed it, whatever those
    still computing weigh: such items are not started and their answers not held."""

    def __init__(self, count: int, cap: int) -> None:
        self.sizes: list[int | None] = [None] * count
        self.cap = cap
        self.cut = count  # items from here on are past the cap

    def add(self, index: int, size: int) -> None:
        self.sizes[index] = size
        total = 0
        for i, known in enumerate(self.sizes[: self.cut]):
            total += known or 0
            if total > self.cap:
                self.cut = i
                return

    def past(self, index: int) -> bool:
        return index >= self.cut

    def exceeded(self) -> BudgetExceeded:
        return BudgetExceeded(
            f"the answers of this batch reach its cap of {self.cap} bytes (TOPP_MAX_BATCH_BYTES) at this request or "
            "one before it; send this one and the ones after it in another batch",
            field=(), budget="batch_bytes", cap=self.cap,
        )


@router.post(
    "/trajectories/batch",
    response_model=BatchResponse,
    responses={status: PROBLEM_RESPONSES[status] for status in (413, 422)},
    summary="Many trajectory requests in one, answered in order, each as POST /v1/trajectories would answer it",
)
async def create_trajectories(
    body: BatchRequest, request: Request, pool: PoolDep, settings: SettingsDep, metrics: MetricsDep
) -> Response:
    count = len(body.requests)
    check_count(count, settings.max_batch)
    record = observe.record_of(request.scope)
    record.items = count
    started = time.perf_counter()
    loop = asyncio.get_running_loop()
    deadline = loop.time() + settings.batch_timeout_s
    gate = asyncio.Semaphore(pool.size)
    cap = ByteCap(count, settings.max_batch_bytes)
    results: list[ItemResult | None] = [None] * count
    solve_ms: list[float] = []  # of every item solved, answered or past the cap

    async def run(req: TrajectoryRequest, index: int) -> ItemResult:
        try:
            async with asyncio.timeout_at(deadline + QUEUE_SLACK_S):
                async with gate:
                    if cap.past(index):
                        raise cap.exceeded()
                    remaining = deadline - loop.time()
                    if remaining <= 0:
                        raise errors.BatchTimeout(settings.batch_timeout_s)
                    timeout = min(settings.solve_timeout_s, remaining)
                    try:
                        result, content, _ = await solve(jobs.solve_trajectory, req, req.format == "ros",
                                                         settings.budget(), pool, timeout)
                    except SolveTimeout:
                        if loop.time() >= deadline:  # the batch's bound ran out first (or was the budget left)
                            raise errors.BatchTimeout(settings.batch_timeout_s) from None
                        raise
        except TimeoutError:
            raise errors.BatchTimeout(settings.batch_timeout_s) from None
        metrics.solve_seconds.labels(ROUTE).observe(result.total_ms / 1e3)
        solve_ms.append(result.solve_ms)
        return ItemResult(200, body=content)

    async def item(index: int, raw) -> None:
        try:
            # as FastAPI validates a body (from_attributes), so that the messages are those of the route
            req = TrajectoryRequest.model_validate(raw, from_attributes=True)
        except ValidationError as exc:
            answer = errors.problem_of_validation(exc.errors(), ITEM_INSTANCE, TrajectoryRequest)
            out = ItemResult(answer.status, problem=answer)
        else:
            try:
                check_sizes(req, settings.budget())
                out = await run(req, index)
            except (ToppError, PoolError, errors.BatchTimeout) as exc:
                out = _problem(exc)
            except Exception:  # a bug: this item's 500, the others still answered
                logger.exception("unexpected error solving item %d of a batch", index)
                answer = errors.internal_problem(ITEM_INSTANCE)
                out = ItemResult(answer.status, problem=answer)
        results[index] = out
        cap.add(index, out.size)
        for later in range(cap.cut, count):  # answers past the cap are not held
            if results[later] is not None and results[later].body is not None:
                results[later] = _problem(cap.exceeded())

    await asyncio.gather(*(item(i, raw) for i, raw in enumerate(body.requests)))
    final = [_problem(cap.exceeded()) if cap.past(i) else r for i, r in enumerate(results)]
    record.solve_ms = sum(solve_ms)
    content = b'{"results":[' + b",".join(r.encode(request) for r in final) + b"]}"
    total_ms = (time.perf_counter() - started) * 1e3
    return Response(content=content, media_type="application/json",
                    headers={"Server-Timing": f"total;dur={total_ms:.2f}"})

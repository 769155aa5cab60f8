"""One request answered without a server, as the service would answer it (``topp-service solve``).

A body over TOPP_MAX_BODY_BYTES is the service's 413. The route is chosen by the request's shape (a
"requests" key: POST /v1/trajectories/batch; a "profile" key: POST /v1/profiles; else POST
/v1/trajectories). The request is validated by the same models, checked against the same caps
(``Settings().budget()``) by the routes' own checks, solved by the same job in a child process under
the same time budget (killed past it), and answered with the same body; a problem is the same
problem+json, from service.errors' table. A batch's items are solved one after the other, each in
its own child, under the batch's bounds (TOPP_MAX_BATCH, TOPP_BATCH_TIMEOUT_S, TOPP_MAX_BATCH_BYTES)
and answered with the route's results.

The child is forked where the platform can (spawned elsewhere), after the solver stack is imported
here: a spawned worker would import it a second time, 2-5 s of a command that often solves in
0.1 s. The command has no threads then, so forking is safe; the server's pool spawns because it has.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import time
from dataclasses import dataclass

from pydantic import ValidationError

from core import topp
from core.errors import BudgetExceeded, ToppError
from schemas.batch import BatchRequest
from schemas.profiles import ProfileRequest
from schemas.trajectories import TrajectoryRequest

from . import errors, jobs
from .routes import batch as batch_route
from .routes import profiles as profile_routes
from .routes import trajectories as trajectory_routes
from .routes.solving import answer_content
from .settings import Settings
from .workers import PoolError, SolveTimeout, WorkerCrashed

logger = logging.getLogger(__name__)

TRAJECTORIES, PROFILES, BATCH = "/v1/trajectories", "/v1/profiles", batch_route.ROUTE
# Per route: the request model, the routes' size checks (before a worker is taken), the job.
ROUTES = {
    TRAJECTORIES: (TrajectoryRequest, trajectory_routes.check_sizes, jobs.solve_trajectory),
    PROFILES: (ProfileRequest, profile_routes.check_sizes, jobs.solve_profile),
}


class UsageError(Exception):
    """The input is not something ``solve`` answers (the command exits 2)."""


@dataclass(frozen=True)
class Answer:
    """What the service would have answered: status, body bytes, media type."""

    status: int
    content: bytes
    media_type: str

    @property
    def ok(self) -> bool:
        return self.status == 200


def route_for(body) -> str:
    """The route a request body is for, by its shape."""
    if isinstance(body, dict):
        if "requests" in body:
            return BATCH
        if "profile" in body:
            return PROFILES
    return TRAJECTORIES


def warm_up() -> None:
    """Import the solver stack before the child starts, so that the time budget is the solve's, as
    in the service's warmed workers (built-in robots are loaded on use); and quiet toppra, which
    warns on every infeasible problem: here that is the answer's problem, not a message."""
    logging.getLogger("toppra").setLevel(logging.ERROR)
    topp.load_backend()


def solve(raw: bytes, settings: Settings | None = None) -> Answer:
    """Answer the request ``raw`` (JSON bytes) as the service would."""
    started = time.perf_counter()
    settings = settings or Settings()
    if len(raw) > settings.max_body_bytes:
        return _problem(errors.ProblemAnswer(errors.request_too_large(settings.max_body_bytes, None)))
    try:
        body = json.loads(raw)
    except ValueError as exc:  # JSONDecodeError, or bytes that are not UTF-8
        where = getattr(exc, "pos", 0)
        error = {"type": "json_invalid", "loc": (where,), "msg": "JSON decode error",
                 "ctx": {"error": getattr(exc, "msg", str(exc))}}
        return _problem(errors.problem_of_validation([error], TRAJECTORIES))
    route = route_for(body)
    if route == BATCH:
        return solve_batch(body, settings, started)
    model, check_sizes, job = ROUTES[route]
    try:
        req = model.model_validate(body)
    except ValidationError as exc:
        return _problem(errors.problem_of_validation(list(exc.errors()), route, model))
    budget = settings.budget()
    want_ros = req.format == "ros"
    try:
        check_sizes(req, budget)
        result = run_in_child(job, (req, budget, want_ros), settings.solve_timeout_s)
    except (ToppError, PoolError) as exc:
        return _problem(errors.problem_of_error(exc, route))
    except Exception:
        logger.exception("unexpected error solving a %s request", route)
        return _problem(errors.internal_problem(route))
    total_ms = (time.perf_counter() - started) * 1e3
    return Answer(200, answer_content(result, want_ros, total_ms), result.media_type)


def solve_batch(body: dict, settings: Settings, started: float) -> Answer:
    """A batch's answer as POST /v1/trajectories/batch gives it, its items solved one at a time."""
    try:
        batch = BatchRequest.model_validate(body)
    except ValidationError as exc:
        return _problem(errors.problem_of_validation(list(exc.errors()), BATCH, BatchRequest))
    count = len(batch.requests)
    try:
        batch_route.check_count(count, settings.max_batch)
    except BudgetExceeded as exc:
        return _problem(errors.problem_of_error(exc, BATCH))
    deadline = time.monotonic() + settings.batch_timeout_s
    cap = batch_route.ByteCap(count, settings.max_batch_bytes)
    past_cap = batch_route.ItemResult(422, problem=errors.problem_of_error(cap.exceeded(), TRAJECTORIES))
    results = []
    for index, raw_item in enumerate(batch.requests):
        # past the byte cap an item is not solved, as the route leaves it unstarted
        result = past_cap if cap.past(index) else _batch_item(raw_item, settings, deadline)
        cap.add(index, result.size)
        results.append(result)
    final = [past_cap if cap.past(i) else r for i, r in enumerate(results)]
    content = b'{"results":[' + b",".join(r.encode(None) for r in final) + b"]}"
    logger.debug("batch of %d answered in %.1f ms", count, (time.perf_counter() - started) * 1e3)
    return Answer(200, content, "application/json")


def _batch_item(raw_item, settings: Settings, deadline: float):
    """One item of a batch, as the batch route answers it (``batch_route.ItemResult``)."""
    try:
        req = TrajectoryRequest.model_validate(raw_item, from_attributes=True)
    except ValidationError as exc:
        answer = errors.problem_of_validation(exc.errors(), TRAJECTORIES, TrajectoryRequest)
        return batch_route.ItemResult(answer.status, problem=answer)
    want_ros = req.format == "ros"
    try:
        budget = settings.budget()
        trajectory_routes.check_sizes(req, budget)
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise errors.BatchTimeout(settings.batch_timeout_s)
        try:
            result = run_in_child(jobs.solve_trajectory, (req, budget, want_ros),
                                  min(settings.solve_timeout_s, remaining))
        except SolveTimeout:
            if time.monotonic() >= deadline:
                raise errors.BatchTimeout(settings.batch_timeout_s) from None
            raise
    except (ToppError, PoolError, errors.BatchTimeout) as exc:
        answer = errors.problem_of_error(exc, TRAJECTORIES)
        return batch_route.ItemResult(answer.status, problem=answer)
    except Exception:
        logger.exception("unexpected error solving a batch item")
        answer = errors.internal_problem(TRAJECTORIES)
        return batch_route.ItemResult(answer.status, problem=answer)
    return batch_route.ItemResult(200, body=answer_content(result, want_ros, result.total_ms))


def run_in_child(job, args: tuple, timeout: float):
    """``job(*args)`` in a child process: its result, or its exception raised here; ``SolveTimeout``
    (the child killed) past ``timeout`` s, ``WorkerCrashed`` if the child dies without an answer."""
    warm_up()
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_child, args=(send, job, args), daemon=True)
    child.start()
    send.close()
    try:
        if not receive.poll(timeout):  # readable: the answer, or EOF when the child died
            raise SolveTimeout(timeout)
        try:
            status, value = receive.recv()
        except EOFError:
            child.join(1.0)
            raise WorkerCrashed(child.exitcode) from None
    finally:
        if child.is_alive():
            child.kill()
        child.join()
        receive.close()
    if status == "ok":
        return value
    raise value


def _child(conn, job, args: tuple) -> None:
    logging.getLogger("toppra").setLevel(logging.ERROR)  # when spawned, warm_up did not run here
    try:
        reply = ("ok", job(*args))
    except Exception as exc:
        reply = ("error", exc)
    try:
        conn.send(reply)
    except Exception as exc:  # a result or error that does not pickle: say what it was
        conn.send(("error", RuntimeError(f"{reply[0]}: {reply[1]!r} could not be sent back: {exc!r}")))
    finally:
        conn.close()


def _problem(answer: errors.ProblemAnswer) -> Answer:
    return Answer(answer.status, json.dumps(answer.body).encode(), errors.PROBLEM_MEDIA_TYPE)

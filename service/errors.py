"""One table from error class to HTTP status and problem type; handlers that answer problem+json.

Every error the service returns is RFC 9457 problem details (application/problem+json) with
``type``, ``title``, ``status``, ``detail``, ``instance``, a JSON ``pointer`` to the offending
field where there is one, ``errors`` (all field errors of a validation failure) and ``details``
(structured fields of domain errors: joint, limit, s, value, bound), and the ``request_id`` of the
request (its log line's). ``problem_of_error`` and ``problem_of_validation`` build a problem without
answering it, for a batch's items.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from core.errors import BudgetExceeded, Infeasible, InvalidInput, OutOfTime, SolverFailed, ToppError
from schemas.batch import BatchRequest
from schemas.common import did_you_mean
from schemas.profiles import ProfileRequest
from schemas.trajectories import TrajectoryRequest

from . import observe
from .workers import MemoryLimitExceeded, PoolError, PoolSaturated, SolveTimeout, WorkerCrashed, WorkerLost

logger = logging.getLogger(__name__)

PROBLEM_MEDIA_TYPE = "application/problem+json"


class BatchTimeout(Exception):
    """A batch item had not finished when the batch's own time bound (TOPP_BATCH_TIMEOUT_S) ran out."""

    def __init__(self, timeout: float) -> None:
        super().__init__(timeout)
        self.timeout = timeout

    def __str__(self) -> str:
        return (f"the batch exceeded its bound of {self.timeout:g} s (TOPP_BATCH_TIMEOUT_S) before this item was "
                "answered; send it again, alone or in a smaller batch")


# error class -> (status, problem type, title); the first matching class in order wins.
PROBLEMS: list[tuple[type[Exception], int, str, str]] = [
    (Infeasible, 422, "infeasible", "No trajectory satisfies the limits"),
    (InvalidInput, 422, "invalid-input", "Invalid input"),
    (SolverFailed, 422, "solver-failed", "The solver did not converge"),
    # Ran out of time while solving (not predicted to): as the pool's timeout, but the worker lives on.
    (OutOfTime, 504, "solve-timeout", "The solve exceeded its time budget"),
    (BudgetExceeded, 422, "cap-exceeded", "Request exceeds a service cap"),
    (PoolSaturated, 503, "saturated", "All solver workers are busy"),
    (SolveTimeout, 504, "solve-timeout", "The solve exceeded its time budget"),
    (BatchTimeout, 504, "batch-timeout", "The batch exceeded its time bound"),
    # A native crash on this input: the worker is replaced; answering 5xx would invite a retry
    # that crashes again, so it is reported against the request (and logged as an error).
    (WorkerCrashed, 422, "solver-crashed", "The solver process crashed on this input"),
    # Under the worker's RLIMIT_AS, a request too big for memory fails with MemoryError, not an OOM kill.
    (MemoryLimitExceeded, 422, "cap-exceeded", "Request exceeds a service cap"),
    # The worker was killed from outside and the retry found no worker within the budget: try again later.
    (WorkerLost, 503, "worker-lost", "The solver worker was lost and no other was free in time"),
    (PoolError, 503, "unavailable", "No solver worker is available"),
]


def pointer(path) -> str:
    """JSON pointer (RFC 6901) of a path of keys and indices."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in path)


@dataclass(frozen=True)
class ProblemAnswer:
    """A problem+json answer before it is sent: its body and headers. A route answers it as a response
    (``respond``); a batch puts the body into the item's result."""

    body: dict[str, Any]
    headers: dict[str, str] | None = None

    @property
    def status(self) -> int:
        return self.body["status"]


def problem_body(status: int, kind: str, title: str, detail: str, instance: str | None, **extra: Any) -> dict:
    """The body of a problem of type ``/problems/{kind}``; extra members that are None are left out."""
    body = {"type": f"/problems/{kind}", "title": title, "status": status, "detail": detail}
    if instance is not None:
        body["instance"] = instance
    body.update({k: v for k, v in extra.items() if v is not None})
    return _jsonable(body)


def stamp(body: dict, request: Request | None) -> dict:
    """``body`` with the request's id, its problem type recorded for the request's log line and metrics."""
    if request is None:
        return body
    record = observe.record_of(request.scope)
    record.problems.append(body["type"].rsplit("/", 1)[-1])
    return {**body, "request_id": record.request_id}


def respond(answer: ProblemAnswer, request: Request | None) -> JSONResponse:
    return JSONResponse(stamp(answer.body, request), status_code=answer.status, media_type=PROBLEM_MEDIA_TYPE,
                        headers=answer.headers)


def problem(
    status: int, kind: str, title: str, detail: str, request: Request | None,
    headers: dict[str, str] | None = None, **extra: Any,
) -> JSONResponse:
    instance = request.url.path if request is not None else None
    return respond(ProblemAnswer(problem_body(status, kind, title, detail, instance, **extra), headers), request)


def request_too_large(cap: int, instance: str | None) -> dict:
    """The problem body of a request body over ``cap`` bytes (TOPP_MAX_BODY_BYTES)."""
    return problem_body(413, "request-too-large", "Request body too large",
                        f"the request body exceeds the cap of {cap} bytes (TOPP_MAX_BODY_BYTES)", instance,
                        pointer="", details={"cap": cap})  # pointer "": the whole body


def internal_problem(instance: str | None) -> ProblemAnswer:
    """The answer to an unexpected error (a bug: nothing a client sends is meant to cause one)."""
    return ProblemAnswer(problem_body(500, "internal", "Internal error",
                                      "an unexpected error occurred; it has been logged", instance))


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if hasattr(value, "item"):  # numpy scalars
        return _jsonable(value.item())
    return str(value)


def problem_of_error(exc: Exception, instance: str | None) -> ProblemAnswer:
    """The problem of a domain or pool error, from the table (TypeError for an unmapped class)."""
    row = next(((status, kind, title) for cls, status, kind, title in PROBLEMS if isinstance(exc, cls)), None)
    if row is None:
        raise TypeError(f"no problem mapping for {type(exc).__name__}")
    status, kind, title = row
    extra: dict[str, Any] = {}
    if isinstance(exc, ToppError):
        if exc.field is not None:
            extra["pointer"] = pointer(exc.field)
        if exc.details:
            extra["details"] = exc.details
    headers = None
    detail = str(exc)
    if isinstance(exc, (PoolSaturated, WorkerLost)):
        headers = {"Retry-After": str(exc.retry_after)}
    elif type(exc) is PoolError:
        headers = {"Retry-After": "5"}
    if isinstance(exc, WorkerCrashed):
        extra["pointer"] = ""  # the request as a whole
        logger.error("solver worker crashed on %s: %s", instance or "?", exc)
    if isinstance(exc, MemoryLimitExceeded):
        extra["pointer"] = ""
        extra["details"] = {"budget": "memory_mb", "cap": exc.limit_mb}
        detail += ("; a smaller request fits: fewer waypoints or gridpoints, a larger sample_period "
                   "(the limit is TOPP_WORKER_MEMORY_MB)")
    if isinstance(exc, BatchTimeout):
        extra["pointer"] = ""
    return ProblemAnswer(problem_body(status, kind, title, detail, instance, **extra), headers)


def domain_problem(exc: Exception, request: Request | None) -> JSONResponse:
    return respond(problem_of_error(exc, request.url.path if request is not None else None), request)


# pydantic puts the member of a union that failed into the location ("constrained-float",
# "list[...]", "str"); those are not request fields.
_UNION_TAG = re.compile(r"[\[\-]|^(str|int|float|bool|list|dict|none|function-.*)$")


def _is_union_tag(part) -> bool:
    return isinstance(part, str) and bool(_UNION_TAG.search(part))


def _first_union_tag(loc: tuple) -> int | None:
    return next((i for i, p in enumerate(loc) if _is_union_tag(p)), None)


def _telling_errors(errs: list[dict]) -> list[dict]:
    """Drop the union members that merely rejected the input's type when another member of the same
    union accepted it and failed further in: for limits.velocity = [1, -1] the telling error is
    "greater than 0" at /limits/velocity/1, not "should be a valid number" at /limits/velocity."""
    deeper = set()
    for err in errs:
        loc = tuple(err.get("loc", ()))
        i = _first_union_tag(loc)
        if i is not None and i + 1 < len(loc):
            deeper.add(loc[:i])
    kept = []
    for err in errs:
        loc = tuple(err.get("loc", ()))
        i = _first_union_tag(loc)
        if i is not None and i + 1 == len(loc) and loc[:i] in deeper:
            continue
        kept.append(err)
    return kept


# The body model of each route, for "did you mean" on an unknown field.
BODY_MODELS = {"/v1/trajectories": TrajectoryRequest, "/v1/profiles": ProfileRequest,
               "/v1/trajectories/batch": BatchRequest}


def _suggestion(model, loc) -> str:
    parts = tuple(p for p in loc if not _is_union_tag(p))
    close = did_you_mean(model, parts) if model is not None and parts else None
    return f"; did you mean '{close}'?" if close else ""


def problem_of_validation(errs: list[dict], instance: str | None, model=None) -> ProblemAnswer:
    """The 422 invalid-input problem of pydantic's errors, whose locations are relative to the body
    (``model``, the body's model, names the field meant by an unknown one)."""
    errors, seen = [], set()
    for err in _telling_errors(errs):
        msg = err.get("msg", "invalid")
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if err.get("type") == "json_invalid":  # loc is the character offset: not a field
            where = ""
            offset = (err.get("loc") or ("?",))[-1]
            msg = f"not valid JSON ({(err.get('ctx') or {}).get('error', msg)} at character {offset})"
        else:
            where = pointer(p for p in err.get("loc", ()) if not _is_union_tag(p))
            if err.get("type") == "extra_forbidden":
                msg += _suggestion(model, err.get("loc", ()))
        if where not in seen:  # one message per field: the first union member's is the telling one
            seen.add(where)
            errors.append({"pointer": where, "detail": msg})
    first = errors[0] if errors else {"pointer": "", "detail": "invalid request"}
    where = first["pointer"] or "the request body"
    body = problem_body(422, "invalid-input", "Invalid input", f"{where}: {first['detail']}", instance,
                        pointer=first["pointer"], errors=errors)
    return ProblemAnswer(body)


def _relative_to_body(err: dict) -> dict:
    loc = tuple(err.get("loc", ()))
    if loc and loc[0] in ("body", "query", "path", "header"):
        loc = loc[1:]
    return {**err, "loc": loc}


def install(app: FastAPI) -> None:
    @app.exception_handler(ToppError)
    async def _domain(request: Request, exc: ToppError) -> JSONResponse:
        return domain_problem(exc, request)

    @app.exception_handler(PoolError)
    async def _pool(request: Request, exc: PoolError) -> JSONResponse:
        return domain_problem(exc, request)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        errs = [_relative_to_body(err) for err in exc.errors()]
        path = request.url.path
        return respond(problem_of_validation(errs, path, BODY_MODELS.get(path)), request)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400:  # a body FastAPI could not parse (e.g. nested too deep)
            return problem(422, "invalid-input", "Invalid input", f"the request body: {exc.detail}", request,
                           pointer="")
        kinds = {404: ("not-found", "Not found"), 405: ("method-not-allowed", "Method not allowed"),
                 413: ("request-too-large", "Request body too large"),
                 415: ("unsupported-media-type", "Unsupported media type")}
        kind, title = kinds.get(exc.status_code, ("http-error", "HTTP error"))
        return problem(exc.status_code, kind, title, str(exc.detail), request,
                       headers=getattr(exc, "headers", None))

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        logger.exception("unhandled error on %s", request.url.path)
        # Sent by Starlette's outermost middleware, past the one that adds the request id header.
        headers = {observe.REQUEST_ID_HEADER: observe.record_of(request.scope).request_id}
        return problem(500, "internal", "Internal error", "an unexpected error occurred; it has been logged", request,
                       headers=headers)

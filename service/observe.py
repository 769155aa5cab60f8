"""What the service tells its operator about each request: an id, one JSON log line, and metrics.

``Observe`` (ASGI middleware, outermost) gives every HTTP request a ``RequestRecord`` in its scope:
the request id (the client's ``X-Request-ID`` when it is a sane token, else a new one; echoed in the
response header), and what the handlers learn on the way (objective, the job's solve time and
worker pid, the problem types answered). When the answer is sent it writes one line to the logger
``service.access`` and observes ``topp_requests``, ``topp_request_duration_seconds`` and
``topp_problems_total``. Bodies are never logged. Routes are named by their template
(``/v1/robots/{name}``); a path no route matches is ``unmatched``, which bounds the label values.

``JsonFormatter`` writes every log record as one JSON object per line; ``configure`` installs it on
the root logger (called once, by ``topp-service serve``; library modules only log).
"""

from __future__ import annotations

import json
import logging
import re
import sys
import time
import uuid
from dataclasses import dataclass, field
from datetime import datetime, timezone

from starlette.routing import Mount, Route, compile_path

from .metrics import Metrics

access_logger = logging.getLogger("service.access")

RECORD_KEY = "topp.record"
REQUEST_ID_HEADER = "X-Request-ID"
# A client's id is kept when it is a plain token of sane length; anything else gets a fresh id.
_CLIENT_ID = re.compile(r"[A-Za-z0-9._:/+=-]{1,128}")
UNMATCHED = "unmatched"


@dataclass
class RequestRecord:
    """What one request's log line and metrics say beyond method, route and status."""

    request_id: str
    objective: str | None = None  # POST /v1/trajectories
    solve_ms: float | None = None  # the job's solve time (a batch: the sum over its items)
    worker_pid: int | None = None  # the worker that ran the job
    items: int | None = None  # a batch: its number of items
    problems: list[str] = field(default_factory=list)  # problem types answered (a batch: its items' too)

    @property
    def problem_type(self) -> str | None:
        """The problem type of the answer itself (a batch's items are counted, not named)."""
        return self.problems[0] if self.problems and self.items is None else None


def record_of(scope) -> RequestRecord:
    """The record of the request of ``scope``; one is made if the middleware did not (a bare app)."""
    record = scope.get(RECORD_KEY)
    if record is None:
        record = scope[RECORD_KEY] = RequestRecord(request_id=uuid.uuid4().hex)
    return record


def _request_id(headers) -> str:
    for name, value in headers:
        if name == b"x-request-id":
            text = value.decode("latin-1")
            if _CLIENT_ID.fullmatch(text):
                return text
            break
    return uuid.uuid4().hex


class RouteNames:
    """The template of the route a path belongs to. FastAPI names its own routes in the scope; the
    OpenAPI document, the docs' assets and requests refused before routing (413, 408, CORS
    preflights) are named by matching the path against every route's template."""

    def __init__(self, app) -> None:
        self.app = app
        self._patterns: list[tuple[re.Pattern, str]] | None = None

    def __call__(self, scope) -> str:
        route = scope.get("route")
        path = getattr(route, "path", None)
        if isinstance(path, str):
            return path
        path = scope.get("path", "")
        for pattern, template in self.patterns():
            if pattern.match(path):
                return template
        return UNMATCHED

    def patterns(self) -> list[tuple[re.Pattern, str]]:
        """(regex, template) of every route; built once (the app's lifespan builds it off the event loop)."""
        if self._patterns is None:
            templates = list(self.app.openapi().get("paths", {}))
            for route in self.app.routes:
                if isinstance(route, Mount):
                    templates.append(route.path + "/{path:path}")
                elif isinstance(route, Route):
                    templates.append(route.path)
            self._patterns = [(compile_path(t)[0], t.replace(":path}", "}")) for t in templates]
        return self._patterns


class Observe:
    """ASGI middleware: request id, one access log line and the request metrics of every request. A
    request whose client left before its answer has status 499 (nginx's "client closed request")."""

    def __init__(self, app, metrics: Metrics, route_names: RouteNames) -> None:
        self.app, self.metrics, self.route_names = app, metrics, route_names

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        started = time.perf_counter()
        record = scope[RECORD_KEY] = RequestRecord(request_id=_request_id(scope.get("headers") or ()))
        status = 499

        async def send_observed(message):
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                headers = list(message.get("headers") or [])
                headers.append((b"x-request-id", record.request_id.encode()))
                message = {**message, "headers": headers}
            await send(message)

        try:
            await self.app(scope, receive, send_observed)
        except Exception:
            status = 500  # answered by Starlette's outermost middleware (errors.install's handler)
            raise
        finally:
            self._observe(scope, record, status, time.perf_counter() - started)

    def _observe(self, scope, record: RequestRecord, status: int, seconds: float) -> None:
        route = self.route_names(scope)
        m = self.metrics
        m.requests.labels(route, str(status)).inc()
        m.request_seconds.labels(route, record.objective or "").observe(seconds)
        for kind in record.problems:
            m.problems.labels(kind).inc()
        fields = {
            "request_id": record.request_id,
            "method": scope.get("method"),
            "route": route,
            "status": status,
            "problem_type": record.problem_type,
            "objective": record.objective,
            "duration_ms": round(seconds * 1e3, 3),
            "solve_ms": None if record.solve_ms is None else round(record.solve_ms, 3),
            "worker_pid": record.worker_pid,
        }
        if record.items is not None:
            fields["items"] = record.items
            fields["item_problems"] = len(record.problems)
        level = logging.ERROR if status >= 500 and status not in (503, 504) else logging.INFO
        access_logger.log(level, "%s %s %s", fields["method"], route, status, extra={"access": fields})


class JsonFormatter(logging.Formatter):
    """One JSON object per line: ``ts`` (UTC, ISO 8601, ms), ``level``, ``logger``, ``msg``, then an
    access record's fields at the top level, and ``exc`` for a traceback."""

    def format(self, record: logging.LogRecord) -> str:
        ts = datetime.fromtimestamp(record.created, timezone.utc).isoformat(timespec="milliseconds")
        line = {"ts": ts.replace("+00:00", "Z"), "level": record.levelname.lower(), "logger": record.name}
        access = getattr(record, "access", None)
        if isinstance(access, dict):
            line["msg"] = "request"
            line.update(access)
        else:
            line["msg"] = record.getMessage()
        if record.exc_info:
            line["exc"] = self.formatException(record.exc_info)
        return json.dumps(line, default=str)


def configure(level: str) -> None:
    """Every log record of the server process as a JSON line on stderr, at ``level`` and above."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter())
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    logging.getLogger("toppra").setLevel(logging.WARNING)

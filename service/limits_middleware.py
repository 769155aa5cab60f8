"""What one client may hold of the server: body size and body time, header time, connections.

- ``BodyLimits`` (ASGI middleware) reads the request body before the app sees it (FastAPI buffers
  JSON bodies anyway): past ``max_bytes`` a 413, whether or not it declares Content-Length; when no
  byte arrives for ``idle_timeout`` s, or the whole body takes longer than ``total_timeout`` s, a
  408. Both close the connection. A client that leaves mid-body gets no answer and leaves no trace.
- ``protocol_class(...)`` (uvicorn's ``http=`` option): uvicorn bounds neither the time a client may
  take to send a request head (a connection that sends nothing, or half a head, was held forever)
  nor, by default, the number of connections. Its H11 protocol, extended: a head not complete
  ``header_timeout`` s after the connection opened or after its first byte is answered 408 and the
  connection closed; a connection beyond ``max_connections`` is answered 503 (problem+json,
  Retry-After) once its head arrives.

Every refusal is problem+json, logged at most at info level: these are clients' doings, not faults.
"""

from __future__ import annotations

import asyncio
import json
import logging

from uvicorn.protocols.http.h11_impl import H11Protocol

from . import observe
from .errors import PROBLEM_MEDIA_TYPE, problem_body, request_too_large

logger = logging.getLogger(__name__)


def _problem(status: int, kind: str, title: str, detail: str, scope, **extra) -> bytes:
    """The problem's bytes; with the request's ``scope``, its instance and request id, and its type recorded."""
    if scope is None:
        return json.dumps(problem_body(status, kind, title, detail, None, **extra)).encode()
    return _stamped(problem_body(status, kind, title, detail, scope.get("path"), **extra), scope)


def _stamped(body: dict, scope) -> bytes:
    """A problem body's bytes with the request's id, its type recorded for the request's log line."""
    record = observe.record_of(scope)
    record.problems.append(body["type"].rsplit("/", 1)[-1])
    return json.dumps({**body, "request_id": record.request_id}).encode()


async def _send_and_close(send, status: int, body: bytes, headers: tuple = ()) -> None:
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", PROBLEM_MEDIA_TYPE.encode()),
                            (b"content-length", str(len(body)).encode()), (b"connection", b"close"), *headers]})
    await send({"type": "http.response.body", "body": body})


class BodyLimits:
    def __init__(self, app, max_bytes: int, idle_timeout: float = 10.0, total_timeout: float = 30.0) -> None:
        self.app, self.max_bytes = app, max_bytes
        self.idle_timeout, self.total_timeout = idle_timeout, total_timeout

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            return await self._too_large(scope, send)
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.total_timeout
        chunks, size = [], 0
        while True:
            idle = min(self.idle_timeout, deadline - loop.time())
            try:
                async with asyncio.timeout(max(idle, 0.0)):
                    message = await receive()
            except TimeoutError:
                return await self._timed_out(scope, send, total=loop.time() >= deadline)
            if message["type"] != "http.request":  # client went away
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return await self._too_large(scope, send)
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _too_large(self, scope, send) -> None:
        body = _stamped(request_too_large(self.max_bytes, scope.get("path")), scope)
        await _send_and_close(send, 413, body)

    async def _timed_out(self, scope, send, total: bool) -> None:
        if total:
            detail = f"the request body did not arrive within {self.total_timeout:g} s (TOPP_BODY_TIMEOUT_S)"
        else:
            detail = f"no byte of the request body arrived for {self.idle_timeout:g} s (TOPP_BODY_IDLE_TIMEOUT_S)"
        logger.info("%s %s: %s", scope.get("method"), scope.get("path"), detail)
        body = _problem(408, "request-timeout", "Request body timed out", detail, scope, pointer="")
        await _send_and_close(send, 408, body)


def protocol_class(header_timeout: float, max_connections: int) -> type[H11Protocol]:
    """uvicorn's H11 protocol with a request-head timeout and a connection bound (``http=`` option)."""

    async def too_many_connections(scope, receive, send) -> None:
        body = _problem(503, "too-many-connections", "Too many connections",
                        f"the server holds its cap of {max_connections} connections (TOPP_MAX_CONNECTIONS); "
                        "retry after 1 s", scope, details={"cap": max_connections})
        await _send_and_close(send, 503, body, ((b"retry-after", b"1"),))

    class BoundedH11Protocol(H11Protocol):
        _head_timer: asyncio.TimerHandle | None = None
        _head_bytes = False  # bytes of a head that is not complete yet

        def connection_made(self, transport) -> None:
            super().connection_made(transport)
            if len(self.connections) > max_connections:
                logger.info("refusing a connection beyond the cap of %d", max_connections)
                self.app = too_many_connections
            self._arm_head_timer()  # a connection that never sends a byte is bounded too

        def connection_lost(self, exc) -> None:
            self._cancel_head_timer()
            super().connection_lost(exc)

        def data_received(self, data: bytes) -> None:
            # Between requests an idle connection is uvicorn's keep-alive timeout's; the first byte of
            # the next head starts this bound.
            if not self._in_request():
                self._head_bytes = True
                if self._head_timer is None:
                    self._arm_head_timer()
            super().data_received(data)

        def handle_events(self) -> None:
            super().handle_events()
            if self._in_request():
                self._head_bytes = False
                self._cancel_head_timer()

        def _in_request(self) -> bool:
            return self.cycle is not None and not self.cycle.response_complete

        def _arm_head_timer(self) -> None:
            self._cancel_head_timer()
            self._head_timer = self.loop.call_later(header_timeout, self._head_timed_out)

        def _cancel_head_timer(self) -> None:
            if self._head_timer is not None:
                self._head_timer.cancel()
                self._head_timer = None

        def _head_timed_out(self) -> None:
            self._head_timer = None
            if self._in_request() or self.transport.is_closing():
                return
            if self._head_bytes:
                # h11 cannot answer a request it has not parsed: the 408 is written as bytes. Only to a
                # client that began a head: one that sent nothing could take it for the answer to its next
                # request, so it is closed silently.
                body = _problem(408, "request-timeout", "Request head timed out",
                                f"the request line and headers did not arrive within {header_timeout:g} s "
                                "(TOPP_HEADER_TIMEOUT_S)", None)
                self.transport.write(
                    b"HTTP/1.1 408 Request Timeout\r\ncontent-type: " + PROBLEM_MEDIA_TYPE.encode()
                    + b"\r\ncontent-length: " + str(len(body)).encode() + b"\r\nconnection: close\r\n\r\n" + body
                )
            self.transport.close()

    return BoundedH11Protocol

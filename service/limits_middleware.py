"""ASGI middleware that caps the request body size (413 problem+json past the cap).

The body is read up to the cap before the app sees it (FastAPI buffers JSON bodies anyway), so an
oversized upload is refused without parsing and whether or not it declares Content-Length.
"""

from __future__ import annotations

import json

from .errors import PROBLEM_MEDIA_TYPE


class BodySizeLimit:
    def __init__(self, app, max_bytes: int) -> None:
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            return await self._reject(scope, send)
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # client went away
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return await self._reject(scope, send)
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

    async def _reject(self, scope, send) -> None:
        body = json.dumps({
            "type": "/problems/request-too-large",
            "title": "Request body too large",
            "status": 413,
            "detail": f"the request body exceeds the cap of {self.max_bytes} bytes",
            "instance": scope.get("path"),
            "pointer": "",  # the whole body
            "details": {"cap": self.max_bytes},
        }).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", PROBLEM_MEDIA_TYPE.encode()),
                                (b"content-length", str(len(body)).encode()), (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})

"""The server's outer wall (an ASGI middleware): a body size limit and safe response headers.

* A request body over ``max_body`` bytes is answered 413 with a JSON message before the app sees it,
  whether it says its length (``Content-Length``) or streams it (bodies are read whole: they are small); a ``Content-Length`` that is not a number is a 400.
* Every response gets ``X-Content-Type-Options: nosniff``, ``Referrer-Policy: no-referrer``, a
  ``Content-Security-Policy`` that allows only the server's own files (the page loads nothing from
  elsewhere and runs no inline script), and ``Cache-Control: no-store`` under ``/api/`` (the
  pictures change with every run).
"""

from __future__ import annotations

import json
from typing import Any

__all__ = ["Guard", "DEFAULT_MAX_BODY"]

#: The default request body limit (bytes): a goal graph document is a few kilobytes.
DEFAULT_MAX_BODY = 256 * 1024

_HEADERS = [
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (
        b"content-security-policy",
        b"default-src 'self'; img-src 'self' data: blob:; style-src 'self'; script-src 'self'; "
        b"frame-ancestors 'none'; form-action 'self'; base-uri 'none'",
    ),
]


class Guard:
    """Wraps an ASGI app (module docstring)."""

    def __init__(self, app: Any, max_body: int = DEFAULT_MAX_BODY) -> None:
        if int(max_body) < 0:
            raise ValueError(f"max_body: expected a byte count >= 0, got {max_body!r}")
        self.app = app
        self.max_body = int(max_body)

    async def _answer(self, send: Any, status: int, message: str) -> None:
        body = json.dumps({"error": message}).encode()
        headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
        await send({"type": "http.response.start", "status": status, "headers": headers + _HEADERS})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None:
            if not length.strip().isdigit():
                await self._answer(send, 400, "Content-Length: expected a number of bytes")
                return
            if int(length) > self.max_body:
                await self._answer(
                    send, 413, f"body: {int(length)} bytes is over the limit of {self.max_body} bytes"
                )
                return
        # read the whole body first (it is small or refused), then hand it to the app in one piece
        chunks: list[bytes] = []
        received, more = 0, True
        while more:
            message = await receive()
            if message.get("type") != "http.request":
                return  # the client went away
            chunk = message.get("body", b"")
            received += len(chunk)
            if received > self.max_body:
                await self._answer(send, 413, f"body: over the limit of {self.max_body} bytes")
                return
            chunks.append(chunk)
            more = bool(message.get("more_body", False))
        body, replayed = b"".join(chunks), False

        async def replay() -> Any:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        api = str(scope.get("path", "")).startswith("/api/")

        async def guarded_send(message: Any) -> None:
            if message.get("type") == "http.response.start":
                extra = list(_HEADERS) + ([(b"cache-control", b"no-store")] if api else [])
                names = {k.lower() for k, _ in message.get("headers", [])}
                headers = list(message.get("headers", [])) + [h for h in extra if h[0] not in names]
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, replay, guarded_send)

"""The HTTP face of a :class:`~sgbot.gui.session.Session`: the page and its JSON API (Starlette).

=======================================  ====================================================================
``GET  /``                               the page (``static/index.html``; its script and style under ``/static/``)
``GET  /api/scene``                      the table: objects (node, class, box), relations, whether it is simulated
``GET  /api/observation.png``            the observed views, every object outlined with its id and class
``GET  /api/observation/{k}.png``        view k alone
``GET  /api/graph``                      the goal graph as the page draws it (nodes, positions, edges, removed,
                                         the validator's report, undo/redo counts)
``PUT  /api/graph``                      make a posted graph document (the project's JSON) the goal
``POST /api/graph/edit``                 one edit (:mod:`sgbot.gui.commands`); 422 with the validator's message
``POST /api/graph/undo`` | ``redo``      409 when there is nothing to undo / redo
``POST /api/graph/reset``                back to the commonsense graph
``POST /api/validate``                   the validator's report of ``{"graph": doc}`` or of the goal graph
``GET  /api/graph.json`` | ``.png``      the goal graph as a file / its drawing
``GET  /api/files``                      the saved graphs of the working folder
``POST /api/graph/save`` | ``load``      ``{"name": "goal.json"}`` in the working folder (JSON + PNG)
``POST /api/imagine``                    start imagining (202); ``GET`` polls it and gives the result
``POST /api/rearrange``                  start rearranging (202; 409 while busy): a dataset scene in the
                                         simulator, a table from files by its move plan (``sgbot plan``)
``GET  /api/rearrange``                  poll it: progress, steps, action log, edges on the final table; for
                                         files the plan: moves (order, class, node, grasp, width, from -> to
                                         in cm, table frame), what could not be planned and why, the log
``GET  /api/rearrange/step/{k}.png``     the table after move k; ``/api/rearrange/{before,after,view}.png``
``GET  /api/rearrange/plan.png``         the move plan's picture (a table from files; 404 before a plan)
``GET  /api/rearrange/plan.json``        the move plan as written in the working folder (a download)
=======================================  ====================================================================

Every ``POST``/``PUT`` must say ``Content-Type: application/json`` (415 otherwise: a cross-site form
cannot post to the server), and its body is valid JSON (400) under the size limit (413,
:class:`~sgbot.gui.guard.Guard`).  Refusals are ``{"error": message, ...}`` with a 4xx status; an
unexpected failure is a 500 with its one-line message, the traceback only in the server's log.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from sgbot.gui.errors import BadRequest, GuiError
from sgbot.gui.guard import DEFAULT_MAX_BODY, Guard
from sgbot.gui.session import Session

__all__ = ["create_app", "STATIC"]

#: The page's files (shipped in the package).
STATIC = Path(__file__).resolve().parent / "static"

_LOG = logging.getLogger("sgbot.gui")

_NO_BODY = object()


class _UnsupportedType(GuiError):
    status = 415


async def _json_body(request: Request, *, optional: bool = False) -> Any:
    """The request's JSON (``_NO_BODY`` for an empty optional body); 415 / 400 otherwise."""
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind != "application/json":
        raise _UnsupportedType(f"Content-Type: expected application/json, got {kind or 'none'!r}")
    raw = await request.body()
    if not raw.strip():
        if optional:
            return _NO_BODY
        raise BadRequest("body: expected a JSON document, got nothing")
    try:
        return json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadRequest(f"body: not valid JSON ({exc})") from None


def _answer(value: Any, status: int = 200) -> Response:
    if isinstance(value, Response):
        return value
    if isinstance(value, bytes):
        return Response(value, status_code=status, media_type="image/png")
    return JSONResponse(value, status_code=status)


def _endpoint(call: Callable[..., Any], *, body: str = "none", status: int = 200) -> Callable[[Request], Any]:
    """An async endpoint: the body read as ``body`` (``none``, ``json``, ``optional``: JSON or empty),
    ``call(body?, **path params)`` run in a worker thread, its JSON or PNG answered."""

    async def endpoint(request: Request) -> Response:
        try:
            args: list[Any] = []
            if body != "none":
                data = await _json_body(request, optional=body == "optional")
                args.append(None if data is _NO_BODY else data)
            elif request.method in ("POST", "PUT"):
                await _json_body(request, optional=True)  # the content type is checked even without a body
            return _answer(await run_in_threadpool(call, *args, **request.path_params), status)
        except GuiError as exc:
            return JSONResponse(exc.body(), status_code=exc.status)
        except (ValueError, OSError) as exc:
            return JSONResponse({"error": str(exc)}, status_code=400)
        except Exception as exc:  # never a traceback to the page
            _LOG.exception("sgbot gui: %s %s failed", request.method, request.url.path)
            return JSONResponse({"error": f"internal error ({type(exc).__name__}): {exc}"}, status_code=500)

    return endpoint


async def _http_error(request: Request, exc: Exception) -> Response:
    """Starlette's own 404 / 405 as JSON under ``/api/``."""
    code = getattr(exc, "status_code", 500)
    detail = getattr(exc, "detail", "error")
    if request.url.path.startswith("/api/"):
        if code == 404:
            detail = f"no such endpoint: {request.url.path}"
        elif code == 405:
            detail = f"{request.method} is not allowed on {request.url.path}"
        return JSONResponse({"error": detail}, status_code=code)
    return Response(str(detail), status_code=code, media_type="text/plain")


def _routes(session: Session) -> list[Any]:
    s = session

    async def unknown(request: Request) -> Response:
        return JSONResponse(
            {"error": f"no such endpoint: {request.method} {request.url.path}"}, status_code=404
        )

    async def index(request: Request) -> Response:
        return FileResponse(STATIC / "index.html", media_type="text/html")

    def download() -> Response:
        headers = {"content-disposition": f'attachment; filename="{s.scene.name}_goal.json"'}
        return Response(s.graph_json(), media_type="application/json", headers=headers)

    def plan_download() -> Response:
        headers = {"content-disposition": 'attachment; filename="plan.json"'}
        return Response(s.plan_json(), media_type="application/json", headers=headers)

    def job(name: str, view: Callable[[], Any]) -> list[Route]:
        return [
            Route(f"/api/{name}", _endpoint(view), methods=["GET"]),
            Route(f"/api/{name}", _endpoint(lambda: s.start(name), status=202), methods=["POST"]),
        ]

    return [
        Route("/", index),
        Mount("/static", app=StaticFiles(directory=STATIC), name="static"),
        Route("/api/scene", _endpoint(s.scene_info)),
        Route("/api/observation.png", _endpoint(s.observation_png)),
        Route("/api/observation/{view:int}.png", _endpoint(s.view_png)),
        Route("/api/graph", _endpoint(s.graph_view), methods=["GET"]),
        Route("/api/graph", _endpoint(s.put_graph, body="json"), methods=["PUT"]),
        Route("/api/graph/edit", _endpoint(s.edit, body="json"), methods=["POST"]),
        Route("/api/graph/undo", _endpoint(s.undo), methods=["POST"]),
        Route("/api/graph/redo", _endpoint(s.redo), methods=["POST"]),
        Route("/api/graph/reset", _endpoint(s.reset), methods=["POST"]),
        Route("/api/graph/save", _endpoint(s.save, body="json"), methods=["POST"]),
        Route("/api/graph/load", _endpoint(s.load, body="json"), methods=["POST"]),
        Route("/api/graph.json", _endpoint(download)),
        Route("/api/graph.png", _endpoint(s.graph_png)),
        Route("/api/validate", _endpoint(s.validate, body="optional"), methods=["POST"]),
        Route("/api/files", _endpoint(s.files)),
        *job("imagine", s.imagine_view),
        *job("rearrange", s.rearrange_view),
        Route("/api/rearrange/step/{index:int}.png", _endpoint(s.step_png)),
        Route("/api/rearrange/plan.json", _endpoint(plan_download)),
        Route("/api/rearrange/{name}.png", _endpoint(s.picture_png)),
        Route("/api/{rest:path}", unknown, methods=["GET", "POST", "PUT", "DELETE", "PATCH"]),
    ]


def create_app(
    session: Session, *, max_body: int = DEFAULT_MAX_BODY, allowed_hosts: list[str] | None = None
) -> Any:
    """The ASGI app of ``session`` (module docstring): the routes inside :class:`Guard`
    (``max_body`` bytes); ``allowed_hosts``: the ``Host`` names accepted (``None``: any; the command
    line passes the bound address, which keeps other sites' pages from reaching it by DNS rebinding)."""
    middleware = [Middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts)] if allowed_hosts else []
    app = Starlette(
        routes=_routes(session),
        middleware=middleware,
        exception_handlers={HTTPException: _http_error},
    )
    app.state.session = session
    return Guard(app, max_body=max_body)

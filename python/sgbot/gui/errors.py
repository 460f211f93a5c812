"""The errors of the goal-graph editor's server, each with the HTTP status it is answered with.

Every refusal is a :class:`GuiError` (a ``ValueError``, so the command line's error wrapper reads it as
bad input too) carrying ``status`` and a ``detail`` dict that goes into the JSON answer beside the
message (``{"error": message, **detail}``): the validator's issues, the edge that was refused, ...
"""

from __future__ import annotations

from typing import Any

__all__ = ["GuiError", "BadRequest", "NotFound", "Conflict", "Refused", "TooLarge"]


class GuiError(ValueError):
    """A request the server answers with ``status`` and ``{"error": message, **detail}``."""

    status = 400

    def __init__(self, message: str, **detail: Any) -> None:
        super().__init__(message)
        self.message = message
        self.detail = detail

    def body(self) -> dict[str, Any]:
        """The JSON answer."""
        return {"error": self.message, **self.detail}


class BadRequest(GuiError):
    """Malformed JSON, a wrong shape, an unknown key, relation or operation (400)."""

    status = 400


class NotFound(GuiError):
    """An id that names no node or edge of the goal graph or the observation, or a missing file (404)."""

    status = 404


class Conflict(GuiError):
    """The request does not fit the state: nothing to undo, a job already running (409)."""

    status = 409


class Refused(GuiError):
    """An edit the validator refuses (a contradiction): the graph is unchanged (422)."""

    status = 422


class TooLarge(GuiError):
    """A request body over the size limit (413)."""

    status = 413

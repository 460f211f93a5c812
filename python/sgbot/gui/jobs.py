"""One worker thread for the server's long work, so that requests answer at once.

:class:`Worker` runs one job at a time (imagining or rearranging: both drive the same pipeline); a
second start while one runs is refused with :class:`~sgbot.gui.errors.Conflict` (409) naming what
runs.  Each job keeps its state for the page to poll: ``idle`` -> ``running`` -> ``done`` or
``failed``, the progress messages so far, the times, and the error message of a failure (bad input
or a missing model: its message; anything else: its type and message, the traceback only in the
server's log).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from sgbot.gui.errors import Conflict

__all__ = ["Worker", "JOBS"]

#: The jobs the page can start.
JOBS = ("imagine", "rearrange")

_LOG = logging.getLogger("sgbot.gui")

#: The most progress messages kept per job (the page shows the last ones).
MAX_MESSAGES = 200


class _State:
    def __init__(self, name: str) -> None:
        self.name = name
        self.state = "idle"
        self.messages: list[str] = []
        self.started: float | None = None
        self.finished: float | None = None
        self.error: str | None = None
        self.status: int | None = None
        self.runs = 0

    def snapshot(self) -> dict[str, Any]:
        end = self.finished if self.finished is not None else time.time()
        return {
            "name": self.name,
            "state": self.state,
            "messages": list(self.messages[-20:]),
            "message": self.messages[-1] if self.messages else "",
            "seconds": None if self.started is None else round(end - self.started, 3),
            "error": self.error,
            "status": self.status,
            "runs": self.runs,
        }


class Worker:
    """Runs the jobs of :data:`JOBS` one at a time in a background thread (module docstring)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._states = {name: _State(name) for name in JOBS}
        self._thread: threading.Thread | None = None
        self._running: str | None = None

    def snapshot(self, name: str) -> dict[str, Any]:
        """The state of job ``name`` (a copy)."""
        with self._lock:
            return self._states[name].snapshot()

    @property
    def running(self) -> str | None:
        """The name of the running job, or ``None``."""
        with self._lock:
            return self._running

    def start(self, name: str, work: Callable[[Callable[[str], None]], Any]) -> dict[str, Any]:
        """Start ``work(report)`` as job ``name``; :class:`Conflict` while any job runs."""
        if name not in self._states:
            raise ValueError(f"name: expected one of {', '.join(JOBS)}, got {name!r}")
        with self._lock:
            if self._running is not None:
                what = "rearranging" if self._running == "rearrange" else "imagining"
                raise Conflict(
                    f"{name}: the table is busy {what} (started {self._states[self._running].snapshot()['seconds']} s "
                    "ago); wait until it is done",
                    running=self._running,
                )
            state = self._states[name]
            state.state, state.messages, state.error, state.status = "running", [], None, None
            state.started, state.finished = time.time(), None
            state.runs += 1
            self._running = name
            self._thread = threading.Thread(
                target=self._run, args=(state, work), name=f"sgbot-gui-{name}", daemon=True
            )
            self._thread.start()
            return state.snapshot()

    def _report(self, state: _State, message: str) -> None:
        with self._lock:
            state.messages.append(str(message))
            del state.messages[: max(0, len(state.messages) - MAX_MESSAGES)]

    def _run(self, state: _State, work: Callable[[Callable[[str], None]], Any]) -> None:
        try:
            work(lambda message: self._report(state, message))
            outcome, error, status = "done", None, None
        except Exception as exc:  # the page gets the message; the log gets the traceback
            status = getattr(exc, "status", None)
            if isinstance(exc, (ValueError, OSError, RuntimeError)):
                error = str(exc) or type(exc).__name__
            else:
                error = f"{type(exc).__name__}: {exc}"
            _LOG.exception("sgbot gui: %s failed", state.name)
            outcome = "failed"
        with self._lock:
            state.state, state.error, state.status = outcome, error, status
            state.finished = time.time()
            self._running = None

    def wait(self, timeout: float = 60.0) -> bool:
        """Wait for the running job (if any) to end; ``False`` on timeout.  For tests and shutdown."""
        thread = self._thread
        if thread is None:
            return True
        thread.join(timeout)
        return not thread.is_alive()

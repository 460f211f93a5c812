"""Serve the page: uvicorn on one address, a warning when it is not this machine only, the browser.

:func:`serve` blocks until the server stops (Ctrl-C).  The default address is ``127.0.0.1``: only
this machine reaches it.  Any other ``host`` (``0.0.0.0``, a LAN address) lets every machine that
can reach it edit the goal and drive the simulator; :func:`serve` says so on stderr first.
"""

from __future__ import annotations

import sys
import threading
import webbrowser
from typing import Any

__all__ = ["LOCAL_HOSTS", "serve", "page_url", "allowed_hosts"]

#: Addresses that only this machine reaches.
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


def page_url(host: str, port: int) -> str:
    """The page's address as a browser writes it."""
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    shown = f"[{shown}]" if ":" in shown else shown
    return f"http://{shown}:{port}/"


def allowed_hosts(host: str) -> list[str] | None:
    """``Host`` header names the app accepts: the local names for a local address, else any."""
    return ["127.0.0.1", "localhost", "[::1]"] if host in LOCAL_HOSTS else None


def serve(
    app: Any,
    *,
    host: str = "127.0.0.1",
    port: int = 8000,
    open_browser: bool = True,
    log_level: str = "warning",
) -> None:
    """Run ``app`` (:func:`sgbot.gui.api.create_app`) with uvicorn until interrupted."""
    import uvicorn  # deferred: the server library loads only when serving

    if not 0 < int(port) < 65536:
        raise ValueError(f"port: expected 1..65535, got {port}")
    if host not in LOCAL_HOSTS:
        print(
            f"sgbot gui: warning: serving on {host}, not only this machine: anyone who can reach "
            f"{host}:{port} can edit the goal graph, write graphs into the working folder and run the simulator",
            file=sys.stderr,
        )
    url = page_url(host, port)
    print(f"sgbot gui: open {url}  (Ctrl-C stops the server)", flush=True)
    if open_browser:
        threading.Timer(1.0, lambda: webbrowser.open(url)).start()
    uvicorn.run(app, host=host, port=int(port), log_level=log_level)

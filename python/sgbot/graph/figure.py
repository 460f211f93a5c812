"""Matplotlib plumbing shared by the drawings: the Agg backend (no screen), text colours, atomic saves.

matplotlib is imported only when a drawing is made (it is heavy and optional for the rest of
:mod:`sgbot.graph`).
"""

from __future__ import annotations

import os
from typing import Any

from sgbot.base.files import atomic_savefig

__all__ = ["pyplot", "text_colour", "save_figure"]


def pyplot() -> Any:
    """``matplotlib.pyplot`` with the Agg backend (PNG, no screen)."""
    import matplotlib  # deferred: loads matplotlib

    if matplotlib.get_backend().lower() != "agg":
        try:
            matplotlib.use("Agg", force=True)
        except Exception:  # pragma: no cover - backend already fixed by the host program
            pass
    import matplotlib.pyplot as plt  # deferred: loads matplotlib

    return plt


def text_colour(hex_colour: str) -> str:
    """``"black"`` or ``"white"``, whichever reads better on the background ``hex_colour`` (``#rrggbb``)."""
    h = hex_colour.lstrip("#")
    r, g, b = (int(h[i : i + 2], 16) / 255 for i in (0, 2, 4))
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.55 else "white"


def save_figure(fig: Any, path: str | os.PathLike[str]) -> None:
    """Write ``fig`` as a PNG to ``path`` atomically (the folder must exist), then close it."""
    try:
        atomic_savefig(fig, path, make_parents=False)
    finally:
        pyplot().close(fig)

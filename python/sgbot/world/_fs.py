"""File helpers shared by the world and the dataset code: atomic writes (:mod:`sgbot._atomic`) and
the user cache folder."""

from __future__ import annotations

import os
from pathlib import Path

from sgbot._atomic import atomic_write_bytes

__all__ = ["atomic_write_bytes", "cache_dir"]


def cache_dir(sub: str = "") -> Path:
    """The user cache folder for generated files (collision meshes, V-HACD results):
    ``$SGBOT_CACHE`` if set, else ``$XDG_CACHE_HOME/sgbot`` or ``~/.cache/sgbot``; ``sub`` is a
    subfolder.  Created on demand."""
    root = os.environ.get("SGBOT_CACHE")
    if not root:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(base, "sgbot")
    p = Path(root) / sub if sub else Path(root)
    p.mkdir(parents=True, exist_ok=True)
    return p

"""File helpers shared by the world and the dataset code: atomic writes and the user cache folder."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["atomic_write_bytes", "cache_dir"]


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and an atomic rename,
    so that readers (and concurrent writers of the same content) never see a partial file.

    Raises:
        ValueError: naming the path when its folder cannot be written.
    """
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    except OSError as exc:
        raise ValueError(f"path: cannot write into {str(p.parent)!r}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; written files are for everyone to read
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return p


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

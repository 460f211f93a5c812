"""File names the page may save to and load from: plain names inside the server's working folder.

A request names a file, never a path: :func:`working_file` accepts ``[A-Za-z0-9_][A-Za-z0-9_.-]*``
with the wanted suffix (``goal.json``), at most :data:`MAX_NAME` characters, and answers
:class:`~sgbot.gui.errors.BadRequest` for anything else (separators, ``..``, absolute paths, NUL,
other suffixes) or for a name whose file resolves outside the folder (a symbolic link out of it).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from sgbot.gui.errors import BadRequest, NotFound

__all__ = ["MAX_NAME", "working_file", "saved_graphs", "ensure_folder"]

#: The longest file name accepted.
MAX_NAME = 80

_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


def working_file(folder: Path, name: Any, suffix: str, *, exists: bool = False) -> Path:
    """``folder / name`` after the checks of the module docstring; ``exists``: it must be a file."""
    if not isinstance(name, str):
        raise BadRequest(f"name: expected a file name (a string), got {type(name).__name__}")
    if len(name) > MAX_NAME or not _NAME.fullmatch(name) or ".." in name or not name.endswith(suffix):
        raise BadRequest(
            f"name: {name[:MAX_NAME]!r} is not a plain file name ending in {suffix} (letters, digits, '_', '-', '.'; "
            f"at most {MAX_NAME} characters; no folders): files are saved in and loaded from the working folder only"
        )
    root = folder.resolve()
    path = root / name
    if path.resolve().parent != root:
        raise BadRequest(f"name: {name!r} leads outside the working folder")
    if exists and not path.is_file():
        raise NotFound(f"name: no file {name!r} in the working folder")
    return path


def saved_graphs(folder: Path) -> list[dict[str, Any]]:
    """``[{name, bytes, modified}]`` of the ``.json`` files directly in ``folder`` (newest first)."""
    root = folder.resolve()
    found = []
    for path in root.glob("*.json"):
        if path.is_file() and path.resolve().parent == root and _NAME.fullmatch(path.name):
            st = path.stat()
            found.append({"name": path.name, "bytes": st.st_size, "modified": st.st_mtime})
    return sorted(found, key=lambda f: (-f["modified"], f["name"]))


def ensure_folder(folder: str | os.PathLike[str]) -> Path:
    """The working folder, created, resolved; ``ValueError`` when it is not a folder."""
    path = Path(folder)
    if path.exists() and not path.is_dir():
        raise ValueError(f"out: {str(path)!r} exists and is not a folder")
    path.mkdir(parents=True, exist_ok=True)
    return path.resolve()

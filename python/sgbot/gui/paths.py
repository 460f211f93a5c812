"""File names the page may save to and load from: plain names inside the server's working folder.

A request names a file, never a path: :func:`working_file` accepts ``[A-Za-z0-9_][A-Za-z0-9_.-]*``
with the wanted suffix (``goal.json``), at most :data:`MAX_NAME` characters, and answers
:class:`~sgbot.gui.errors.BadRequest` for anything else (separators, ``..``, absolute paths, NUL,
other suffixes) or for a name whose file resolves outside the folder (a symbolic link out of it).
The move plan of a table from files is written there too, under the fixed names :data:`PLAN_JSON`
and :data:`PLAN_PNG`, which :func:`graph_file` keeps goal graphs from taking.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from sgbot.gui.errors import BadRequest, NotFound

__all__ = ["MAX_NAME", "PLAN_JSON", "PLAN_PNG", "working_file", "graph_file", "saved_graphs", "ensure_folder"]

#: The longest file name accepted.
MAX_NAME = 80

#: The move plan's files in the working folder (``sgbot plan``'s names).
PLAN_JSON, PLAN_PNG = "plan.json", "plan.png"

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


def graph_file(folder: Path, name: Any, *, exists: bool = False) -> Path:
    """A goal graph's file (:func:`working_file` with ``.json``); the move plan's name is refused
    (saving a graph as ``plan.json`` would overwrite the plan and its picture)."""
    path = working_file(folder, name, ".json", exists=False)
    if path.name == PLAN_JSON:
        raise BadRequest(f"name: {PLAN_JSON!r} is the move plan's file; choose another name for a goal graph")
    if exists and not path.is_file():
        raise NotFound(f"name: no file {name!r} in the working folder")
    return path


def saved_graphs(folder: Path) -> list[dict[str, Any]]:
    """``[{name, bytes, modified}]`` of the ``.json`` files directly in ``folder`` (newest first),
    the move plan's :data:`PLAN_JSON` left out."""
    root = folder.resolve()
    found = []
    for path in root.glob("*.json"):
        if path.name == PLAN_JSON:
            continue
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

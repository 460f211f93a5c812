"""Files: atomic writes, JSON reads and the user cache folder.

Every part that writes results (graphs, datasets, checkpoints, reports, figures) writes through
:func:`atomic_write` or its byte, text and figure forms, so readers, and a run killed half-way,
never see a partial file; ``durable=True`` adds an ``fsync`` (checkpoints); ``make_parents=False``
refuses a missing folder.  :func:`read_json` reads a JSON file with one-line errors.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

__all__ = [
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_savefig",
    "read_bytes",
    "read_json",
    "update_json",
    "cache_dir",
]


def atomic_write(
    path: str | os.PathLike[str],
    write: Callable[[IO[bytes]], Any],
    *,
    make_parents: bool = True,
    durable: bool = False,
) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path``, then rename it over ``path``.

    Args:
        path: the file to write.
        write: writes the content into the binary file object it is given.
        make_parents: create missing folders; when ``False`` a missing folder is a ``ValueError``.
        durable: ``fsync`` before the rename (checkpoints: survive a power cut, not only a kill).

    Raises:
        ValueError: naming the folder when it does not exist (``make_parents=False``) or cannot be
            written.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    try:
        if make_parents:
            parent.mkdir(parents=True, exist_ok=True)
        elif not parent.is_dir():
            raise ValueError(f"path: folder {str(parent)!r} does not exist")
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise ValueError(f"path: cannot write into {str(parent)!r}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; written files are for everyone to read
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return p


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, **kwargs: Any) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(data), **kwargs)


def atomic_write_text(path: str | os.PathLike[str], text: str, **kwargs: Any) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(text.encode("utf-8")), **kwargs)


def atomic_savefig(fig: Any, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Save a matplotlib figure as PNG at ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fig.savefig(fh, format="png"), **kwargs)


def read_bytes(path: str | os.PathLike[str], *, argument: str = "path") -> bytes:
    """The bytes of the file ``path``.

    Raises:
        ValueError: naming ``argument`` and the file when it cannot be read.
    """
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError as exc:
        raise ValueError(f"{argument}: cannot read {str(path)!r}: {exc.strerror or exc}") from None


def read_json(path: str | os.PathLike[str], *, argument: str = "path") -> Any:
    """The JSON document in ``path``.

    Raises:
        ValueError: naming ``argument`` and the file when it cannot be read or is not valid JSON.
    """
    p = Path(path)
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"{argument}: cannot read {str(p)!r}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{argument}: {str(p)!r} is not valid JSON: {exc}") from None


def update_json(path: str | os.PathLike[str], entries: Any, *, argument: str = "path") -> Path:
    """Set the top-level keys ``entries`` (a mapping) of the JSON object in ``path``, keeping every
    other key (a missing file starts empty); written atomically, indented as the shipped files are.

    Several tools share one file this way (``python/sgbot/weights/recipe.json`` holds the recipe of
    every shipped model, each tool writing its own keys).

    Raises:
        ValueError: naming ``argument`` when the file is not valid JSON or not an object.
    """
    p = Path(path)
    doc = read_json(p, argument=argument) if p.is_file() else {}
    if not isinstance(doc, dict):
        raise ValueError(f"{argument}: {str(p)!r} holds a JSON {type(doc).__name__}, expected an object")
    doc.update(dict(entries))
    return atomic_write_text(p, json.dumps(doc, indent=2, default=str))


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

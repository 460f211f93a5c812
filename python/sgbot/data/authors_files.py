"""The file formats of the authors' released SG-Bot layout (see :mod:`sgbot.data.authors`):
scene names, depth pickles (numpy arrays only), column-major matrices with the mesh scale, and
scene OBJs with one group per object.
"""

from __future__ import annotations

import io
import math
import os
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.sim.meshes import MeshData

__all__ = ["parse_scene_name", "safe_unpickle", "column_major_matrix", "without_scale", "read_obj_groups"]


_NAME = re.compile(
    r"^(?P<prefix>(?P<table>[^_]+)_(?P<sid>\d+)_(?P<n>\d+)_(?P<tag>scene-[A-Za-z]+-[A-Za-z]+-[A-Za-z]+))"
    r"(?P<state>(_type-[A-Za-z]+-[A-Za-z]+-[A-Za-z]+)?_goal|_mid)?$"
)


def parse_scene_name(name: str) -> dict[str, Any] | None:
    """The parts of an authors' scene name (``prefix``, ``table``, ``scene_number``,
    ``num_objects``, ``tag``, ``state`` = ``initial``/``mid``/``goal``), or None."""
    m = _NAME.match(name)
    if not m:
        return None
    st = m.group("state") or ""
    state = "goal" if st.endswith("_goal") else ("mid" if st == "_mid" else "initial")
    return {
        "prefix": m.group("prefix"),
        "table": m.group("table"),
        "scene_number": int(m.group("sid")),
        "num_objects": int(m.group("n")),
        "tag": m.group("tag"),
        "state": state,
        "suffix": st,
    }


class _NumpyOnly(pickle.Unpickler):
    """Unpickles numpy arrays and plain containers only (a depth ``.pkl`` needs no more)."""

    _ALLOWED = {
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
        ("numpy.core.multiarray", "scalar"),
        ("numpy._core.multiarray", "scalar"),
        ("builtins", "list"),
        ("builtins", "dict"),
        ("builtins", "tuple"),
        ("_codecs", "encode"),
    }

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in self._ALLOWED:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refusing to load {module}.{name} (only numpy arrays are allowed)")


def safe_unpickle(path: str | os.PathLike[str]) -> Any:
    """Load a pickle that may hold only numpy arrays and plain containers.

    Raises:
        ValueError: naming the file when it cannot be read or holds anything else.
    """
    try:
        with open(path, "rb") as fh:
            return _NumpyOnly(io.BytesIO(fh.read())).load()
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError) as exc:
        raise ValueError(f"path: cannot read {str(path)!r}: {exc}") from None


def column_major_matrix(value: Any, where: str) -> np.ndarray:
    """A 4x4 matrix stored column-major (16 numbers), as a row-major array."""
    M = np.asarray(value, dtype=np.float64)
    if M.size != 16 or not np.all(np.isfinite(M)):
        raise ValueError(f"{where}: expected a 4x4 matrix, got {np.shape(value)}")
    return M.reshape(4, 4).T  # stored column-major


def without_scale(M: np.ndarray) -> np.ndarray:
    """A ``local_to_world_matrix`` with its mesh scale (Frobenius norm / sqrt 3) removed."""
    T = M.copy()
    s = np.linalg.norm(T[:3, :3], ord="fro") / math.sqrt(3.0)
    if s <= 0:
        raise ValueError("local_to_world_matrix: the rotation part is zero")
    T[:3, :3] /= s
    T[3] = [0.0, 0.0, 0.0, 1.0]
    return T


def read_obj_groups(path: Path) -> dict[str, MeshData]:
    """``{object name: mesh}`` of a scene OBJ with one ``o`` group per object (global vertex
    numbering, as OBJ files have)."""
    verts: list[list[float]] = []
    faces: dict[str, list[list[int]]] = {}
    first: dict[str, int] = {}
    current = None
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ValueError(f"path: cannot read {str(path)!r}: {exc.strerror or exc}") from None
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] in ("o", "g") and len(parts) > 1:
            current = " ".join(parts[1:])
            faces.setdefault(current, [])
            first.setdefault(current, len(verts))
        elif parts[0] == "v" and len(parts) >= 4:
            verts.append([float(x) for x in parts[1:4]])
        elif parts[0] == "f" and current is not None:
            idx = [int(p.split("/")[0]) for p in parts[1:]]
            idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
            for k in range(1, len(idx) - 1):  # fan-triangulate polygons
                faces[current].append([idx[0], idx[k], idx[k + 1]])
    V = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
    out = {}
    for name, f in faces.items():
        F = np.asarray(f, dtype=np.int64).reshape(-1, 3)
        if len(F) == 0:
            continue
        used = np.unique(F)
        remap = -np.ones(len(V), dtype=np.int64)
        remap[used] = np.arange(len(used))
        out[name] = MeshData(V[used], remap[F])
    return out

"""Edit operations from text: a JSON patch (file or decoded), and the command line's ``--add-node``.

A patch is a list (or ``{"ops": [...]}``) of objects::

    [{"op": "set", "edge": "fork right of plate"},
     {"op": "add", "edge": [2, "close by", 5]},
     {"op": "remove", "edge": {"subject": 2, "relation": "left", "object": 5}},
     {"op": "add_node", "class": "cup", "id": 9, "attributes": {"name": "cup_9"}},
     {"op": "remove_node", "node": "box"},
     {"op": "set_class", "node": 3, "class": "teaspoon"}]

An ``edge`` is a phrase (:mod:`sgbot.graph.phrases`), ``[subject, relation, object]``, the authors'
``[s, o, rel id, name]`` row or ``{subject, relation, object}``; the operations are
:class:`~sgbot.graph.edit.EditOp` (applied by :func:`~sgbot.graph.edit.apply_edits`).
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sgbot.base import vocab
from sgbot.base.checks import as_int_or_none
from sgbot.base.files import read_json
from sgbot.graph.edit import EditOp

__all__ = ["parse_patch", "load_patch", "add_node_op"]


def _patch_edge(op: Mapping[str, Any], kind: str, loc: str) -> EditOp:
    e = op.get("edge")
    if isinstance(e, str):
        return EditOp(kind, phrase=e)
    if isinstance(e, list) and len(e) == 3:
        return EditOp(kind, subject=e[0], relation=e[1], object=e[2])
    if isinstance(e, list) and len(e) == 4:  # the authors' [s, o, rel id, name] row
        if vocab.relation_id(e[2], argument=f"{loc}.edge[2]") != vocab.relation_id(
            e[3], argument=f"{loc}.edge[3]"
        ):
            raise ValueError(f"{loc}.edge: relation id {e[2]!r} disagrees with name {e[3]!r}")
        return EditOp(kind, subject=e[0], relation=e[2], object=e[1])
    if isinstance(e, Mapping) and set(e) == {"subject", "relation", "object"}:
        return EditOp(kind, subject=e["subject"], relation=e["relation"], object=e["object"])
    raise ValueError(
        f"{loc}.edge: expected a phrase, [subject, relation, object], [s, o, rel id, name] or "
        f"{{subject, relation, object}}, got {e!r}"
    )


def parse_patch(data: Any, *, where: str = "patch") -> list[EditOp]:
    """Edit operations from a JSON patch (see the module docstring)."""
    if isinstance(data, Mapping):
        if set(data) != {"ops"}:
            raise ValueError(f'{where}: expected a list of operations or {{"ops": [...]}}')
        data = data["ops"]
    if not isinstance(data, list):
        raise ValueError(f"{where}: expected a list of operations, got {type(data).__name__}")
    ops: list[EditOp] = []
    allowed = {
        "set": {"op", "edge"},
        "add": {"op", "edge"},
        "remove": {"op", "edge", "node"},
        "add_node": {"op", "class", "id", "attributes"},
        "remove_node": {"op", "node"},
        "set_class": {"op", "node", "class"},
    }
    for i, op in enumerate(data):
        loc = f"{where}[{i}]"
        if not isinstance(op, Mapping) or "op" not in op:
            raise ValueError(f"{loc}: expected an object with an 'op' key, got {op!r}")
        kind = op["op"]
        if kind not in allowed:
            raise ValueError(f"{loc}.op: unknown operation {kind!r} (known: {', '.join(allowed)})")
        extra = set(op) - allowed[kind]
        if extra:
            raise ValueError(f"{loc}: unknown keys {sorted(extra)} for op {kind!r}")
        if kind in ("set", "add") or (kind == "remove" and "edge" in op):
            ops.append(_patch_edge(op, kind, loc))
        elif kind == "remove":
            ops.append(EditOp("remove_node", node=op.get("node")))
        elif kind == "add_node":
            nid = op.get("id")
            as_int_or_none(nid, f"{loc}.id")
            attrs = op.get("attributes", {})
            if not isinstance(attrs, Mapping):
                raise ValueError(f"{loc}.attributes: expected an object")
            ops.append(EditOp("add_node", cls=op.get("class"), node_id=nid, attributes=dict(attrs)))
        elif kind == "remove_node":
            ops.append(EditOp("remove_node", node=op.get("node")))
        else:
            ops.append(EditOp("set_class", node=op.get("node"), cls=op.get("class")))
    return ops


def load_patch(path: str | os.PathLike[str]) -> list[EditOp]:
    """Read a JSON patch file."""
    return parse_patch(read_json(path, argument="patch"), where=str(Path(path)))


def add_node_op(text: str) -> EditOp:
    """``"cup"``, ``"cup=7"``, ``"cup:7"`` or ``"cup 7"`` -> an ``add_node`` op."""
    m = re.fullmatch(r"\s*([A-Za-z_ ]+?)\s*(?:[=: ]\s*(\d+))?\s*", text or "")
    if not m:
        raise ValueError(f"add-node: expected CLASS or CLASS=ID, got {text!r}")
    return EditOp("add_node", cls=m.group(1), node_id=int(m.group(2)) if m.group(2) else None)

"""The JSON document of a scene graph, in the 3DSSG-style layout of the authors' dataset.

One graph is one JSON object::

    {
      "scene_id": "table1_0003_goal",                 # optional
      "objects": {"0": "plate", "1": "fork"},         # node id (as a string) -> class, node order
      "relationships": [[1, 0, 1, "left"]],           # [subject id, object id, relation id, name]
      "attributes": {"1": {"name": "fork_1"}},        # optional, per-node attributes
      "meta": {"source": "commonsense"}               # optional, graph-level metadata
    }

This is the per-scene record of the authors' ``relationships_{split}.json`` (which holds many of
them under ``"scans"``; :func:`sgbot.graph.load_graphs` / :func:`sgbot.graph.save_graphs` read and
write that file).  The ``_in_scene_`` edges to the root are implicit, as in the authors' files.
Unknown top-level keys are kept (:attr:`GraphParts.extra`, then ``SceneGraph.extra``) and written
back, so a load/save round trip is lossless.  Relationship rows with three entries ``[s, o, rel_id]``
are accepted; a relation name that disagrees with its id is an error.

This module turns documents into the parts of a graph and back; :meth:`SceneGraph.from_dict
<sgbot.graph.core.SceneGraph.from_dict>` and :meth:`~sgbot.graph.core.SceneGraph.to_dict` build on it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

from sgbot.base import vocab
from sgbot.graph.elements import Edge, GraphError, Issue, Node

__all__ = ["GraphParts", "graph_document", "parse_document", "decode_document", "format_json"]

_KNOWN_KEYS = {"scene_id", "objects", "relationships", "attributes", "meta"}


class GraphParts(NamedTuple):
    """What a document holds: nodes and edges in document order, ``scene_id``, ``meta`` and the
    unknown top-level keys (``extra``)."""

    nodes: list[Node]
    edges: list[Edge]
    scene_id: str | None
    meta: Mapping[str, Any]
    extra: dict[str, Any]


def graph_document(
    scene_id: str | None,
    nodes: Iterable[Node],
    edges: Iterable[Edge],
    meta: Mapping[str, Any],
    extra: Mapping[str, Any],
) -> dict[str, Any]:
    """The JSON object of one graph (see the module docstring)."""
    nodes = list(nodes)
    out: dict[str, Any] = {}
    if scene_id is not None:
        out["scene_id"] = scene_id
    out["objects"] = {str(n.id): n.cls for n in nodes}
    out["relationships"] = [[e.subject, e.object, e.relation, e.name] for e in edges]
    attrs = {str(n.id): dict(n.attributes) for n in nodes if n.attributes}
    if attrs:
        out["attributes"] = attrs
    if meta:
        out["meta"] = dict(meta)
    for k, v in extra.items():
        out[k] = v
    return out


def _parse_id(key: Any, where: str, issues: list[Issue]) -> int | None:
    if isinstance(key, bool):
        issues.append(Issue("bad_node", f"{where}: node id {key!r} is not an integer"))
        return None
    if isinstance(key, int):
        if key < 0:
            issues.append(Issue("bad_node", f"{where}: node id {key!r} is negative"))
            return None
        return key
    if isinstance(key, str) and key.strip().lstrip("+").isdigit():
        return int(key)
    issues.append(Issue("bad_node", f"{where}: node id {key!r} is not an integer >= 0"))
    return None


def _parse_nodes(
    objects: Mapping[Any, Any], attrs: Mapping[Any, Any], where: str, issues: list[Issue]
) -> list[Node]:
    """The nodes of ``objects`` with their ``attributes``; every problem becomes an issue."""
    nodes: list[Node] = []
    seen: set[int] = set()
    for key, cls in objects.items():
        nid = _parse_id(key, f"{where}.objects", issues)
        if nid is None:
            continue
        if nid in seen:
            issues.append(
                Issue("duplicate_node", f"{where}.objects: node id {nid} appears twice", nodes=(nid,))
            )
            continue
        seen.add(nid)
        try:
            node_attrs = attrs.get(str(nid), attrs.get(nid, {})) if isinstance(attrs, Mapping) else {}
            nodes.append(Node(nid, cls, node_attrs))
        except ValueError as exc:
            kind = "unknown_class" if "unknown class" in str(exc) else "bad_node"
            if "'_scene_' is the implicit root" in str(exc):
                kind = "scene_node"
            issues.append(Issue(kind, f"{where}.objects[{key!r}]: {exc}", nodes=(nid,)))
    for key in attrs:
        nid = _parse_id(key, f"{where}.attributes", issues)
        if nid is not None and nid not in seen:
            issues.append(
                Issue("dangling", f"{where}.attributes: node {nid} is not in 'objects'", nodes=(nid,))
            )
    return nodes


def _parse_row(row: Any, loc: str, issues: list[Issue]) -> Edge | None:
    """One ``[subject, object, relation id(, name)]`` row, or ``None`` with its problems as issues."""
    if not isinstance(row, list) or len(row) not in (3, 4):
        issues.append(Issue("bad_edge", f"{loc}: expected [subject, object, relation id, name], got {row!r}"))
        return None
    s = _parse_id(row[0], loc, issues)
    o = _parse_id(row[1], loc, issues)
    rel = row[2]
    try:
        if isinstance(rel, str):
            rid = vocab.relation_id(rel, argument=f"{loc} relation")
        else:
            rid = vocab.relation_id(
                int(rel) if isinstance(rel, int) and not isinstance(rel, bool) else rel,
                argument=f"{loc} relation id",
            )
        if len(row) == 4:
            name_id = vocab.relation_id(row[3], argument=f"{loc} relation name")
            if name_id != rid:
                issues.append(
                    Issue(
                        "relation_mismatch",
                        f"{loc}: relation id {rel!r} ({vocab.RELATIONS[rid]}) disagrees with name {row[3]!r}",
                    )
                )
                return None
    except ValueError as exc:
        issues.append(Issue("unknown_relation", str(exc)))
        return None
    if s is None or o is None:
        return None
    return Edge(s, rid, o)


def _member(
    data: Mapping[str, Any], key: str, default: Any, ok: type, problem: str, issues: list[Issue]
) -> Any:
    """``data[key]`` (``default`` when absent); ``problem`` as an issue and ``default`` when it is no ``ok``."""
    value = data.get(key, default)
    if not isinstance(value, ok):
        issues.append(Issue("bad_document", problem))
        return default
    return value


def parse_document(data: Mapping[str, Any], *, where: str = "graph") -> GraphParts:
    """The parts of one graph object; ``GraphError`` lists every problem found (with its location).

    The structural checks of the graph itself (dangling, self and duplicate edges) are left to
    :class:`~sgbot.graph.core.SceneGraph`.
    """
    if not isinstance(data, Mapping):
        raise GraphError(
            [Issue("bad_document", f"{where}: expected a JSON object, got {type(data).__name__}")]
        )
    issues: list[Issue] = []
    scene_id = data.get("scene_id")
    if scene_id is not None and not isinstance(scene_id, str):
        issues.append(Issue("bad_document", f"{where}.scene_id: expected a string, got {scene_id!r}"))
        scene_id = None
    objects = data.get("objects")
    if objects is None:
        issues.append(Issue("bad_document", f"{where}: missing 'objects' ({{id: class}})"))
        objects = {}
    if not isinstance(objects, Mapping):
        issues.append(
            Issue(
                "bad_document",
                f"{where}.objects: expected an object {{id: class}}, got {type(objects).__name__}",
            )
        )
        objects = {}
    attrs = _member(
        data, "attributes", {}, Mapping, f"{where}.attributes: expected an object {{id: {{...}}}}", issues
    )
    nodes = _parse_nodes(objects, attrs, where, issues)
    rels = _member(
        data,
        "relationships",
        [],
        list,
        f"{where}.relationships: expected a list of [s, o, rel_id, name]",
        issues,
    )
    edges = [
        e
        for i, row in enumerate(rels)
        if (e := _parse_row(row, f"{where}.relationships[{i}]", issues)) is not None
    ]
    meta = _member(data, "meta", {}, Mapping, f"{where}.meta: expected an object", issues)
    extra = {k: v for k, v in data.items() if k not in _KNOWN_KEYS}
    if issues:
        raise GraphError(issues, prefix=f"cannot read {where}")
    return GraphParts(nodes, edges, scene_id, meta, extra)


def decode_document(text: str, *, where: str = "graph") -> tuple[Any, str]:
    """``(graph object, where)`` from the JSON text of one graph.  A ``{"scans": [...]}`` document
    with exactly one scene is accepted too (its location becomes ``where.scans[0]``)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise GraphError([Issue("bad_json", f"{where}: not valid JSON: {exc}")]) from None
    if isinstance(data, Mapping) and "scans" in data and "objects" not in data:
        scans = data["scans"]
        if not isinstance(scans, list) or len(scans) != 1:
            n = len(scans) if isinstance(scans, list) else "?"
            raise GraphError(
                [Issue("bad_document", f"{where}: holds {n} scans; use load_graphs() for several")]
            )
        return scans[0], f"{where}.scans[0]"
    return data, where


_FLAT_LIST = re.compile(r"\[\s*([^\[\]{}]*?)\s*\]", re.S)


def format_json(obj: Any, *, indent: int | None = 2) -> str:
    """``json.dumps`` with lists of scalars (relationship rows, boxes) kept on one line."""
    text = json.dumps(obj, indent=indent, allow_nan=False)
    if indent is None:
        return text + "\n"

    def flat(m: re.Match[str]) -> str:
        inner = m.group(1)
        if not inner:
            return "[]"
        return "[" + re.sub(r",\s*\n\s*", ", ", inner) + "]"

    return _FLAT_LIST.sub(flat, text) + "\n"

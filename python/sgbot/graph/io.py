"""JSON I/O for scene graphs in the 3DSSG-style layout of the authors' dataset.

One graph is one JSON object::

    {
      "scene_id": "table1_0003_goal",                 # optional
      "objects": {"0": "plate", "1": "fork"},         # node id (as a string) -> class, node order
      "relationships": [[1, 0, 1, "left"]],           # [subject id, object id, relation id, name]
      "attributes": {"1": {"name": "fork_1"}},        # optional, per-node attributes
      "meta": {"source": "commonsense"}               # optional, graph-level metadata
    }

This is the per-scene record of the authors' ``relationships_{split}.json`` (which holds many of
them under ``"scans"``; :func:`load_graphs` / :func:`save_graphs` read and write that file).
The ``_in_scene_`` edges to the root are implicit, as in the authors' files.  Unknown top-level
keys are kept in :attr:`SceneGraph.extra` and written back, so a load/save round trip is
lossless.  Relationship rows with three entries ``[s, o, rel_id]`` are accepted; a relation name
that disagrees with its id is an error.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from sgbot.base import files as _atomic
from sgbot.base import vocab
from sgbot.graph.core import Edge, GraphError, Issue, Node, SceneGraph

__all__ = [
    "graph_to_dict",
    "graph_from_dict",
    "dumps",
    "loads",
    "load_graph",
    "save_graph",
    "load_graphs",
    "save_graphs",
    "atomic_write_text",
    "format_json",
]

_KNOWN_KEYS = {"scene_id", "objects", "relationships", "attributes", "meta"}


def graph_to_dict(graph: SceneGraph) -> dict[str, Any]:
    """The JSON object of one graph (see the module docstring)."""
    out: dict[str, Any] = {}
    if graph.scene_id is not None:
        out["scene_id"] = graph.scene_id
    out["objects"] = {str(n.id): n.cls for n in graph.nodes}
    out["relationships"] = [[e.subject, e.object, e.relation, e.name] for e in graph.edges]
    attrs = {str(n.id): dict(n.attributes) for n in graph.nodes if n.attributes}
    if attrs:
        out["attributes"] = attrs
    if graph.meta:
        out["meta"] = dict(graph.meta)
    for k, v in graph.extra.items():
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


def graph_from_dict(data: Mapping[str, Any], *, where: str = "graph") -> SceneGraph:
    """Parse one graph object; ``GraphError`` lists every problem found (with its location)."""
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
    attrs = data.get("attributes", {})
    if not isinstance(attrs, Mapping):
        issues.append(Issue("bad_document", f"{where}.attributes: expected an object {{id: {{...}}}}"))
        attrs = {}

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

    edges: list[Edge] = []
    rels = data.get("relationships", [])
    if not isinstance(rels, list):
        issues.append(
            Issue("bad_document", f"{where}.relationships: expected a list of [s, o, rel_id, name]")
        )
        rels = []
    for i, row in enumerate(rels):
        loc = f"{where}.relationships[{i}]"
        if not isinstance(row, list) or len(row) not in (3, 4):
            issues.append(
                Issue("bad_edge", f"{loc}: expected [subject, object, relation id, name], got {row!r}")
            )
            continue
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
                    continue
        except ValueError as exc:
            issues.append(Issue("unknown_relation", str(exc)))
            continue
        if s is None or o is None:
            continue
        edges.append(Edge(s, rid, o))
    meta = data.get("meta", {})
    if not isinstance(meta, Mapping):
        issues.append(Issue("bad_document", f"{where}.meta: expected an object"))
        meta = {}
    extra = {k: v for k, v in data.items() if k not in _KNOWN_KEYS}
    if issues:
        raise GraphError(issues, prefix=f"cannot read {where}")
    # SceneGraph's own checks (dangling, self, duplicate edges) collect the remaining problems.
    try:
        return SceneGraph(nodes, edges, scene_id=scene_id, meta=meta, extra=extra)
    except GraphError as exc:
        raise GraphError(exc.issues, prefix=f"cannot read {where}") from None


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


def dumps(graph: SceneGraph, *, indent: int | None = 2) -> str:
    """JSON text of one graph (no NaN; relationship rows on one line each)."""
    return format_json(graph_to_dict(graph), indent=indent)


def loads(text: str, *, where: str = "graph") -> SceneGraph:
    """Parse JSON text of one graph.  A ``{"scans": [...]}`` document with exactly one scene is
    accepted too."""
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
        return graph_from_dict(scans[0], where=f"{where}.scans[0]")
    return graph_from_dict(data, where=where)


def load_graph(path: str | os.PathLike[str]) -> SceneGraph:
    """Read one graph from a JSON file (``-`` reads standard input)."""
    if str(path) == "-":
        import sys

        return loads(sys.stdin.read(), where="<stdin>")
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"path: cannot read {str(p)!r}: {exc.strerror or exc}") from None
    return loads(text, where=str(p))


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and ``os.replace`` (never half a file);
    the folder must exist."""
    return _atomic.atomic_write_text(path, text, make_parents=False)


def save_graph(graph: SceneGraph, path: str | os.PathLike[str], *, indent: int | None = 2) -> Path:
    """Write one graph as JSON, atomically."""
    return atomic_write_text(path, dumps(graph, indent=indent))


def load_graphs(path: str | os.PathLike[str]) -> list[SceneGraph]:
    """Read the authors' ``relationships_{split}.json`` (``{"scans": [graph, ...]}``), a JSON list
    of graphs, or a single graph (returned as a one-element list)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"path: cannot read {str(p)!r}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise GraphError([Issue("bad_json", f"{p}: not valid JSON: {exc}")]) from None
    if isinstance(data, Mapping) and "scans" in data:
        scans = data["scans"]
        where = f"{p}.scans"
    elif isinstance(data, list):
        scans, where = data, str(p)
    else:
        return [graph_from_dict(data, where=str(p))]
    if not isinstance(scans, list):
        raise GraphError([Issue("bad_document", f"{where}: expected a list of graphs")])
    return [graph_from_dict(s, where=f"{where}[{i}]") for i, s in enumerate(scans)]


def save_graphs(
    graphs: Iterable[SceneGraph], path: str | os.PathLike[str], *, indent: int | None = None
) -> Path:
    """Write ``{"scans": [graph, ...]}`` (the authors' relationships file layout), atomically."""
    doc = {"scans": [graph_to_dict(g) for g in graphs]}
    return atomic_write_text(path, json.dumps(doc, indent=indent, allow_nan=False) + "\n")

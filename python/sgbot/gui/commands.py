"""Edit requests of the page, checked: JSON -> the project's edit operations (:class:`~sgbot.graph.EditOp`).

One request is one edit (``POST /api/graph/edit``)::

    {"op": "add",          "edge": {"subject": 2, "relation": "right", "object": 1}}
    {"op": "remove",       "edge": {"subject": 2, "relation": "left", "object": 1}}
    {"op": "change",       "edge": {"subject": 2, "relation": "left", "object": 1}, "relation": "right"}
    {"op": "set",          "phrase": "fork right of plate"}        (or "edge": {...}: the pair's
                                                                    contradicting edges go, as `sgbot graph edit --set`)
    {"op": "remove_node",  "node": 4}                              (take it off the table)
    {"op": "restore_node", "node": 4}                              (keep an observed object on the table)

An ``edge`` is ``{"subject", "relation", "object"}`` or ``[subject, relation, object]`` (node ids, a
relation name of :data:`sgbot.base.vocab.RELATIONS`).  Every problem is a
:class:`~sgbot.gui.errors.BadRequest` (shape, type, unknown relation or key) or a
:class:`~sgbot.gui.errors.NotFound` (a node or edge the graph does not have) that names it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sgbot.base import vocab
from sgbot.graph import Edge, EditOp, SceneGraph, parse_phrase
from sgbot.gui.errors import BadRequest, NotFound

__all__ = ["EDIT_KEYS", "EditRequest", "parse_edit", "edge_key", "node_id", "edge_of"]

#: The keys each operation takes (``op`` included).
EDIT_KEYS: dict[str, frozenset[str]] = {
    "add": frozenset({"op", "edge"}),
    "remove": frozenset({"op", "edge"}),
    "change": frozenset({"op", "edge", "relation"}),
    "set": frozenset({"op", "edge", "phrase"}),
    "remove_node": frozenset({"op", "node"}),
    "restore_node": frozenset({"op", "node"}),
}

#: The longest phrase accepted (characters).
MAX_PHRASE = 200


@dataclass(frozen=True)
class EditRequest:
    """A checked edit: ``ops`` for :func:`~sgbot.graph.apply_edits` (empty for ``restore_node``, which
    the editor carries out itself), ``node`` for node operations, ``edge`` (its key, ``"s|rel|o"``) where
    the page shows a refusal, and ``text`` for the history."""

    kind: str
    ops: tuple[EditOp, ...]
    text: str
    edge: str | None = None
    node: int | None = None


def edge_key(edge: Edge) -> str:
    """``"subject|relation name|object"``: how the page and the API name an edge."""
    return f"{edge.subject}|{edge.name}|{edge.object}"


def node_id(value: Any, argument: str) -> int:
    """An integer node id (JSON numbers only: ``true`` and ``"2"`` are refused)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise BadRequest(f"{argument}: expected an integer node id, got {value!r}")
    return value


def relation_name(value: Any, argument: str) -> str:
    """A relation name of the vocabulary (or its id), normalised."""
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise BadRequest(f"{argument}: expected a relation name, got {value!r}")
    try:
        return vocab.normalise_relation(value)
    except ValueError:
        raise BadRequest(
            f"{argument}: unknown relation {value!r} (known: {', '.join(vocab.RELATIONS)})"
        ) from None


def _graph_node(graph: SceneGraph, value: Any, argument: str) -> int:
    nid = node_id(value, argument)
    if nid not in graph:
        raise NotFound(f"{argument}: no node {nid} in the goal graph (nodes: {graph.node_ids})", node=nid)
    return nid


def edge_of(graph: SceneGraph, value: Any, argument: str = "edge", *, present: bool | None = None) -> Edge:
    """The edge a request names, its nodes in the graph; ``present`` True/False: it must / must not be
    in the graph already (``None``: either)."""
    if isinstance(value, Mapping):
        if set(value) != {"subject", "relation", "object"}:
            raise BadRequest(f"{argument}: expected the keys subject, relation, object, got {sorted(value)}")
        s, r, o = value["subject"], value["relation"], value["object"]
    elif isinstance(value, list) and len(value) == 3:
        s, r, o = value
    else:
        raise BadRequest(f"{argument}: expected {{subject, relation, object}} or [subject, relation, object]")
    edge = Edge(
        _graph_node(graph, s, f"{argument}.subject"),
        relation_name(r, f"{argument}.relation"),
        _graph_node(graph, o, f"{argument}.object"),
    )
    if present is True and not graph.has_edge(edge.subject, edge.relation, edge.object):
        raise NotFound(
            f"{argument}: '{graph.describe_edge(edge)}' is not in the goal graph", edge=edge_key(edge)
        )
    if present is False and graph.has_edge(edge.subject, edge.relation, edge.object):
        raise BadRequest(
            f"{argument}: '{graph.describe_edge(edge)}' is already in the goal graph", edge=edge_key(edge)
        )
    return edge


def _op(kind: str, edge: Edge) -> EditOp:
    return EditOp(kind, subject=edge.subject, relation=edge.name, object=edge.object)


def parse_edit(graph: SceneGraph, body: Any) -> EditRequest:
    """Check one edit request against ``graph`` (module docstring)."""
    if not isinstance(body, Mapping):
        raise BadRequest(f"body: expected a JSON object, got {type(body).__name__}")
    kind = body.get("op")
    if not isinstance(kind, str) or kind not in EDIT_KEYS:
        raise BadRequest(f"op: expected one of {', '.join(EDIT_KEYS)}, got {kind!r}")
    unknown = set(body) - EDIT_KEYS[kind]
    if unknown:
        raise BadRequest(f"{kind}: unknown keys {sorted(unknown)} (expected {sorted(EDIT_KEYS[kind])})")
    d = graph.describe_edge
    if kind in ("remove_node", "restore_node"):
        if "node" not in body:
            raise BadRequest(f"{kind}: needs 'node'")
        nid = node_id(body["node"], "node")
        if kind == "remove_node":
            _graph_node(graph, nid, "node")
            if graph.node(nid).cls == vocab.SUPPORT_CLASS:
                raise BadRequest("node: the table stays in the goal graph", node=nid)
            return EditRequest(
                kind, (EditOp("remove_node", node=nid),), f"remove {graph.label(nid)}", node=nid
            )
        return EditRequest(kind, (), f"restore node {nid}", node=nid)
    if kind == "set" and "phrase" in body:
        if "edge" in body:
            raise BadRequest("set: give 'phrase' or 'edge', not both")
        phrase = body["phrase"]
        if not isinstance(phrase, str) or not phrase.strip() or len(phrase) > MAX_PHRASE:
            raise BadRequest(f"phrase: expected a non-empty string of at most {MAX_PHRASE} characters")
        try:
            edge = Edge(*parse_phrase(graph, phrase))
        except ValueError as exc:
            raise BadRequest(f"phrase: {exc}") from None
        return EditRequest(kind, (_op("set", edge),), f"set '{d(edge)}'", edge_key(edge))
    if "edge" not in body:
        raise BadRequest(f"{kind}: needs 'edge'")
    if kind == "add":
        edge = edge_of(graph, body["edge"], present=False)
        return EditRequest(kind, (_op("add", edge),), f"add '{d(edge)}'", edge_key(edge))
    if kind == "set":
        edge = edge_of(graph, body["edge"])
        return EditRequest(kind, (_op("set", edge),), f"set '{d(edge)}'", edge_key(edge))
    edge = edge_of(graph, body["edge"], present=True)
    if kind == "remove":
        return EditRequest(kind, (_op("remove", edge),), f"remove '{d(edge)}'", edge_key(edge))
    if "relation" not in body:
        raise BadRequest("change: needs 'relation' (the edge's new relation)")
    new = Edge(edge.subject, relation_name(body["relation"], "relation"), edge.object)
    if new == edge:
        raise BadRequest(f"relation: '{d(edge)}' already has relation {new.name!r}", edge=edge_key(edge))
    if graph.has_edge(new.subject, new.relation, new.object):
        raise BadRequest(f"relation: '{d(new)}' is already in the goal graph", edge=edge_key(edge))
    return EditRequest(
        kind, (_op("remove", edge), _op("add", new)), f"change '{d(edge)}' to {new.name!r}", edge_key(edge)
    )

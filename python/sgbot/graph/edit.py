"""User-defined mode: edit a scene graph by API, by short English phrases, or by a JSON patch.

Phrases ("fork right of plate") and node references (ids, names, ``class#k``, classes) are read by
:mod:`sgbot.graph.phrases`; JSON patches by :mod:`sgbot.graph.patch`.

Operations (:class:`EditOp`; :func:`apply_edits` applies a list to a copy, all or nothing):

``set``         make ``S REL O`` hold: removes the edges between S and O (either direction)
                that contradict it (``fork left plate`` when setting ``fork right plate``; any
                support relation against an order relation; other support kinds; ``none``),
                then adds it unless present.  Every removal is logged.
``add``         add ``S REL O``; an error if it is already there.
``remove``      remove ``S REL O`` (error if absent); ``S any O`` removes every edge from S to
                O; a bare node reference removes that node and its edges.
``add_node``    add a node (``class``, optional ``id`` and ``attributes``).
``remove_node`` remove a node and its edges.
``set_class``   change a node's class.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from sgbot.base import vocab
from sgbot.graph.core import SceneGraph
from sgbot.graph.elements import Edge
from sgbot.graph.phrases import ANY_RELATION, parse_phrase, resolve_node

__all__ = ["EditOp", "EditResult", "conflicting_edges", "set_relation", "apply_edits"]


def conflicting_edges(graph: SceneGraph, edge: Edge) -> list[Edge]:
    """Edges of ``graph`` between the same two nodes (either direction) that contradict
    ``edge`` (the ones :func:`set_relation` replaces)."""
    r = edge.name
    s, o = edge.subject, edge.object
    out: list[Edge] = []
    for e in graph.edges_between(s, o):
        if e == edge:
            continue
        same_dir = (e.subject, e.object) == (s, o)
        if e.relation == vocab.NONE_RELATION and same_dir:
            out.append(e)
        elif r in vocab.ORDER_RELATIONS:
            inv = vocab.INVERSE_RELATION[r]
            axis = vocab.RELATION_AXIS[r][0]
            if same_dir and e.name == inv:
                out.append(e)  # A left B  vs  A right B
            elif not same_dir and e.name == r:
                out.append(e)  # A left B  vs  B left A
            elif e.name in vocab.SUPPORT_RELATIONS:
                out.append(e)
            elif e.name in vocab.RELATION_AXIS and vocab.RELATION_AXIS[e.name][0] == axis:
                pass  # B right A says the same thing
        elif r in vocab.SUPPORT_RELATIONS:
            if e.name in vocab.ORDER_RELATIONS:
                out.append(e)
            elif e.name in vocab.SUPPORT_RELATIONS:
                out.append(e)  # another support kind, or B on A
    return out


def set_relation(
    graph: SceneGraph, subject: int, relation: str | int, obj: int
) -> tuple[Edge | None, list[Edge]]:
    """Make ``subject REL obj`` hold in place: remove the contradicting edges of the pair and
    add the edge unless present.  Returns ``(added edge or None, removed edges)``."""
    edge = Edge(subject, relation, obj)
    graph.node(subject), graph.node(obj)
    removed = conflicting_edges(graph, edge)
    for e in removed:
        graph.remove_edge(e.subject, e.relation, e.object)
    if graph.has_edge(subject, edge.relation, obj):
        return None, removed
    graph.add_edge(subject, edge.relation, obj)
    return edge, removed


@dataclass(frozen=True)
class EditOp:
    """One edit.  Edge operations take either ``phrase`` or ``subject``/``relation``/``object``
    (node references: ids, names or classes); node operations take ``node`` and/or ``cls``."""

    kind: str
    phrase: str | None = None
    subject: str | int | None = None
    relation: str | int | None = None
    object: str | int | None = None
    node: str | int | None = None
    cls: str | None = None
    node_id: int | None = None
    attributes: Mapping[str, Any] = field(default_factory=dict)

    KINDS = ("set", "add", "remove", "add_node", "remove_node", "set_class")

    def __post_init__(self) -> None:
        if self.kind not in self.KINDS:
            raise ValueError(f"op: unknown edit kind {self.kind!r} (known: {', '.join(self.KINDS)})")

    def describe(self) -> str:
        if self.phrase is not None:
            return f"{self.kind} {self.phrase!r}"
        if self.kind in ("set", "add", "remove") and self.subject is not None:
            return f"{self.kind} {self.subject} {self.relation} {self.object}"
        parts = [self.kind] + [str(x) for x in (self.node, self.cls, self.node_id) if x is not None]
        return " ".join(parts)


@dataclass
class EditResult:
    """The edited graph (a copy) and one log line per change, in order."""

    graph: SceneGraph
    log: list[str]


def _edge_args(graph: SceneGraph, op: EditOp, allow_any: bool) -> tuple[int, str, int]:
    if op.phrase is not None:
        return parse_phrase(graph, op.phrase, allow_any=allow_any)
    if op.subject is None or op.relation is None or op.object is None:
        raise ValueError(f"op {op.kind}: needs a phrase or subject, relation and object")
    s = resolve_node(graph, op.subject, argument="subject")
    o = resolve_node(graph, op.object, argument="object")
    if allow_any and str(op.relation).strip().lower() in ("any", "*", "all"):
        return s, ANY_RELATION, o
    return s, vocab.normalise_relation(op.relation), o


def _remove_node_logged(g: SceneGraph, nid: int, log: list[str]) -> None:
    label = g.label(nid)
    texts = [g.describe_edge(e) for e in g.edges_of(nid)]
    g.remove_node(nid)
    log.append(
        f"removed node {label}" + (f" and its edges: {'; '.join(repr(t) for t in texts)}" if texts else "")
    )


def _apply_one(g: SceneGraph, op: EditOp, log: list[str]) -> None:
    d = g.describe_edge
    if op.kind == "set":
        s, r, o = _edge_args(g, op, allow_any=False)
        added, removed = set_relation(g, s, r, o)
        for e in removed:
            log.append(f"removed '{d(e)}' (contradicts '{d(Edge(s, r, o))}')")
        log.append(f"added '{d(added)}'" if added else f"kept '{d(Edge(s, r, o))}' (already present)")
    elif op.kind == "add":
        s, r, o = _edge_args(g, op, allow_any=False)
        e = g.add_edge(s, r, o)
        log.append(f"added '{d(e)}'")
    elif op.kind == "remove":
        if op.phrase is not None:
            try:
                s, r, o = parse_phrase(g, op.phrase, allow_any=True)
            except ValueError as edge_exc:
                if "no relation found" not in str(edge_exc):
                    raise
                nid = resolve_node(g, op.phrase, argument=f"remove {op.phrase!r}")
                _remove_node_logged(g, nid, log)
                return
        else:
            s, r, o = _edge_args(g, op, allow_any=True)
        if r == ANY_RELATION:
            es = g.edges_between(s, o, both_directions=False)
            if not es:
                raise ValueError(f"remove: no edge from {g.label(s)} to {g.label(o)}")
            for e in es:
                g.remove_edge(e.subject, e.relation, e.object)
                log.append(f"removed '{d(e)}'")
        else:
            e = g.remove_edge(s, r, o)
            log.append(f"removed '{d(e)}'")
    elif op.kind == "add_node":
        if op.cls is None:
            raise ValueError("add_node: needs a class")
        nid = g.add_node(op.cls, op.node_id, op.attributes)
        log.append(f"added node {g.label(nid)}")
    elif op.kind == "remove_node":
        if op.node is None:
            raise ValueError("remove_node: needs a node reference")
        _remove_node_logged(g, resolve_node(g, op.node), log)
    elif op.kind == "set_class":
        if op.node is None or op.cls is None:
            raise ValueError("set_class: needs a node reference and a class")
        nid = resolve_node(g, op.node)
        old = g.set_class(nid, op.cls)
        log.append(f"changed node {nid} from {old} to {g.node(nid).cls}")


def apply_edits(graph: SceneGraph, ops: Iterable[EditOp]) -> EditResult:
    """Apply ``ops`` in order to a copy of ``graph`` (the input is never changed).

    Raises ``ValueError`` naming the failing operation (its index and text); no partial result
    is returned.  The result is not validated here: call :func:`sgbot.graph.validate`.
    """
    g = graph.copy()
    log: list[str] = []
    for k, op in enumerate(ops):
        try:
            _apply_one(g, op, log)
        except ValueError as exc:
            raise ValueError(f"edit #{k + 1} ({op.describe()}): {exc}") from None
    return EditResult(g, log)

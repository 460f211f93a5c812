"""User-defined mode: edit a scene graph by API, by short English phrases, or by a JSON patch.

Phrases read "SUBJECT RELATION OBJECT", with articles and a verb allowed::

    "fork right of plate"            "the knife is to the left of the plate"
    "spoon in front of bowl"         "cup#2 close to teapot"      "3 lying in 5"
    "teaspoon_4 near cup"            "box on top of table"        "fork any plate" (remove)

A node reference is, in order of precedence: a node id (``3``), a node's ``name`` attribute,
``class#k`` (the k-th node of that class by id, from 1), ``class_ID`` / ``class:ID`` (node ID,
which must have that class), or a class name (or alias: spoon, mug, table, jug, pot, dish) when
exactly one node matches.  Ambiguous or unknown references raise ``ValueError`` listing the
candidates.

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

JSON patch: a list (or ``{"ops": [...]}``) of objects::

    [{"op": "set", "edge": "fork right of plate"},
     {"op": "add", "edge": [2, "close by", 5]},
     {"op": "remove", "edge": {"subject": 2, "relation": "left", "object": 5}},
     {"op": "add_node", "class": "cup", "id": 9, "attributes": {"name": "cup_9"}},
     {"op": "remove_node", "node": "box"},
     {"op": "set_class", "node": 3, "class": "teaspoon"}]
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sgbot.base import vocab
from sgbot.graph.core import Edge, SceneGraph

__all__ = [
    "EditOp",
    "EditResult",
    "parse_phrase",
    "resolve_node",
    "conflicting_edges",
    "set_relation",
    "apply_edits",
    "parse_patch",
    "load_patch",
    "RELATION_PHRASES",
    "add_node_op",
]

_ANY = "*"

#: Phrase (tuple of lower-case words) -> relation name.  ``any``/``*`` mean every relation
#: (remove only).
RELATION_PHRASES: dict[tuple[str, ...], str] = {}


def _register(rel: str, *phrases: str) -> None:
    for p in phrases:
        RELATION_PHRASES[tuple(p.split())] = rel


for _r in vocab.RELATIONS:
    _register(_r, _r, _r.replace(" ", "_"))
_register("left", "left of", "to the left of", "on the left of", "left to", "at the left of")
_register("right", "right of", "to the right of", "on the right of", "right to", "at the right of")
_register("front", "in front of", "front of", "in front", "before")
_register("behind", "behind of", "in back of", "back of", "at the back of", "behind")
_register("close by", "close to", "near", "near to", "next to", "beside", "by", "nearby", "close")
_register("standing on", "stands on", "standing on top of", "on top of", "on", "upon")
_register("lying on", "lies on", "lying on top of", "laying on", "lays on")
_register("lying in", "lies in", "in", "inside", "inside of", "within")
_register("symmetrical to", "symmetric to", "symmetrical with", "symmetric with", "mirrors")
_register(_ANY, "any", "*", "all")

_PHRASES_BY_LEN = sorted(RELATION_PHRASES, key=len, reverse=True)
_ARTICLES = {"the", "a", "an"}
_VERBS = {
    "is",
    "are",
    "goes",
    "go",
    "should",
    "be",
    "must",
    "placed",
    "put",
    "sits",
    "sit",
    "stays",
    "stay",
    "lies_",
    "to",
    "being",
    "set",
}


def _tokens(text: str) -> list[str]:
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"phrase: expected a non-empty phrase like 'fork left of plate', got {text!r}")
    return [t for t in re.split(r"[\s,;.!?]+", text.strip().lower()) if t]


def resolve_node(graph: SceneGraph, ref: str | int, *, argument: str = "node") -> int:
    """The id of the node ``ref`` names (see the module docstring for the forms accepted)."""
    if isinstance(ref, bool):
        raise ValueError(f"{argument}: expected a node reference, got {ref!r}")
    if isinstance(ref, int):
        graph.node(ref)
        return ref
    if not isinstance(ref, str):
        raise ValueError(f"{argument}: expected a node reference (id, name or class), got {ref!r}")
    words = [w for w in _tokens(ref) if w not in _ARTICLES]
    if not words:
        raise ValueError(f"{argument}: empty node reference {ref!r}")
    key = "_".join(words)
    if key.isdigit():
        nid = int(key)
        if nid not in graph:
            raise ValueError(f"{argument}: no node with id {nid} (ids: {graph.node_ids})")
        return nid
    named = [n.id for n in graph.nodes if str(n.attributes.get("name", "")).lower() == key]
    if len(named) == 1:
        return named[0]
    if len(named) > 1:
        raise ValueError(f"{argument}: name {ref!r} is used by several nodes {named}")

    def classes_for(word: str) -> tuple[str, ...]:
        w = word.replace("-", "_")
        if w in vocab.CLASS_ALIASES:
            return vocab.CLASS_ALIASES[w]
        if w.endswith("s") and w[:-1] in vocab.CLASS_ALIASES:
            return vocab.CLASS_ALIASES[w[:-1]]
        try:
            return (vocab.normalise_class(w),)
        except ValueError:
            pass
        if w.endswith("s"):
            try:
                return (vocab.normalise_class(w[:-1]),)
            except ValueError:
                pass
        return ()

    def candidates(word: str) -> list[int]:
        cs = set(classes_for(word))
        return sorted(n.id for n in graph.nodes if n.cls in cs)

    m = re.fullmatch(r"(.+?)#(\d+)", key)
    if m and classes_for(m.group(1)):
        ids = candidates(m.group(1))
        k = int(m.group(2))
        if not 1 <= k <= len(ids):
            raise ValueError(
                f"{argument}: {ref!r} asks for instance {k} but the graph has {len(ids)} node(s) "
                f"of that class {ids}"
            )
        return ids[k - 1]
    m = re.fullmatch(r"(.+?)[_:](\d+)", key)
    if m and classes_for(m.group(1)):
        nid = int(m.group(2))
        if nid not in graph:
            raise ValueError(f"{argument}: {ref!r}: no node with id {nid} (ids: {graph.node_ids})")
        if graph.node(nid).cls not in classes_for(m.group(1)):
            raise ValueError(
                f"{argument}: {ref!r}: node {nid} is a {graph.node(nid).cls}, not a {m.group(1)}"
            )
        return nid
    cls = classes_for(key)
    if not cls:
        raise ValueError(
            f"{argument}: {ref!r} is neither a node id, a node name nor a class "
            f"(classes: {', '.join(vocab.OBJECT_CLASSES)})"
        )
    ids = candidates(key)
    if not ids:
        raise ValueError(
            f"{argument}: the graph has no {key} (nodes: {', '.join(graph.label(i) for i in graph.node_ids) or 'none'})"
        )
    if len(ids) > 1:
        opts = ", ".join(f"{graph.node(i).cls}#{k + 1} (id {i})" for k, i in enumerate(ids))
        raise ValueError(f"{argument}: {ref!r} is ambiguous; say which one: {opts}")
    return ids[0]


def parse_phrase(graph: SceneGraph, text: str, *, allow_any: bool = False) -> tuple[int, str, int]:
    """Parse "SUBJECT RELATION OBJECT" into ``(subject id, relation name, object id)``.

    ``allow_any`` lets the relation be ``any``/``*``/``all`` (returned as ``"*"``).
    Raises ``ValueError`` naming the phrase when no relation is found or a reference fails.
    """
    toks = _tokens(text)
    best: tuple[int, int, str] | None = None
    for i in range(1, len(toks) - 1):
        for ph in _PHRASES_BY_LEN:
            n = len(ph)
            if tuple(toks[i : i + n]) == ph and i + n < len(toks):
                best = (i, n, RELATION_PHRASES[ph])
                break
        if best is not None:
            break
    if best is None:
        raise ValueError(
            f"phrase: no relation found in {text!r}; write 'SUBJECT RELATION OBJECT', e.g. "
            f"'fork left of plate' (relations: {', '.join(vocab.RELATIONS[1:])})"
        )
    i, n, rel = best
    if rel == _ANY and not allow_any:
        raise ValueError(f"phrase: {text!r}: 'any' is only allowed when removing edges")
    subj = [t for t in toks[:i] if t not in _ARTICLES]
    while subj and subj[-1] in _VERBS:
        subj.pop()
    obj = [t for t in toks[i + n :] if t not in _ARTICLES]
    while obj and obj[0] in _VERBS:
        obj.pop(0)
    if not subj or not obj:
        raise ValueError(f"phrase: {text!r} needs a subject and an object around the relation")
    s = resolve_node(graph, " ".join(subj), argument=f"phrase {text!r} subject")
    o = resolve_node(graph, " ".join(obj), argument=f"phrase {text!r} object")
    if s == o:
        raise ValueError(f"phrase: {text!r} relates {graph.label(s)} to itself")
    return s, rel, o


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
        return s, _ANY, o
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
        if r == _ANY:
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
            if nid is not None and (isinstance(nid, bool) or not isinstance(nid, int)):
                raise ValueError(f"{loc}.id: expected an int, got {nid!r}")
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
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"patch: cannot read {str(p)!r}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"patch: {str(p)!r} is not valid JSON: {exc}") from None
    return parse_patch(data, where=str(p))


def add_node_op(text: str) -> EditOp:
    """``"cup"``, ``"cup=7"``, ``"cup:7"`` or ``"cup 7"`` -> an ``add_node`` op."""
    m = re.fullmatch(r"\s*([A-Za-z_ ]+?)\s*(?:[=: ]\s*(\d+))?\s*", text or "")
    if not m:
        raise ValueError(f"add-node: expected CLASS or CLASS=ID, got {text!r}")
    return EditOp("add_node", cls=m.group(1), node_id=int(m.group(2)) if m.group(2) else None)

"""The scene-graph type: object nodes, directed relation edges, and the tensors a model needs.

A :class:`SceneGraph` has object nodes (:class:`~sgbot.graph.elements.Node`: an integer id, a class of
:mod:`sgbot.base.vocab`, optional JSON-serialisable attributes) and directed edges
(:class:`~sgbot.graph.elements.Edge`) ``(subject, relation, object)`` read as "subject REL object"
(``fork left plate``: the fork is left of the plate).  Several relations per ordered pair are allowed;
the exact same edge twice is not.  The ``_scene_`` root of the authors' models is implicit: it is added
by :meth:`SceneGraph.to_tensors` (:class:`GraphTensors`) and never stored as a node.

Construction and every edit are strict: bad ids, unknown classes or relations, dangling or self
edges raise :class:`~sgbot.graph.elements.GraphError` (a ``ValueError``) listing *every* problem found,
not just the first.  Semantic contradictions (``A left B`` and ``A right B``, cycles ...) are allowed in
the object so that they can be loaded, shown and fixed; :func:`sgbot.graph.validate` reports them.
JSON documents: :mod:`sgbot.graph.document` (the layout), :mod:`sgbot.graph.io` (files).
"""

from __future__ import annotations

import copy as _copy
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph.document import decode_document, format_json, graph_document, parse_document
from sgbot.graph.elements import (
    Edge,
    GraphError,
    Issue,
    Node,
    check_json_value,
    check_node_id,
    coerce_all,
    coerce_edge,
    coerce_node,
)
from sgbot.graph.tensors import check_arrays, graph_arrays, graph_elements

__all__ = ["SceneGraph", "GraphTensors"]


class SceneGraph:
    """A scene graph: ordered object nodes and ordered directed edges.

    Args:
        nodes: :class:`Node` objects, ``(id, class[, attributes])`` tuples, mappings with
            ``id``/``class``/``attributes``, or one mapping ``{id: class}``.
        edges: :class:`Edge` objects, ``(subject, relation, object)`` triples or mappings.
        scene_id: the scene's name (``scene_id`` in the 3DSSG-style JSON), optional.
        meta: graph-level JSON-serialisable metadata (e.g. how the graph was made).

    Raises:
        GraphError: listing every structural problem (duplicate ids, unknown classes or
            relations, dangling edges, self edges, duplicate edges).
    """

    __slots__ = ("_nodes", "_edges", "_edge_set", "scene_id", "meta", "extra")

    def __init__(
        self,
        nodes: Iterable[Any] | Mapping[int, str] = (),
        edges: Iterable[Any] = (),
        *,
        scene_id: str | None = None,
        meta: Mapping[str, Any] | None = None,
        extra: Mapping[str, Any] | None = None,
    ) -> None:
        if scene_id is not None and not isinstance(scene_id, str):
            raise ValueError(f"scene_id: expected a str or None, got {scene_id!r}")
        self.scene_id: str | None = scene_id
        self.meta: dict[str, Any] = dict(meta or {})
        check_json_value(self.meta, "meta")
        #: unknown top-level JSON keys, kept so that a load/save round trip is lossless.
        self.extra: dict[str, Any] = dict(extra or {})
        self._nodes: dict[int, Node] = {}
        self._edges: list[Edge] = []
        self._edge_set: set[Edge] = set()

        issues: list[Issue] = []
        if isinstance(nodes, Mapping):
            node_items: list[Any] = [(k, v) for k, v in nodes.items()]
        else:
            node_items = list(nodes)
        for node in coerce_all(node_items, coerce_node, "nodes", "unknown_class", "bad_node", issues):
            if node.id in self._nodes:
                issues.append(Issue("duplicate_node", f"node id {node.id} appears twice", nodes=(node.id,)))
                continue
            self._nodes[node.id] = node
        for edge in coerce_all(edges, coerce_edge, "edges", "unknown_relation", "bad_edge", issues):
            problem = self._edge_problem(edge)
            if problem is not None:
                issues.append(problem)
                continue
            self._edges.append(edge)
            self._edge_set.add(edge)
        if issues:
            raise GraphError(issues)

    # ------------------------------------------------------------------ queries
    @property
    def nodes(self) -> tuple[Node, ...]:
        """Nodes in insertion order."""
        return tuple(self._nodes.values())

    @property
    def edges(self) -> tuple[Edge, ...]:
        """Edges in insertion order."""
        return tuple(self._edges)

    @property
    def node_ids(self) -> list[int]:
        return list(self._nodes)

    @property
    def classes(self) -> dict[int, str]:
        """``{node id: class name}`` in node order."""
        return {n.id: n.cls for n in self._nodes.values()}

    def __len__(self) -> int:
        return len(self._nodes)

    def __contains__(self, node_id: object) -> bool:
        return node_id in self._nodes

    def __iter__(self) -> Iterator[Node]:
        return iter(self._nodes.values())

    def node(self, node_id: int) -> Node:
        """The node with this id; ``ValueError`` naming the id if absent."""
        try:
            return self._nodes[node_id]
        except (KeyError, TypeError):
            raise ValueError(f"node_id: no node {node_id!r} in the graph (ids: {self.node_ids})") from None

    def has_edge(self, subject: int, relation: str | int, obj: int) -> bool:
        return Edge(subject, relation, obj) in self._edge_set

    def edges_of(self, node_id: int) -> list[Edge]:
        """Edges in which ``node_id`` is the subject or the object."""
        return [e for e in self._edges if node_id in (e.subject, e.object)]

    def edges_between(self, a: int, b: int, *, both_directions: bool = True) -> list[Edge]:
        """Edges from ``a`` to ``b`` (and from ``b`` to ``a`` if ``both_directions``)."""
        return [
            e
            for e in self._edges
            if (e.subject, e.object) == (a, b) or (both_directions and (e.subject, e.object) == (b, a))
        ]

    def nodes_of_class(self, cls: str) -> list[int]:
        """Ids of the nodes of a class, in id order."""
        c = vocab.normalise_class(cls)
        return sorted(n.id for n in self._nodes.values() if n.cls == c)

    def label(self, node_id: int) -> str:
        """Short human label of a node: ``fork#2`` when several forks exist, else ``fork``,
        followed by ``(id 7)``."""
        n = self.node(node_id)
        same = self.nodes_of_class(n.cls)
        base = n.cls if len(same) == 1 else f"{n.cls}#{same.index(n.id) + 1}"
        return f"{base}(id {n.id})"

    def describe_edge(self, edge: Edge) -> str:
        """``"fork(id 1) left plate(id 5)"``; uses raw ids for nodes not in the graph."""
        s = self.label(edge.subject) if edge.subject in self._nodes else f"?(id {edge.subject})"
        o = self.label(edge.object) if edge.object in self._nodes else f"?(id {edge.object})"
        return f"{s} {edge.name} {o}"

    def describe(self) -> str:
        """Multi-line human summary: nodes then edges."""
        lines = [f"scene graph {self.scene_id or '(unnamed)'}: {len(self)} nodes, {len(self._edges)} edges"]
        lines += [f"  node {self.label(n.id)}" for n in self._nodes.values()]
        lines += [f"  edge {self.describe_edge(e)}" for e in self._edges]
        return "\n".join(lines)

    # ------------------------------------------------------------------ edits
    def _edge_problem(self, edge: Edge) -> Issue | None:
        missing = [i for i in (edge.subject, edge.object) if i not in self._nodes]
        if missing:
            return Issue(
                "dangling",
                f"edge '{edge}' refers to missing node(s) {missing}",
                edges=(edge,),
                nodes=tuple(missing),
            )
        if edge.subject == edge.object:
            return Issue(
                "self_edge",
                f"edge '{self.describe_edge(edge)}' relates a node to itself",
                edges=(edge,),
                nodes=(edge.subject,),
            )
        if edge in self._edge_set:
            return Issue(
                "duplicate_edge",
                f"edge '{self.describe_edge(edge)}' appears twice",
                edges=(edge,),
            )
        return None

    def next_id(self) -> int:
        """Smallest id larger than every node id (0 for an empty graph)."""
        return max(self._nodes, default=-1) + 1

    def add_node(
        self, cls: str, node_id: int | None = None, attributes: Mapping[str, Any] | None = None
    ) -> int:
        """Add a node of class ``cls``; returns its id (``next_id()`` when not given)."""
        nid = self.next_id() if node_id is None else check_node_id(node_id, "node_id")
        if nid in self._nodes:
            raise ValueError(f"node_id: node {nid} already exists ({self.label(nid)})")
        self._nodes[nid] = Node(nid, cls, attributes or {})
        return nid

    def remove_node(self, node_id: int) -> list[Edge]:
        """Remove a node and its edges; returns the removed edges (in graph order)."""
        self.node(node_id)
        removed = self.edges_of(node_id)
        for e in removed:
            self._edge_set.discard(e)
        self._edges = [e for e in self._edges if e not in set(removed)]
        del self._nodes[node_id]
        return removed

    def set_class(self, node_id: int, cls: str) -> str:
        """Change a node's class; returns the old class."""
        old = self.node(node_id)
        self._nodes[node_id] = Node(node_id, cls, old.attributes)
        return old.cls

    def set_attributes(self, node_id: int, attributes: Mapping[str, Any]) -> None:
        """Replace a node's attributes."""
        old = self.node(node_id)
        self._nodes[node_id] = Node(node_id, old.cls, attributes)

    def add_edge(self, subject: int, relation: str | int, obj: int) -> Edge:
        """Add ``subject REL obj``; ``GraphError`` if dangling, a self edge or already present."""
        edge = Edge(subject, relation, obj)
        problem = self._edge_problem(edge)
        if problem is not None:
            raise GraphError([problem], prefix="cannot add edge")
        self._edges.append(edge)
        self._edge_set.add(edge)
        return edge

    def remove_edge(self, subject: int, relation: str | int, obj: int) -> Edge:
        """Remove ``subject REL obj``; ``ValueError`` naming the edge when it is absent."""
        edge = Edge(subject, relation, obj)
        if edge not in self._edge_set:
            between = self.edges_between(subject, obj, both_directions=False)
            have = ", ".join(f"'{self.describe_edge(e)}'" for e in between) or "none"
            raise ValueError(f"edge: '{edge}' is not in the graph (edges from {subject} to {obj}: {have})")
        self._edge_set.discard(edge)
        self._edges.remove(edge)
        return edge

    def copy(self) -> SceneGraph:
        """A deep copy."""
        g = SceneGraph.__new__(SceneGraph)
        g._nodes = dict(self._nodes)
        g._edges = list(self._edges)
        g._edge_set = set(self._edge_set)
        g.scene_id = self.scene_id
        g.meta = _copy.deepcopy(self.meta)
        g.extra = _copy.deepcopy(self.extra)
        return g

    def subgraph(self, node_ids: Iterable[int]) -> SceneGraph:
        """The graph induced by ``node_ids`` (edges among them only)."""
        keep = set(node_ids)
        for i in keep:
            self.node(i)
        g = SceneGraph(
            [n for n in self._nodes.values() if n.id in keep],
            [e for e in self._edges if e.subject in keep and e.object in keep],
            scene_id=self.scene_id,
            meta=self.meta,
            extra=self.extra,
        )
        return g

    # ------------------------------------------------------------------ comparison
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SceneGraph):
            return NotImplemented
        return (
            self.scene_id == other.scene_id
            and list(self._nodes.values()) == list(other._nodes.values())
            and self._edges == other._edges
            and self.meta == other.meta
            and self.extra == other.extra
        )

    __hash__ = None  # type: ignore[assignment]

    def same_structure(self, other: SceneGraph) -> bool:
        """True when both graphs have the same nodes (id and class) and the same edge set,
        ignoring order, attributes, ``scene_id`` and metadata."""
        return self.classes == other.classes and set(self._edges) == set(other._edges)

    def __repr__(self) -> str:
        return f"SceneGraph(scene_id={self.scene_id!r}, nodes={len(self._nodes)}, edges={len(self._edges)})"

    # ------------------------------------------------------------------ conversions
    def to_dict(self) -> dict[str, Any]:
        """The 3DSSG-style JSON object (see :mod:`sgbot.graph.document`)."""
        return graph_document(self.scene_id, self.nodes, self.edges, self.meta, self.extra)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = "graph") -> SceneGraph:
        """Parse one graph object; ``GraphError`` lists every problem found (with its location)."""
        parts = parse_document(data, where=where)
        # The graph's own checks (dangling, self, duplicate edges) collect the remaining problems.
        try:
            return cls(parts.nodes, parts.edges, scene_id=parts.scene_id, meta=parts.meta, extra=parts.extra)
        except GraphError as exc:
            raise GraphError(exc.issues, prefix=f"cannot read {where}") from None

    def to_json(self, *, indent: int | None = 2) -> str:
        """JSON text of the graph (no NaN; relationship rows on one line each)."""
        return format_json(self.to_dict(), indent=indent)

    @classmethod
    def from_json(cls, text: str, *, where: str = "graph") -> SceneGraph:
        """Parse JSON text of one graph (a ``{"scans": [...]}`` document with one scene too)."""
        data, where = decode_document(text, where=where)
        return cls.from_dict(data, where=where)

    def to_tensors(self, *, add_root: bool = True) -> GraphTensors:
        """Arrays a graph network needs; see :class:`GraphTensors`."""
        return GraphTensors.from_graph(self, add_root=add_root)

    @classmethod
    def from_tensors(
        cls,
        classes: Any,
        triples: Any,
        node_ids: Any | None = None,
        *,
        scene_id: str | None = None,
    ) -> SceneGraph:
        """Inverse of :meth:`to_tensors`; see :meth:`GraphTensors.to_graph`."""
        return GraphTensors.make(classes, triples, node_ids).to_graph(scene_id=scene_id)


@dataclass(frozen=True)
class GraphTensors:
    """A graph as integer arrays, in the Graph-to-3D layout.

    Attributes:
        node_ids: ``(N,)`` int64, the graph's node ids in node order; the ``_scene_`` root, when
            present, is last with id :data:`~sgbot.graph.tensors.ROOT_ID` (-1).
        classes: ``(N,)`` int64 class ids (``objs`` in Graph-to-3D).
        triples: ``(E, 3)`` int64 rows ``[subject index, relation id, object index]`` where the
            indices point into ``node_ids`` (``triples`` in Graph-to-3D); the root's
            ``_in_scene_`` edges (relation 0, one per object) come last.
        root: index of the root node, or -1 when there is none.
    """

    node_ids: np.ndarray
    classes: np.ndarray
    triples: np.ndarray
    root: int

    @property
    def edge_index(self) -> np.ndarray:
        """``(2, E)`` int64 ``[subject indices; object indices]`` (PyG-style)."""
        return np.ascontiguousarray(self.triples[:, [0, 2]].T)

    @property
    def relations(self) -> np.ndarray:
        """``(E,)`` int64 relation ids."""
        return np.ascontiguousarray(self.triples[:, 1])

    @classmethod
    def from_graph(cls, graph: SceneGraph, *, add_root: bool = True) -> GraphTensors:
        """The arrays of ``graph`` (:func:`~sgbot.graph.tensors.graph_arrays`)."""
        ids = graph.node_ids
        return cls(*graph_arrays(ids, [graph.node(i).cls for i in ids], graph.edges, add_root=add_root))

    @classmethod
    def make(cls, classes: Any, triples: Any, node_ids: Any | None = None) -> GraphTensors:
        """Build from array-likes (numpy or torch tensors), checking shapes and ranges.

        ``classes`` is ``(N,)``; ``triples`` is ``(E, 3)`` ``[s, rel, o]`` with indices into the
        nodes; ``node_ids`` defaults to ``0..N-1`` for objects and -1 for a ``_scene_`` node.
        """
        return cls(*check_arrays(classes, triples, node_ids))

    def to_graph(self, *, scene_id: str | None = None) -> SceneGraph:
        """The :class:`SceneGraph`; the root and its relation-0 edges are removed, and any
        other edge touching the root raises ``ValueError`` (nothing is dropped silently)."""
        nodes, edges = graph_elements(self.node_ids, self.classes, self.triples, self.root)
        return SceneGraph(nodes, edges, scene_id=scene_id)

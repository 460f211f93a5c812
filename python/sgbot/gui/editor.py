"""The goal graph the page edits: every edit validated, undo and redo, nodes taken off and put back.

:class:`GraphEditor` holds the goal graph of one observed table.  It starts from the commonsense
graph of the observed classes (or a given graph).  An edit (:mod:`sgbot.gui.commands`) is applied to
a copy (:func:`sgbot.graph.apply_edits`) and kept only when :func:`sgbot.graph.validate` finds no error
and the graph still names only observed objects with their observed classes; otherwise
:class:`~sgbot.gui.errors.Refused` carries the validator's messages and the graph is unchanged.  Each
accepted change bumps :attr:`GraphEditor.version` (what the imagined scene is checked against) and
goes on the undo stack.

Not thread-safe by itself: the server holds one lock around it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sgbot.base import vocab
from sgbot.graph import Edge, SceneGraph, apply_edits, commonsense_graph, default_rules, validate
from sgbot.graph.validation import check_graph_against_observation
from sgbot.gui.commands import EditRequest, edge_key
from sgbot.gui.errors import BadRequest, Conflict, NotFound, Refused

__all__ = ["GraphEditor", "TABLE_NODE", "start_graph"]

#: The table's node id in the graphs the editor makes (the dataset's convention).
TABLE_NODE = 0


def start_graph(observed: Mapping[int, str], scene_id: str | None = None) -> SceneGraph:
    """The commonsense goal graph of the observed objects ``{node: class}`` (the table is node 0)."""
    if TABLE_NODE in observed:
        raise ValueError(f"observed: node {TABLE_NODE} is the table's id; an observed object has it")
    return commonsense_graph({TABLE_NODE: vocab.SUPPORT_CLASS, **dict(observed)}, scene_id=scene_id)


@dataclass(frozen=True)
class _Entry:
    graph: SceneGraph
    text: str


class GraphEditor:
    """The goal graph of one table (module docstring).

    Args:
        observed: ``{node: class}`` of the observed objects (node ids as in the observation).
        graph: the starting graph (default: :func:`start_graph`); checked like a loaded one.
        history: how many edits undo remembers.
    """

    def __init__(
        self, observed: Mapping[int, str], graph: SceneGraph | None = None, *, history: int = 200
    ) -> None:
        self.observed = {int(n): vocab.normalise_class(c) for n, c in observed.items()}
        self.history = int(history)
        self._graph = start_graph(self.observed) if graph is None else self.checked(graph, "graph")
        self._undo: list[_Entry] = []
        self._redo: list[_Entry] = []
        self._stash: dict[int, list[Edge]] = {}  # edges of the nodes taken off, for restore_node
        self.version = 0
        self.log: list[str] = [
            "started from the commonsense graph" if graph is None else "started from a given graph"
        ]

    # ------------------------------------------------------------------ state
    @property
    def graph(self) -> SceneGraph:
        """A copy of the current goal graph."""
        return self._graph.copy()

    @property
    def can_undo(self) -> int:
        return len(self._undo)

    @property
    def can_redo(self) -> int:
        return len(self._redo)

    def removed(self) -> list[int]:
        """Observed objects the goal graph leaves out (they leave the table)."""
        return sorted(n for n in self.observed if n not in self._graph)

    def checked(self, graph: SceneGraph, what: str) -> SceneGraph:
        """``graph`` if it can be this table's goal: valid, only observed objects with their classes."""
        if not isinstance(graph, SceneGraph):
            raise BadRequest(f"{what}: expected a scene graph")
        report = validate(graph)
        if not report.ok:
            raise Refused(
                f"{what}: refused by the validator: " + "; ".join(i.message for i in report.errors),
                issues=report.to_dict()["issues"],
            )
        objects = {n: _Observed(c) for n, c in self.observed.items()}
        try:
            check_graph_against_observation(graph, objects)
        except ValueError as exc:
            raise Refused(f"{what}: {exc}") from None
        return graph

    # ------------------------------------------------------------------ changes
    def _commit(self, new: SceneGraph, text: str, log: list[str]) -> list[str]:
        if new == self._graph:
            self.log = [f"{text}: nothing changed"]
            return self.log
        self._undo.append(_Entry(self._graph, text))
        del self._undo[: max(0, len(self._undo) - self.history)]
        self._redo.clear()
        self._graph = new
        self.version += 1
        self.log = log or [text]
        return self.log

    def apply(self, request: EditRequest) -> list[str]:
        """Carry out a checked edit; :class:`Refused` (graph unchanged) when the result is invalid."""
        if request.kind == "restore_node":
            return self._restore(request)
        try:
            result = apply_edits(self._graph, request.ops)
        except ValueError as exc:
            raise BadRequest(str(exc), edge=request.edge) from None
        report = validate(result.graph)
        if not report.ok:
            messages = "; ".join(i.message for i in report.errors)
            raise Refused(
                f"{request.text}: refused by the validator: {messages}",
                issues=report.to_dict()["issues"],
                edge=request.edge,
            )
        if request.kind == "remove_node" and request.node is not None:
            self._stash[request.node] = list(self._graph.edges_of(request.node))
        return self._commit(result.graph, request.text, result.log)

    def _restore(self, request: EditRequest) -> list[str]:
        """Put an observed object back: its class, the edges it had when it was taken off (each kept
        only while the graph stays valid), else its support edge on the table by the rules."""
        nid = int(request.node)  # type: ignore[arg-type]
        if nid not in self.observed:
            raise NotFound(
                f"node: {nid} is not an observed object (observed: {sorted(self.observed)})", node=nid
            )
        if nid in self._graph:
            raise Conflict(f"node: {self._graph.label(nid)} is already in the goal graph", node=nid)
        g = self._graph.copy()
        g.add_node(self.observed[nid], nid)
        log = [f"restored node {g.label(nid)}"]
        edges = self._stash.get(nid)
        if edges is None and TABLE_NODE in g:
            rules = default_rules()
            rel = rules.support_relation.get(self.observed[nid], rules.support_relation.get("*"))
            edges = [Edge(nid, rel, TABLE_NODE)] if rel else []
        for e in edges or []:
            if e.subject not in g or e.object not in g or g.has_edge(e.subject, e.relation, e.object):
                continue
            g.add_edge(e.subject, e.relation, e.object)
            if validate(g).ok:
                log.append(f"added '{g.describe_edge(e)}'")
            else:
                g.remove_edge(e.subject, e.relation, e.object)
                log.append(f"left out '{g.describe_edge(e)}' (it contradicts the graph now)")
        return self._commit(self.checked(g, request.text), request.text, log)

    def replace(self, graph: SceneGraph, text: str) -> list[str]:
        """Make ``graph`` the goal (a loaded file, the commonsense graph again); undoable."""
        return self._commit(self.checked(graph.copy(), text), text, [text])

    def reset(self) -> list[str]:
        """Back to the commonsense graph of the observed objects (undoable)."""
        return self.replace(start_graph(self.observed, self._graph.scene_id), "back to the commonsense graph")

    def undo(self) -> list[str]:
        """Undo the last change; :class:`Conflict` when there is none."""
        if not self._undo:
            raise Conflict("undo: nothing to undo")
        entry = self._undo.pop()
        self._redo.append(_Entry(self._graph, entry.text))
        self._graph = entry.graph
        self.version += 1
        self.log = [f"undid: {entry.text}"]
        return self.log

    def redo(self) -> list[str]:
        """Redo the last undone change; :class:`Conflict` when there is none."""
        if not self._redo:
            raise Conflict("redo: nothing to redo")
        entry = self._redo.pop()
        self._undo.append(_Entry(self._graph, entry.text))
        self._graph = entry.graph
        self.version += 1
        self.log = [f"redid: {entry.text}"]
        return self.log

    # ------------------------------------------------------------------ the page's view
    def view(self, positions: Mapping[int, Any]) -> dict[str, Any]:
        """The JSON the page draws: nodes with positions (``positions``: ``{node: (x, y)}`` in [0, 1],
        y up), edges with keys, support captions, the removed objects, the validator's report."""
        g = self._graph
        tables = [n.id for n in g.nodes if n.cls == vocab.SUPPORT_CLASS]
        nodes = []
        for n in g.nodes:
            if n.cls == vocab.SUPPORT_CLASS:
                continue
            x, y = positions.get(n.id, (0.5, 0.5))
            nodes.append({"id": n.id, "cls": n.cls, "label": g.label(n.id), "x": float(x), "y": float(y)})
        edges = [
            {
                "key": edge_key(e),
                "subject": e.subject,
                "relation": e.name,
                "object": e.object,
                "text": g.describe_edge(e),
                "support": e.object in tables,
            }
            for e in g.edges
        ]
        return {
            "version": self.version,
            "graph": g.to_dict(),
            "nodes": nodes,
            "tables": tables,
            "edges": edges,
            "removed": [{"id": n, "cls": self.observed[n]} for n in self.removed()],
            "validation": validate(g).to_dict(),
            "undo": self.can_undo,
            "redo": self.can_redo,
            "log": list(self.log),
        }


@dataclass(frozen=True)
class _Observed:
    """What :func:`check_graph_against_observation` reads of an observed object: its class."""

    cls: str

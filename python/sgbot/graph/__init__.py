"""Scene graphs, SG-Bot's coarse stage.

* :class:`SceneGraph` (nodes with vocabulary classes, directed relation edges), lossless JSON in
  the authors' 3DSSG-style layout (:func:`load_graph`, :func:`save_graph`, :func:`load_graphs`),
  and the tensors a graph network needs (:meth:`SceneGraph.to_tensors`).
* Commonsense mode: :func:`commonsense_graph` applies a rule table (data: ``rules.json``).
* User-defined mode: :func:`apply_edits` with phrases (``"fork right of plate"``) and patches.
* :func:`validate`: unknown classes/relations, dangling ids, self edges, contradictions, each
  error naming its edges.
* Geometry: :func:`label_graph` (relations from boxes with the authors' tests) and
  :func:`satisfied` (per-edge truth and constraint accuracy).
* :func:`solve_layout`: graph-only placement of objects on a table.
* :func:`draw_graph`, :func:`draw_layout`: PNG drawings.

Importing this package is light: matplotlib loads only when drawing.
"""

from __future__ import annotations

from typing import Any

from sgbot.graph.core import ROOT_ID, Edge, GraphError, GraphTensors, Issue, Node, SceneGraph
from sgbot.graph.edit import (
    EditOp,
    EditResult,
    apply_edits,
    conflicting_edges,
    load_patch,
    parse_patch,
    parse_phrase,
    resolve_node,
    set_relation,
)
from sgbot.graph.io import (
    dumps,
    graph_from_dict,
    graph_to_dict,
    load_graph,
    load_graphs,
    loads,
    save_graph,
    save_graphs,
)
from sgbot.graph.relations import (
    GEOMETRIC_RELATIONS,
    EdgeCheck,
    RelationTests,
    SatisfactionReport,
    holding_relations,
    label_graph,
    label_relations,
    relation_holds,
    satisfied,
)
from sgbot.graph.rules import CommonsenseRules, commonsense_graph, default_rules
from sgbot.graph.validate import ValidationReport, validate, validate_document
from sgbot.scene.boxes import as_box, world_aabb
from sgbot.scene.table import TableSpec

__all__ = [
    "ROOT_ID",
    "Edge",
    "GraphError",
    "GraphTensors",
    "Issue",
    "Node",
    "SceneGraph",
    "EditOp",
    "EditResult",
    "apply_edits",
    "conflicting_edges",
    "load_patch",
    "parse_patch",
    "parse_phrase",
    "resolve_node",
    "set_relation",
    "GEOMETRIC_RELATIONS",
    "EdgeCheck",
    "RelationTests",
    "SatisfactionReport",
    "TableSpec",
    "as_box",
    "holding_relations",
    "label_graph",
    "label_relations",
    "relation_holds",
    "satisfied",
    "world_aabb",
    "dumps",
    "graph_from_dict",
    "graph_to_dict",
    "load_graph",
    "load_graphs",
    "loads",
    "save_graph",
    "save_graphs",
    "CommonsenseRules",
    "commonsense_graph",
    "default_rules",
    "ValidationReport",
    "validate",
    "validate_document",
    "Pose2D",
    "UnsatisfiedEdge",
    "Layout",
    "solve_layout",
    "choose_anchor",
    "draw_graph",
    "draw_layout",
]

_LAZY = {
    "Pose2D": "solver",
    "UnsatisfiedEdge": "solver",
    "Layout": "solver",
    "solve_layout": "solver",
    "choose_anchor": "solver",
    "draw_graph": "draw",
    "draw_layout": "draw",
}


def __getattr__(name: str) -> Any:
    """Load the solver and the drawing code (matplotlib) only when first used."""
    if name in _LAZY:
        import importlib

        mod = importlib.import_module(f".{_LAZY[name]}", __name__)
        value = getattr(mod, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

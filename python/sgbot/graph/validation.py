"""Validation of scene graphs: structure and contradictions, with messages naming the edges.

Kinds of :class:`~sgbot.graph.elements.Issue` reported (all errors unless marked):

structure (also raised by :class:`SceneGraph` itself, collected here for documents):
    ``bad_json``, ``bad_document``, ``bad_node``, ``bad_edge``, ``unknown_class``,
    ``unknown_relation``, ``relation_mismatch``, ``scene_node``, ``duplicate_node``,
    ``duplicate_edge``, ``dangling``, ``self_edge``
contradictions:
    ``opposite``        A left B and A right B (or front/behind) on the same ordered pair
    ``mutual``          A left B and B left A (the pair ordered both ways)
    ``cycle``           a longer cycle in the left/right order (x) or the front/behind order (y),
                        e.g. A left B, B left C, C left A
    ``support_cycle``   A on/in B and B on/in A, or a longer support cycle
    ``support_kind``    more than one of standing on / lying on / lying in on one ordered pair
    ``support_spatial`` A on/in B and an order relation between A and B (A's centre lies over B,
                        so it is neither left, right, in front of nor behind it)
    ``table_relation``  the support table as subject of an edge, or ordered against an object
warnings:
    ``none_edge``       an explicit relation-0 ("none") edge; it constrains nothing
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from sgbot.base import vocab
from sgbot.graph.contradictions import find_contradictions
from sgbot.graph.core import SceneGraph
from sgbot.graph.elements import GraphError, Issue

__all__ = [
    "ValidationReport",
    "validate",
    "validate_document",
    "check_graph_against_observation",
]


@dataclass
class ValidationReport:
    """The outcome of :func:`validate`.

    Attributes:
        issues: every finding, errors first in detection order, then warnings.
        graph: the parsed graph, or ``None`` when the document could not be parsed.
    """

    issues: list[Issue] = field(default_factory=list)
    graph: SceneGraph | None = None

    @property
    def errors(self) -> list[Issue]:
        return [i for i in self.issues if i.severity == "error"]

    @property
    def warnings(self) -> list[Issue]:
        return [i for i in self.issues if i.severity == "warning"]

    @property
    def ok(self) -> bool:
        """True when there is no error (warnings allowed)."""
        return not self.errors

    def kinds(self) -> list[str]:
        return [i.kind for i in self.issues]

    def raise_if_invalid(self, *, strict: bool = False) -> None:
        """Raise :class:`GraphError` on errors (and on warnings when ``strict``)."""
        bad = self.issues if strict else self.errors
        if bad:
            raise GraphError(bad)

    def __str__(self) -> str:
        if not self.issues:
            return "ok: no problems found"
        head = f"{len(self.errors)} error(s), {len(self.warnings)} warning(s)"
        return head + "\n" + "\n".join(f"  {i}" for i in self.issues)

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "issues": [
                {
                    "severity": i.severity,
                    "kind": i.kind,
                    "message": i.message,
                    "edges": [[e.subject, e.object, e.relation, e.name] for e in i.edges],
                    "nodes": list(i.nodes),
                }
                for i in self.issues
            ],
        }


def validate(graph: SceneGraph | Mapping[str, Any]) -> ValidationReport:
    """Check a graph (or a JSON document of one) and report every problem.

    Structural problems of a document (unknown class or relation, dangling ids, self edges,
    duplicates, malformed rows) are collected together; when the document parses, its
    contradictions are reported too.  Nothing is dropped: every edge named by a problem is in
    that issue's ``edges``.
    """
    if not isinstance(graph, SceneGraph):
        return validate_document(graph)
    issues = find_contradictions(graph)
    for e in graph.edges:
        if e.relation == vocab.NONE_RELATION:
            issues.append(
                Issue(
                    "none_edge",
                    f"'{graph.describe_edge(e)}' has relation 'none' (id 0), which constrains nothing; "
                    "it is kept as given",
                    edges=(e,),
                    severity="warning",
                )
            )
    errors = [i for i in issues if i.severity == "error"]
    warnings = [i for i in issues if i.severity != "error"]
    return ValidationReport(errors + warnings, graph)


def validate_document(data: Mapping[str, Any] | str) -> ValidationReport:
    """Like :func:`validate` for JSON text or an already-decoded JSON object."""
    try:
        graph = SceneGraph.from_json(data) if isinstance(data, str) else SceneGraph.from_dict(data)
    except GraphError as exc:
        return ValidationReport(list(exc.issues), None)
    return validate(graph)


def check_graph_against_observation(graph: Any, objs: Mapping[int, Any]) -> tuple[list[int], tuple[int, ...]]:
    """``(kept object nodes, removed nodes)`` of a goal graph and the observed objects.

    Raises:
        ValueError: a graph object that was not observed, or a class that differs from the observed one.
    """
    if not isinstance(graph, SceneGraph):
        raise ValueError(f"graph: expected a SceneGraph or None, got {type(graph).__name__}")
    cls_of = graph.classes
    kept = sorted(n for n, c in cls_of.items() if c != vocab.SUPPORT_CLASS)
    unseen = [n for n in kept if n not in objs]
    if unseen:
        raise ValueError(
            f"graph: node(s) {unseen} are not observed (observed: {sorted(objs)}); the goal can only "
            "hold objects that are on the table"
        )
    wrong = [
        f"{n}: graph {cls_of[n]!r} vs observed {objs[n].cls!r}"
        for n in kept
        if vocab.normalise_class(objs[n].cls) != cls_of[n]
    ]
    if wrong:
        raise ValueError(f"graph: classes differ from the observation ({'; '.join(wrong)})")
    removed = tuple(sorted(n for n in objs if n not in cls_of))
    return kept, removed

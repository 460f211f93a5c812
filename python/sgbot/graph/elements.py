"""The parts of a scene graph: object nodes, directed relation edges, and the issues found in them.

A :class:`Node` is an object with an integer id (>= 0), a class of :mod:`sgbot.base.vocab` and optional
JSON-serialisable attributes; an :class:`Edge` is ``(subject, relation, object)`` read "subject REL
object" (``fork left plate``: the fork is left of the plate).  Both check themselves on construction.
An :class:`Issue` is one finding of a check (:class:`~sgbot.graph.core.SceneGraph`'s own, a document's,
or :func:`sgbot.graph.validate`'s); :class:`GraphError` carries every issue found, not just the first.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from sgbot.base import vocab

__all__ = [
    "Node",
    "Edge",
    "Issue",
    "GraphError",
    "check_node_id",
    "check_json_value",
    "coerce_node",
    "coerce_edge",
    "coerce_all",
]

T = TypeVar("T")


def check_node_id(value: object, argument: str) -> int:
    """``value`` as a node id (an int >= 0); ``ValueError`` naming ``argument``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{argument}: node ids are ints >= 0, got {value!r}")
    if int(value) < 0:
        raise ValueError(f"{argument}: node ids are ints >= 0, got {value!r}")
    return int(value)


def check_json_value(value: Any, argument: str) -> None:
    """``ValueError`` naming ``argument`` unless ``value`` is JSON-serialisable (no NaN)."""
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{argument}: must be JSON-serialisable, got {value!r} ({exc})") from None


@dataclass(frozen=True)
class Node:
    """An object node.

    Attributes:
        id: integer id, unique in its graph (the authors' ``global_id``), >= 0.
        cls: class name of :data:`sgbot.base.vocab.CLASSES` (never ``_scene_``).
        attributes: free JSON-serialisable attributes (e.g. ``{"name": "fork_3"}``).
    """

    id: int
    cls: str
    attributes: Mapping[str, Any] = field(default_factory=dict, compare=True, hash=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "id", check_node_id(self.id, "Node.id"))
        cls = vocab.normalise_class(self.cls, argument=f"Node({self.id}).cls")
        if cls == vocab.SCENE_CLASS:
            raise ValueError(f"Node({self.id}).cls: '_scene_' is the implicit root and cannot be a node")
        object.__setattr__(self, "cls", cls)
        if not isinstance(self.attributes, Mapping):
            raise ValueError(f"Node({self.id}).attributes: expected a mapping, got {self.attributes!r}")
        attrs = dict(self.attributes)
        for k in attrs:
            if not isinstance(k, str):
                raise ValueError(f"Node({self.id}).attributes: keys must be str, got {k!r}")
        check_json_value(attrs, f"Node({self.id}).attributes")
        object.__setattr__(self, "attributes", attrs)

    @property
    def class_id(self) -> int:
        """Class id of :data:`sgbot.base.vocab.CLASSES`."""
        return vocab.class_id(self.cls)

    @property
    def name(self) -> str:
        """``attributes["name"]`` if set, else ``"{class}_{id}"`` (the authors' naming)."""
        n = self.attributes.get("name")
        return n if isinstance(n, str) and n else f"{self.cls}_{self.id}"


@dataclass(frozen=True, order=True)
class Edge:
    """A directed relation edge "subject REL object".

    ``relation`` is stored as the relation id of :data:`sgbot.base.vocab.RELATIONS`; the constructor
    also accepts a name or spelling (``Edge(2, "left", 5) == Edge(2, 1, 5)``).
    """

    subject: int
    relation: int
    object: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "subject", check_node_id(self.subject, "Edge.subject"))
        object.__setattr__(self, "object", check_node_id(self.object, "Edge.object"))
        object.__setattr__(self, "relation", vocab.relation_id(self.relation, argument="Edge.relation"))

    @property
    def name(self) -> str:
        """Relation name (``"left"``, ``"close by"`` ...)."""
        return vocab.RELATIONS[self.relation]

    def reversed_pair(self) -> tuple[int, int]:
        return (self.object, self.subject)

    def __str__(self) -> str:
        return f"{self.subject} {self.name} {self.object}"

    def as_triple(self) -> tuple[int, str, int]:
        """``(subject, relation name, object)``."""
        return (self.subject, self.name, self.object)


@dataclass(frozen=True)
class Issue:
    """One validation finding.

    Attributes:
        kind: machine-readable kind, e.g. ``"opposite"``, ``"mutual"``, ``"cycle"``,
            ``"dangling"``, ``"self_edge"``, ``"unknown_class"`` (see :mod:`sgbot.graph.validation`).
        message: a human sentence naming the nodes and edges involved.
        edges: the edges involved (in graph order), possibly empty.
        nodes: the node ids involved, possibly empty.
        severity: ``"error"`` or ``"warning"``.
    """

    kind: str
    message: str
    edges: tuple[Edge, ...] = ()
    nodes: tuple[int, ...] = ()
    severity: str = "error"

    def __str__(self) -> str:
        return f"{self.severity}: [{self.kind}] {self.message}"


class GraphError(ValueError):
    """A ``ValueError`` that carries every :class:`Issue` found."""

    def __init__(self, issues: Sequence[Issue], prefix: str = "invalid scene graph") -> None:
        self.issues: tuple[Issue, ...] = tuple(issues)
        lines = "\n  ".join(str(i) for i in self.issues)
        super().__init__(f"{prefix} ({len(self.issues)} problem(s)):\n  {lines}")


def coerce_node(item: Any, index: int) -> Node:
    """A :class:`Node` from a Node, ``(id, class[, attributes])`` or a mapping; ``ValueError`` naming ``nodes[index]``."""
    if isinstance(item, Node):
        return item
    if isinstance(item, Mapping):
        unknown = set(item) - {"id", "class", "cls", "attributes"}
        if unknown:
            raise ValueError(f"nodes[{index}]: unknown keys {sorted(unknown)}")
        cls = item.get("class", item.get("cls"))
        return Node(item.get("id"), cls, item.get("attributes", {}))  # type: ignore[arg-type]
    if isinstance(item, Sequence) and not isinstance(item, str) and len(item) in (2, 3):
        return Node(*item)
    raise ValueError(f"nodes[{index}]: expected a Node, (id, class[, attributes]) or a mapping, got {item!r}")


def coerce_edge(item: Any, index: int) -> Edge:
    """An :class:`Edge` from an Edge, ``(subject, relation, object)`` or a mapping; ``ValueError`` naming ``edges[index]``."""
    if isinstance(item, Edge):
        return item
    if isinstance(item, Mapping):
        unknown = set(item) - {"subject", "relation", "object"}
        if unknown:
            raise ValueError(f"edges[{index}]: unknown keys {sorted(unknown)}")
        return Edge(item.get("subject"), item.get("relation"), item.get("object"))  # type: ignore[arg-type]
    if isinstance(item, Sequence) and not isinstance(item, str) and len(item) == 3:
        return Edge(*item)
    raise ValueError(
        f"edges[{index}]: expected an Edge, (subject, relation, object) or a mapping, got {item!r}"
    )


def coerce_all(
    items: Iterable[Any],
    coerce: Callable[[Any, int], T],
    where: str,
    unknown: str,
    bad: str,
    issues: list[Issue],
) -> Iterator[T]:
    """Each of ``items`` that ``coerce(item, index)`` accepts, in order; each one it refuses adds an
    :class:`Issue` to ``issues``: kind ``unknown`` (e.g. ``"unknown_class"``) when the message says so
    (``"unknown class"``), else ``bad``, the message prefixed by ``where[index]``."""
    for i, item in enumerate(items):
        try:
            value = coerce(item, i)
        except ValueError as exc:
            kind = unknown if unknown.replace("_", " ") in str(exc) else bad
            issues.append(Issue(kind, f"{where}[{i}]: {exc}"))
            continue
        yield value

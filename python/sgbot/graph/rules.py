"""Commonsense mode: goal scene graphs from the observed classes, driven by a rule table.

The rules are data (``rules.json`` next to this file, readable and documented in its
``description``); :class:`CommonsenseRules` loads, checks and applies them.  A user can replace
the table with their own file, or extend it: a file with ``"extends": "default"`` starts from the
shipped table and replaces only the keys (and the per-class entries) it gives.

Semantics of a table (all deterministic for a given input):

* ``remove``: classes taken off the table (obstacles); their nodes are not in the goal graph,
  so ``M <= N`` nodes remain.  The removed ids are recorded in ``graph.meta["removed"]``.
* ``classes[C].cases``: a node of class C gets the edges of *every* case whose ``if`` classes
  are all present and whose ``unless`` classes are all absent; an edge ``[relation, target]``
  points at the first node (lowest id) of the target class, which must be listed in ``if``.
* ``classes[C].repeat``: the k-th node of class C (by id) gets ``REL`` to the (k-1)-th
  (two forks: the second is left of the first).
* ``classes[C].otherwise``: ``"row"`` puts the first node of C, when it got no case edge, in a
  row chained along ``row`` (member k ``REL`` member k-1, in class-id order); ``"none"`` leaves it
  unconnected.
* ``support``: when a node of ``support.class`` is present, every other node gets the relation
  ``support.relation[its class]`` (or ``"*"``) to the first such node.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sgbot.base import vocab
from sgbot.base.files import read_json
from sgbot.graph.core import SceneGraph
from sgbot.graph.elements import Edge
from sgbot.graph.rule_table import ClassRule, check_table, default_table

__all__ = ["CommonsenseRules", "commonsense_graph", "default_rules"]


@dataclass(frozen=True)
class CommonsenseRules:
    """A checked commonsense rule table (see the module docstring for the semantics)."""

    name: str
    version: int
    description: str
    remove: frozenset[str]
    row: str | None
    support_class: str | None
    support_relation: Mapping[str, str]
    classes: Mapping[str, ClassRule]

    # ------------------------------------------------------------------ loading
    @classmethod
    def default(cls) -> CommonsenseRules:
        """The shipped table (``sgbot/graph/rules.json``)."""
        return default_rules()

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> CommonsenseRules:
        """Load a table from a JSON file; ``"extends": "default"`` merges over the shipped one."""
        return cls.from_dict(read_json(path, argument="rules"), where=str(Path(path)))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = "rules") -> CommonsenseRules:
        """Check and build a table (:func:`~sgbot.graph.rule_table.check_table`); ``GraphError`` lists
        every problem with its location."""
        return cls(**check_table(data, where=where))

    def to_dict(self) -> dict[str, Any]:
        """The JSON table (``from_dict(to_dict())`` is the same table)."""
        out: dict[str, Any] = {
            "name": self.name,
            "version": self.version,
            "description": self.description,
            "remove": sorted(self.remove, key=vocab.class_id),
            "row": self.row,
        }
        if self.support_class is not None:
            out["support"] = {"class": self.support_class, "relation": dict(self.support_relation)}
        out["classes"] = {
            c: {
                "repeat": r.repeat,
                "otherwise": r.otherwise,
                "cases": [
                    {
                        "if": list(k.if_present),
                        **({"unless": list(k.unless)} if k.unless else {}),
                        "edges": [list(e) for e in k.edges],
                    }
                    for k in r.cases
                ],
            }
            for c, r in self.classes.items()
        }
        return out

    # ------------------------------------------------------------------ applying
    def apply(
        self,
        classes: Sequence[str] | Mapping[int, str],
        *,
        scene_id: str | None = None,
    ) -> SceneGraph:
        """The goal graph for the observed objects.

        Args:
            classes: the observed objects' classes, as a list (node ids 0..N-1 in order) or as a
                mapping ``{node id: class}`` (ids kept, so goal nodes match observed objects).
            scene_id: optional ``scene_id`` of the result.

        Returns:
            A :class:`SceneGraph` with the kept nodes (in input order) and the rule edges;
            ``meta`` records ``source``, ``rules`` and ``removed`` (``{id: class}``).
        """
        norm = _observed(classes)
        removed = {nid: c for nid, c in norm if c in self.remove}
        kept = [(nid, c) for nid, c in norm if c not in self.remove]
        graph = SceneGraph(
            kept,
            scene_id=scene_id,
            meta={
                "source": "commonsense",
                "rules": self.name,
                "removed": {str(k): v for k, v in removed.items()},
            },
        )
        present = {c for _, c in kept}
        instances: dict[str, list[int]] = {}
        for nid, c in sorted(kept):
            instances.setdefault(c, []).append(nid)
        first = {c: ids[0] for c, ids in instances.items()}

        edges = self._edges(kept, present, instances, first)
        for e in edges:
            graph.add_edge(e.subject, e.relation, e.object)
        return graph

    def _edges(
        self,
        kept: list[tuple[int, str]],
        present: set[str],
        instances: Mapping[str, list[int]],
        first: Mapping[str, int],
    ) -> list[Edge]:
        """The rule edges of the kept nodes, in rule order (cases, repeats, the row, the support), once each."""
        edges: list[Edge] = []
        seen: set[Edge] = set()

        def add(s: int, r: str, o: int) -> None:
            e = Edge(s, r, o)
            if e not in seen and s != o:
                seen.add(e)
                edges.append(e)

        placed: set[int] = set()
        for nid, c in sorted(kept):
            rule = self.classes[c]
            for case in rule.cases:
                if case.applies(present):
                    for r, t in case.edges:
                        add(nid, r, first[t])
                        placed.add(nid)
            ids = instances[c]
            k = ids.index(nid)
            if k > 0 and rule.repeat is not None:
                add(nid, rule.repeat, ids[k - 1])
        if self.row is not None:
            members = [
                first[c]
                for c in sorted(instances, key=vocab.class_id)
                if self.classes[c].otherwise == "row" and first[c] not in placed
            ]
            for a, b in zip(members[1:], members[:-1]):
                add(a, self.row, b)
        if self.support_class is not None and self.support_class in present:
            table = first[self.support_class]
            for nid, c in sorted(kept):
                if c == self.support_class:
                    continue
                add(nid, self.support_relation.get(c, self.support_relation["*"]), table)
        return edges


def _observed(classes: Sequence[str] | Mapping[int, str]) -> list[tuple[int, str]]:
    """``[(node id, class)]`` of the observed objects, classes normalised; ``ValueError`` listing every bad one."""
    if isinstance(classes, Mapping):
        items = list(classes.items())
    elif isinstance(classes, (str, bytes)):
        raise ValueError(f"classes: expected a list of class names, got the string {classes!r}")
    else:
        items = list(enumerate(classes))
    norm: list[tuple[int, str]] = []
    problems: list[str] = []
    for _i, (nid, c) in enumerate(items):
        try:
            cn = vocab.normalise_class(c, argument=f"classes[{nid!r}]")
            if cn == vocab.SCENE_CLASS:
                raise ValueError(f"classes[{nid!r}]: '_scene_' is the implicit root, not an object")
            norm.append((nid, cn))
        except ValueError as exc:
            problems.append(str(exc))
    if problems:
        raise ValueError("; ".join(problems))
    return norm


_DEFAULT: CommonsenseRules | None = None


def default_rules() -> CommonsenseRules:
    """The shipped rule table (loaded once)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = CommonsenseRules.from_dict(default_table(), where="sgbot/graph/rules.json")
    return _DEFAULT


def commonsense_graph(
    classes: Sequence[str] | Mapping[int, str],
    *,
    rules: CommonsenseRules | str | os.PathLike[str] | None = None,
    scene_id: str | None = None,
) -> SceneGraph:
    """The commonsense goal graph of the observed classes (see :class:`CommonsenseRules`).

    ``rules`` is a table, a path to a JSON table, or ``None`` for the shipped one.
    """
    if rules is None:
        table = default_rules()
    elif isinstance(rules, CommonsenseRules):
        table = rules
    else:
        table = CommonsenseRules.load(rules)
    return table.apply(classes, scene_id=scene_id)

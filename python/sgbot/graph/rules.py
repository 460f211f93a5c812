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

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

from sgbot.base import vocab
from sgbot.graph.core import Edge, GraphError, Issue, SceneGraph

__all__ = ["Case", "ClassRule", "CommonsenseRules", "commonsense_graph", "default_rules"]

_TOP_KEYS = {"name", "version", "description", "remove", "row", "support", "classes", "extends"}
_CLASS_KEYS = {"repeat", "otherwise", "cases", "description"}
_CASE_KEYS = {"if", "unless", "edges", "description"}


@dataclass(frozen=True)
class Case:
    """One rule case: when ``if_present`` classes are all present and ``unless`` classes all
    absent, add ``(node, relation, first node of target)`` for each ``(relation, target)``."""

    if_present: tuple[str, ...]
    unless: tuple[str, ...]
    edges: tuple[tuple[str, str], ...]

    def applies(self, present: set[str]) -> bool:
        return all(c in present for c in self.if_present) and not any(c in present for c in self.unless)


@dataclass(frozen=True)
class ClassRule:
    """The rule of one class: its cases, the relation between repeated instances, and what
    happens to a first instance that no case placed (``"row"`` or ``"none"``)."""

    cls: str
    cases: tuple[Case, ...]
    repeat: str | None
    otherwise: str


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
        p = Path(path)
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ValueError(f"rules: cannot read {str(p)!r}: {exc.strerror or exc}") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"rules: {str(p)!r} is not valid JSON: {exc}") from None
        return cls.from_dict(data, where=str(p))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = "rules") -> CommonsenseRules:
        """Check and build a table; ``GraphError`` lists every problem with its location."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: expected a JSON object, got {type(data).__name__}")
        data = dict(data)
        ext = data.pop("extends", None)
        if ext is not None:
            if ext != "default":
                raise ValueError(f'{where}.extends: only "default" can be extended, got {ext!r}')
            base = _default_dict()
            merged = {k: v for k, v in base.items()}
            for k, v in data.items():
                if k == "classes" and isinstance(v, Mapping):
                    classes = dict(base["classes"])
                    classes.update(v)
                    merged["classes"] = classes
                else:
                    merged[k] = v
            removed = merged.get("remove", [])
            if isinstance(removed, list) and isinstance(merged.get("classes"), dict):
                # A class the extension removes no longer needs its base entry.
                merged["classes"] = {
                    k: v
                    for k, v in merged["classes"].items()
                    if k not in removed or k in data.get("classes", {})
                }
            data = merged
        issues: list[Issue] = []

        def bad(msg: str) -> None:
            issues.append(Issue("bad_rules", msg))

        def cls_name(x: Any, loc: str) -> str | None:
            try:
                c = vocab.normalise_class(x, argument=loc)
            except ValueError as exc:
                bad(str(exc))
                return None
            if c == vocab.SCENE_CLASS:
                bad(f"{loc}: '_scene_' is the implicit root and takes no rule")
                return None
            return c

        def rel_name(x: Any, loc: str, allow_none: bool = False) -> str | None:
            if x is None and allow_none:
                return None
            try:
                r = vocab.normalise_relation(x, argument=loc)
            except ValueError as exc:
                bad(str(exc))
                return None
            if r == "none":
                bad(f"{loc}: relation 'none' constrains nothing; leave the edge out")
                return None
            return r

        for k in sorted(set(data) - _TOP_KEYS):
            bad(f"{where}: unknown key {k!r} (known: {', '.join(sorted(_TOP_KEYS))})")
        name = data.get("name", "custom")
        version = data.get("version", 1)
        description = data.get("description", "")
        if not isinstance(name, str):
            bad(f"{where}.name: expected a string")
        if isinstance(version, bool) or not isinstance(version, int):
            bad(f"{where}.version: expected an int")
        remove_raw = data.get("remove", [])
        remove: set[str] = set()
        if not isinstance(remove_raw, list):
            bad(f"{where}.remove: expected a list of classes")
        else:
            for i, c in enumerate(remove_raw):
                cn = cls_name(c, f"{where}.remove[{i}]")
                if cn:
                    remove.add(cn)
        row = rel_name(data.get("row"), f"{where}.row", allow_none=True)

        support_class: str | None = None
        support_relation: dict[str, str] = {}
        sup = data.get("support")
        if sup is not None:
            if not isinstance(sup, Mapping) or set(sup) - {"class", "relation"}:
                bad(f'{where}.support: expected {{"class": ..., "relation": {{class or \'*\': relation}}}}')
            else:
                support_class = cls_name(sup.get("class"), f"{where}.support.class")
                rel_map = sup.get("relation", {})
                if not isinstance(rel_map, Mapping):
                    bad(f"{where}.support.relation: expected an object {{class or '*': relation}}")
                    rel_map = {}
                for k, v in rel_map.items():
                    key = k if k == "*" else cls_name(k, f"{where}.support.relation key")
                    r = rel_name(v, f"{where}.support.relation[{k!r}]")
                    if key and r:
                        if r not in vocab.SUPPORT_RELATIONS:
                            bad(f"{where}.support.relation[{k!r}]: {r!r} is not a support relation")
                        support_relation[key] = r
                if "*" not in support_relation:
                    bad(f"{where}.support.relation: needs a '*' entry for the other classes")

        classes: dict[str, ClassRule] = {}
        raw_classes = data.get("classes")
        if not isinstance(raw_classes, Mapping):
            bad(f"{where}.classes: expected an object {{class: rule}}")
            raw_classes = {}
        for key, entry in raw_classes.items():
            loc = f"{where}.classes[{key!r}]"
            c = cls_name(key, loc)
            if c is None:
                continue
            if c in remove:
                bad(f"{loc}: class {c!r} is also in 'remove'; a removed class takes no rule")
                continue
            if not isinstance(entry, Mapping):
                bad(f"{loc}: expected an object with 'cases', 'repeat', 'otherwise'")
                continue
            for k in sorted(set(entry) - _CLASS_KEYS):
                bad(f"{loc}: unknown key {k!r} (known: {', '.join(sorted(_CLASS_KEYS))})")
            repeat = rel_name(entry.get("repeat"), f"{loc}.repeat", allow_none=True)
            otherwise = entry.get("otherwise", "none")
            if otherwise not in ("row", "none"):
                bad(f'{loc}.otherwise: expected "row" or "none", got {otherwise!r}')
            cases: list[Case] = []
            raw_cases = entry.get("cases", [])
            if not isinstance(raw_cases, list):
                bad(f"{loc}.cases: expected a list")
                raw_cases = []
            for j, case in enumerate(raw_cases):
                cl = f"{loc}.cases[{j}]"
                if not isinstance(case, Mapping):
                    bad(f"{cl}: expected an object with 'if', 'unless', 'edges'")
                    continue
                for k in sorted(set(case) - _CASE_KEYS):
                    bad(f"{cl}: unknown key {k!r} (known: {', '.join(sorted(_CASE_KEYS))})")
                ifp = [cls_name(x, f"{cl}.if") for x in _as_list(case.get("if", []), f"{cl}.if", bad)]
                unl = [
                    cls_name(x, f"{cl}.unless") for x in _as_list(case.get("unless", []), f"{cl}.unless", bad)
                ]
                edges: list[tuple[str, str]] = []
                for m, pair in enumerate(_as_list(case.get("edges", []), f"{cl}.edges", bad)):
                    el = f"{cl}.edges[{m}]"
                    if not isinstance(pair, list) or len(pair) != 2:
                        bad(f"{el}: expected [relation, target class], got {pair!r}")
                        continue
                    r = rel_name(pair[0], f"{el} relation")
                    t = cls_name(pair[1], f"{el} target")
                    if r is None or t is None:
                        continue
                    if t == c:
                        bad(f"{el}: target {t!r} is the rule's own class; use 'repeat' for instances")
                        continue
                    if t not in ifp:
                        bad(f"{el}: target {t!r} must be listed in the case's 'if' (it must be present)")
                        continue
                    edges.append((r, t))
                if not edges:
                    bad(f"{cl}: a case needs at least one edge")
                overlap = set(ifp) & set(unl)
                if overlap - {None}:
                    bad(f"{cl}: classes {sorted(overlap - {None})} are in both 'if' and 'unless'")
                cases.append(Case(tuple(x for x in ifp if x), tuple(x for x in unl if x), tuple(edges)))
            classes[c] = ClassRule(c, tuple(cases), repeat, otherwise)
        missing = [c for c in vocab.OBJECT_CLASSES if c not in classes and c not in remove]
        if missing:
            bad(
                f"{where}.classes: every class needs a rule or a place in 'remove'; missing: {', '.join(missing)}"
            )
        if issues:
            raise GraphError(issues, prefix=f"invalid commonsense rules {where}")
        return cls(
            name=name,
            version=int(version),
            description=str(description),
            remove=frozenset(remove),
            row=row,
            support_class=support_class,
            support_relation=MappingProxyType(dict(support_relation)),
            classes=MappingProxyType(dict(sorted(classes.items(), key=lambda kv: vocab.class_id(kv[0])))),
        )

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
        for e in edges:
            graph.add_edge(e.subject, e.relation, e.object)
        return graph


def _as_list(x: Any, loc: str, bad: Any) -> list[Any]:
    if isinstance(x, list):
        return x
    if isinstance(x, str):
        return [x]
    bad(f"{loc}: expected a list, got {x!r}")
    return []


def _default_dict() -> dict[str, Any]:
    text = resources.files("sgbot.graph").joinpath("rules.json").read_text(encoding="utf-8")
    return json.loads(text)


_DEFAULT: CommonsenseRules | None = None


def default_rules() -> CommonsenseRules:
    """The shipped rule table (loaded once)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = CommonsenseRules.from_dict(_default_dict(), where="sgbot/graph/rules.json")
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

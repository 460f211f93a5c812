"""The commonsense rule table as data: its JSON form checked into cases and class rules.

:func:`check_table` reads a table (the shipped ``rules.json``, a user's file, or a file that
``"extends": "default"``) and returns the fields of a :class:`~sgbot.graph.rules.CommonsenseRules`,
or raises :class:`~sgbot.graph.elements.GraphError` listing every problem with its location
(``rules.classes['fork'].cases[0].edges[1] target``).  The semantics of the keys are in
:mod:`sgbot.graph.rules`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from types import MappingProxyType
from typing import Any

from sgbot.base import vocab
from sgbot.graph.elements import GraphError, Issue

__all__ = ["Case", "ClassRule", "default_table", "merge_extension", "check_table"]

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


def default_table() -> dict[str, Any]:
    """The shipped table's JSON object (``sgbot/graph/rules.json``), read afresh."""
    text = resources.files("sgbot.graph").joinpath("rules.json").read_text(encoding="utf-8")
    return json.loads(text)


def merge_extension(data: Mapping[str, Any], where: str) -> dict[str, Any]:
    """``data`` without ``extends``; with ``"extends": "default"``, merged over the shipped table (its
    per-class entries replaced one by one; the classes ``data`` removes lose their base entry)."""
    data = dict(data)
    ext = data.pop("extends", None)
    if ext is None:
        return data
    if ext != "default":
        raise ValueError(f'{where}.extends: only "default" can be extended, got {ext!r}')
    base = default_table()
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
            k: v for k, v in merged["classes"].items() if k not in removed or k in data.get("classes", {})
        }
    return merged


class _Checker:
    """Collects the problems of one table (``issues``) while converting its names."""

    def __init__(self) -> None:
        self.issues: list[Issue] = []

    def bad(self, msg: str) -> None:
        self.issues.append(Issue("bad_rules", msg))

    def cls_name(self, x: Any, loc: str) -> str | None:
        try:
            c = vocab.normalise_class(x, argument=loc)
        except ValueError as exc:
            self.bad(str(exc))
            return None
        if c == vocab.SCENE_CLASS:
            self.bad(f"{loc}: '_scene_' is the implicit root and takes no rule")
            return None
        return c

    def rel_name(self, x: Any, loc: str, allow_none: bool = False) -> str | None:
        if x is None and allow_none:
            return None
        try:
            r = vocab.normalise_relation(x, argument=loc)
        except ValueError as exc:
            self.bad(str(exc))
            return None
        if r == "none":
            self.bad(f"{loc}: relation 'none' constrains nothing; leave the edge out")
            return None
        return r

    def as_list(self, x: Any, loc: str) -> list[Any]:
        if isinstance(x, list):
            return x
        if isinstance(x, str):
            return [x]
        self.bad(f"{loc}: expected a list, got {x!r}")
        return []

    def unknown_keys(self, entry: Mapping[str, Any], known: set[str], loc: str) -> None:
        for k in sorted(set(entry) - known):
            self.bad(f"{loc}: unknown key {k!r} (known: {', '.join(sorted(known))})")


def _support(ck: _Checker, sup: Any, where: str) -> tuple[str | None, dict[str, str]]:
    """``(support class, {class or '*': support relation})`` of the ``support`` entry."""
    support_class: str | None = None
    support_relation: dict[str, str] = {}
    if sup is None:
        return support_class, support_relation
    if not isinstance(sup, Mapping) or set(sup) - {"class", "relation"}:
        ck.bad(f'{where}.support: expected {{"class": ..., "relation": {{class or \'*\': relation}}}}')
        return support_class, support_relation
    support_class = ck.cls_name(sup.get("class"), f"{where}.support.class")
    rel_map = sup.get("relation", {})
    if not isinstance(rel_map, Mapping):
        ck.bad(f"{where}.support.relation: expected an object {{class or '*': relation}}")
        rel_map = {}
    for k, v in rel_map.items():
        key = k if k == "*" else ck.cls_name(k, f"{where}.support.relation key")
        r = ck.rel_name(v, f"{where}.support.relation[{k!r}]")
        if key and r:
            if r not in vocab.SUPPORT_RELATIONS:
                ck.bad(f"{where}.support.relation[{k!r}]: {r!r} is not a support relation")
            support_relation[key] = r
    if "*" not in support_relation:
        ck.bad(f"{where}.support.relation: needs a '*' entry for the other classes")
    return support_class, support_relation


def _case(ck: _Checker, case: Any, c: str, cl: str) -> Case | None:
    """One case ``cl`` of class ``c``'s rule, or ``None`` when it is not an object."""
    if not isinstance(case, Mapping):
        ck.bad(f"{cl}: expected an object with 'if', 'unless', 'edges'")
        return None
    ck.unknown_keys(case, _CASE_KEYS, cl)
    ifp = [ck.cls_name(x, f"{cl}.if") for x in ck.as_list(case.get("if", []), f"{cl}.if")]
    unl = [ck.cls_name(x, f"{cl}.unless") for x in ck.as_list(case.get("unless", []), f"{cl}.unless")]
    edges: list[tuple[str, str]] = []
    for m, pair in enumerate(ck.as_list(case.get("edges", []), f"{cl}.edges")):
        el = f"{cl}.edges[{m}]"
        if not isinstance(pair, list) or len(pair) != 2:
            ck.bad(f"{el}: expected [relation, target class], got {pair!r}")
            continue
        r = ck.rel_name(pair[0], f"{el} relation")
        t = ck.cls_name(pair[1], f"{el} target")
        if r is None or t is None:
            continue
        if t == c:
            ck.bad(f"{el}: target {t!r} is the rule's own class; use 'repeat' for instances")
            continue
        if t not in ifp:
            ck.bad(f"{el}: target {t!r} must be listed in the case's 'if' (it must be present)")
            continue
        edges.append((r, t))
    if not edges:
        ck.bad(f"{cl}: a case needs at least one edge")
    overlap = set(ifp) & set(unl)
    if overlap - {None}:
        ck.bad(f"{cl}: classes {sorted(overlap - {None})} are in both 'if' and 'unless'")
    return Case(tuple(x for x in ifp if x), tuple(x for x in unl if x), tuple(edges))


def _class_rule(ck: _Checker, key: Any, entry: Any, remove: set[str], where: str) -> ClassRule | None:
    """The rule of the ``classes`` entry ``key``, or ``None`` when it cannot be one."""
    loc = f"{where}.classes[{key!r}]"
    c = ck.cls_name(key, loc)
    if c is None:
        return None
    if c in remove:
        ck.bad(f"{loc}: class {c!r} is also in 'remove'; a removed class takes no rule")
        return None
    if not isinstance(entry, Mapping):
        ck.bad(f"{loc}: expected an object with 'cases', 'repeat', 'otherwise'")
        return None
    ck.unknown_keys(entry, _CLASS_KEYS, loc)
    repeat = ck.rel_name(entry.get("repeat"), f"{loc}.repeat", allow_none=True)
    otherwise = entry.get("otherwise", "none")
    if otherwise not in ("row", "none"):
        ck.bad(f'{loc}.otherwise: expected "row" or "none", got {otherwise!r}')
    raw_cases = entry.get("cases", [])
    if not isinstance(raw_cases, list):
        ck.bad(f"{loc}.cases: expected a list")
        raw_cases = []
    cases = [
        k for j, case in enumerate(raw_cases) if (k := _case(ck, case, c, f"{loc}.cases[{j}]")) is not None
    ]
    return ClassRule(c, tuple(cases), repeat, otherwise)


def check_table(data: Mapping[str, Any], *, where: str = "rules") -> dict[str, Any]:
    """The fields of a :class:`~sgbot.graph.rules.CommonsenseRules` from a table's JSON object.

    Raises:
        ValueError: ``data`` is not an object, or extends another table than ``"default"``.
        GraphError: listing every problem of the table, each with its location.
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a JSON object, got {type(data).__name__}")
    data = merge_extension(data, where)
    ck = _Checker()
    ck.unknown_keys(data, _TOP_KEYS, where)
    name = data.get("name", "custom")
    version = data.get("version", 1)
    description = data.get("description", "")
    if not isinstance(name, str):
        ck.bad(f"{where}.name: expected a string")
    if isinstance(version, bool) or not isinstance(version, int):
        ck.bad(f"{where}.version: expected an int")
    remove_raw = data.get("remove", [])
    remove: set[str] = set()
    if not isinstance(remove_raw, list):
        ck.bad(f"{where}.remove: expected a list of classes")
    else:
        for i, c in enumerate(remove_raw):
            cn = ck.cls_name(c, f"{where}.remove[{i}]")
            if cn:
                remove.add(cn)
    row = ck.rel_name(data.get("row"), f"{where}.row", allow_none=True)
    support_class, support_relation = _support(ck, data.get("support"), where)
    classes: dict[str, ClassRule] = {}
    raw_classes = data.get("classes")
    if not isinstance(raw_classes, Mapping):
        ck.bad(f"{where}.classes: expected an object {{class: rule}}")
        raw_classes = {}
    for key, entry in raw_classes.items():
        rule = _class_rule(ck, key, entry, remove, where)
        if rule is not None:
            classes[rule.cls] = rule
    missing = [c for c in vocab.OBJECT_CLASSES if c not in classes and c not in remove]
    if missing:
        ck.bad(
            f"{where}.classes: every class needs a rule or a place in 'remove'; missing: {', '.join(missing)}"
        )
    if ck.issues:
        raise GraphError(ck.issues, prefix=f"invalid commonsense rules {where}")
    return dict(
        name=name,
        version=int(version),
        description=str(description),
        remove=frozenset(remove),
        row=row,
        support_class=support_class,
        support_relation=MappingProxyType(dict(support_relation)),
        classes=MappingProxyType(dict(sorted(classes.items(), key=lambda kv: vocab.class_id(kv[0])))),
    )

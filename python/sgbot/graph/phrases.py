"""Short English phrases about scene graphs: node references and "SUBJECT RELATION OBJECT".

Phrases read "SUBJECT RELATION OBJECT", with articles and a verb allowed::

    "fork right of plate"            "the knife is to the left of the plate"
    "spoon in front of bowl"         "cup#2 close to teapot"      "3 lying in 5"
    "teaspoon_4 near cup"            "box on top of table"        "fork any plate" (remove)

A node reference is, in order of precedence: a node id (``3``), a node's ``name`` attribute,
``class#k`` (the k-th node of that class by id, from 1), ``class_ID`` / ``class:ID`` (node ID,
which must have that class), or a class name (or alias: spoon, mug, table, jug, pot, dish) when
exactly one node matches.  Ambiguous or unknown references raise ``ValueError`` listing the
candidates.  :mod:`sgbot.graph.edit` applies what they say.
"""

from __future__ import annotations

import re

from sgbot.base import vocab
from sgbot.graph.core import SceneGraph

__all__ = ["ANY_RELATION", "RELATION_PHRASES", "resolve_node", "parse_phrase"]

#: The relation of a phrase that removes every edge of a pair (``any``, ``*``, ``all``).
ANY_RELATION = "*"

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
_register(ANY_RELATION, "any", "*", "all")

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


def _classes_for(word: str) -> tuple[str, ...]:
    """The classes a word names: an alias, a class name, or either in the plural; ``()`` for none."""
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


def _candidates(graph: SceneGraph, word: str) -> list[int]:
    """Ids of the nodes whose class ``word`` names, in id order."""
    cs = set(_classes_for(word))
    return sorted(n.id for n in graph.nodes if n.cls in cs)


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

    m = re.fullmatch(r"(.+?)#(\d+)", key)
    if m and _classes_for(m.group(1)):
        ids = _candidates(graph, m.group(1))
        k = int(m.group(2))
        if not 1 <= k <= len(ids):
            raise ValueError(
                f"{argument}: {ref!r} asks for instance {k} but the graph has {len(ids)} node(s) "
                f"of that class {ids}"
            )
        return ids[k - 1]
    m = re.fullmatch(r"(.+?)[_:](\d+)", key)
    if m and _classes_for(m.group(1)):
        nid = int(m.group(2))
        if nid not in graph:
            raise ValueError(f"{argument}: {ref!r}: no node with id {nid} (ids: {graph.node_ids})")
        if graph.node(nid).cls not in _classes_for(m.group(1)):
            raise ValueError(
                f"{argument}: {ref!r}: node {nid} is a {graph.node(nid).cls}, not a {m.group(1)}"
            )
        return nid
    cls = _classes_for(key)
    if not cls:
        raise ValueError(
            f"{argument}: {ref!r} is neither a node id, a node name nor a class "
            f"(classes: {', '.join(vocab.OBJECT_CLASSES)})"
        )
    ids = _candidates(graph, key)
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
    if rel == ANY_RELATION and not allow_any:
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

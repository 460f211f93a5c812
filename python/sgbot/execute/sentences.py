"""The wording of the action log: object names (``the fork``, ``the cup #3`` when two cups are on
the table) and the sentence of a goal move (``moving the knife to the right of the plate``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from sgbot.base import vocab
from sgbot.scene.goal import GoalScene

__all__ = ["Names", "move_sentence"]

#: Relation phrases for the action log ("moving the knife to the right of the plate").
_PHRASES = {
    "left": "to the left of",
    "right": "to the right of",
    "front": "in front of",
    "behind": "behind",
    "close by": "close to",
    "standing on": "onto",
    "lying on": "onto",
    "lying in": "into",
    "symmetrical to": "symmetrical to",
}


class Names:
    """How the action log names an object: ``the <class>``, with ``#<node>`` when the class is
    on the table more than once."""

    def __init__(self, classes: Mapping[int, str]) -> None:
        self.classes = dict(classes)
        counts: dict[str, int] = {}
        for c in self.classes.values():
            counts[c] = counts.get(c, 0) + 1
        self._dup = {c for c, k in counts.items() if k > 1}

    def __call__(self, node: int) -> str:
        cls = self.classes.get(node, "object")
        return f"the {cls} #{node}" if cls in self._dup else f"the {cls}"

    def possessive(self, node: int) -> str:
        return self(node) + "'s"

    def join(self, nodes: Iterable[int]) -> str:
        names = [self(n) for n in nodes]
        if len(names) <= 1:
            return "".join(names)
        return ", ".join(names[:-1]) + " and " + names[-1]


def move_sentence(node: int, goal: GoalScene, names: Names) -> str:
    """The action-log sentence of a goal move: by its first goal-graph relation to another object
    (not the table), else by the first relation of another object to it, else ``to its goal``."""
    g = goal.graph
    if g is not None and node in g:
        edges = [
            e
            for e in g.edges
            if e.subject == node
            and e.object in g
            and g.node(e.object).cls != vocab.SUPPORT_CLASS
            and e.name in _PHRASES
        ]
        if edges:
            e = edges[0]
            return f"moving {names(node)} {_PHRASES[e.name]} {names(e.object)}"
        inverse = [
            e
            for e in g.edges
            if e.object == node
            and e.subject in g
            and e.name in vocab.INVERSE_RELATION
            and g.node(e.subject).cls != vocab.SUPPORT_CLASS
        ]
        if inverse:
            e = inverse[0]
            return f"moving {names(node)} {_PHRASES[vocab.INVERSE_RELATION[e.name]]} {names(e.subject)}"
    return f"moving {names(node)} to its goal"

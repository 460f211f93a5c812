"""The sgbot vocabulary: object classes, relations and class colours.

This module is the one source of truth for the ids the authors' SG-Bot dataset uses
(``classes.txt`` and ``relationships.txt``, see ``docs/dataset.md``).  Models store these ids in
checkpoints and datasets store them on disk, so **never reorder the tuples below**; append only.

Class ids (14)::

    0 _scene_   1 fork   2 knife   3 tablespoon   4 teaspoon   5 plate   6 bowl   7 cup
    8 teapot    9 pitcher   10 can   11 box   12 obstacle   13 support_table

Relation ids (10)::

    0 none   1 left   2 right   3 front   4 behind   5 close by   6 standing on   7 lying on
    8 lying in   9 symmetrical to

Relation 0 doubles as the ``_in_scene_`` edge from every object node to the ``_scene_`` root.

Relations read "subject REL object": ``fork left plate`` means the fork is left of the plate.
Frames: world z-up, metres; seen from the camera side of the table +x is right and +y is away
from the viewer, so *front* means smaller y (nearer the viewer) and *behind* larger y.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

__all__ = [
    "CLASSES",
    "RELATIONS",
    "NUM_CLASSES",
    "NUM_RELATIONS",
    "SCENE_CLASS",
    "SCENE_CLASS_ID",
    "IN_SCENE",
    "NONE_RELATION",
    "OBJECT_CLASSES",
    "CUTLERY",
    "SPOONS",
    "SUPPORT_CLASS",
    "OBSTACLE_CLASS",
    "SEGMENTERS",
    "ORDER_RELATIONS",
    "SUPPORT_RELATIONS",
    "INVERSE_RELATION",
    "RELATION_AXIS",
    "CLASS_COLOURS",
    "CLASS_ALIASES",
    "class_id",
    "class_name",
    "class_colour",
    "relation_id",
    "relation_name",
    "normalise_class",
    "normalise_relation",
]

#: Object classes, index = class id (authors' ``classes.txt`` with ``_scene_`` first).
CLASSES: tuple[str, ...] = (
    "_scene_",
    "fork",
    "knife",
    "tablespoon",
    "teaspoon",
    "plate",
    "bowl",
    "cup",
    "teapot",
    "pitcher",
    "can",
    "box",
    "obstacle",
    "support_table",
)

#: Relations, index = relation id (authors' ``relationships.txt``).
RELATIONS: tuple[str, ...] = (
    "none",
    "left",
    "right",
    "front",
    "behind",
    "close by",
    "standing on",
    "lying on",
    "lying in",
    "symmetrical to",
)

NUM_CLASSES: int = len(CLASSES)
NUM_RELATIONS: int = len(RELATIONS)

SCENE_CLASS: str = "_scene_"
SCENE_CLASS_ID: int = 0
#: Relation id of the implicit edge from each object to the ``_scene_`` root.
IN_SCENE: int = 0
NONE_RELATION: int = 0

#: Classes an object node may have (everything but the ``_scene_`` root).
OBJECT_CLASSES: tuple[str, ...] = CLASSES[1:]
CUTLERY: frozenset[str] = frozenset({"fork", "knife", "tablespoon", "teaspoon"})
SPOONS: frozenset[str] = frozenset({"tablespoon", "teaspoon"})
SUPPORT_CLASS: str = "support_table"
OBSTACLE_CLASS: str = "obstacle"

#: Segmenter names (:mod:`sgbot.observe.registry` makes them; here so the command line stays light).
SEGMENTERS: tuple[str, ...] = ("ground-truth", "geometric", "learned")

#: Relations that order two objects along one table axis.
ORDER_RELATIONS: frozenset[str] = frozenset({"left", "right", "front", "behind"})
#: Relations in which the object carries the subject.
SUPPORT_RELATIONS: frozenset[str] = frozenset({"standing on", "lying on", "lying in"})

#: ``A rel B`` holds iff ``B INVERSE_RELATION[rel] A`` holds (for the relations that have one).
INVERSE_RELATION: Mapping[str, str] = MappingProxyType(
    {"left": "right", "right": "left", "front": "behind", "behind": "front"}
)

#: Axis (0 = world x, 1 = world y) and sign of an order relation: ``A rel B`` means
#: ``sign * (coord(A) - coord(B)) < 0`` along ``axis``.
RELATION_AXIS: Mapping[str, tuple[int, int]] = MappingProxyType(
    {"left": (0, +1), "right": (0, -1), "front": (1, +1), "behind": (1, -1)}
)

#: Display colour per class (hex sRGB), used by drawings and the GUI.
CLASS_COLOURS: Mapping[str, str] = MappingProxyType(
    {
        "_scene_": "#9e9e9e",
        "fork": "#1f77b4",
        "knife": "#d62728",
        "tablespoon": "#2ca02c",
        "teaspoon": "#98df8a",
        "plate": "#f2e6c9",
        "bowl": "#ff7f0e",
        "cup": "#9467bd",
        "teapot": "#8c564b",
        "pitcher": "#17becf",
        "can": "#bcbd22",
        "box": "#e377c2",
        "obstacle": "#4d4d4d",
        "support_table": "#c9a66b",
    }
)

#: Everyday words accepted where a class name is expected (edit phrases); each maps to the
#: classes it may mean.
CLASS_ALIASES: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "spoon": ("tablespoon", "teaspoon"),
        "table": ("support_table",),
        "mug": ("cup",),
        "jug": ("pitcher",),
        "pot": ("teapot",),
        "dish": ("plate",),
    }
)

_CLASS_IDS = {name: i for i, name in enumerate(CLASSES)}
_RELATION_IDS = {name: i for i, name in enumerate(RELATIONS)}
# Spellings accepted for relation names: underscores, "of", "to the ... of", "in front of".
_RELATION_SPELLINGS = {
    **{name: name for name in RELATIONS},
    **{name.replace(" ", "_"): name for name in RELATIONS},
    "left of": "left",
    "right of": "right",
    "in front of": "front",
    "front of": "front",
    "in_front_of": "front",
    "close to": "close by",
    "closeby": "close by",
    "near": "close by",
    "next to": "close by",
    "symmetric to": "symmetrical to",
    "_in_scene_": "none",
    "in_scene": "none",
}


def normalise_class(name: object, *, argument: str = "class") -> str:
    """Return the canonical class name for ``name`` (case and spaces forgiven).

    Raises:
        ValueError: naming ``argument`` when ``name`` is not a class of the vocabulary.
    """
    if not isinstance(name, str):
        raise ValueError(f"{argument}: expected a class name (str), got {name!r}")
    key = name.strip().lower().replace(" ", "_").replace("-", "_")
    if key in _CLASS_IDS:
        return key
    raise ValueError(f"{argument}: unknown class {name!r}; known classes: {', '.join(CLASSES)}")


def normalise_relation(name: object, *, argument: str = "relation") -> str:
    """Return the canonical relation name for a name, a common spelling, or an id.

    Accepts ``"close_by"``, ``"left of"``, ``"in front of"``, ints ``0..9`` and the like.

    Raises:
        ValueError: naming ``argument`` when ``name`` is not a relation of the vocabulary.
    """
    if isinstance(name, bool):
        raise ValueError(f"{argument}: expected a relation name or id, got {name!r}")
    if isinstance(name, int):
        return relation_name(name, argument=argument)
    if not isinstance(name, str):
        raise ValueError(f"{argument}: expected a relation name or id, got {name!r}")
    key = " ".join(name.strip().lower().split())
    if key in _RELATION_SPELLINGS:
        return _RELATION_SPELLINGS[key]
    key2 = key.replace(" ", "_")
    if key2 in _RELATION_SPELLINGS:
        return _RELATION_SPELLINGS[key2]
    raise ValueError(f"{argument}: unknown relation {name!r}; known relations: {', '.join(RELATIONS)}")


def class_id(name: str, *, argument: str = "class") -> int:
    """Class id (0..13) of a class name."""
    return _CLASS_IDS[normalise_class(name, argument=argument)]


def class_name(index: int, *, argument: str = "class id") -> str:
    """Class name of a class id (0..13)."""
    if isinstance(index, bool) or not isinstance(index, int) and not hasattr(index, "__index__"):
        raise ValueError(f"{argument}: expected an int in [0, {NUM_CLASSES - 1}], got {index!r}")
    i = int(index)
    if not 0 <= i < NUM_CLASSES:
        raise ValueError(f"{argument}: expected an int in [0, {NUM_CLASSES - 1}], got {index!r}")
    return CLASSES[i]


def relation_id(name: str | int, *, argument: str = "relation") -> int:
    """Relation id (0..9) of a relation name (or spelling, or id)."""
    return _RELATION_IDS[normalise_relation(name, argument=argument)]


def relation_name(index: int, *, argument: str = "relation id") -> str:
    """Relation name of a relation id (0..9)."""
    if isinstance(index, bool) or not isinstance(index, int) and not hasattr(index, "__index__"):
        raise ValueError(f"{argument}: expected an int in [0, {NUM_RELATIONS - 1}], got {index!r}")
    i = int(index)
    if not 0 <= i < NUM_RELATIONS:
        raise ValueError(f"{argument}: expected an int in [0, {NUM_RELATIONS - 1}], got {index!r}")
    return RELATIONS[i]


def class_colour(name: str) -> tuple[float, float, float]:
    """Display colour of a class as an RGB triple in [0, 1]."""
    h = CLASS_COLOURS[normalise_class(name)].lstrip("#")
    return (int(h[0:2], 16) / 255.0, int(h[2:4], 16) / 255.0, int(h[4:6], 16) / 255.0)

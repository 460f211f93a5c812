"""The procedural object library: a seeded mesh generator for every object class of the vocabulary.

Each class has a generator (:mod:`sgbot.sim.shapes`) with seeded shape variation (profiles,
radii, heights, wall thickness, handle and spout placement, tine counts, cutlery outlines) and
real-world sizes (:data:`SIZE_RANGES`).  Instance ``index`` of class ``cls`` under
``library_seed`` is always the same object: :func:`make_object` seeds
``numpy.random.default_rng([library_seed, class id, index])``.  Any number of instances per
class can be made (the dataset uses :data:`DEFAULT_INSTANCES_PER_CLASS` = 32).

Canonical object frame (the frame of ``T_world_object``): z up in the object's resting pose, the
origin at the centre of the mesh's axis-aligned bounding box, so ``size = (l, w, h)`` is the
box extent along the object's x, y, z.  Cutlery lies with its long axis along +x (tines, blade
or spoon head at +x); a cup's, teapot's or pitcher's handle points to +x (spout to -x).

Collision shapes are convex pieces in the same frame: convex objects use their hull; concave
ones (plate, bowl, cup, pitcher, and handles and spouts) are decomposed procedurally into
wedge-shaped wall pieces, a base and tube segments, so no V-HACD run is needed for the library
(V-HACD is used for external meshes, see :mod:`sgbot.sim.external`).

Dynamics (mass kg, lateral friction, restitution) are the authors' per-class table
(:data:`PHYSICS`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.checks import as_int
from sgbot.sim.meshes import MeshData, concatenate, is_watertight, sample_surface, signed_volume
from sgbot.sim.shapes import GENERATORS

__all__ = [
    "Physics",
    "PHYSICS",
    "SIZE_RANGES",
    "LIBRARY_CLASSES",
    "DEFAULT_INSTANCES_PER_CLASS",
    "COLOUR_MODES",
    "SHARED_PALETTE",
    "ObjectModel",
    "make_object",
    "ObjectLibrary",
]

#: Classes the library can make (every object class but the support table).
LIBRARY_CLASSES: tuple[str, ...] = tuple(c for c in vocab.OBJECT_CLASSES if c != vocab.SUPPORT_CLASS)
DEFAULT_INSTANCES_PER_CLASS: int = 32


@dataclass(frozen=True)
class Physics:
    """Dynamics of one class: ``mass`` kg, ``lateral_friction`` and ``restitution`` (unitless)."""

    mass: float
    lateral_friction: float
    restitution: float


#: The authors' per-class dynamics (``initial.py`` of ymxlzgy/SG-Bot).
PHYSICS: Mapping[str, Physics] = MappingProxyType(
    {
        "fork": Physics(0.15, 0.75, 0.7),
        "knife": Physics(0.15, 0.75, 0.7),
        "tablespoon": Physics(0.15, 0.75, 0.7),
        "teaspoon": Physics(0.15, 0.75, 0.7),
        "bowl": Physics(0.25, 0.7, 0.7),
        "box": Physics(0.25, 0.7, 0.5),
        "can": Physics(0.2, 0.7, 0.5),
        "cup": Physics(0.25, 0.7, 0.7),
        "pitcher": Physics(0.3, 0.7, 0.7),
        "plate": Physics(0.3, 0.7, 0.5),
        "teapot": Physics(0.3, 0.7, 0.7),
        "obstacle": Physics(0.2, 0.7, 0.5),
    }
)

#: Real-world size ranges per class: ``{cls: ((lmin, lmax), (wmin, wmax), (hmin, hmax))}`` metres,
#: the canonical-frame extents every generated instance falls in (tested).  They bound what the
#: generators of :mod:`sgbot.sim.shapes` draw (real tableware: dessert to dinner forks, side to
#: dinner plates, ramekins to 20 cm bowls, espresso cups to tall mugs; figures and sources in
#: docs/dataset.md, "Object sizes"), with a few millimetres to spare.
SIZE_RANGES: Mapping[str, tuple[tuple[float, float], ...]] = MappingProxyType(
    {
        "fork": ((0.145, 0.22), (0.015, 0.033), (0.006, 0.027)),
        "knife": ((0.175, 0.255), (0.013, 0.03), (0.003, 0.02)),
        "tablespoon": ((0.16, 0.23), (0.03, 0.058), (0.006, 0.025)),
        "teaspoon": ((0.095, 0.155), (0.017, 0.038), (0.004, 0.02)),
        "plate": ((0.145, 0.29), (0.145, 0.29), (0.014, 0.036)),
        "bowl": ((0.08, 0.205), (0.08, 0.205), (0.025, 0.095)),
        "cup": ((0.065, 0.15), (0.05, 0.115), (0.048, 0.14)),
        "teapot": ((0.15, 0.305), (0.095, 0.175), (0.09, 0.16)),
        "pitcher": ((0.09, 0.24), (0.06, 0.16), (0.11, 0.24)),
        "can": ((0.05, 0.09), (0.05, 0.09), (0.068, 0.172)),
        "box": ((0.05, 0.21), (0.04, 0.16), (0.025, 0.16)),
        "obstacle": ((0.02, 0.16), (0.02, 0.16), (0.02, 0.16)),
    }
)

# Colour palettes (sRGB in [0, 1]); an instance takes one and a small seeded jitter.
_PALETTES: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "cutlery": ("#c0c3c8", "#b5b8bd", "#d0d2d6", "#a9acb2", "#c9b98f"),
        "plate": ("#f4f1ea", "#ffffff", "#e8eef4", "#dfe9dc", "#f3e3c3", "#c9d6e8"),
        "bowl": ("#f2f0eb", "#c0392b", "#2e86c1", "#27ae60", "#f1c40f", "#8e5a3c", "#7d3c98"),
        "cup": ("#fdfefe", "#e74c3c", "#3498db", "#1abc9c", "#f39c12", "#34495e", "#d35400"),
        "teapot": ("#f8f9f9", "#6e2c00", "#1f618d", "#196f3d", "#922b21", "#b7950b"),
        "pitcher": ("#d6eaf8", "#fef9e7", "#a9cce3", "#f5cba7", "#d5f5e3"),
        "can": ("#c0392b", "#2874a6", "#229954", "#aab7b8", "#f4d03f", "#6c3483"),
        "box": ("#c8a165", "#b9770e", "#e59866", "#5dade2", "#58d68d", "#ec7063"),
        "obstacle": ("#e74c3c", "#8e44ad", "#16a085", "#f39c12", "#2c3e50", "#d4ac0d", "#cb4335"),
    }
)

#: One palette for every class (``colours="shared"``): whites, greys and metal next to strong and
#: muted hues, so that a colour says nothing about the class (real tableware comes in any colour).
#: None equals the table's wood (``#b88f61``) or the floor's grey.
SHARED_PALETTE: tuple[str, ...] = (
    "#f4f1ea",  # off-white
    "#c0c3c8",  # silver
    "#8a8d91",  # steel grey
    "#2c3e50",  # dark slate
    "#c0392b",  # red
    "#ec7063",  # salmon
    "#e67e22",  # orange
    "#f1c40f",  # yellow
    "#27ae60",  # green
    "#16a085",  # teal
    "#2e86c1",  # blue
    "#1f3a93",  # navy
    "#8e44ad",  # purple
    "#e84393",  # pink
    "#6e2c00",  # dark brown
    "#d5f5e3",  # pale mint
)

#: How instances get their colours: ``"class"`` from their class's own palette (the default; every
#: dataset before the option), ``"shared"`` from :data:`SHARED_PALETTE` whatever the class.
COLOUR_MODES: tuple[str, ...] = ("class", "shared")


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """One object instance: its mesh, collision pieces, colour and dynamics.

    Attributes:
        cls: vocabulary class.
        key: unique instance name, ``"{cls}_{index:03d}"`` for the library (the mesh reference
            stored in datasets), or the manifest name for external meshes.
        index: instance index within its class (-1 for external meshes).
        mesh: visual mesh in the canonical frame (module docstring), metres.
        collision: convex collision pieces in the same frame (each used as its convex hull).
        colour: RGBA in [0, 1].
        physics: mass (kg), lateral friction and restitution.
        params: the shape parameters drawn for this instance (JSON-serialisable), for the record.
        source: ``"procedural"`` or the path of the external mesh file.
        collision_file: an OBJ with one object per convex piece (e.g. a V-HACD result) to use
            instead of ``collision``, or ``None``.
    """

    cls: str
    key: str
    index: int
    mesh: MeshData
    collision: tuple[MeshData, ...]
    colour: tuple[float, float, float, float]
    physics: Physics
    params: Mapping[str, Any] = field(default_factory=dict)
    source: str = "procedural"
    collision_file: str | None = None

    @property
    def size(self) -> np.ndarray:
        """(3,) canonical extents ``(l, w, h)``, metres."""
        return self.mesh.extents

    @property
    def class_id(self) -> int:
        return vocab.class_id(self.cls)

    def sample_surface(self, count: int, rng: np.random.Generator | int = 0) -> np.ndarray:
        """``count`` surface points in the canonical frame, (count, 3) float64."""
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        return sample_surface(self.mesh, count, gen)

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable summary (no mesh arrays)."""
        return {
            "class": self.cls,
            "key": self.key,
            "index": self.index,
            "source": self.source,
            "size": [round(float(x), 6) for x in self.size],
            "colour": [round(float(c), 4) for c in self.colour],
            "mass": self.physics.mass,
            "lateral_friction": self.physics.lateral_friction,
            "restitution": self.physics.restitution,
            "params": dict(self.params),
        }


def _colour(rng: np.random.Generator, options: Sequence[str]) -> tuple[float, float, float, float]:
    """One of ``options`` (hex sRGB) with a small seeded jitter: one integer draw, then three normals."""
    h = options[int(rng.integers(len(options)))].lstrip("#")
    base = np.array([int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4)])
    rgb = np.clip(base + rng.normal(0.0, 0.025, size=3), 0.0, 1.0)
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0)


# ----------------------------------------------------------------------------- instances


def _round_params(p: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (round(float(v), 6) if isinstance(v, (float, np.floating)) else v) for k, v in p.items()}


def _colour_mode(colours: Any) -> str:
    if colours not in COLOUR_MODES:
        raise ValueError(f"colours: expected one of {', '.join(COLOUR_MODES)}, got {colours!r}")
    return str(colours)


def make_object(cls: str, index: int, *, library_seed: int = 0, colours: str = "class") -> ObjectModel:
    """Instance ``index`` (>= 0) of class ``cls`` (the same arguments give the same object).

    ``colours`` (:data:`COLOUR_MODES`) picks the palette of the colour, drawn last from the same
    generator: ``"shared"`` gives the same mesh as ``"class"`` in a colour from
    :data:`SHARED_PALETTE`.

    Raises:
        ValueError: naming the argument, for an unknown class, ``support_table``, a bad index or
            an unknown colour mode.
    """
    name = vocab.normalise_class(cls, argument="cls")
    if name not in GENERATORS:
        raise ValueError(
            f"cls: the library has no generator for {name!r}; choose from {', '.join(LIBRARY_CLASSES)}"
        )
    as_int(index, "index", minimum=0)
    as_int(library_seed, "library_seed", minimum=0)
    mode = _colour_mode(colours)
    rng = np.random.default_rng([int(library_seed), vocab.class_id(name), int(index)])
    parts, pieces, params, palette = GENERATORS[name](rng)
    mesh = concatenate(parts)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    centre = (lo + hi) / 2
    mesh = mesh.translated(-centre)
    pieces = tuple(p.translated(-centre) for p in pieces)
    colour = _colour(rng, SHARED_PALETTE if mode == "shared" else _PALETTES[palette])
    return ObjectModel(
        cls=name,
        key=f"{name}_{int(index):03d}",
        index=int(index),
        mesh=mesh,
        collision=pieces,
        colour=colour,
        physics=PHYSICS[name],
        params=_round_params(params),
    )


class ObjectLibrary:
    """The instances a dataset draws from: ``instances`` per class (indices ``0..instances-1``)
    under ``library_seed``, made on first use and cached, plus any external models added.

    Args:
        instances: instances per class (>= 1); DEFAULT_INSTANCES_PER_CLASS by default.
        library_seed: seed of the procedural shapes.
        classes: the classes offered (all library classes by default).
        prefer_external: a class with external models offers only those (else both kinds).
        colours: the procedural instances' palette (:data:`COLOUR_MODES`); external models keep
            the colour their manifest gives.
    """

    def __init__(
        self,
        instances: int = DEFAULT_INSTANCES_PER_CLASS,
        *,
        library_seed: int = 0,
        classes: Sequence[str] | None = None,
        prefer_external: bool = False,
        colours: str = "class",
    ) -> None:
        self.instances = as_int(instances, "instances", minimum=1)
        self.colours = _colour_mode(colours)
        self.library_seed = int(library_seed)
        names = (
            LIBRARY_CLASSES
            if classes is None
            else [vocab.normalise_class(c, argument="classes") for c in classes]
        )
        self.classes: tuple[str, ...] = tuple(names)
        self.prefer_external = bool(prefer_external)
        self._cache: dict[str, ObjectModel] = {}
        self._external: dict[str, list[ObjectModel]] = {}

    def add_external(self, models: Sequence[ObjectModel]) -> None:
        """Offer external models (e.g. from :func:`sgbot.sim.external.load_manifest`) besides
        the procedural ones; their keys must be unique."""
        for m in models:
            if m.key in self._cache or any(m.key == o.key for ms in self._external.values() for o in ms):
                raise ValueError(f"models: duplicate key {m.key!r}")
            self._external.setdefault(m.cls, []).append(m)

    def keys(self, cls: str) -> list[str]:
        """Instance keys offered for ``cls``."""
        c = vocab.normalise_class(cls, argument="cls")
        external = [m.key for m in self._external.get(c, [])]
        if external and self.prefer_external:
            return external
        procedural = [f"{c}_{i:03d}" for i in range(self.instances)] if c in self.classes else []
        return procedural + external

    def get(self, key: str) -> ObjectModel:
        """The model of an instance key (``"bowl_007"`` or an external key)."""
        if key in self._cache:
            return self._cache[key]
        for ms in self._external.values():
            for m in ms:
                if m.key == key:
                    return m
        cls, _, idx = key.rpartition("_")
        if not idx.isdigit() or cls not in GENERATORS:
            raise ValueError(f"key: unknown object instance {key!r}")
        model = make_object(cls, int(idx), library_seed=self.library_seed, colours=self.colours)
        self._cache[key] = model
        return model

    def choose(self, cls: str, rng: np.random.Generator) -> ObjectModel:
        """A random instance of ``cls``."""
        keys = self.keys(cls)
        if not keys:
            raise ValueError(f"cls: the library offers no instance of {cls!r}")
        return self.get(keys[int(rng.integers(len(keys)))])


def check_model(model: ObjectModel) -> list[str]:
    """Problems of a model (empty when fine): a mesh that is not watertight or has no volume."""
    problems = []
    if not is_watertight(model.mesh):
        problems.append(f"{model.key}: visual mesh is not watertight")
    if signed_volume(model.mesh) <= 0:
        problems.append(f"{model.key}: visual mesh has no positive volume")
    return problems

"""Scene generation: initial and goal tabletop states with renders and scene-graph labels.

One scene (:func:`generate_scene`), all seeded by ``numpy.random.default_rng([seed, index])`` so
that a scene depends only on the dataset seed and its index (not on workers or order):

1. Classes (:func:`sgbot.data.sampling.sample_classes`): 3-8 objects drawn with the authors'
   pairing rules (a plate brings a fork and a knife, a bowl a tablespoon, a cup a teaspoon),
   plus random others (teapot, pitcher, can, box) and obstacles; instances from the
   :class:`ObjectLibrary`.
2. Initial state: random collision-free positions and yaw on the table, settled
   (:meth:`Scene.scatter`; objects that fall are re-placed; if any is dropped the whole draw is
   retried, at most :data:`MAX_SCENE_TRIES` times).
3. Goal graph: the commonsense graph (:func:`sgbot.graph.commonsense_graph`) for most scenes;
   a *variant* (one to three relations changed, e.g. fork right of the plate, spoon behind the
   bowl) for the rest (``1 - commonsense_fraction``).  Obstacles are not in it.
4. Goal state (:mod:`sgbot.data.goal_state`): the dataset's goal policy places the graph's
   objects, the anchor (the plate, else the largest) at its initial position: ``"tidy"`` (the
   default) is the placement policy (:mod:`sgbot.graph.tidy`: *the* tidy layout the graph
   describes, falling back to the layout solver for a graph it cannot realise), ``"solver"`` a
   seeded draw of :func:`sgbot.graph.solve_layout`; cutlery points away from the viewer, handles
   to the right.  The objects are set there in a fresh physics scene (obstacles on the floor
   beside the table) and settled; the layout is retried with another draw (at most
   :data:`~sgbot.data.goal_state.MAX_GOAL_TRIES`) until every relation of the goal graph holds
   on the settled boxes.  The goal graph's ``meta["goal_maker"]`` and the scene report say
   which made the goal.
5. Labels: the scene graph of each state from its settled boxes with the authors' relation
   tests (:func:`sgbot.graph.label_graph`); renders of ``views`` cameras per state (the same
   cameras for both states), with optional sensor noise.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.checks import as_int
from sgbot.data.goal_state import GOAL_POLICIES, best_goal
from sgbot.data.sampling import fix_support, sample_classes
from sgbot.graph import (
    SceneGraph,
    TableSpec,
    commonsense_graph,
    label_graph,
)
from sgbot.scene.table import DEFAULT_TABLE
from sgbot.sim.camera import Camera, Frame, add_noise, table_cameras
from sgbot.sim.external import VHACD_RESOLUTION_RANGE, load_manifest
from sgbot.sim.objects import COLOUR_MODES, DEFAULT_INSTANCES_PER_CLASS, ObjectLibrary, ObjectModel
from sgbot.sim.scene import TABLE_NODE, Scene

__all__ = [
    "GenerationConfig",
    "GeneratedState",
    "GeneratedScene",
    "generate_scene",
    "make_library",
    "scene_name",
    "split_of",
    "MAX_SCENE_TRIES",
]

MAX_SCENE_TRIES = 4


@dataclass(frozen=True)
class GenerationConfig:
    """Settings of a dataset (recorded in its manifest; a resumed run must use the same).

    Attributes:
        seed: dataset seed.
        scenes: number of scenes (>= 1); test: how many of them form the test split.
        width, height: image size, pixels; views: cameras per state; fov_y: degrees.
        noise: add sensor noise (depth ``depth_sigma`` metres, RGB ``rgb_sigma`` levels).
        shadow: render shadows.
        min_objects, max_objects: objects per scene (3..8 by default).
        instances: procedural instances per class; library_seed: their seed.
        commonsense_fraction: share of scenes whose goal graph is the commonsense one.
        points: dense canonical points stored per object instance.
        settle_steps: bound on the settling steps of each state (1/240 s each).
        table: the table top.
        objects: an external-mesh manifest (:mod:`sgbot.sim.external`) whose models are
            offered besides the procedural ones; prefer_external: classes it covers use only
            its models; vhacd_resolution: V-HACD voxels for its concave meshes.
        goal_policy: what makes the goal layouts (:data:`~sgbot.data.goal_state.GOAL_POLICIES`):
            ``"tidy"`` the placement policy (:mod:`sgbot.graph.tidy`), ``"solver"`` a draw of the
            layout solver (format-1 datasets; a config read without the field is one).
        colours: the procedural objects' palette (:data:`~sgbot.sim.objects.COLOUR_MODES`):
            ``"class"`` each class its own colours (every dataset made before the field: a config
            read without it is one), ``"shared"`` one palette for all classes
            (:data:`~sgbot.sim.objects.SHARED_PALETTE`), so that colour says nothing of the class.
    """

    seed: int = 0
    scenes: int = 1042
    test: int = 90
    width: int = 640
    height: int = 480
    views: int = 2
    fov_y: float = 50.0
    noise: bool = True
    depth_sigma: float = 0.003
    rgb_sigma: float = 3.0
    shadow: bool = True
    min_objects: int = 3
    max_objects: int = 8
    instances: int = DEFAULT_INSTANCES_PER_CLASS
    library_seed: int = 0
    commonsense_fraction: float = 0.7
    points: int = 5625
    settle_steps: int = 1200
    table: TableSpec = DEFAULT_TABLE
    objects: str | None = None
    prefer_external: bool = False
    vhacd_resolution: int = 50_000
    goal_policy: str = GOAL_POLICIES[0]
    colours: str = COLOUR_MODES[0]

    def __post_init__(self) -> None:
        ints = {
            "seed": 0,
            "scenes": 1,
            "test": 0,
            "width": 8,
            "height": 8,
            "views": 1,
            "min_objects": 1,
            "max_objects": 1,
            "instances": 1,
            "library_seed": 0,
            "points": 16,
            "settle_steps": 0,
        }
        for name, lo in ints.items():
            as_int(getattr(self, name), name, minimum=lo)
        if self.test > self.scenes:
            raise ValueError(f"test: expected at most scenes ({self.scenes}), got {self.test!r}")
        if self.min_objects > self.max_objects or self.max_objects > 12:
            raise ValueError(
                f"min_objects, max_objects: expected 1 <= min <= max <= 12, got "
                f"{self.min_objects!r}, {self.max_objects!r}"
            )
        if not 0.0 <= self.commonsense_fraction <= 1.0:
            raise ValueError(
                f"commonsense_fraction: expected a number in [0, 1], got {self.commonsense_fraction!r}"
            )
        if self.depth_sigma < 0 or self.rgb_sigma < 0:
            raise ValueError(
                f"depth_sigma, rgb_sigma: expected >= 0, got {self.depth_sigma!r}, {self.rgb_sigma!r}"
            )
        if self.objects is not None and not isinstance(self.objects, str):
            raise ValueError(f"objects: expected a manifest path (str) or None, got {self.objects!r}")
        lo, hi = VHACD_RESOLUTION_RANGE
        as_int(self.vhacd_resolution, "vhacd_resolution", minimum=lo, maximum=hi)
        if self.goal_policy not in GOAL_POLICIES:
            raise ValueError(f"goal_policy: expected one of {GOAL_POLICIES}, got {self.goal_policy!r}")
        if self.colours not in COLOUR_MODES:
            raise ValueError(f"colours: expected one of {COLOUR_MODES}, got {self.colours!r}")
        if not isinstance(self.table, TableSpec):
            raise ValueError(f"table: expected a TableSpec, got {type(self.table).__name__}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["table"] = self.table.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> GenerationConfig:
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"config: unknown keys {sorted(unknown)}")
        kw = dict(d)
        # format-1 datasets predate the field: their goals are layout-solver draws
        kw.setdefault("goal_policy", "solver")
        # datasets made before the field drew every colour from its class's palette
        kw.setdefault("colours", "class")
        if "table" in kw:
            kw["table"] = TableSpec.from_dict(kw["table"])
        return cls(**kw)


@dataclass
class GeneratedState:
    """One state of a generated scene (``initial`` or ``goal``).

    Attributes:
        poses: ``{node: T_world_object (4, 4)}``.
        boxes: ``{node: [l, w, h, cx, cy, cz, yaw]}`` (metres, radians).
        param6: ``{node: [l, w, h, cx, cy, cz]}`` world axis-aligned (the authors' boxes).
        on_table: ``{node: bool}``.
        frames: rendered views.
        graph: scene graph labelled from the boxes of the objects on the table (and the table).
    """

    poses: dict[int, np.ndarray]
    boxes: dict[int, np.ndarray]
    param6: dict[int, np.ndarray]
    on_table: dict[int, bool]
    frames: list[Frame]
    graph: SceneGraph


@dataclass
class GeneratedScene:
    """A generated scene in memory (see :mod:`sgbot.data.format` for how it is written)."""

    scene_id: str
    index: int
    split: str
    tag: str
    objects: dict[int, ObjectModel]
    initial: GeneratedState
    goal: GeneratedState
    goal_spec: SceneGraph
    cameras: list[Camera]
    report: dict[str, Any] = field(default_factory=dict)

    @property
    def classes(self) -> dict[int, str]:
        """``{node: class}`` including the table node."""
        return {TABLE_NODE: vocab.SUPPORT_CLASS, **{n: m.cls for n, m in self.objects.items()}}


def make_library(config: GenerationConfig) -> ObjectLibrary:
    """The object library a config describes: its procedural instances, plus the models of its
    external manifest (``config.objects``) when given."""
    lib = ObjectLibrary(
        config.instances,
        library_seed=config.library_seed,
        prefer_external=config.prefer_external,
        colours=config.colours,
    )
    if config.objects is not None:
        lib.add_external(load_manifest(config.objects, resolution=config.vhacd_resolution))
    return lib


def scene_name(index: int) -> str:
    """Scene id of an index: ``scene_00042``."""
    return f"scene_{int(index):05d}"


def split_of(config: GenerationConfig) -> dict[int, str]:
    """``{index: "train" | "test"}``: ``config.test`` indices drawn with the dataset seed."""
    rng = np.random.default_rng([config.seed, 0x5E5])
    test = set(rng.permutation(config.scenes)[: config.test].tolist())
    return {i: ("test" if i in test else "train") for i in range(config.scenes)}


def _state(
    scene: Scene, frames: list[Frame], classes: Mapping[int, str], table: TableSpec, scene_id: str
) -> GeneratedState:
    nodes = sorted(scene.objects)
    poses = {n: scene.pose(n) for n in nodes}
    boxes = {n: scene.box(n) for n in nodes}
    param6 = {n: scene.aabb(n) for n in nodes}
    on_table = {n: scene.on_table(n) for n in nodes}
    keep = {TABLE_NODE: vocab.SUPPORT_CLASS, **{n: classes[n] for n in nodes if on_table[n]}}
    graph = label_graph({n: boxes[n] for n in keep if n != TABLE_NODE}, keep, table=table, scene_id=scene_id)
    return GeneratedState(poses, boxes, param6, on_table, frames, graph)


def _render(
    scene: Scene, cameras: list[Camera], config: GenerationConfig, rng: np.random.Generator
) -> list[Frame]:
    frames = []
    for cam in cameras:
        f = scene.render(cam, shadow=config.shadow)
        if config.noise:
            f = add_noise(f, rng, depth_sigma=config.depth_sigma, rgb_sigma=config.rgb_sigma)
        frames.append(f)
    return frames


def generate_scene(
    config: GenerationConfig,
    index: int,
    *,
    library: ObjectLibrary | None = None,
    split: str | None = None,
    cache_dir: str | None = None,
) -> GeneratedScene:
    """Generate scene ``index`` of the dataset described by ``config`` (see the module docstring).

    Raises:
        ValueError: for an index outside ``[0, config.scenes)``.
        RuntimeError: when no draw of the scene could be placed in :data:`MAX_SCENE_TRIES` tries.
    """
    as_int(index, "index", minimum=0, maximum=config.scenes - 1)
    t0 = time.perf_counter()
    lib = library or make_library(config)
    if lib.colours != config.colours:
        raise ValueError(f"library: its colours are {lib.colours!r}, the config's {config.colours!r}")
    table = config.table
    sid = scene_name(index)
    rng = np.random.default_rng([config.seed, int(index)])
    report: dict[str, Any] = {"scene_tries": 0, "dropped": [], "replaced": 0}

    scene, tag = _initial_scene(config, lib, rng, report, sid, cache_dir)
    objects = {n: scene.objects[n].model for n in sorted(scene.objects)}
    cls_of = {n: m.cls for n, m in objects.items()}
    cameras = table_cameras(
        rng,
        views=config.views,
        table_centre=(table.cx, table.cy, table.height),
        width=config.width,
        height=config.height,
        fov_y=config.fov_y,
    )
    try:
        initial = _state(scene, _render(scene, cameras, config, rng), cls_of, table, sid)
    finally:
        scene.close()

    all_classes = {TABLE_NODE: vocab.SUPPORT_CLASS, **cls_of}
    base = fix_support(commonsense_graph(all_classes, scene_id=f"{sid}_goal"), objects)
    use_variant = rng.random() >= config.commonsense_fraction
    goal_tries, best = best_goal(
        base,
        use_variant,
        objects,
        initial.boxes,
        table,
        rng,
        settle_steps=config.settle_steps,
        cache_dir=cache_dir,
        policy=config.goal_policy,
    )
    spec, made, gscene, res, sat, moved = best
    layout = made.layout
    try:
        goal = _state(gscene, _render(gscene, cameras, config, rng), cls_of, table, f"{sid}_goal")
    finally:
        gscene.close()
    spec.meta = {**dict(spec.meta), "anchor": layout.anchor, "goal_maker": made.maker}
    report.update(
        {
            "goal_tries": goal_tries,
            "goal_source": spec.meta.get("source"),
            "goal_maker": made.maker,
            "goal_fallback": made.reason if made.maker != config.goal_policy else None,
            "goal_steps": res.steps,
            "goal_settled": res.settled,
            "goal_unsatisfied": [str(e) for e in sat.unsatisfied],
            "goal_accuracy": float(sat.accuracy),
            "layout_unsatisfied": [u.reason for u in layout.unsatisfied],
            "off_table": list(layout.off_table),
            "anchor_moved": round(moved, 6),
            "seconds": round(time.perf_counter() - t0, 3),
        }
    )
    return GeneratedScene(
        sid,
        int(index),
        split or split_of(config)[int(index)],
        tag,
        objects,
        initial,
        goal,
        spec,
        cameras,
        report,
    )


def _initial_scene(
    config: GenerationConfig,
    lib: ObjectLibrary,
    rng: np.random.Generator,
    report: dict[str, Any],
    sid: str,
    cache_dir: str | None,
) -> tuple[Scene, str]:
    """Step 2: draw the classes and instances and scatter them (settled) on the table; a draw
    that drops an object is retried, at most :data:`MAX_SCENE_TRIES` times.  Returns the scene
    and its tag; ``report`` gets the tries, drops and re-placements."""
    for attempt in range(MAX_SCENE_TRIES):
        report["scene_tries"] = attempt + 1
        classes, tag = sample_classes(rng, config.min_objects, config.max_objects)
        models = [lib.choose(c, rng) for c in classes]
        # big objects first: they are the hardest to fit
        order = sorted(range(len(models)), key=lambda k: -float(models[k].size[0] * models[k].size[1]))
        s = Scene(config.table, cache_dir=cache_dir)
        rep = s.scatter(
            [models[k] for k in order], rng, nodes=[k + 1 for k in order], max_steps=config.settle_steps
        )
        report["replaced"] += rep.replaced
        report["initial_steps"] = rep.steps
        if not rep.dropped:
            return s, tag
        report["dropped"].append([list(d) for d in rep.dropped])
        s.close()
    raise RuntimeError(
        f"scene {sid}: could not place the objects in {MAX_SCENE_TRIES} draws "
        f"(last problems: {report['dropped'][-1]})"
    )

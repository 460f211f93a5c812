"""The table the page works on: a dataset scene (simulated, rearrangeable) or a user's RGB-D files.

:class:`TableScene` holds what the page shows on the left, the observation (objects with masks,
classes, clouds, boxes; :class:`~sgbot.observe.Observation`), and what the server needs to act:

* :func:`dataset_scene`: a scene of a dataset folder (``--data DIR --scene ID`` or ``--scene
  DIR/scenes/ID``).  Its initial state is observed exactly as ``sgbot rearrange`` observes it: the
  simulated world of the record (:func:`sgbot.evaluation.record_world`) and the stored frames through
  the chosen segmenter (:func:`sgbot.evaluation.record_observation`), so the node ids are the ones the
  rearrangement sees later.
* :func:`file_scene`: RGB-D files (``sgbot observe``'s inputs), the table frame found from the depth
  when no pose is given (:func:`sgbot.observe.table_frame.table_of_frames`); and
  :func:`frames_scene`: frames already in memory with any segmenter object.  Such a table cannot be
  rearranged in the simulator; its "Rearrange" is the move plan (:mod:`sgbot.gui.planning`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sgbot.data import load_dataset
from sgbot.evaluation import record_observation, record_world
from sgbot.observe.files import load_frame
from sgbot.observe.observation import Observation, observe
from sgbot.observe.registry import make_segmenter
from sgbot.observe.table_frame import table_of_frames

__all__ = ["TableScene", "dataset_scene", "file_scene", "frames_scene"]


@dataclass
class TableScene:
    """One observed table.

    Attributes:
        name: the scene id or the first RGB file's name.
        kind: ``"dataset"`` (simulated: rearrangeable) or ``"files"``.
        observation: the first observation (world frame, metres).
        segmenter: the segmenter's name (or type name for an object).
        dataset, record: the :class:`~sgbot.data.Dataset` and its ``SceneRecord`` (dataset scenes).
        info: how the table frame was found (files: ``frame`` ``table`` or ``given``).
    """

    name: str
    kind: str
    observation: Observation
    segmenter: str
    dataset: Any = None
    record: Any = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def simulated(self) -> bool:
        """True for a dataset scene (the page's Rearrange runs the simulator)."""
        return self.kind == "dataset"

    @property
    def classes(self) -> dict[int, str]:
        """``{node: class}`` of the observed objects."""
        return dict(self.observation.classes)

    def world(self, seed: int = 0) -> Any:
        """A fresh simulated world of a dataset scene's initial state, observed with the scene's
        segmenter (a context manager: close it)."""
        if not self.simulated:
            raise ValueError("scene: only a dataset scene has a simulated world")
        return _world(self.dataset, self.record, self.segmenter, seed)


def _world(dataset: Any, record: Any, segmenter: str, seed: int) -> Any:
    """The simulated world of a record's initial state, observed through ``segmenter`` (a name)."""
    world = record_world(record, manifest=dataset.manifest, root=dataset.root, seed=seed)
    if segmenter != "ground-truth":
        try:
            world.use_segmenter(make_segmenter(segmenter))
        except Exception:
            world.close()
            raise
    return world


def _dataset_and_id(data: str | None, scene: str) -> tuple[Any, str]:
    path = Path(scene)
    if data is None:
        if not (path / "scene.json").is_file():
            raise ValueError(
                f"scene: {scene!r} is not a scene folder (no scene.json); pass --data DATASET --scene SCENE_ID"
            )
        root, sid = path.parent.parent, path.name
    else:
        root, sid = Path(data), scene
    ds = load_dataset(root, allow_incomplete=True)
    ids = ds.scene_ids()
    if sid not in ids:
        raise ValueError(f"scene: {sid!r} is not a scene of {root} (e.g. {', '.join(ids[:3])})")
    return ds, sid


def dataset_scene(
    data: str | None, scene: str, *, segmenter: str = "ground-truth", seed: int = 0
) -> TableScene:
    """The observed initial state of a dataset scene (module docstring).

    Raises:
        ValueError: no such dataset or scene, a scene that cannot be simulated, a bad segmenter name.
    """
    ds, sid = _dataset_and_id(data, scene)
    record = ds.scene(sid)
    with _world(ds, record, segmenter, seed) as world:
        observation = record_observation(record, world)
    return TableScene(sid, "dataset", observation, segmenter, ds, record)


def frames_scene(
    frames: Sequence[Any],
    segmenter: Any,
    *,
    name: str = "frames",
    table: Any = None,
    info: dict[str, Any] | None = None,
    **options: Any,
) -> TableScene:
    """The observation of frames already in memory with a segmenter object (``segment(frame)``).

    ``table``: the table top when it is known (the frames must have ``T_world_camera``); ``None``: found
    from the depth (:func:`~sgbot.observe.table_frame.table_of_frames`).  ``options`` go to
    :func:`~sgbot.observe.observe`.
    """
    if table is None:
        frames, table, found = table_of_frames(list(frames))
    else:
        if any(getattr(f, "T_world_camera", None) is None for f in frames):
            raise ValueError("frames: with a given table every frame needs T_world_camera")
        found = {"frame": "given", "table": "given"}
    observation = observe(list(frames), segmenter, table=table, **options)
    label = getattr(segmenter, "name", None) or type(segmenter).__name__
    return TableScene(name, "files", observation, str(label), info={**found, **(info or {})})


def file_scene(
    rgb: Sequence[str],
    depth: Sequence[str],
    intrinsics: Sequence[str],
    extrinsics: Sequence[str | None] | None = None,
    *,
    depth_scale: float | None = None,
    segmenter: str = "geometric",
    weights: str | None = None,
    threads: int = 1,
) -> TableScene:
    """The observation of RGB-D files, one entry per view in each list (``intrinsics`` once for all
    views, or once per view; ``extrinsics`` per view or ``None``)."""
    views = len(rgb)
    if views == 0 or len(depth) != views:
        raise ValueError(f"depth: one per rgb image ({views}), got {len(depth)}")
    Ks = list(intrinsics) * views if len(intrinsics) == 1 else list(intrinsics)
    Ts = list(extrinsics) if extrinsics else [None] * views
    if len(Ks) != views or len(Ts) != views:
        raise ValueError(f"intrinsics, extrinsics: once per view ({views}) (intrinsics also once for all)")
    frames = [load_frame(r, d, K, T, depth_scale=depth_scale) for r, d, K, T in zip(rgb, depth, Ks, Ts)]
    seg = make_segmenter(segmenter, weights=weights, num_threads=threads)
    scene = frames_scene(frames, seg, name=Path(rgb[0]).name, num_threads=threads)
    scene.segmenter = segmenter
    return scene

"""The simulated world of a dataset scene, rebuilt from its :class:`~sgbot.data.SceneRecord`.

:func:`record_world` makes the live PyBullet table (:class:`sgbot.execute.world.SimWorld`) of a
record's ``initial`` (or ``goal``) state, so that a method can be run on exactly the table the
dataset recorded:

* **Objects**: the record names each object's instance (``ObjectRecord.instance``).  Procedural
  instances come from the object library the dataset's manifest describes
  (:func:`sgbot.data.generate.make_library`: ``instances`` per class under ``library_seed``; the
  same arguments always give the same mesh); external models from the manifest's external-mesh
  manifest (``config.objects``) when that file is still there, else from the dataset's own copy
  of the mesh (``objects/<instance>/mesh.obj``, already in the canonical frame) with a V-HACD
  collision, the recorded colour, mass and friction.  A procedural instance whose mesh digest
  differs from the dataset's ``objects/<instance>/model.json`` (a library that changed since the
  data was made) is refused with the instance's name.
* **Poses**: every object is set **exactly** at its recorded ``T_world_object`` and **not
  settled** (``settle_steps=0``): the recorded state is itself the end of a settle, and setting it
  again reproduces it (measured on five test scenes of the 1,042-scene dataset: 120 further steps
  move no object more than 0.05 mm, 1,120 steps no more than 0.06 mm).  The world is then
  **checked** against the record: every object's mesh box (:meth:`~sgbot.sim.scene.Scene.box`) must equal the
  recorded box within ``tolerance`` (1e-6 m and rad by default; measured: at most 4.4e-16), which
  checks the mesh and the pose at once; the largest deviation is kept in
  ``world.record_check``.
* **Table**: the manifest's ``config.table`` (the world's default table when there is none).
* **Cameras**: the record's own views of that state (``ViewRecord.camera``), rendered with the
  dataset's sensor settings (``noise``, ``depth_sigma``, ``rgb_sigma``, ``shadow``; noise seeded
  by ``seed``) whenever the world is observed again.
* **First observation**: :func:`record_observation` observes the *stored* frames of the state
  (exactly what the dataset holds, the same for every method and what the StructFormer baseline
  was trained on) through the world's segmenter and observation settings; renders of the rebuilt
  world have identical segmentation masks, and depth on the table and the objects that differs
  only by the sensor noise (measured on the same five scenes: median |depth difference| 3.0-3.3
  mm, two noisy images of sigma 3 mm; noise-free, within the stored 0.1 mm).  Only the
  background differs: the world has a parking shelf beside the table (where obstacles taken off
  it go) that the dataset's renders do not show (segmentation 0, never observed).

The true goal of a scene (poses, boxes, ``goal_spec``) stays in the record: metrics read it from
there (:func:`sgbot.evaluation.scoring.scene_result_from_run`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base.checks import as_int
from sgbot.data.generate import GenerationConfig, make_library
from sgbot.execute.world import SimWorld
from sgbot.observe import observe
from sgbot.scene.table import DEFAULT_TABLE, TableSpec
from sgbot.sim.external import load_external_model
from sgbot.sim.objects import ObjectLibrary

__all__ = [
    "record_config",
    "record_models",
    "record_world",
    "record_observation",
    "WorldMismatch",
    "DEFAULT_TOLERANCE",
]

#: Largest allowed difference between a rebuilt object's box and the recorded one (metres, radians).
DEFAULT_TOLERANCE = 1e-6

_LIBRARIES: dict[tuple[Any, ...], Any] = {}


class WorldMismatch(ValueError):
    """The rebuilt world does not reproduce the recorded state (a different mesh or pose)."""


def record_config(manifest: Mapping[str, Any] | None) -> Any:
    """The :class:`~sgbot.data.GenerationConfig` of a dataset manifest (``manifest["config"]``),
    or ``None`` when the manifest has none (e.g. the authors' layout)."""
    cfg = (manifest or {}).get("config")
    if not isinstance(cfg, Mapping):
        return None
    try:
        return GenerationConfig.from_dict(cfg)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"manifest: config cannot be read as a GenerationConfig ({exc})") from None


def _library(config: Any) -> Any:
    """The object library of a config, cached per process (instances are made on first use)."""
    if config is None:
        key: tuple[Any, ...] = ("default",)
        if key not in _LIBRARIES:
            _LIBRARIES[key] = ObjectLibrary()
        return _LIBRARIES[key]
    key = (
        config.instances,
        config.library_seed,
        config.prefer_external,
        config.objects,
        config.vhacd_resolution,
        config.colours,
    )
    if key not in _LIBRARIES:
        try:
            _LIBRARIES[key] = make_library(config)
        except ValueError:
            # the external-mesh manifest moved away: procedural instances only; external ones
            # come from the dataset's copy of their mesh (record_models)
            _LIBRARIES[key] = ObjectLibrary(
                config.instances,
                library_seed=config.library_seed,
                prefer_external=config.prefer_external,
                colours=config.colours,
            )
    return _LIBRARIES[key]


def _stored_model(obj: Any, root: Path, resolution: int) -> Any:
    """An external object rebuilt from the dataset's copy of its mesh."""
    mesh = root / obj.mesh
    info = obj.info
    entry: dict[str, Any] = {"class": obj.cls, "mesh": str(mesh), "name": obj.instance, "collision": "vhacd"}
    for k in ("mass", "lateral_friction", "restitution"):
        if k in info:
            entry[k] = float(info[k])
    if "colour" in info:
        entry["colour"] = [float(c) for c in info["colour"]]
    model = load_external_model(
        entry, base=".", where=f"object {obj.node} ({obj.instance})", resolution=resolution
    )
    return dataclasses.replace(model, key=obj.instance)


def _digest_of(root: Path | None, instance: str) -> str | None:
    if root is None:
        return None
    p = root / "objects" / instance / "model.json"
    try:
        return json.loads(p.read_text(encoding="utf-8")).get("mesh_digest")
    except (OSError, ValueError):
        return None


def record_models(
    record: Any, *, config: Any = None, root: str | os.PathLike[str] | None = None, library: Any = None
) -> dict[int, Any]:
    """``{node: ObjectModel}`` of a record's objects (module docstring).

    Args:
        record: a :class:`~sgbot.data.SceneRecord`.
        config: the dataset's :class:`~sgbot.data.GenerationConfig` (``None``: library defaults).
        root: the dataset folder (to check mesh digests and find stored meshes of external objects).
        library: an :class:`~sgbot.sim.objects.ObjectLibrary` to use instead of the config's.

    Raises:
        ValueError: naming the object when its instance cannot be made, or when the library's
            mesh differs from the dataset's.
    """
    lib = library if library is not None else _library(config)
    base = Path(root) if root is not None else None
    resolution = getattr(config, "vhacd_resolution", 50_000)
    out: dict[int, Any] = {}
    for n in sorted(record.objects):
        o = record.objects[n]
        source = str(o.info.get("source", "procedural"))
        try:
            model = lib.get(o.instance)
        except ValueError:
            model = None
        if model is None and source != "procedural" and base is not None and (base / o.mesh).is_file():
            model = _stored_model(o, base, resolution)
        if model is None:
            raise ValueError(
                f"record: object {n} ({o.cls}, instance {o.instance!r}, source {source!r}) is neither an "
                f"instance of the dataset's object library nor an external mesh found on disk; "
                f"it cannot be simulated"
            )
        if model.cls != o.cls:
            raise WorldMismatch(
                f"record: object {n}: instance {o.instance!r} is a {model.cls!r} in the library, "
                f"the record says {o.cls!r}"
            )
        want = _digest_of(base, o.instance) if model.source == "procedural" else None
        if want is not None and want != model.mesh.digest():
            raise WorldMismatch(
                f"record: object {n}: the library's mesh of {o.instance!r} differs from the dataset's "
                f"(objects/{o.instance}/model.json mesh_digest); the object library changed since "
                f"the dataset was generated"
            )
        out[n] = model
    return out


def _record_check(
    world: Any, nodes: Iterable[int], record: Any, st: Any, state: str, tolerance: float | None
) -> float:
    """The largest difference between a world object's mesh box and its recorded box (metres /
    radians; the yaw modulo a turn).  Raises :class:`WorldMismatch` above ``tolerance``."""
    worst, where = 0.0, None
    for n in nodes:
        box = world.scene.box(n)
        want = np.asarray(st.boxes[n], dtype=np.float64)
        d = np.abs(box - want)
        d[6] = abs((box[6] - want[6] + np.pi) % (2 * np.pi) - np.pi)
        if float(d.max()) > worst:
            worst, where = float(d.max()), n
    if tolerance is not None and worst > tolerance:
        raise WorldMismatch(
            f"record: scene {record.scene_id}: object {where} ({record.objects[where].cls}) is "
            f"{worst:.3g} m/rad from its recorded {state} box after setting it (tolerance "
            f"{tolerance:g}); the mesh or the pose differs from the dataset's"
        )
    return worst


def record_world(
    record: Any,
    *,
    manifest: Mapping[str, Any] | None = None,
    root: str | os.PathLike[str] | None = None,
    state: str = "initial",
    library: Any = None,
    table: Any = None,
    noise: bool | None = None,
    shadow: bool | None = None,
    seed: int = 0,
    settle_steps: int = 0,
    tolerance: float = DEFAULT_TOLERANCE,
    cache_dir: str | None = None,
    observe_options: Mapping[str, Any] | None = None,
) -> Any:
    """The :class:`~sgbot.execute.world.SimWorld` of a record's state (module docstring).

    Args:
        record: a :class:`~sgbot.data.SceneRecord` (from :func:`sgbot.data.load_dataset` or
            :func:`sgbot.data.record_of`).
        manifest: the dataset's manifest (``Dataset.manifest``): library, table and sensor settings.
        root: the dataset folder (``Dataset.root``), for mesh digests and stored external meshes.
        state: ``"initial"`` (default) or ``"goal"``.
        library: an object library to use instead of the manifest's.
        table: the table top (default: the manifest's, else the world's default table).
        noise, shadow: sensor noise and shadows of later renders (default: the dataset's).
        seed: seed of the sensor noise.
        settle_steps: simulation steps after setting the poses (0: none, the recorded state as is).
        tolerance: largest allowed |box difference| to the record after setting (and settling);
            ``None`` skips the check.
        cache_dir: folder of compound collision files (default: the user cache).
        observe_options: keyword arguments of :func:`sgbot.observe.observe`.

    Returns:
        A :class:`SimWorld` observed by the state's cameras; ``world.record_check`` is the largest
        box deviation from the record (metres / radians) and ``world.record`` the record.

    Raises:
        WorldMismatch: a rebuilt object's box differs from the recorded one by more than
            ``tolerance`` (names the object and the difference).
    """
    if state not in ("initial", "goal"):
        raise ValueError(f"state: expected 'initial' or 'goal', got {state!r}")
    as_int(settle_steps, "settle_steps", minimum=0)
    config = record_config(manifest)
    if table is None:
        table = config.table if config is not None else DEFAULT_TABLE
    if not isinstance(table, TableSpec):
        raise ValueError(f"table: expected a TableSpec, got {type(table).__name__}")
    st = record.state(state)
    if not st.views:
        raise ValueError(f"record: scene {record.scene_id} has no camera views of its {state} state")
    models = record_models(record, config=config, root=root, library=library)
    kwargs: dict[str, Any] = {
        "noise": bool(config.noise if (noise is None and config is not None) else bool(noise)),
        "shadow": bool(config.shadow if (shadow is None and config is not None) else bool(shadow)),
        "seed": int(seed),
        "observe_options": observe_options,
    }
    if config is not None:
        kwargs.update(depth_sigma=config.depth_sigma, rgb_sigma=config.rgb_sigma)
    world = SimWorld.from_state(
        models,
        st.poses,
        [v.camera for v in st.views],
        table=table,
        settle_steps=int(settle_steps),
        cache_dir=cache_dir,
        **kwargs,
    )
    try:
        worst = _record_check(world, models, record, st, state, tolerance)
    except Exception:
        world.close()
        raise
    world.record_check = worst
    world.record = record
    return world


def record_observation(record: Any, world: Any, *, state: str = "initial") -> Any:
    """The observation of a record's *stored* frames of ``state``, made with the world's
    segmenter, table and observation settings (what :meth:`SimWorld.observe` does with fresh
    renders).  ``meta["frames"]`` is ``"stored"``."""
    st = record.state(state)
    frames = [v.frame() for v in st.views]
    obs = (
        world.observe_frames(frames)
        if hasattr(world, "observe_frames")
        else observe(frames, world.segmenter, table=world.table, **world.observe_options)
    )
    obs.meta["frames"] = "stored"
    return obs

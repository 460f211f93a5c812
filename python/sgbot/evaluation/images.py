"""The fidelity renders of ``sgbot evaluate --images``: the final and the true goal table of a scene.

The paper's FID and FID-CLIP (:mod:`sgbot.evaluation.fid`) compare rendered rearranged scenes with
rendered true goal scenes from one viewpoint.  :func:`scene_images` writes both for one scene, from
:func:`image_camera` (straight down at the table centre from 1.6 m), with shadows and without
sensor noise, showing only the objects that stay on the table in the true goal.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base.files import atomic_write_bytes
from sgbot.data.png import encode_png
from sgbot.evaluation.replay import record_world
from sgbot.execute.world import top_camera

__all__ = ["image_camera", "scene_images"]


def image_camera(table: Any, size: tuple[int, int] = (320, 256)) -> Any:
    """The camera of :func:`scene_images`: looking straight down at the table centre from 1.6 m
    (:func:`sgbot.execute.world.top_camera`), ``size = (width, height)`` pixels."""
    return top_camera(table, width=int(size[0]), height=int(size[1]))


def _render_on_table(world: Any, nodes: Sequence[int], camera: Any) -> np.ndarray:
    """RGB of the world from ``camera`` with only ``nodes`` in view (the others are moved far
    below the floor first; the world is changed)."""
    away = np.eye(4)
    for k, n in enumerate(sorted(set(world.nodes) - set(nodes))):
        away[:3, 3] = [50.0 + k, 50.0, -50.0]
        world.set_pose(n, away.copy())
    return world.scene.render(camera, shadow=True).rgb


def scene_images(
    record: Any,
    world: Any,
    folder: str | os.PathLike[str],
    method: str,
    *,
    manifest: Mapping[str, Any] | None = None,
    root: str | os.PathLike[str] | None = None,
    size: tuple[int, int] = (320, 256),
) -> dict[str, Path]:
    """Write the fidelity renders of one scene: the final table ``folder/<method>/<scene_id>.png``
    (from ``world``, after execution) and the true goal ``folder/goal/<scene_id>.png`` (the
    record's goal state rebuilt; written once, shared by the methods).  Both show only the
    objects that stay on the table in the true goal (obstacles are drawn in neither), from
    :func:`image_camera`, with shadows and without sensor noise.  ``world`` is changed (the other
    objects are moved out of view).  Returns ``{"final": path, "goal": path}``."""
    keep = [n for n, on in record.goal.on_table.items() if on]
    cam = image_camera(world.table, size)
    base = Path(folder)
    paths = {
        "final": base / method / f"{record.scene_id}.png",
        "goal": base / "goal" / f"{record.scene_id}.png",
    }
    atomic_write_bytes(paths["final"], encode_png(_render_on_table(world, keep, cam), level=1))
    if not paths["goal"].is_file():
        with record_world(record, manifest=manifest, root=root, state="goal") as goal_world:
            atomic_write_bytes(paths["goal"], encode_png(_render_on_table(goal_world, keep, cam), level=1))
    return paths

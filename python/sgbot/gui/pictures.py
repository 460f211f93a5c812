"""What the page shows as pictures: PNG bytes of images and drawings, and the top-down scene as data.

* :func:`png`: (H, W, 3) uint8 RGB -> PNG bytes (OpenCV).
* :func:`view_of_overlay`: one view cut out of the picture of the observed views with every object's
  outline, node id and class (:func:`sgbot.observe.export.overlay_image`).
* :func:`graph_png`: the goal graph's drawing (:func:`sgbot.graph.draw.draw_graph`, matplotlib; one
  drawing at a time, pyplot is not thread-safe).
* :func:`diagram_positions`: where the page puts each node of the goal graph, as seen from the viewer.
* :func:`topdown`: the imagined goal scene from above, as the page's SVG draws it: the table, each
  observed object's cloud and each imagined object's footprint and points (world x, y in metres).
"""

from __future__ import annotations

import io
import threading
from collections.abc import Mapping
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph import SceneGraph
from sgbot.graph.draw import draw_graph, spatial_positions
from sgbot.graph.figure import pyplot
from sgbot.scene.boxes import box_footprint

__all__ = ["png", "view_of_overlay", "graph_png", "diagram_positions", "topdown", "thin_xy"]

_PYPLOT = threading.Lock()


def png(rgb: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 RGB image."""
    import cv2  # deferred: OpenCV loads only where pictures are made

    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"rgb: expected an (H, W, 3) uint8 image, got {image.shape} {image.dtype}")
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image[:, :, ::-1]))
    if not ok:
        raise ValueError("rgb: OpenCV could not encode the PNG")
    return buf.tobytes()


def view_of_overlay(overlay: np.ndarray, shapes: list[tuple[int, int]], view: int) -> np.ndarray:
    """View ``view`` cut out of :func:`~sgbot.observe.export.overlay_image`'s picture of views whose
    images are ``shapes`` ((H, W) each): side by side, 4 pixels apart, top-aligned."""
    x0 = sum(w + 4 for _, w in shapes[:view])
    h, w = shapes[view]
    return np.ascontiguousarray(overlay[:h, x0 : x0 + w])


def graph_png(graph: SceneGraph, title: str) -> bytes:
    """The goal graph's drawing as PNG bytes."""
    with _PYPLOT:
        fig = draw_graph(graph, title=title)
        try:
            buf = io.BytesIO()
            fig.savefig(buf, format="png")
        finally:
            pyplot().close(fig)
    return buf.getvalue()


def diagram_positions(graph: SceneGraph, observed_xy: Mapping[int, Any]) -> dict[int, tuple[float, float]]:
    """``{node: (x, y)}`` in [0, 1] (y up: behind is up) of the graph's objects: the layout solver's
    picture of the relations (:func:`sgbot.graph.draw.spatial_positions`); where it cannot draw the
    graph, the observed positions ``observed_xy`` (``{node: (x, y)}`` world metres)."""
    objects = [n.id for n in graph.nodes if n.cls != vocab.SUPPORT_CLASS]
    if not objects:
        return {}
    try:
        raw = {n: np.asarray(p, dtype=np.float64) for n, p in spatial_positions(graph).items()}
    except (ValueError, RuntimeError, np.linalg.LinAlgError):
        raw = {}
    if set(raw) != set(objects) or not all(np.all(np.isfinite(p)) for p in raw.values()):
        raw = {n: np.asarray(observed_xy.get(n, (0.0, 0.0)), dtype=np.float64)[:2] for n in objects}
    xy = _spread(np.array([raw[n] for n in objects]), MIN_GAP)
    return {n: (float(p[0]), float(p[1])) for n, p in zip(objects, xy)}


#: The least distance between two nodes of the diagram (in its unit square).
MIN_GAP = 0.3


def _fit(xy: np.ndarray) -> np.ndarray:
    """Positions centred in [0.1, 0.9]^2, the larger span scaled to 0.8 (aspect kept)."""
    centre = (xy.min(axis=0) + xy.max(axis=0)) / 2
    span = float(np.max(xy.max(axis=0) - xy.min(axis=0)))
    return 0.5 + (xy - centre) * (0.8 / span if span > 1e-9 else 0.0)


def _spread(xy: np.ndarray, gap: float, rounds: int = 60) -> np.ndarray:
    """Positions fitted to the unit square and pushed apart until no two are closer than ``gap`` (or
    ``rounds`` pass): each close pair moves apart along the line between them, so left stays left."""
    xy = _fit(xy)
    for _ in range(rounds):
        moved = False
        for i in range(len(xy)):
            for j in range(i + 1, len(xy)):
                d = xy[j] - xy[i]
                dist = float(np.hypot(*d))
                if dist >= gap:
                    continue
                direction = d / dist if dist > 1e-9 else np.array([1.0, 0.0])
                push = (gap - dist) / 2 * direction
                xy[i] -= push
                xy[j] += push
                moved = True
        xy = _fit(xy)
        if not moved:
            break
    return xy


def thin_xy(points: Any, count: int) -> list[list[float]]:
    """At most ``count`` evenly strided points' ``[x, y]`` (metres, 4 decimals) of an (N, 3) cloud."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    step = max(1, int(np.ceil(len(pts) / max(1, count))))
    return np.round(pts[::step, :2], 4).tolist()


def topdown(observation: Any, goal: Any, *, points: int = 150) -> dict[str, Any]:
    """The page's top-down drawing of an imagined goal over the observed clouds (module docstring):
    ``table`` (x0, x1, y0, y1), ``observed`` and ``imagined`` lists per object."""
    t = observation.table
    observed = [
        {"node": int(n), "cls": o.cls, "points": thin_xy(o.points, points)}
        for n, o in sorted(observation.objects.items())
    ]
    imagined = [
        {
            "node": int(n),
            "cls": o.cls,
            "box": [round(float(x), 5) for x in o.box],
            "footprint": np.round(box_footprint(o.box), 5).tolist(),
            "points": thin_xy(o.points, points),
        }
        for n, o in sorted(goal.objects.items())
    ]
    return {"table": [t.xmin, t.xmax, t.ymin, t.ymax], "observed": observed, "imagined": imagined}

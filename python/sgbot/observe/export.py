"""An observation on disk, and a picture of it: what ``sgbot observe`` writes.

* ``observation.json``: ``{"table": {length, width, height, cx, cy, frame, ...}, "objects": [{"node",
  "cls", "confidence", "box" [l, w, h, cx, cy, cz, yaw], "n_points", "pixels"}, ...], "views",
  "seconds", "segmenter"}`` (world/table frame, metres, radians);
* ``observation.npz``: ``node_<id>`` (N, 3) float64 points of each object, same frame;
* ``overlay.png``: every view side by side, masks tinted in their class colour, outlined, with a
  bounding box and ``class confidence`` label;
* ``goal_graph.png`` (and ``goal_graph.json``): the commonsense goal graph of the observed classes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base.files import atomic_write_bytes
from sgbot.graph import commonsense_graph
from sgbot.graph.draw import draw_graph
from sgbot.graph.figure import pyplot
from sgbot.observe.observation import Observation

__all__ = ["observation_document", "overlay_image", "write_observation", "CLASS_COLOURS"]

#: RGB of each class in pictures (obstacles grey).
CLASS_COLOURS: dict[str, tuple[int, int, int]] = {
    "fork": (230, 25, 75),
    "knife": (60, 180, 75),
    "tablespoon": (255, 225, 25),
    "teaspoon": (0, 130, 200),
    "plate": (245, 130, 48),
    "bowl": (145, 30, 180),
    "cup": (70, 240, 240),
    "teapot": (240, 50, 230),
    "pitcher": (210, 245, 60),
    "can": (250, 190, 212),
    "box": (0, 128, 128),
    "obstacle": (128, 128, 128),
}


def observation_document(observation: Observation, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The JSON document of an observation (see the module docstring)."""
    t = observation.table
    objects = []
    for node, o in sorted(observation.objects.items()):
        objects.append(
            {
                "node": int(node),
                "cls": o.cls,
                "confidence": round(float(o.confidence), 4),
                "box": [round(float(x), 6) for x in o.box],
                "n_points": int(len(o.points)),
                "pixels": [int(p) for p in o.pixels],
                "on_table": bool(o.on_table),
            }
        )
    table = {"length": t.length, "width": t.width, "height": t.height, "cx": t.cx, "cy": t.cy}
    doc: dict[str, Any] = {
        "table": table,
        "objects": objects,
        "views": int(observation.meta.get("views", len(observation.frames))),
        "seconds": {k: round(float(v), 4) for k, v in observation.meta.get("seconds", {}).items()},
    }
    for key, value in (extra or {}).items():
        if key == "table":
            table.update(value)
        else:
            doc[key] = value
    return doc


def overlay_image(observation: Observation, *, alpha: float = 0.45) -> np.ndarray:
    """(H, W x views, 3) uint8: the views side by side with every object's mask, box and label."""
    import cv2  # deferred: OpenCV loads only where pictures are drawn

    panels = []
    for v, frame in enumerate(observation.frames):
        rgb = np.asarray(frame.rgb).copy()
        tint = rgb.astype(np.float32)
        labels = []
        for node, o in sorted(observation.objects.items()):
            crop = o.masks.get(v)
            if crop is None or crop.crop.size == 0:
                continue
            mask = crop.full()
            colour = np.array(CLASS_COLOURS.get(o.cls, (255, 255, 255)), dtype=np.float32)
            tint[mask] = (1 - alpha) * tint[mask] + alpha * colour
            labels.append((mask, colour, f"{node} {o.cls} {o.confidence:.2f}"))
        out = np.clip(tint, 0, 255).astype(np.uint8)
        for mask, colour, text in labels:
            c = tuple(int(x) for x in colour)
            contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(out, contours, -1, c, 1)
            x, y, w, h = cv2.boundingRect(mask.astype(np.uint8))
            cv2.rectangle(out, (x, y), (x + w - 1, y + h - 1), c, 1)
            scale = max(0.35, out.shape[0] / 960)
            (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
            ty = y - 3 if y - th - 4 >= 0 else min(out.shape[0] - 2, y + h + th + 3)
            cv2.rectangle(out, (x, ty - th - 2), (x + tw + 2, ty + 2), (0, 0, 0), -1)
            cv2.putText(out, text, (x + 1, ty), cv2.FONT_HERSHEY_SIMPLEX, scale, c, 1, cv2.LINE_AA)
        panels.append(out)
    height = max(p.shape[0] for p in panels)
    padded = [np.pad(p, ((0, height - p.shape[0]), (0, 4), (0, 0)), constant_values=255) for p in panels]
    return np.concatenate(padded, axis=1)[:, :-4]


def _png(image: np.ndarray) -> bytes:
    import cv2  # deferred: OpenCV loads only where pictures are drawn

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image[:, :, ::-1]))
    if not ok:
        raise ValueError("overlay: OpenCV could not encode the PNG")
    return buf.tobytes()


def write_observation(
    observation: Observation, out_dir: str | os.PathLike[str], *, extra: dict[str, Any] | None = None
) -> dict[str, Path]:
    """Write the files of the module docstring to ``out_dir`` (created); ``{name: path}``."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out: {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "json": out / "observation.json",
        "npz": out / "observation.npz",
        "overlay": out / "overlay.png",
        "graph": out / "goal_graph.png",
        "graph_json": out / "goal_graph.json",
    }
    doc = observation_document(observation, extra)
    atomic_write_bytes(files["json"], (json.dumps(doc, indent=2) + "\n").encode())
    arrays = {f"node_{n}": np.asarray(o.points, dtype=np.float64) for n, o in observation.objects.items()}
    tmp = out / ".observation.tmp.npz"
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, files["npz"])
    atomic_write_bytes(files["overlay"], _png(overlay_image(observation)))
    graph = commonsense_graph({0: "support_table", **observation.classes}, scene_id="observed_goal")
    atomic_write_bytes(files["graph_json"], (graph.to_json() + "\n").encode())
    title = f"commonsense goal graph of {len(observation.objects)} observed objects"
    fig = draw_graph(graph, files["graph"], title=title)
    pyplot().close(fig)
    return files

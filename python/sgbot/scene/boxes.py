"""Boxes on the table: checks, footprints, volumes, 3-D IoU, and the classes' symmetries.

Frames and units: world z-up, metres, radians. A box is ``[l, w, h, cx, cy, cz, yaw]``: extents along
the object's own x, y, z, the centre in the world frame and the rotation about world +z (the dataset's
format); 6 entries mean yaw 0 (the authors' *param6*). Every stage uses these: the relation tests of
:mod:`sgbot.graph.relations`, the imagination's fix-ups, the baselines and the metrics.

Symmetries of the classes (:data:`SYMMETRY`, :func:`symmetry_of`; judged from the procedural meshes of
:mod:`sgbot.sim.objects`), used by the symmetry-aware metrics of :mod:`sgbot.evaluation.metrics`:

================================ ======== ====================================================================
class                            kind     symmetry-aware rotation error
================================ ======== ====================================================================
plate, bowl, can                 ``z``    angle between the object z axes (any turn about the object's
                                          own z is free): bodies of revolution without handle or spout
box                              ``d2``   minimum over the box's rotation group {I, 180 deg about x, y, z}
                                          (a cuboid with l != w; our boxes draw w <= l)
box with ``l - w <= 2 mm``       ``d4``   minimum over the square prism's 8 rotations (quarter turns about z,
                                          each also upside down): :func:`instance_symmetry`, which needs
                                          the object's size; a quarter turn moves the side faces by at
                                          most 1 mm, the depth resolution of the data
fork, knife, tablespoon,         none     plain error: tines, blade edge, spoon bowl and bends make every
teaspoon, cup, teapot, pitcher,           non-trivial rotation visible (cutlery is mirror-symmetric at
obstacle                                  most, which is no rotation); handles and spouts break cups',
                                          teapots' and pitchers' revolution symmetry
================================ ======== ====================================================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.transforms import yaw_of as _yaw_of

__all__ = [
    "as_box",
    "world_aabb",
    "SYMMETRY_KINDS",
    "SYMMETRY",
    "symmetry_of",
    "instance_symmetry",
    "SQUARE_BOX_TOLERANCE",
    "as_rotation",
    "as_pose",
    "as_vector3",
    "yaw_of",
    "yawed_box",
    "box_from_pose",
    "box_footprint",
    "footprint_overlaps",
    "box_volume",
    "box_intersection_volume",
    "box_iou",
    "box_iom",
]


def as_box(box: Any, *, argument: str = "box") -> np.ndarray:
    """Check and convert a box to a float64 ``(7,)`` array ``[l, w, h, cx, cy, cz, yaw]``.

    Accepts 6 entries (yaw 0) or 7.  Raises ``ValueError`` naming ``argument`` when the shape
    is wrong, a value is not finite, or an extent is not > 0.
    """
    try:
        a = np.asarray(box, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(
            f"{argument}: expected 6 or 7 numbers [l, w, h, cx, cy, cz(, yaw)], got {box!r}"
        ) from None
    if a.shape[0] == 6:
        a = np.concatenate([a, [0.0]])
    if a.shape != (7,):
        raise ValueError(
            f"{argument}: expected 6 or 7 numbers [l, w, h, cx, cy, cz(, yaw)], got shape {np.shape(box)}"
        )
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{argument}: values must be finite, got {a.tolist()}")
    if np.any(a[:3] <= 0):
        raise ValueError(f"{argument}: extents l, w, h must be > 0 metres, got {a[:3].tolist()}")
    return a


def world_aabb(box: Any) -> np.ndarray:
    """World axis-aligned box ``[L, W, H, cx, cy, cz]`` (param6) of a (possibly yawed) box."""
    b = as_box(box)
    c, s = abs(math.cos(b[6])), abs(math.sin(b[6]))
    return np.array([b[0] * c + b[1] * s, b[0] * s + b[1] * c, b[2], b[3], b[4], b[5]])


#: Symmetry kinds: ``"none"``; ``"z"`` continuous about the object's z axis; ``"d2"`` the
#: rotations of a cuboid with three different extents (identity and 180 deg about x, y and z);
#: ``"d4"`` those of a cuboid with a square footprint (quarter turns about z, each also upside down).
SYMMETRY_KINDS: tuple[str, ...] = ("none", "z", "d2", "d4")

#: A plain box whose length and width differ by at most this (metres) is square (``"d4"``): a
#: quarter turn moves each side face by at most half of it, 3 mm, the dataset's depth noise (one
#: sigma), and a 1.5 mm shift halves that. Measured (docs/evaluation.md, "Precise matching"): a
#: 12.9 x 12.4 cm box fits its quarter turn better than its true pose (9.3 vs 9.6 mm^2), and so does
#: a 6.1 x 5.8 cm one; with 2 mm both were matched at 90 degrees and counted turned.
SQUARE_BOX_TOLERANCE = 0.006


#: Symmetry kind per class (classes not listed: ``"none"``); the module docstring's table says why.
SYMMETRY: Mapping[str, str] = MappingProxyType({"plate": "z", "bowl": "z", "can": "z", "box": "d2"})


def symmetry_of(cls_or_kind: str | None) -> str:
    """The symmetry kind of a class name (or a kind itself; ``None`` gives ``"none"``).

    Raises ``ValueError`` for a string that is neither a class of :mod:`sgbot.base.vocab` nor a kind.
    """
    if cls_or_kind is None:
        return "none"
    if cls_or_kind in SYMMETRY_KINDS:
        return cls_or_kind
    cls = vocab.normalise_class(cls_or_kind, argument="cls")
    return SYMMETRY.get(cls, "none")


def instance_symmetry(cls_or_kind: str | None, size: Any = None) -> str:
    """The symmetry kind of one object: its class's (:func:`symmetry_of`), except that a box whose
    length and width (``size`` (3,) metres, the object's own extents) differ by at most
    :data:`SQUARE_BOX_TOLERANCE` is ``"d4"``. ``size`` ``None`` gives the class's kind."""
    kind = symmetry_of(cls_or_kind)
    if kind != "d2" or size is None:
        return kind
    extents = as_vector3(size, "size")
    return "d4" if abs(float(extents[0] - extents[1])) <= SQUARE_BOX_TOLERANCE else kind


def as_rotation(value: Any, name: str) -> np.ndarray:
    """A 3x3 rotation from a 3x3 or a 4x4 (its rotation block); orthonormal to 1e-5, det +1."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a 3x3 rotation or a 4x4 rigid transform, got {value!r}") from None
    if a.shape == (4, 4):
        a = a[:3, :3]
    if a.shape != (3, 3):
        raise ValueError(f"{name}: expected a 3x3 rotation or a 4x4 rigid transform, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: values must be finite")
    if not np.allclose(a.T @ a, np.eye(3), atol=1e-5) or np.linalg.det(a) < 0:
        raise ValueError(f"{name}: the 3x3 block must be a rotation (orthonormal to 1e-5, det +1)")
    return a


def as_pose(value: Any, name: str) -> np.ndarray:
    try:
        T = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a 4x4 rigid transform, got {value!r}") from None
    if T.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 rigid transform, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name}: values must be finite")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise ValueError(f"{name}: the last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    as_rotation(T[:3, :3], name)
    return T


def as_vector3(value: Any, name: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected 3 numbers (metres), got {value!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: expected 3 finite numbers (metres), got {np.asarray(value).tolist()!r}")
    return v


def _box(value: Any, name: str) -> np.ndarray:
    return as_box(value, argument=name)


def yaw_of(R: Any) -> float:
    """Heading (radians) of a rotation's x axis projected on the xy-plane (its y axis minus 90 deg
    when the x axis points nearly straight up): the convention of :func:`sgbot.base.transforms.yaw_of`."""
    R = as_rotation(R, "R")
    return _yaw_of(R)


def yawed_box(points: np.ndarray, yaw: float) -> np.ndarray:
    """The ``[l, w, h, cx, cy, cz, yaw]`` box of world ``points`` (N, 3) in the frame turned by
    ``yaw`` about +z: their extents along that frame's axes and the centre of that extent."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = points @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> yawed frame
    lo, hi = local.min(axis=0), local.max(axis=0)
    mid = (lo + hi) / 2
    centre = np.array([c * mid[0] - s * mid[1], s * mid[0] + c * mid[1], mid[2]])
    return np.array([*(hi - lo), *centre, yaw])


def box_from_pose(size: Any, T_world_object: Any) -> np.ndarray:
    """The ``[l, w, h, cx, cy, cz, yaw]`` box of an object of canonical ``size`` (l, w, h metres,
    origin at the box centre) at a pose.

    ``yaw`` is :func:`yaw_of` the rotation and the extents are those of the 8 rotated corners in
    that yawed frame (:func:`yawed_box`), as :meth:`sgbot.sim.scene.Scene.box` does with mesh
    vertices: exact for an upright object (its canonical box), the enclosing yawed box of a
    tilted one.
    """
    s = as_vector3(size, "size")
    if np.any(s <= 0):
        raise ValueError(f"size: extents must be > 0 metres, got {s.tolist()}")
    T = as_pose(T_world_object, "T_world_object")
    corners = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]) * s
    world = corners @ T[:3, :3].T + T[:3, 3]
    return yawed_box(world, yaw_of(T[:3, :3]))


def box_footprint(box: Any, clearance: float = 0.0) -> np.ndarray:
    """(4, 2) the corners of a box's footprint on the xy-plane, counter-clockwise, grown by
    ``clearance`` metres on every side."""
    b = _box(box, "box")
    c, s = math.cos(b[6]), math.sin(b[6])
    half = b[:2] / 2 + clearance
    local = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * half
    return local @ np.array([[c, s], [-s, c]]) + b[3:5]


def footprint_overlaps(boxes: Mapping[int, Any], min_area: float = 1e-4) -> list[tuple[int, int]]:
    """Pairs ``(a, b)``, ``a < b``, of ``boxes`` whose yawed footprints on the xy-plane intersect by
    more than ``min_area`` square metres (heights are ignored: pass the boxes of one support level)."""
    from shapely.geometry import Polygon  # deferred: shapely loads only for overlap tests

    bx = {k: _box(v, f"boxes[{k}]") for k, v in boxes.items()}
    polys = {k: Polygon(box_footprint(b)) for k, b in bx.items()}
    keys = sorted(bx)
    out = []
    for i, a in enumerate(keys):
        for b in keys[i + 1 :]:
            A, B = bx[a], bx[b]
            # footprints farther apart than their circumradii cannot meet
            if math.hypot(A[3] - B[3], A[4] - B[4]) > (math.hypot(A[0], A[1]) + math.hypot(B[0], B[1])) / 2:
                continue
            if polys[a].intersection(polys[b]).area > min_area:
                out.append((a, b))
    return out


def box_volume(box: Any) -> float:
    """``l * w * h`` (cubic metres)."""
    b = _box(box, "box")
    return float(b[0] * b[1] * b[2])


def _intersection(a: np.ndarray, b: np.ndarray) -> float:
    from shapely.geometry import Polygon  # deferred: shapely loads only for overlap tests

    dz = min(a[5] + a[2] / 2, b[5] + b[2] / 2) - max(a[5] - a[2] / 2, b[5] - b[2] / 2)
    if dz <= 0:
        return 0.0
    # cheap rejection: footprints farther apart than their circumradii cannot meet
    if math.hypot(a[3] - b[3], a[4] - b[4]) > (math.hypot(a[0], a[1]) + math.hypot(b[0], b[1])) / 2:
        return 0.0
    area = Polygon(box_footprint(a)).intersection(Polygon(box_footprint(b))).area
    return float(area * dz)


def box_intersection_volume(box_a: Any, box_b: Any) -> float:
    """Volume (cubic metres) of the intersection of two yawed boxes: footprint polygon
    intersection (shapely) times the overlap of the z ranges."""
    return _intersection(_box(box_a, "box_a"), _box(box_b, "box_b"))


def box_iou(box_a: Any, box_b: Any) -> float:
    """3-D intersection over union of two ``[l, w, h, cx, cy, cz, yaw]`` boxes, in [0, 1]."""
    a, b = _box(box_a, "box_a"), _box(box_b, "box_b")
    inter = _intersection(a, b)
    union = a[0] * a[1] * a[2] + b[0] * b[1] * b[2] - inter
    return float(min(1.0, max(0.0, inter / union)))


def box_iom(box_a: Any, box_b: Any) -> float:
    """Intersection over the *smaller* volume, in [0, 1]: what the authors' ``box3d_iou`` helper
    (graphto3d ``helpers/metrics.py``) returns.  Not an IoU: a box inside a larger one scores 1."""
    a, b = _box(box_a, "box_a"), _box(box_b, "box_b")
    inter = _intersection(a, b)
    return float(min(1.0, max(0.0, inter / min(a[0] * a[1] * a[2], b[0] * b[1] * b[2]))))

"""The procedural object library: a seeded mesh generator for every object class of the vocabulary.

Each class has a generator with seeded shape variation (profiles, radii, heights, wall
thickness, handle and spout placement, tine counts, cutlery outlines) and real-world sizes
(:data:`SIZE_RANGES`).  Instance ``index`` of class ``cls`` under ``library_seed`` is always the
same object: :func:`make_object` seeds ``numpy.random.default_rng([library_seed, class id,
index])``.  Any number of instances per class can be made (the dataset uses
:data:`DEFAULT_INSTANCES_PER_CLASS` = 32).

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

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.sim.meshes import (
    MeshData,
    box_mesh,
    concatenate,
    convex_mesh,
    extrude,
    is_watertight,
    lathe,
    offset_inwards,
    sample_surface,
    shell_profile,
    tube,
)

__all__ = [
    "Physics",
    "PHYSICS",
    "SIZE_RANGES",
    "LIBRARY_CLASSES",
    "DEFAULT_INSTANCES_PER_CLASS",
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
#: the canonical-frame extents every generated instance falls in (tested).
SIZE_RANGES: Mapping[str, tuple[tuple[float, float], ...]] = MappingProxyType(
    {
        "fork": ((0.16, 0.22), (0.018, 0.032), (0.005, 0.025)),
        "knife": ((0.18, 0.25), (0.013, 0.03), (0.003, 0.02)),
        "tablespoon": ((0.16, 0.22), (0.035, 0.05), (0.007, 0.025)),
        "teaspoon": ((0.11, 0.16), (0.024, 0.036), (0.005, 0.02)),
        "plate": ((0.19, 0.29), (0.19, 0.29), (0.014, 0.035)),
        "bowl": ((0.11, 0.19), (0.11, 0.19), (0.04, 0.09)),
        "cup": ((0.08, 0.14), (0.06, 0.10), (0.07, 0.12)),
        "teapot": ((0.17, 0.30), (0.11, 0.20), (0.10, 0.22)),
        "pitcher": ((0.12, 0.22), (0.08, 0.15), (0.14, 0.25)),
        "can": ((0.05, 0.08), (0.05, 0.08), (0.07, 0.15)),
        "box": ((0.05, 0.21), (0.04, 0.16), (0.025, 0.16)),
        "obstacle": ((0.04, 0.16), (0.02, 0.16), (0.02, 0.16)),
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


# ----------------------------------------------------------------------------- helpers


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _colour(rng: np.random.Generator, palette: str) -> tuple[float, float, float, float]:
    options = _PALETTES[palette]
    h = options[int(rng.integers(len(options)))].lstrip("#")
    base = np.array([int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4)])
    rgb = np.clip(base + rng.normal(0.0, 0.025, size=3), 0.0, 1.0)
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0)


def _circle(r: float, z: float, n: int = 16) -> np.ndarray:
    a = 2 * np.pi * np.arange(n) / n
    return np.stack([r * np.cos(a), r * np.sin(a), np.full(n, z)], axis=1)


def _vessel_pieces(
    outer: np.ndarray, thickness: float, floor_top: float, *, wedges: int = 12, bands: int = 3
) -> list[MeshData]:
    """Convex pieces of a revolved open vessel: a base frustum and ``wedges x bands`` wall bricks."""
    O = np.asarray(outer, dtype=np.float64)
    inner = offset_inwards(O, thickness)
    r_floor = float(np.interp(floor_top, O[:, 1], O[:, 0]))
    pieces = [convex_mesh(np.vstack([_circle(max(O[0, 0], 1e-3), 0.0, 24), _circle(r_floor, floor_top, 24)]))]
    k_lo = max(int(np.searchsorted(O[:, 1], floor_top)) - 1, 0)
    idx = np.linspace(k_lo, len(O) - 1, bands + 1).round().astype(int)
    a = 2 * np.pi * np.arange(wedges + 1) / wedges
    for b in range(bands):
        ks = np.arange(idx[b], idx[b + 1] + 1)
        prof = np.vstack([O[ks], inner[ks]])
        prof[:, 1] = np.maximum(prof[:, 1], 0.0)
        for j in range(wedges):
            angs = np.linspace(a[j], a[j + 1], 3)
            pts = np.concatenate(
                [np.stack([r * np.cos(angs), r * np.sin(angs), np.full(3, z)], axis=1) for r, z in prof]
            )
            pieces.append(convex_mesh(pts))
    return pieces


def _tube_pieces(path: np.ndarray, radius: Any, step: int = 2) -> list[MeshData]:
    """Convex pieces along a tube: hulls of the cross-sections over windows of ``step`` segments."""
    M = len(path)
    R = np.broadcast_to(np.asarray(radius, dtype=np.float64), (M,))
    pieces = []
    for k in range(0, M - 1, step):
        k1 = min(k + step, M - 1)
        sub = tube(path[k : k1 + 1], R[k : k1 + 1], sides=10)
        pieces.append(convex_mesh(sub.vertices))
    return pieces


def _handle_path(
    r_top: float, z_top: float, r_bot: float, z_bot: float, reach: float, n: int = 13, squareness: float = 0.0
) -> np.ndarray:
    """A C-shaped handle centre line in the xz-plane on the +x side, from (r_top, z_top) out by
    ``reach`` and back to (r_bot, z_bot); ``squareness`` in [0, 1) flattens the bow."""
    phi = np.linspace(np.pi / 2, -np.pi / 2, n)
    c = np.cos(phi)
    c = np.sign(c) * np.abs(c) ** (1.0 - squareness)
    t = (1 - np.sin(phi)) / 2  # 0 at the top, 1 at the bottom
    x = (r_top + (r_bot - r_top) * t) + reach * c
    z = z_top + (z_bot - z_top) * t
    return np.stack([x, np.zeros(n), z], axis=1)


def _cutlery_z(
    mesh: MeshData, thick_fn: Callable[[np.ndarray], np.ndarray], lift_fn: Callable[[np.ndarray], np.ndarray]
) -> MeshData:
    """Reshape a flat extrusion (z in [0, t]): scale its thickness by ``thick_fn(x)`` and lift
    it by ``lift_fn(x)`` (both functions of the vertex x)."""
    v = mesh.vertices.copy()
    x = v[:, 0]
    v[:, 2] = v[:, 2] * thick_fn(x) + lift_fn(x)
    return MeshData(v, mesh.faces)


def _polygon(geom: Any) -> Any:
    from shapely.geometry import Polygon

    if geom.geom_type != "Polygon":  # pragma: no cover - the outlines below are connected
        geom = max(geom.geoms, key=lambda g: g.area)
    return Polygon(geom.exterior.coords).simplify(2e-5, preserve_topology=True)


def _rounded_handle(L: float, w_end: float, w_neck: float, x0: float = 0.0) -> Any:
    from shapely.geometry import Point, Polygon

    r = w_end / 2
    body = Polygon([(x0 + r, -w_end / 2), (x0 + L, -w_neck / 2), (x0 + L, w_neck / 2), (x0 + r, w_end / 2)])
    return body.union(Point(x0 + r, 0.0).buffer(r, quad_segs=6))


# ----------------------------------------------------------------------------- generators
# Each returns (components, collision pieces, params, palette) in a construction frame whose
# bottom is at z = 0; make_object centres it.

Built = tuple[list[MeshData], list[MeshData], dict[str, Any], str]


def _fork(rng: np.random.Generator) -> Built:
    from shapely.geometry import Polygon
    from shapely.geometry import box as sbox
    from shapely.ops import unary_union

    L = _u(rng, 0.175, 0.205)
    tines = int(rng.choice([3, 4, 4]))
    head_w = _u(rng, 0.021, 0.027)
    head_l = _u(rng, 0.045, 0.06)
    tine_frac = _u(rng, 0.5, 0.68)
    tine_w = head_w / tines * _u(rng, 0.45, 0.6)
    handle_l = L - head_l - _u(rng, 0.02, 0.03)
    w_end, w_neck = _u(rng, 0.013, 0.02), _u(rng, 0.005, 0.007)
    t = _u(rng, 0.0022, 0.0032)
    x0 = L - head_l
    xt = x0 + head_l * (1 - tine_frac)
    parts = [
        _rounded_handle(handle_l, w_end, w_neck),
        Polygon(
            [
                (handle_l - 0.001, -w_neck / 2),
                (x0, -head_w / 2),
                (x0, head_w / 2),
                (handle_l - 0.001, w_neck / 2),
            ]
        ),
        sbox(x0 - 0.0005, -head_w / 2, xt + 0.0005, head_w / 2),
    ]
    for i in range(tines):
        yc = -head_w / 2 + tine_w / 2 + i * (head_w - tine_w) / (tines - 1)
        parts.append(sbox(xt, yc - tine_w / 2, L, yc + tine_w / 2))
    flat = extrude(_polygon(unary_union(parts)), t)
    bend = _u(rng, 0.004, 0.009)
    thick = _u(rng, 1.2, 2.0)
    xm = x0 - 0.01
    mesh = _cutlery_z(
        flat,
        lambda x: 1 + (thick - 1) * np.clip((handle_l - x) / handle_l * 1.6, 0, 1),
        lambda x: bend * ((x - xm) / (L / 2)) ** 2,
    )
    params = {
        "length": L,
        "tines": tines,
        "head_width": head_w,
        "head_length": head_l,
        "tine_fraction": tine_frac,
        "thickness": t,
        "bend": bend,
    }
    return [mesh], [convex_mesh(mesh.vertices)], params, "cutlery"


def _knife(rng: np.random.Generator) -> Built:
    from shapely.geometry import Polygon

    L = _u(rng, 0.195, 0.235)
    handle_l = L * _u(rng, 0.4, 0.48)
    w_handle = _u(rng, 0.014, 0.02)
    w_blade = _u(rng, 0.016, 0.024)
    tip = _u(rng, 0.1, 0.4)
    t = _u(rng, 0.0022, 0.003)
    blade = Polygon(
        [
            (handle_l - 0.002, -w_handle / 2),
            (handle_l + 0.006, -w_blade / 2),
            (L - 0.015, -w_blade / 2),
            (L, -w_blade / 2 + tip * w_blade),
            (L - (L - handle_l) * _u(rng, 0.15, 0.35), w_blade / 2),
            (handle_l + 0.006, w_blade / 2),
            (handle_l - 0.002, w_handle / 2),
        ]
    )
    flat = extrude(_polygon(_rounded_handle(handle_l, w_handle, w_handle * 0.92).union(blade)), t)
    thick = _u(rng, 2.2, 3.6)
    bend = _u(rng, 0.001, 0.005)
    mesh = _cutlery_z(
        flat,
        lambda x: 1 + (thick - 1) * np.clip((handle_l - x) / 0.02, 0, 1),
        lambda x: bend * ((x - handle_l) / (L / 2)) ** 2,
    )
    params = {
        "length": L,
        "handle_length": handle_l,
        "blade_width": w_blade,
        "thickness": t,
        "handle_thickness_ratio": thick,
        "bend": bend,
    }
    return [mesh], [convex_mesh(mesh.vertices)], params, "cutlery"


def _spoon(rng: np.random.Generator, tea: bool) -> Built:
    if tea:
        L, a, b, d = (
            _u(rng, 0.125, 0.145),
            _u(rng, 0.018, 0.022),
            _u(rng, 0.0125, 0.016),
            _u(rng, 0.006, 0.009),
        )
    else:
        L, a, b, d = (
            _u(rng, 0.175, 0.205),
            _u(rng, 0.03, 0.036),
            _u(rng, 0.0185, 0.023),
            _u(rng, 0.008, 0.012),
        )
    t = 0.0015
    outer = np.stack(
        [b * np.array([0.3, 0.62, 0.84, 0.96, 1.0]), d * np.array([0.0, 0.3, 0.6, 0.85, 1.0])], axis=1
    )
    head = lathe(shell_profile(outer, t, t * 1.2), sections=32).scaled([a / b, 1.0, 1.0])
    xc = L - a
    head = head.translated([xc, 0.0, 0.0])
    x_join = xc - a * 0.55
    w_end, w_neck = _u(rng, 0.009, 0.014) * (0.8 if tea else 1.0), _u(rng, 0.004, 0.006)
    th = _u(rng, 0.0022, 0.003)
    flat = extrude(_polygon(_rounded_handle(x_join, w_end, w_neck)), th)
    rise = d - th
    curve = _u(rng, 0.6, 1.4)
    handle = _cutlery_z(flat, lambda x: np.ones_like(x), lambda x: rise * np.clip(x / x_join, 0, 1) ** curve)
    params = {"length": L, "head_length": 2 * a, "head_width": 2 * b, "depth": d, "handle_curve": curve}
    both = concatenate([head, handle])
    return [head, handle], [convex_mesh(both.vertices)], params, "cutlery"


def _plate(rng: np.random.Generator) -> Built:
    R = _u(rng, 0.1, 0.14)
    H = _u(rng, 0.016, 0.03)
    rf = R * _u(rng, 0.42, 0.58)
    rw = R * _u(rng, 0.6, 0.75)
    t = _u(rng, 0.0035, 0.005)
    outer = np.array([[rf, 0.0], [rf + 0.002, 0.0025], [rw, H * 0.3], [(rw + R) / 2, H * 0.62], [R, H]])
    prof = shell_profile(outer, t, min(H * 0.45, 0.01))
    mesh = lathe(prof, sections=64)
    params = {"radius": R, "height": H, "foot_radius": rf, "well_radius": rw, "thickness": t}
    return [mesh], [convex_mesh(mesh.vertices)], params, "plate"


def _bowl(rng: np.random.Generator) -> Built:
    R = _u(rng, 0.06, 0.09)
    H = _u(rng, 0.045, 0.08)
    rf = R * _u(rng, 0.38, 0.55)
    q = _u(rng, 1.5, 2.6)
    t = _u(rng, 0.003, 0.0045)
    floor = _u(rng, 0.006, 0.011)
    s = np.linspace(0.0, 1.0, 12)
    outer = np.stack([rf + (R - rf) * (1 - (1 - s) ** q), H * s], axis=1)
    outer = np.vstack([[rf * 0.92, 0.0], outer[:1] + [0.0, 0.003], outer[1:]])
    mesh = lathe(shell_profile(outer, t, floor), sections=48)
    params = {"radius": R, "height": H, "foot_radius": rf, "shape": q, "thickness": t, "floor": floor}
    return [mesh], _vessel_pieces(outer, t, floor), params, "bowl"


def _cup(rng: np.random.Generator) -> Built:
    R = _u(rng, 0.034, 0.045)
    H = _u(rng, 0.075, 0.105)
    rb = R * _u(rng, 0.72, 1.0)
    t = _u(rng, 0.003, 0.0045)
    floor = _u(rng, 0.006, 0.01)
    s = np.linspace(0.0, 1.0, 8)
    belly = _u(rng, 0.0, 0.006)
    outer = np.stack([rb + (R - rb) * s + belly * np.sin(np.pi * s), H * s], axis=1)
    outer = np.vstack([[rb - 0.004, 0.0], outer[:1] + [0.0, 0.004], outer[1:]])
    body = lathe(shell_profile(outer, t, floor), sections=48)
    z_top, z_bot = H * _u(rng, 0.7, 0.86), H * _u(rng, 0.18, 0.35)
    r_at = lambda z: float(np.interp(z, outer[:, 1], outer[:, 0])) - t / 2  # noqa: E731
    reach = _u(rng, 0.018, 0.032)
    hr = _u(rng, 0.004, 0.006)
    path = _handle_path(r_at(z_top), z_top, r_at(z_bot), z_bot, reach, squareness=_u(rng, 0.0, 0.6))
    handle = tube(path, hr)
    params = {
        "radius": R,
        "height": H,
        "bottom_radius": rb,
        "thickness": t,
        "handle_top": z_top,
        "handle_bottom": z_bot,
        "handle_reach": reach,
        "handle_radius": hr,
    }
    return [body, handle], _vessel_pieces(outer, t, floor, wedges=10) + _tube_pieces(path, hr), params, "cup"


def _teapot(rng: np.random.Generator) -> Built:
    R = _u(rng, 0.06, 0.085)
    Hb = _u(rng, 0.08, 0.12)
    rl = R * _u(rng, 0.45, 0.6)
    zw = Hb * _u(rng, 0.3, 0.5)
    a = np.linspace(-np.pi / 2, np.pi / 2, 12)
    # a body of revolution: bottom radius -> widest at zw -> lid radius at the top
    z = np.where(a < 0, zw * (1 + np.sin(a)), zw + (Hb - zw) * np.sin(a))
    r = np.where(a < 0, R * (0.7 + 0.3 * np.cos(a)), rl + (R - rl) * np.cos(a))
    knob_r, knob_h = _u(rng, 0.008, 0.014), _u(rng, 0.012, 0.02)
    dome = _u(rng, 0.006, 0.016)
    prof = np.vstack(
        [
            [[0.0, 0.0]],
            np.stack([r, z], axis=1),
            [
                [rl * 0.9, Hb + dome * 0.4],
                [rl * 0.5, Hb + dome],
                [knob_r, Hb + dome],
                [knob_r * 1.2, Hb + dome + knob_h],
                [0.0, Hb + dome + knob_h + 0.002],
            ],
        ]
    )
    body = lathe(prof, sections=48)
    r_at = lambda zz: float(np.interp(zz, z, r))  # noqa: E731
    # spout on -x: from inside the body, out and up
    z0, z_tip = Hb * _u(rng, 0.2, 0.35), Hb * _u(rng, 0.8, 1.05)
    ls = _u(rng, 0.04, 0.07)
    P0 = np.array([-(r_at(z0) - 0.012), 0.0, z0])
    P2 = np.array([-(R + ls), 0.0, z_tip])
    P1 = np.array([-(R + ls * 0.35), 0.0, z0 + 0.15 * (z_tip - z0)])
    s = np.linspace(0, 1, 10)[:, None]
    spath = (1 - s) ** 2 * P0 + 2 * (1 - s) * s * P1 + s**2 * P2
    sr = np.linspace(_u(rng, 0.011, 0.015), _u(rng, 0.005, 0.007), 10)
    spout = tube(spath, sr)
    z_top, z_bot = Hb * _u(rng, 0.75, 0.9), Hb * _u(rng, 0.2, 0.35)
    reach = _u(rng, 0.03, 0.05)
    hr = _u(rng, 0.005, 0.0075)
    hpath = _handle_path(
        r_at(z_top) - 0.004, z_top, r_at(z_bot) - 0.004, z_bot, reach, squareness=_u(rng, 0.0, 0.5)
    )
    handle = tube(hpath, hr)
    params = {
        "radius": R,
        "body_height": Hb,
        "lid_radius": rl,
        "spout_length": ls,
        "spout_base": z0,
        "spout_tip": z_tip,
        "handle_reach": reach,
    }
    pieces = [convex_mesh(body.vertices)] + _tube_pieces(spath, sr, step=3) + _tube_pieces(hpath, hr)
    return [body, spout, handle], pieces, params, "teapot"


def _pitcher(rng: np.random.Generator) -> Built:
    H = _u(rng, 0.15, 0.22)
    rb = _u(rng, 0.042, 0.058)
    rt = rb * _u(rng, 0.75, 1.05)
    bulge = _u(rng, 0.0, 0.015)
    t = _u(rng, 0.0035, 0.005)
    floor = _u(rng, 0.008, 0.012)
    s = np.linspace(0.0, 1.0, 12)
    outer = np.stack([rb + (rt - rb) * s + bulge * np.sin(np.pi * s * 0.9), H * s], axis=1)
    outer = np.vstack([[rb - 0.004, 0.0], outer[:1] + [0.0, 0.004], outer[1:]])
    body = lathe(shell_profile(outer, t, floor), sections=48)
    r_at = lambda zz: float(np.interp(zz, outer[:, 1], outer[:, 0])) - t / 2  # noqa: E731
    z_top, z_bot = H * _u(rng, 0.78, 0.9), H * _u(rng, 0.25, 0.42)
    reach = _u(rng, 0.03, 0.05)
    hr = _u(rng, 0.006, 0.008)
    hpath = _handle_path(r_at(z_top), z_top, r_at(z_bot), z_bot, reach, squareness=_u(rng, 0.2, 0.7))
    handle = tube(hpath, hr)
    R_top = float(outer[-1, 0])
    ls = _u(rng, 0.015, 0.028)
    ang = math.radians(_u(rng, 18, 30))
    lip = np.array(
        [
            [-R_top * math.cos(ang), sgn * R_top * math.sin(ang), zz]
            for sgn in (-1, 1)
            for zz in (H - 0.012, H)
        ]
        + [
            [-(R_top + ls), 0.0, H + 0.004],
            [-(R_top + ls * 0.3), 0.0, H - 0.025],
            [-(R_top - t), 0.0, H - 0.004],
        ]
    )
    spout = convex_mesh(lip)
    params = {
        "height": H,
        "bottom_radius": rb,
        "top_radius": rt,
        "bulge": bulge,
        "thickness": t,
        "handle_reach": reach,
        "spout_length": ls,
    }
    pieces = _vessel_pieces(outer, t, floor, wedges=10) + _tube_pieces(hpath, hr) + [spout]
    return [body, handle, spout], pieces, params, "pitcher"


def _can(rng: np.random.Generator) -> Built:
    R = _u(rng, 0.029, 0.037)
    H = _u(rng, 0.08, 0.135)
    c = _u(rng, 0.003, 0.006)
    prof = np.array(
        [
            [0.0, 0.0],
            [R - c, 0.0],
            [R - 0.0008, c * 0.6],
            [R, c * 1.5],
            [R, H - c * 1.5],
            [R - 0.0015, H - 0.003],
            [R - 0.002, H],
            [R - 0.0035, H],
            [R - 0.0035, H - 0.002],
            [0.0, H - 0.002],
        ]
    )
    mesh = lathe(prof, sections=48)
    return [mesh], [convex_mesh(mesh.vertices)], {"radius": R, "height": H}, "can"


def _box(rng: np.random.Generator) -> Built:
    l = _u(rng, 0.06, 0.2)
    w = _u(rng, 0.05, min(l, 0.15))
    h = _u(rng, 0.03, 0.15)
    h = min(h, 2.2 * min(l, w))  # keep it standing stably
    mesh = box_mesh([l, w, h]).translated([0.0, 0.0, h / 2])
    return [mesh], [mesh], {"length": l, "width": w, "height": h}, "box"


def _obstacle(rng: np.random.Generator) -> Built:
    kind = str(rng.choice(["blob", "prism", "dome", "wedge"]))
    if kind == "blob":
        n = 160
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        ax = np.array([_u(rng, 0.03, 0.07), _u(rng, 0.025, 0.06), _u(rng, 0.02, 0.05)])
        wobble = 1 + 0.15 * np.sin(3 * d[:, 0] + rng.uniform(0, 6)) * np.cos(2 * d[:, 1] + rng.uniform(0, 6))
        pts = d * ax * wobble[:, None]
    elif kind == "prism":
        k = int(rng.integers(3, 8))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(0.025, 0.065, k)
        base = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
        h = _u(rng, 0.03, 0.12)
        pts = np.vstack(
            [np.hstack([base, np.zeros((k, 1))]), np.hstack([base * _u(rng, 0.6, 1.0), np.full((k, 1), h)])]
        )
        if k == 3:
            pts = np.vstack([pts, [[0.0, 0.0, h * 0.5]]])
    elif kind == "dome":
        r = _u(rng, 0.03, 0.065)
        h = _u(rng, 0.03, 0.09)
        a = np.linspace(0, np.pi / 2, 8)
        pts = np.concatenate(
            [_circle(r * math.cos(t_), h * math.sin(t_), 24) for t_ in a[:-1]] + [[[0, 0, h]]]
        )
    else:
        l, w, h = _u(rng, 0.05, 0.14), _u(rng, 0.04, 0.1), _u(rng, 0.03, 0.09)
        top = _u(rng, 0.1, 0.5)
        pts = np.array(
            [[x, y, 0.0] for x in (-l / 2, l / 2) for y in (-w / 2, w / 2)]
            + [[x, y, h] for x in (-l / 2, -l / 2 + l * top) for y in (-w / 2, w / 2)]
        )
    mesh = convex_mesh(pts)
    mesh = mesh.translated([0.0, 0.0, -mesh.vertices[:, 2].min()])
    # rest it on its flattest side: the hull face with the largest area becomes the bottom for blobs
    if kind == "blob":
        mesh = _flatten_bottom(mesh)
    return [mesh], [mesh], {"kind": kind}, "obstacle"


def _flatten_bottom(mesh: MeshData) -> MeshData:
    """Cut a blob flat at 15 % of its height so it rests still (the hull of the points above)."""
    v = mesh.vertices
    zc = v[:, 2].min() + 0.15 * (v[:, 2].max() - v[:, 2].min())
    pts = v.copy()
    pts[:, 2] = np.maximum(pts[:, 2], zc)
    out = convex_mesh(pts)
    return out.translated([0.0, 0.0, -zc])


_GENERATORS: Mapping[str, Callable[[np.random.Generator], Built]] = MappingProxyType(
    {
        "fork": _fork,
        "knife": _knife,
        "tablespoon": lambda r: _spoon(r, False),
        "teaspoon": lambda r: _spoon(r, True),
        "plate": _plate,
        "bowl": _bowl,
        "cup": _cup,
        "teapot": _teapot,
        "pitcher": _pitcher,
        "can": _can,
        "box": _box,
        "obstacle": _obstacle,
    }
)


def _round_params(p: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (round(float(v), 6) if isinstance(v, (float, np.floating)) else v) for k, v in p.items()}


def make_object(cls: str, index: int, *, library_seed: int = 0) -> ObjectModel:
    """Instance ``index`` (>= 0) of class ``cls`` (the same arguments give the same object).

    Raises:
        ValueError: naming the argument, for an unknown class, ``support_table`` or a bad index.
    """
    name = vocab.normalise_class(cls, argument="cls")
    if name not in _GENERATORS:
        raise ValueError(
            f"cls: the library has no generator for {name!r}; choose from {', '.join(LIBRARY_CLASSES)}"
        )
    for arg, val in (("index", index), ("library_seed", library_seed)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 0:
            raise ValueError(f"{arg}: expected an int >= 0, got {val!r}")
    rng = np.random.default_rng([int(library_seed), vocab.class_id(name), int(index)])
    parts, pieces, params, palette = _GENERATORS[name](rng)
    mesh = concatenate(parts)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    centre = (lo + hi) / 2
    mesh = mesh.translated(-centre)
    pieces = tuple(p.translated(-centre) for p in pieces)
    colour = _colour(rng, palette)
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
    """

    def __init__(
        self,
        instances: int = DEFAULT_INSTANCES_PER_CLASS,
        *,
        library_seed: int = 0,
        classes: Sequence[str] | None = None,
        prefer_external: bool = False,
    ) -> None:
        if isinstance(instances, bool) or not isinstance(instances, (int, np.integer)) or instances < 1:
            raise ValueError(f"instances: expected an int >= 1, got {instances!r}")
        self.instances = int(instances)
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
        if not idx.isdigit() or cls not in _GENERATORS:
            raise ValueError(f"key: unknown object instance {key!r}")
        model = make_object(cls, int(idx), library_seed=self.library_seed)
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
    from sgbot.sim.meshes import signed_volume

    if signed_volume(model.mesh) <= 0:
        problems.append(f"{model.key}: visual mesh has no positive volume")
    return problems

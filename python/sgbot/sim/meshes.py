"""Small, dependency-light mesh builders used by the procedural object library.

Every builder returns a :class:`MeshData` (vertices ``(V, 3)`` float64 metres, faces ``(F, 3)``
int64, counter-clockwise seen from outside) that is closed and consistently wound: every edge is
shared by exactly two faces.  A mesh may hold several closed components (a cup's body and its
handle); they may interpenetrate, which is fine for rendering, physics (each collision piece is a
convex hull) and surface sampling.

Builders: :func:`lathe` (a profile revolved about +z), :func:`tube` (a circle swept along a 3-D
path, capped), :func:`convex_mesh` (the convex hull of points), :func:`extrude` (a shapely polygon
extruded along +z, through trimesh), :func:`box_mesh`.  :func:`write_obj` writes a deterministic
Wavefront OBJ (fixed formatting, so the same mesh gives the same bytes).
"""

from __future__ import annotations

import hashlib
import io
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base.files import atomic_write_bytes

__all__ = [
    "MeshData",
    "lathe",
    "tube",
    "convex_mesh",
    "extrude",
    "box_mesh",
    "concatenate",
    "shell_profile",
    "is_watertight",
    "signed_volume",
    "volume_centroid",
    "sample_surface",
    "write_obj",
    "obj_text",
]


@dataclass(frozen=True)
class MeshData:
    """A triangle mesh: ``vertices`` (V, 3) float64 metres, ``faces`` (F, 3) int64 (CCW outside)."""

    vertices: np.ndarray
    faces: np.ndarray

    def transformed(self, T: np.ndarray) -> MeshData:
        """The mesh with ``T`` (4x4) applied to its vertices."""
        v = self.vertices @ T[:3, :3].T + T[:3, 3]
        return MeshData(v, self.faces)

    def translated(self, t: Sequence[float]) -> MeshData:
        return MeshData(self.vertices + np.asarray(t, dtype=np.float64), self.faces)

    def scaled(self, s: Sequence[float] | float) -> MeshData:
        return MeshData(self.vertices * np.asarray(s, dtype=np.float64), self.faces)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3): min and max corner."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def extents(self) -> np.ndarray:
        """(3,) size of the axis-aligned bounding box, metres."""
        b = self.bounds
        return b[1] - b[0]

    def area_per_face(self) -> np.ndarray:
        t = self.vertices[self.faces]
        return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)

    def vertex_normals(self) -> np.ndarray:
        """(V, 3) area-weighted unit vertex normals."""
        t = self.vertices[self.faces]
        fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        vn = np.zeros_like(self.vertices)
        for k in range(3):
            np.add.at(vn, self.faces[:, k], fn)
        n = np.linalg.norm(vn, axis=1, keepdims=True)
        return vn / np.where(n > 0, n, 1.0)

    def render_arrays(self, crease_deg: float = 40.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vertices, flat indices and normals for a renderer: smooth normals, except that a face
        corner whose face normal is more than ``crease_deg`` from the smooth normal gets its own
        vertex with the face normal (sharp box edges stay sharp)."""
        t = self.vertices[self.faces]
        fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-18)
        vn = self.vertex_normals()
        cos = np.einsum("fkj,fj->fk", vn[self.faces], fn)
        sharp = cos < np.cos(np.radians(crease_deg))
        verts = [self.vertices]
        norms = [vn]
        idx = self.faces.copy()
        fi, ki = np.nonzero(sharp)
        if len(fi):
            verts.append(self.vertices[self.faces[fi, ki]])
            norms.append(fn[fi])
            idx[fi, ki] = len(self.vertices) + np.arange(len(fi))
        return np.concatenate(verts), idx.reshape(-1), np.concatenate(norms)

    def digest(self) -> str:
        """SHA-256 of the vertex and face bytes (hex), a cache key."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.vertices, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(self.faces, dtype=np.int64).tobytes())
        return h.hexdigest()


def signed_volume(mesh: MeshData) -> float:
    """Signed enclosed volume, m^3 (positive for outward-facing triangles)."""
    t = mesh.vertices[mesh.faces]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


def volume_centroid(mesh: MeshData) -> np.ndarray:
    """(3,) centre of mass of the solid a closed mesh encloses (uniform density), in the mesh's frame.

    Falls back to the vertex mean for a mesh that encloses no volume."""
    t = mesh.vertices[mesh.faces]
    vol = (
        np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0
    )  # signed tetrahedra with the origin
    total = float(vol.sum())
    if abs(total) < 1e-15:
        return mesh.vertices.mean(axis=0)
    return (vol[:, None] * t.sum(axis=1)).sum(axis=0) / (4.0 * total)


def _oriented(v: np.ndarray, f: np.ndarray) -> MeshData:
    m = MeshData(np.ascontiguousarray(v, dtype=np.float64), np.ascontiguousarray(f, dtype=np.int64))
    if signed_volume(m) < 0:
        m = MeshData(m.vertices, np.ascontiguousarray(m.faces[:, ::-1]))
    return m


def is_watertight(mesh: MeshData) -> bool:
    """True when every undirected edge is used by exactly two faces, once in each direction
    (closed and consistently wound) and no face is degenerate."""
    f = mesh.faces
    if len(f) == 0:
        return False
    if np.any(f[:, 0] == f[:, 1]) or np.any(f[:, 1] == f[:, 2]) or np.any(f[:, 0] == f[:, 2]):
        return False
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = int(f.max()) + 1
    directed = e[:, 0] * n + e[:, 1]
    if len(np.unique(directed)) != len(directed):
        return False
    reverse = e[:, 1] * n + e[:, 0]
    return bool(np.all(np.isin(reverse, directed)))


def lathe(profile: Any, sections: int = 48) -> MeshData:
    """Revolve a closed ``(r, z)`` profile about +z.

    ``profile`` (K, 2) runs from a point on the axis (``r = 0``) through points with ``r > 0``
    back to a point on the axis; the two axis points become poles.  Returns a closed mesh.
    """
    P = np.asarray(profile, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 2 or len(P) < 3:
        raise ValueError(f"profile: expected (K >= 3, 2) (r, z) points, got shape {P.shape}")
    if abs(P[0, 0]) > 1e-12 or abs(P[-1, 0]) > 1e-12 or np.any(P[1:-1, 0] <= 0):
        raise ValueError("profile: must start and end on the axis (r = 0) with r > 0 in between")
    if sections < 3:
        raise ValueError(f"sections: expected an int >= 3, got {sections!r}")
    a = 2 * np.pi * np.arange(sections) / sections
    ca, sa = np.cos(a), np.sin(a)
    inner = P[1:-1]
    rings = [np.stack([r * ca, r * sa, np.full(sections, z)], axis=1) for r, z in inner]
    v = np.concatenate([[[0.0, 0.0, P[0, 1]]], *rings, [[0.0, 0.0, P[-1, 1]]]])
    K = len(inner)
    faces: list[np.ndarray] = []
    s = np.arange(sections)
    s1 = (s + 1) % sections
    ring = lambda k: 1 + k * sections  # noqa: E731
    faces.append(np.stack([np.zeros(sections, dtype=np.int64), ring(0) + s1, ring(0) + s], axis=1))
    for k in range(K - 1):
        a0, b0 = ring(k) + s, ring(k) + s1
        a1, b1 = ring(k + 1) + s, ring(k + 1) + s1
        faces.append(np.stack([a0, b0, b1], axis=1))
        faces.append(np.stack([a0, b1, a1], axis=1))
    last = len(v) - 1
    faces.append(np.stack([ring(K - 1) + s, ring(K - 1) + s1, np.full(sections, last)], axis=1))
    return _oriented(v, np.concatenate(faces))


def shell_profile(outer: Any, thickness: float, floor_top: float) -> np.ndarray:
    """The closed lathe profile of an open vessel (bowl, cup, plate, pitcher).

    ``outer`` (K, 2) is the outside wall from the foot ``(r_foot, 0)`` up to the rim ``(R, H)``
    (z non-decreasing).  The inside wall is the outer wall offset inwards by ``thickness``
    (metres) and cut at ``floor_top`` (the top of the floor, metres).  Returns the profile
    ``(0, 0) -> outer -> rim -> inner (downwards) -> (0, floor_top)`` for :func:`lathe`.
    """
    O = np.asarray(outer, dtype=np.float64)
    inner = offset_inwards(O, thickness)
    keep = inner[:, 1] >= floor_top
    if not keep[-1]:
        raise ValueError("outer: the vessel is shallower than its floor")
    first = int(np.argmax(keep))
    pts = inner[first:]
    if first > 0:
        a, b = inner[first - 1], inner[first]
        t = (floor_top - a[1]) / (b[1] - a[1])
        pts = np.vstack([a + t * (b - a), pts])
    if np.any(pts[:, 0] <= 0):
        raise ValueError("thickness: the inside wall crosses the axis")
    return np.vstack([[[0.0, 0.0]], O, pts[::-1], [[0.0, floor_top]]])


def offset_inwards(O: np.ndarray, thickness: float) -> np.ndarray:
    """Offset an upward ``(r, z)`` polyline by ``thickness`` towards the inside of the material
    (the tangent turned by +90 degrees), with averaged normals at the joints."""
    d = np.diff(O, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n_seg = np.stack([-d[:, 1], d[:, 0]], axis=1)
    n = np.vstack([n_seg[:1], n_seg[:-1] + n_seg[1:], n_seg[-1:]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return O + thickness * n


def tube(path: Any, radius: Any, sides: int = 14) -> MeshData:
    """A circle of ``radius`` (scalar or per path point, metres) swept along ``path`` (M, 3),
    with flat caps at both ends; the cross-section frame is parallel-transported."""
    C = np.asarray(path, dtype=np.float64)
    M = len(C)
    if C.ndim != 2 or C.shape[1] != 3 or M < 2:
        raise ValueError(f"path: expected (M >= 2, 3) points, got shape {C.shape}")
    R = np.broadcast_to(np.asarray(radius, dtype=np.float64), (M,))
    if np.any(R <= 0):
        raise ValueError("radius: must be > 0")
    T = np.gradient(C, axis=0)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0]) if abs(T[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(T[0], ref)
    u /= np.linalg.norm(u)
    frames = []
    for k in range(M):
        u = u - T[k] * float(u @ T[k])
        u /= np.linalg.norm(u)
        frames.append((u, np.cross(T[k], u)))
    a = 2 * np.pi * np.arange(sides) / sides
    rings = [
        C[k] + R[k] * (np.cos(a)[:, None] * fu + np.sin(a)[:, None] * fv) for k, (fu, fv) in enumerate(frames)
    ]
    v = np.concatenate([*rings, C[:1], C[-1:]])
    s = np.arange(sides)
    s1 = (s + 1) % sides
    faces = []
    for k in range(M - 1):
        a0, b0 = k * sides + s, k * sides + s1
        a1, b1 = (k + 1) * sides + s, (k + 1) * sides + s1
        faces += [np.stack([a0, b0, b1], axis=1), np.stack([a0, b1, a1], axis=1)]
    c0, c1 = M * sides, M * sides + 1
    faces.append(np.stack([np.full(sides, c0), s1, s], axis=1))
    last = (M - 1) * sides
    faces.append(np.stack([last + s, last + s1, np.full(sides, c1)], axis=1))
    return _oriented(v, np.concatenate(faces))


def convex_mesh(points: Any) -> MeshData:
    """The convex hull of ``points`` (N >= 4, 3) as a closed mesh (only hull vertices kept)."""
    from scipy.spatial import ConvexHull  # deferred: scipy loads only when a hull is built

    P = np.asarray(points, dtype=np.float64)
    hull = ConvexHull(P)
    used = np.unique(hull.simplices)
    remap = -np.ones(len(P), dtype=np.int64)
    remap[used] = np.arange(len(used))
    v = P[used]
    f = remap[hull.simplices]
    centre = v.mean(axis=0)
    t = v[f]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    flip = np.einsum("ij,ij->i", n, t.mean(axis=1) - centre) < 0
    f[flip] = f[flip][:, ::-1]
    return MeshData(np.ascontiguousarray(v), np.ascontiguousarray(f))


def extrude(polygon: Any, height: float) -> MeshData:
    """A shapely ``Polygon`` (x, y metres) extruded from z = 0 to ``height`` (needs trimesh with
    shapely and mapbox-earcut)."""
    import trimesh  # deferred: trimesh (and shapely) load only for an extrusion

    m = trimesh.creation.extrude_polygon(polygon, float(height))
    return _oriented(np.asarray(m.vertices), np.asarray(m.faces))


def box_mesh(extents: Sequence[float]) -> MeshData:
    """An axis-aligned box centred on the origin with ``extents`` (l, w, h) metres."""
    e = np.asarray(extents, dtype=np.float64) / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64) * e
    return convex_mesh(corners)


def concatenate(meshes: Iterable[MeshData]) -> MeshData:
    """Join meshes into one (components kept as they are)."""
    vs, fs, off = [], [], 0
    for m in meshes:
        vs.append(m.vertices)
        fs.append(m.faces + off)
        off += len(m.vertices)
    return MeshData(np.concatenate(vs), np.concatenate(fs))


def sample_surface(mesh: MeshData, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` points uniformly on the surface (area-weighted), (count, 3) float64."""
    tri = mesh.vertices[mesh.faces]
    area = mesh.area_per_face()
    face = rng.choice(len(tri), size=count, p=area / area.sum())
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[face]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def obj_text(mesh: MeshData, *, name: str | None = None, pieces: Sequence[MeshData] | None = None) -> str:
    """Wavefront OBJ text with fixed formatting (``%.6f``): one object for ``mesh``, or one
    ``o`` object per convex piece when ``pieces`` is given (PyBullet reads such a file as a
    compound of convex hulls)."""
    buf = io.StringIO()
    parts = list(pieces) if pieces is not None else [mesh]
    off = 1
    for k, m in enumerate(parts):
        buf.write(f"o {name or 'mesh'}_{k}\n" if pieces is not None else f"o {name or 'mesh'}\n")
        for x, y, z in m.vertices:
            buf.write(f"v {x:.6f} {y:.6f} {z:.6f}\n")
        for a, b, c in m.faces + off:
            buf.write(f"f {a} {b} {c}\n")
        off += len(m.vertices)
    return buf.getvalue()


def write_obj(
    path: str | os.PathLike[str],
    mesh: MeshData,
    *,
    name: str | None = None,
    pieces: Sequence[MeshData] | None = None,
) -> Path:
    """Write :func:`obj_text` to ``path`` atomically (temporary file + rename)."""
    return atomic_write_bytes(path, obj_text(mesh, name=name, pieces=pieces).encode("ascii"))

"""Synthetic registration cases: partial depth views of real meshes, rendered with PyBullet.

A case is what the execution stage faces: ``P``, an object's cloud back-projected from one depth view
at its initial pose (partial, with sensor noise), and ``Q``, a dense cloud of the same mesh at a goal
pose. The true ``T_goal_initial`` is known, so a matcher can be scored by ADD-S. The meshes are the
household-ish ones that ship with ``pybullet_data`` (duck, bunny, mug, teddy, torus, lego brick, stone)
plus a procedural bowl, scaled to tabletop sizes. Used by the tests, the benchmarks and ``sgbot core-demo``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from sgbot.base.transforms import quaternion_xyzw
from sgbot.native.geometry import backproject, farthest_point_sample, voxel_downsample
from sgbot.native.kdtree import KDTree
from sgbot.sim.meshes import MeshData, sample_surface

__all__ = [
    "RegistrationCase",
    "load_obj",
    "mesh_library",
    "random_rotation",
    "render_partial_view",
    "make_cases",
    "add_s",
]

# pybullet_data meshes and the size (largest extent, metres) we scale each to.
_PYBULLET_MESHES = {
    "duck": ("duck.obj", 0.14),
    "bunny": ("bunny.obj", 0.14),
    "mug": ("objects/mug.obj", 0.12),
    "teddy": ("teddy2_VHACD_CHs.obj", 0.16),
    "torus": ("torus/torus_textured.obj", 0.12),
    "lego": ("lego/lego.obj", 0.10),
    "stone": ("stone.obj", 0.12),
}


@dataclass(frozen=True)
class RegistrationCase:
    """One matching problem. ``T_true`` maps P onto Q (``T_goal_initial``).

    Attributes:
        name: mesh name and case index.
        P: (N, 3) partial observed cloud, world frame, metres.
        Q: (M, 3) dense goal cloud, world frame, metres.
        T_true: (4, 4) true ``T_goal_initial``.
        model: (K, 3) dense samples of the object at its *initial* pose, for ADD-S.
    """

    name: str
    P: np.ndarray
    Q: np.ndarray
    T_true: np.ndarray
    model: np.ndarray


def load_obj(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) of a Wavefront OBJ file (polygons are fan-triangulated)."""
    vertices: list[list[float]] = []
    faces: list[list[int]] = []
    try:
        handle = open(path, encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ValueError(f"cannot read mesh file {path!r}: {exc.strerror}") from None
    with handle:
        for line in handle:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v" and len(parts) >= 4:
                vertices.append([float(x) for x in parts[1:4]])
            elif parts[0] == "f" and len(parts) >= 4:
                idx = [int(p.split("/")[0]) for p in parts[1:]]
                idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    if not vertices or not faces:
        raise ValueError(f"mesh file {path!r} has no vertices or faces")
    return np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)


def _normalised(vertices: np.ndarray, faces: np.ndarray, size: float) -> MeshData:
    """The mesh centred on its bounding-box centre and scaled so its largest extent is ``size``."""
    used = vertices[np.unique(faces)]
    lo, hi = used.min(axis=0), used.max(axis=0)
    scale = size / float((hi - lo).max())
    return MeshData((vertices - (lo + hi) / 2) * scale, faces)


def _bowl(size: float = 0.15, sections: int = 48) -> MeshData:
    # A revolved profile (r, z): a bowl with a foot, a rim and an inner wall (watertight).
    profile = (
        np.array(
            [
                [0.0, 0.0],
                [0.30, 0.0],
                [0.32, 0.03],
                [0.42, 0.10],
                [0.50, 0.30],
                [0.50, 0.33],
                [0.46, 0.33],
                [0.37, 0.14],
                [0.25, 0.07],
                [0.0, 0.07],
            ]
        )
        * size
    )
    angles = 2 * np.pi * np.arange(sections) / sections
    rings = [
        np.stack([r * np.cos(angles), r * np.sin(angles), np.full(sections, z)], axis=1) for r, z in profile
    ]
    vertices = np.concatenate(rings)
    faces = []
    for k in range(len(profile) - 1):
        for s in range(sections):
            a, b = k * sections + s, k * sections + (s + 1) % sections
            c, d = a + sections, b + sections
            faces += [[a, b, d], [a, d, c]]
    return _normalised(vertices, np.asarray(faces), size)


def mesh_library(names: list[str] | None = None) -> dict[str, MeshData]:
    """The benchmark meshes (all by default, in that order), each scaled to a tabletop size and
    centred on its bounding-box centre: ``{name: mesh}``."""
    import pybullet_data  # deferred: loads pybullet's data package

    root = pybullet_data.getDataPath()
    available = list(_PYBULLET_MESHES) + ["bowl"]
    chosen = available if names is None else names
    out = {}
    for name in chosen:
        if name == "bowl":
            out[name] = _bowl()
        elif name in _PYBULLET_MESHES:
            file, size = _PYBULLET_MESHES[name]
            vertices, faces = load_obj(os.path.join(root, file))
            out[name] = _normalised(vertices, faces, size)
        else:
            raise ValueError(f"unknown mesh {name!r}; choose from {', '.join(available)}")
    return out


def random_rotation(rng: np.random.Generator, kind: str = "any") -> np.ndarray:
    """A random rotation: uniform on SO(3) (``"any"``) or about z only (``"yaw"``)."""
    if kind == "yaw":
        a = rng.uniform(-np.pi, np.pi)
        return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    if kind != "any":
        raise ValueError(f"kind must be 'any' or 'yaw', got {kind!r}")
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def render_partial_view(
    mesh: MeshData,
    T_world_object: np.ndarray,
    *,
    width: int = 640,
    height: int = 480,
    noise: float = 0.001,
    rng: np.random.Generator | None = None,
    erode_pixels: int = 1,
) -> np.ndarray:
    """The object's cloud as a tabletop RGB-D camera sees it: PyBullet TinyRenderer depth and
    segmentation, back-projected with :func:`sgbot.backproject` (world frame, metres).

    The camera looks at the object from 0.6 m, 45 degrees above the horizon. Depth gets Gaussian noise
    of ``noise`` metres (sigma) before back-projection.
    """
    import pybullet as p  # deferred: loads the simulator

    rng = np.random.default_rng(0) if rng is None else rng
    client = p.connect(p.DIRECT)
    try:
        visual = p.createVisualShape(
            p.GEOM_MESH,
            vertices=mesh.vertices.tolist(),
            indices=mesh.faces.reshape(-1).tolist(),
            physicsClientId=client,
        )
        R = T_world_object[:3, :3]
        body = p.createMultiBody(
            baseMass=0,
            baseVisualShapeIndex=visual,
            basePosition=T_world_object[:3, 3].tolist(),
            baseOrientation=quaternion_xyzw(R),
            physicsClientId=client,
        )
        target = T_world_object[:3, 3]
        eye = target + np.array([0.0, -0.6 * np.cos(np.pi / 4), 0.6 * np.sin(np.pi / 4)])
        near, far, fov = 0.05, 3.0, 60.0
        view = p.computeViewMatrix(eye.tolist(), target.tolist(), [0, 0, 1])
        proj = p.computeProjectionMatrixFOV(fov, width / height, near, far)
        _, _, _, depth_buffer, seg = p.getCameraImage(
            width, height, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=client
        )
    finally:
        p.disconnect(client)
    depth_buffer = np.asarray(depth_buffer, dtype=np.float64).reshape(height, width)
    seg = np.asarray(seg, dtype=np.int32).reshape(height, width)
    depth = far * near / (far - (far - near) * depth_buffer)
    depth = depth + rng.normal(scale=noise, size=depth.shape) if noise > 0 else depth
    fy = (height / 2) / np.tan(np.radians(fov) / 2)
    # TinyRenderer's principal point, measured by back-projecting rendered planes (sgbot.sim.camera):
    # cx = W/2, cy = H/2 - 1 in OpenCV's pixel convention.
    K = np.array([[fy, 0, width / 2], [0, fy, height / 2 - 1.0], [0, 0, 1]])
    V = np.asarray(view).reshape(4, 4).T  # OpenGL camera: x right, y up, looking down -z
    T_world_gl = np.linalg.inv(V)
    T_world_camera = T_world_gl @ np.diag([1.0, -1.0, -1.0, 1.0])  # OpenCV camera: y down, z forward
    clouds = backproject(
        depth.astype(np.float32),
        K,
        T_world_camera=T_world_camera,
        depth_range=(near, far),
        labels=seg,
        erode_pixels=erode_pixels,
    )
    return clouds.get(body, np.zeros((0, 3)))


def make_cases(
    count_per_mesh: int = 6,
    *,
    meshes: list[str] | None = None,
    rotation: str = "any",
    p_points: int = 1000,
    q_points: int = 2048,
    noise: float = 0.001,
    seed: int = 0,
    width: int = 640,
    height: int = 480,
) -> list[RegistrationCase]:
    """``count_per_mesh`` cases for every mesh: a partial view at a random initial pose (P, FPS-sampled
    to ``p_points``) against ``q_points`` surface samples at a random goal pose (Q), goal displaced by
    up to 0.3 m and rotated by ``rotation`` ("any": uniform on SO(3); "yaw": about z only)."""
    rng = np.random.default_rng(seed)
    cases = []
    for name, mesh in mesh_library(meshes).items():
        for k in range(count_per_mesh):
            R_init = random_rotation(rng, rotation) if rotation == "any" else random_rotation(rng, "yaw")
            T_init = _pose(R_init, np.array([rng.uniform(-0.2, 0.2), rng.uniform(0.3, 0.5), 0.1]))
            T_goal = _pose(
                random_rotation(rng, rotation) @ R_init,
                T_init[:3, 3] + np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 0.0]),
            )
            view = render_partial_view(mesh, T_init, width=width, height=height, noise=noise, rng=rng)
            if len(view) < 50:
                raise RuntimeError(f"the view of {name} holds only {len(view)} points")
            view = voxel_downsample(view, 0.002)
            P = view[farthest_point_sample(view, min(p_points, len(view)))]
            canonical = sample_surface(mesh, q_points, rng)
            Q = canonical @ T_goal[:3, :3].T + T_goal[:3, 3]
            model = sample_surface(mesh, 1000, rng) @ T_init[:3, :3].T + T_init[:3, 3]
            cases.append(RegistrationCase(f"{name}-{k}", P, Q, T_goal @ np.linalg.inv(T_init), model))
    return cases


def add_s(T_estimate: np.ndarray, T_true: np.ndarray, model: np.ndarray) -> float:
    """ADD-S (metres): mean distance from each model point moved by T_estimate to the nearest model point
    moved by T_true. Symmetry-aware: a bowl turned about its axis scores 0."""
    truth = model @ T_true[:3, :3].T + T_true[:3, 3]
    estimate = model @ T_estimate[:3, :3].T + T_estimate[:3, 3]
    distances, _ = KDTree(truth).query(estimate, k=1)
    return float(distances.mean())

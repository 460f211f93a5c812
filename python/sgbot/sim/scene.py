"""A PyBullet tabletop scene with its own DIRECT physics client.

:class:`Scene` holds a static table (a slab whose top is the plane ``z = table.height``), a floor
``floor_depth`` metres below it, and objects of :class:`~sgbot.sim.objects.ObjectModel`.  It
never touches PyBullet's implicit global client, so many scenes can live in one process.

* Node ids: the table is node :data:`TABLE_NODE` (0); objects get node ids 1, 2, ... in the order
  they are added.  Segmentation ids in rendered frames are ``node id + 1`` (0 is background).
* Poses are ``T_world_object`` 4x4 (object frame: see :mod:`sgbot.sim.objects`).
* Boxes are ``[l, w, h, cx, cy, cz, yaw]`` (metres, radians about +z): ``yaw`` is the heading of
  the object's x axis projected on the table and ``l, w, h`` the extents of its mesh in that
  yawed frame, so an upright object's box is its canonical size; :meth:`Scene.aabb` gives the
  authors' axis-aligned *param6* ``[l, w, h, cx, cy, cz]``.
* Everything is bounded: :meth:`Scene.settle` runs at most ``max_steps`` steps; :meth:`Scene.scatter`
  (:mod:`sgbot.sim.placement`) tries at most ``tries`` poses per object and ``rounds``
  re-placements, and reports what it dropped.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base.files import atomic_write_bytes
from sgbot.base.files import cache_dir as user_cache_dir
from sgbot.base.transforms import pose_matrix, quaternion_xyzw, rotation_from_quaternion, tilt_of, yaw_of
from sgbot.scene.boxes import yawed_box
from sgbot.scene.table import DEFAULT_TABLE, TableSpec
from sgbot.sim.camera import Camera, Frame
from sgbot.sim.meshes import obj_text, volume_centroid
from sgbot.sim.objects import ObjectModel
from sgbot.sim.placement import Placement

__all__ = [
    "TABLE_NODE",
    "SceneObject",
    "SettleResult",
    "Scene",
]

TABLE_NODE: int = 0

_TABLE_RGBA = (0.72, 0.56, 0.38, 1.0)
_FLOOR_RGBA = (0.42, 0.42, 0.45, 1.0)


@dataclass
class SceneObject:
    """An object in a :class:`Scene`: its node id, model, PyBullet body id and its centre of mass
    ``com`` (3,) in the object frame (PyBullet's base pose is that of the centre of mass)."""

    node: int
    model: ObjectModel
    body: int
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class SettleResult:
    """Outcome of :meth:`Scene.settle`: ``steps`` run, ``settled`` (all slow at the end) and the
    node ids still ``moving``."""

    steps: int
    settled: bool
    moving: tuple[int, ...]


class Scene(Placement):
    """A table, a floor and objects in a private PyBullet DIRECT client.

    Args:
        table: the table top (world frame); :data:`DEFAULT_TABLE` by default.
        timestep: simulation step, seconds (default 1/240).
        floor_depth: the floor lies this far below the table top, metres.
        cache_dir: folder for compound collision files (default: the user cache,
            :func:`sgbot.base.files.cache_dir`).

    Use as a context manager or call :meth:`close`.
    """

    def __init__(
        self,
        table: TableSpec = DEFAULT_TABLE,
        *,
        timestep: float = 1.0 / 240.0,
        floor_depth: float = 0.75,
        cache_dir: str | Path | None = None,
    ) -> None:
        import pybullet as p  # deferred: importing sgbot.sim.scene does not start the simulator

        if not isinstance(table, TableSpec):
            raise ValueError(f"table: expected a TableSpec, got {type(table).__name__}")
        if not (0 < timestep <= 0.05):
            raise ValueError(f"timestep: expected seconds in (0, 0.05], got {timestep!r}")
        if not (floor_depth > table.thickness):
            raise ValueError(f"floor_depth: expected metres > table.thickness, got {floor_depth!r}")
        self._p = p
        self.table = table
        self.timestep = float(timestep)
        self.floor_z = table.height - float(floor_depth)
        self._cache_dir = Path(cache_dir) if cache_dir is not None else None
        self.client: int = p.connect(p.DIRECT)
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.timestep,
            numSolverIterations=50,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=c)
        half = [table.length / 2, table.width / 2, table.thickness / 2]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=_TABLE_RGBA, physicsClientId=c)
        self.table_body: int = p.createMultiBody(
            0.0, col, vis, [table.cx, table.cy, table.height - table.thickness / 2], physicsClientId=c
        )
        p.changeDynamics(self.table_body, -1, lateralFriction=0.8, restitution=0.3, physicsClientId=c)
        fcol = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        fvis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=[6.0, 6.0, 0.001], rgbaColor=_FLOOR_RGBA, physicsClientId=c
        )
        self.floor_body: int = p.createMultiBody(0.0, fcol, fvis, [0.0, 0.0, self.floor_z], physicsClientId=c)
        self.objects: dict[int, SceneObject] = {}
        self._next_node = TABLE_NODE + 1
        self._shape_cache: dict[str, int] = {}

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self.client is not None and self.client >= 0:
            try:
                self._p.disconnect(physicsClientId=self.client)
            except Exception:  # pragma: no cover - already gone
                pass
            self.client = -1

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ objects
    def _collision_shape(self, model: ObjectModel) -> int:
        p, c = self._p, self.client
        if model.collision_file is not None:
            return p.createCollisionShape(p.GEOM_MESH, fileName=str(model.collision_file), physicsClientId=c)
        if len(model.collision) == 1:
            return p.createCollisionShape(
                p.GEOM_MESH, vertices=model.collision[0].vertices.tolist(), physicsClientId=c
            )
        h = hashlib.sha256()
        for piece in model.collision:
            h.update(piece.vertices.tobytes())
        key = h.hexdigest()[:32]
        folder = self._cache_dir if self._cache_dir is not None else user_cache_dir("collision")
        path = Path(folder) / f"{key}.obj"
        if not path.exists():
            atomic_write_bytes(
                path, obj_text(model.collision[0], name="piece", pieces=model.collision).encode("ascii")
            )
        return p.createCollisionShape(p.GEOM_MESH, fileName=str(path), physicsClientId=c)

    def add(self, model: ObjectModel, pose: Any, *, node: int | None = None) -> int:
        """Add ``model`` at ``pose`` (4x4 ``T_world_object``, or ``(x, y, yaw)`` resting on the table)
        and return its node id (``node`` if given and free, else the next id)."""
        if not isinstance(model, ObjectModel):
            raise ValueError(f"model: expected an ObjectModel, got {type(model).__name__}")
        T = self._as_pose(model, pose)
        if node is None:
            node = self._next_node
        elif node in self.objects or node == TABLE_NODE or node < 0:
            raise ValueError(f"node: id {node!r} is taken or reserved")
        self._next_node = max(self._next_node, node + 1)
        p, c = self._p, self.client
        col = self._collision_shape(model)
        rv, ri, rn = model.mesh.render_arrays()
        vis = p.createVisualShape(
            p.GEOM_MESH,
            vertices=rv.tolist(),
            indices=ri.tolist(),
            normals=rn.tolist(),
            rgbaColor=list(model.colour),
            specularColor=[0.25, 0.25, 0.25],
            physicsClientId=c,
        )
        # The centre of mass is the solid's, not the frame origin (the box centre): a cup's handle
        # moves the box centre off the body's axis and up, and with it there every cup dropped 5 cm
        # tipped over; with the true centre none should.
        com = volume_centroid(model.mesh)
        body = p.createMultiBody(
            model.physics.mass,
            col,
            vis,
            T[:3, 3].tolist(),
            quaternion_xyzw(T[:3, :3]),
            baseInertialFramePosition=com.tolist(),
            physicsClientId=c,
        )
        p.changeDynamics(
            body,
            -1,
            lateralFriction=model.physics.lateral_friction,
            restitution=model.physics.restitution,
            spinningFriction=0.001,
            rollingFriction=0.0005,
            linearDamping=0.04,
            angularDamping=0.04,
            physicsClientId=c,
        )
        self.objects[node] = SceneObject(node, model, body, com)
        return node

    def remove(self, node: int) -> None:
        """Take an object out of the scene."""
        obj = self._obj(node)
        self._p.removeBody(obj.body, physicsClientId=self.client)
        del self.objects[node]

    def _obj(self, node: int) -> SceneObject:
        if node not in self.objects:
            raise ValueError(f"node: no object with id {node!r} in the scene (ids: {sorted(self.objects)})")
        return self.objects[node]

    def _as_pose(self, model: ObjectModel, pose: Any) -> np.ndarray:
        T = np.asarray(pose, dtype=np.float64)
        if T.shape == (4, 4):
            if not np.all(np.isfinite(T)):
                raise ValueError("pose: must be finite")
            return T
        if T.shape == (3,):
            z = self.table.height + model.size[2] / 2 + 0.002
            return pose_matrix(T[0], T[1], z, T[2])
        raise ValueError(f"pose: expected a 4x4 T_world_object or (x, y, yaw), got shape {T.shape}")

    def set_pose(self, node: int, pose: Any) -> None:
        """Teleport an object (4x4 or ``(x, y, yaw)`` on the table), with zero velocity."""
        obj = self._obj(node)
        T = self._as_pose(obj.model, pose)
        p, c = self._p, self.client
        com_world = T[:3, :3] @ obj.com + T[:3, 3]  # PyBullet places the centre of mass
        p.resetBasePositionAndOrientation(
            obj.body, com_world.tolist(), quaternion_xyzw(T[:3, :3]), physicsClientId=c
        )
        p.resetBaseVelocity(obj.body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=c)

    def pose(self, node: int) -> np.ndarray:
        """``T_world_object`` (4x4) of an object now."""
        obj = self._obj(node)
        pos, q = self._p.getBasePositionAndOrientation(obj.body, physicsClientId=self.client)
        T = np.eye(4)
        T[:3, :3] = rotation_from_quaternion(q)
        T[:3, 3] = np.asarray(pos) - T[:3, :3] @ obj.com  # from the centre of mass to the object frame
        return T

    def world_vertices(self, node: int) -> np.ndarray:
        """(V, 3) the object's mesh vertices in the world frame."""
        T = self.pose(node)
        return self._obj(node).model.mesh.vertices @ T[:3, :3].T + T[:3, 3]

    def box(self, node: int) -> np.ndarray:
        """(7,) ``[l, w, h, cx, cy, cz, yaw]`` of an object now (see the module docstring)."""
        T = self.pose(node)
        return yawed_box(self.world_vertices(node), yaw_of(T[:3, :3]))

    def aabb(self, node: int) -> np.ndarray:
        """(6,) the authors' *param6*: world axis-aligned ``[l, w, h, cx, cy, cz]`` of the mesh."""
        v = self.world_vertices(node)
        lo, hi = v.min(axis=0), v.max(axis=0)
        return np.array([*(hi - lo), *((lo + hi) / 2)])

    def boxes(self) -> dict[int, np.ndarray]:
        """``{node: box}`` for every object (see :meth:`box`)."""
        return {n: self.box(n) for n in self.objects}

    def tilt(self, node: int) -> float:
        """Angle (radians) between the object's z axis and world +z."""
        return float(tilt_of(self.pose(node)))

    def on_table(self, node: int, *, max_tilt: float = math.radians(25.0)) -> bool:
        """True when the object rests on the table top: its centre over the top, its bottom within
        2 cm of it and tilted less than ``max_tilt`` radians."""
        v = self.world_vertices(node)
        T = self.pose(node)
        t = self.table
        inside = t.xmin <= T[0, 3] <= t.xmax and t.ymin <= T[1, 3] <= t.ymax
        return bool(inside and abs(v[:, 2].min() - t.height) < 0.02 and self.tilt(node) < max_tilt)

    # ------------------------------------------------------------------ physics
    def step(self, steps: int = 1) -> None:
        """Run ``steps`` simulation steps."""
        for _ in range(int(steps)):
            self._p.stepSimulation(physicsClientId=self.client)

    def settle(
        self,
        max_steps: int = 1200,
        *,
        check_every: int = 30,
        linear_tol: float = 0.004,
        angular_tol: float = 0.04,
        min_steps: int = 60,
    ) -> SettleResult:
        """Step until every object is at rest (speed below ``linear_tol`` m/s and ``angular_tol``
        rad/s at a check) or ``max_steps`` steps have run."""
        if max_steps < 0 or check_every < 1:
            raise ValueError(
                f"max_steps, check_every: expected >= 0 and >= 1, got {max_steps!r}, {check_every!r}"
            )
        p, c = self._p, self.client
        steps = 0
        moving: list[int] = list(self.objects)
        while steps < max_steps:
            n = min(check_every, max_steps - steps)
            self.step(n)
            steps += n
            moving = []
            for node, obj in self.objects.items():
                lin, ang = p.getBaseVelocity(obj.body, physicsClientId=c)
                if np.linalg.norm(lin) > linear_tol or np.linalg.norm(ang) > angular_tol:
                    moving.append(node)
            if not moving and steps >= min_steps:
                break
        return SettleResult(steps, not moving, tuple(moving))

    # ------------------------------------------------------------------ rendering
    def segmentation_ids(self) -> dict[int, int]:
        """``{PyBullet body id: segmentation id}``: the table and each object (node id + 1)."""
        out = {self.table_body: TABLE_NODE + 1}
        for node, obj in self.objects.items():
            out[obj.body] = node + 1
        return out

    def render(self, camera: Camera, *, shadow: bool = True) -> Frame:
        """Render RGB, metric depth and segmentation ids with TinyRenderer (no noise; see
        :func:`sgbot.sim.camera.add_noise`)."""
        p = self._p
        W, H = camera.width, camera.height
        _, _, rgba, depth_buf, seg = p.getCameraImage(
            W,
            H,
            camera.view_matrix(),
            camera.projection_matrix(),
            renderer=p.ER_TINY_RENDERER,
            shadow=int(bool(shadow)),
            lightDirection=[0.6, -0.9, 1.6],
            lightColor=[1.0, 1.0, 1.0],
            lightDistance=3.0,
            lightAmbientCoeff=0.55,
            lightDiffuseCoeff=0.55,
            lightSpecularCoeff=0.08,
            physicsClientId=self.client,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(H, W, 4)[:, :, :3].copy()
        d = np.asarray(depth_buf, dtype=np.float64).reshape(H, W)
        near, far = camera.near, camera.far
        depth = (far * near / (far - (far - near) * d)).astype(np.float32)
        raw = np.asarray(seg, dtype=np.int64).reshape(H, W)
        lut = self.segmentation_ids()
        out = np.zeros((H, W), dtype=np.int32)
        for body, sid in lut.items():
            out[raw == body] = sid
        return Frame(rgb, depth, out, camera)

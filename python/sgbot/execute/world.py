"""The world the execution stage acts on: the :class:`World` contract and :class:`SimWorld`, a
live PyBullet table (a :class:`~sgbot.sim.scene.Scene`) joined to the cameras that observe it, a
segmenter (:mod:`sgbot.observe`) and the parking shelf (:class:`~sgbot.execute.config.ParkingArea`);
:func:`top_camera`, the top-down camera of the per-step images.

It lives on the execute floor, not in :mod:`sgbot.sim`, because it joins the simulator to the
observation stage. Any object that has the members of :class:`World` (and, optionally, ``parking``
and ``image()``) can stand in for a :class:`SimWorld`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from sgbot.execute.config import ParkingArea
from sgbot.observe.observation import Observation, observe
from sgbot.observe.segmenters import GroundTruthSegmenter
from sgbot.observe.tracking import Tracker, names_by_overlap
from sgbot.scene.table import DEFAULT_TABLE, TableSpec
from sgbot.sim.camera import Camera, Frame, add_noise
from sgbot.sim.scene import Scene

__all__ = ["World", "SimWorld", "top_camera"]


def top_camera(
    table: TableSpec,
    *,
    width: int = 320,
    height: int = 240,
    distance: float = 1.6,
    fov_y: float = 42.0,
    x_offset: float = 0.0,
) -> Camera:
    """A camera looking straight down at the table centre (image up = world +y, right = +x)."""
    c = (table.cx + x_offset, table.cy, table.height)
    return Camera(int(width), int(height), float(fov_y), (c[0], c[1], c[2] + distance), c, up=(0.0, 1.0, 0.0))


@runtime_checkable
class World(Protocol):
    """What :func:`~sgbot.execute.loop.rearrange` and the registered executors (``oracle``,
    ``pick_place``) use of the world they act on; :class:`SimWorld` is the simulated one.

    Frames and units: world frame z-up, metres; poses are ``(4, 4)`` float64 ``T_world_object``
    (object frame: origin at its bounding-box centre, z up; :mod:`sgbot.sim.objects`); node ids are
    the segmenter's, the same as in the scene graph and the goal scene.

    The loop also uses two optional members when a world has them: ``parking``
    (:class:`~sgbot.execute.config.ParkingArea`, where obstacles go; default
    ``ParkingArea.beside(observation.table)``) and ``image(camera) -> (H, W, 3) uint8`` RGB (the
    per-step images of ``ExecutionConfig.record_images``). The ``oracle`` executor also lifts a
    moved object clear of ``shelf_body`` (the parking shelf's PyBullet body id) when there is one;
    the ``pick_place`` executor takes the other objects' clouds of ``last_observation`` (the latest
    :class:`~sgbot.observe.observation.Observation`; :func:`~sgbot.execute.loop.rearrange` sets it
    from the first observation it is given) as the obstacles its grasps must clear.

    Attributes:
        table: the table top (:class:`~sgbot.scene.table.TableSpec`).
        scene: the PyBullet :class:`~sgbot.sim.scene.Scene` the simulated executors step, settle and
            query (bodies, contacts).
    """

    table: TableSpec
    scene: Scene

    def observe(self) -> Observation:
        """A fresh :class:`~sgbot.observe.Observation` of the table (called after every move)."""
        ...

    def pose(self, node: int) -> np.ndarray:
        """The ``(4, 4)`` ``T_world_object`` of object ``node`` now."""
        ...

    def set_pose(self, node: int, T: np.ndarray) -> None:
        """Teleport object ``node`` to ``T`` (``(4, 4)`` ``T_world_object``), with zero velocity."""
        ...


class SimWorld:
    """A live PyBullet table to observe and act on (a :class:`World`): a
    :class:`~sgbot.sim.scene.Scene`, the cameras that observe it, a segmenter and the parking shelf.
    Beyond :class:`World` it has ``parking``, ``image()``, ``frames()`` (the rendered
    :class:`~sgbot.sim.camera.Frame` of every camera), ``cameras``, ``nodes``, ``classes()`` and
    ``close()`` (also as a context manager).

    Args:
        scene: the scene (objects keep their node ids; the world owns it and closes it).
        cameras: the cameras of an observation (e.g. ``GeneratedScene.cameras``).
        segmenter: default :class:`~sgbot.observe.GroundTruthSegmenter` of the scene's objects.
            A segmenter whose ids are per frame (``stable_ids = False``: learned, geometric) is
            followed by a :class:`~sgbot.observe.tracking.Tracker`: the first observation's objects
            are named after the scene's objects they cover (``name_by_overlap``, so that a
            dataset's goal graph applies; ``False``: 1..N), and later observations keep the ids by
            class and expected position (:meth:`expect_motion`), never by the simulator's masks.
        name_by_overlap: see ``segmenter``.
        noise: add sensor noise to the renders (depth ``depth_sigma`` m, RGB ``rgb_sigma``).
        seed: seed of the noise.
        parking: the parking area (default :meth:`ParkingArea.beside` the table); a static shelf
            is added to the scene under it.
        observe_options: keyword arguments of :func:`sgbot.observe.observe`.
        shadow: render shadows.
    """

    def __init__(
        self,
        scene: Scene,
        cameras: Sequence[Camera],
        *,
        segmenter: Any = None,
        noise: bool = False,
        depth_sigma: float = 0.003,
        rgb_sigma: float = 3.0,
        seed: int = 0,
        parking: ParkingArea | None = None,
        observe_options: Mapping[str, Any] | None = None,
        shadow: bool = False,
        name_by_overlap: bool = True,
    ) -> None:
        if not cameras:
            raise ValueError("cameras: expected at least one camera")
        self.scene = scene
        self.table: TableSpec = scene.table
        self.cameras = list(cameras)
        self.segmenter = (
            segmenter
            if segmenter is not None
            else GroundTruthSegmenter({n: o.model.cls for n, o in scene.objects.items()})
        )
        self.noise = bool(noise)
        self.depth_sigma, self.rgb_sigma = float(depth_sigma), float(rgb_sigma)
        self.rng = np.random.default_rng(seed)
        self.parking = parking if parking is not None else ParkingArea.beside(self.table)
        self.observe_options = dict(observe_options or {})
        self.shadow = bool(shadow)
        self.tracker = None if getattr(self.segmenter, "stable_ids", True) else Tracker()
        self.name_by_overlap = bool(name_by_overlap)
        self.last_observation: Observation | None = None  # the latest observation: grasp obstacles
        self._add_shelf()

    def _add_shelf(self) -> None:
        import pybullet as p  # deferred: loads pybullet

        x0, x1, y0, y1 = self.parking.extent
        if x1 <= x0 or y1 <= y0:
            self.shelf_body = None
            return
        th = self.table.thickness
        half = [(x1 - x0) / 2, (y1 - y0) / 2, th / 2]
        c = self.scene.client
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.55, 0.6, 1.0], physicsClientId=c
        )
        self.shelf_body = p.createMultiBody(
            0.0, col, vis, [(x0 + x1) / 2, (y0 + y1) / 2, self.parking.z - th / 2], physicsClientId=c
        )
        p.changeDynamics(self.shelf_body, -1, lateralFriction=0.8, physicsClientId=c)

    @classmethod
    def from_state(
        cls,
        models: Mapping[int, Any],
        poses: Mapping[int, np.ndarray],
        cameras: Sequence[Camera],
        *,
        table: TableSpec | None = None,
        settle_steps: int = 120,
        cache_dir: str | None = None,
        **kwargs: Any,
    ) -> SimWorld:
        """A world with ``models[node]`` at ``poses[node]`` (``T_world_object``), settled for at most
        ``settle_steps`` steps. ``kwargs`` go to the constructor."""
        scene = Scene(table or DEFAULT_TABLE, cache_dir=cache_dir)
        try:
            for node in sorted(models):
                if node not in poses:
                    raise ValueError(f"poses: no pose for node {node}")
                scene.add(models[node], np.asarray(poses[node], dtype=np.float64), node=int(node))
            if settle_steps:
                scene.settle(int(settle_steps))
        except Exception:
            scene.close()
            raise
        return cls(scene, cameras, **kwargs)

    @classmethod
    def from_generated(cls, generated: Any, state: str = "initial", **kwargs: Any) -> SimWorld:
        """The world of a :class:`~sgbot.data.generate.GeneratedScene` in its ``initial`` (or
        ``goal``) state, observed by the scene's cameras. Pass ``table=`` when the scene was
        generated on another table than the default; other ``kwargs`` go to :meth:`from_state`."""
        if state not in ("initial", "goal"):
            raise ValueError(f"state: expected 'initial' or 'goal', got {state!r}")
        st = getattr(generated, state)
        return cls.from_state(generated.objects, st.poses, generated.cameras, **kwargs)

    # -- sensing
    def frames(self) -> list[Frame]:
        """Render every camera (with noise when enabled)."""
        out = []
        for cam in self.cameras:
            f = self.scene.render(cam, shadow=self.shadow)
            if self.noise:
                f = add_noise(f, self.rng, depth_sigma=self.depth_sigma, rgb_sigma=self.rgb_sigma)
            out.append(f)
        return out

    def observe(self) -> Observation:
        """Render and observe (:func:`sgbot.observe.observe`)."""
        t0 = time.perf_counter()
        frames = self.frames()
        t1 = time.perf_counter()
        obs = self.observe_frames(frames)
        obs.meta.setdefault("seconds", {})["render"] = t1 - t0
        return obs

    def observe_frames(self, frames: Sequence[Any]) -> Observation:
        """:func:`sgbot.observe.observe` of ``frames`` with the world's segmenter, table and
        settings, then the tracker's ids (a segmenter with per-frame ids; see the class). It becomes
        :attr:`last_observation` (the grasping executors' obstacles), stored frames included."""
        obs = observe(frames, self.segmenter, table=self.table, **self.observe_options)
        if self.tracker is not None and not len(self.tracker):
            names = names_by_overlap(obs, frames, self.classes()) if self.name_by_overlap else None
            obs = self.tracker.first(obs, names)
        elif self.tracker is not None:
            obs = self.tracker.update(obs)
        self.last_observation = obs
        return obs

    def use_segmenter(self, segmenter: Any) -> None:
        """Observe with ``segmenter`` from now on (a fresh tracker for per-frame ids)."""
        if not hasattr(segmenter, "segment"):
            raise ValueError(
                f"segmenter: expected an object with segment(frame), got {type(segmenter).__name__}"
            )
        self.segmenter = segmenter
        self.tracker = None if getattr(segmenter, "stable_ids", True) else Tracker()

    def expect_motion(self, node: int, T_delta: np.ndarray) -> None:
        """The loop moved ``node`` by ``T_delta``: where the tracker expects it next."""
        if self.tracker is not None:
            self.tracker.expect(node, T_delta)

    def image(self, camera: Camera | None = None) -> np.ndarray:
        """(H, W, 3) uint8 RGB of the table from ``camera`` (default: :func:`top_camera`)."""
        cam = camera if camera is not None else top_camera(self.table, x_offset=0.15)
        return self.scene.render(cam, shadow=True).rgb

    # -- state
    def pose(self, node: int) -> np.ndarray:
        return self.scene.pose(node)

    def set_pose(self, node: int, T: np.ndarray) -> None:
        self.scene.set_pose(node, T)

    @property
    def nodes(self) -> list[int]:
        return sorted(self.scene.objects)

    def classes(self) -> dict[int, str]:
        return {n: o.model.cls for n, o in self.scene.objects.items()}

    def close(self) -> None:
        self.scene.close()

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

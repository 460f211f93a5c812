"""Tiny synthetic scenes in the dataset-record layout, for tests and smoke runs of the models.

:func:`toy_records` makes SceneRecord-like objects (the attributes ``sgbot.data`` records have,
see :mod:`sgbot.imagine.train.samples`) in milliseconds, with no physics and no renderer: objects are
primitive solids (cuboids, cylinders, a cylinder with a handle at +x) sized from the library's
:data:`~sgbot.sim.objects.SIZE_RANGES`, the initial state scatters them on the table with
random yaw, the goal state places the commonsense goal graph with
:func:`sgbot.graph.solve_layout`, and each view is a point-splatting render (z-buffered) of the
objects' surface samples and the table top into depth and segmentation images (seg = node + 1;
the table is node 0).  Good enough to exercise every data path; not a substitute for the
generated dataset.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.transforms import pose_matrix
from sgbot.data.sampling import GOAL_YAW
from sgbot.graph import TableSpec, commonsense_graph, label_graph, solve_layout
from sgbot.sim.camera import Frame
from sgbot.sim.objects import SIZE_RANGES

__all__ = [
    "ToyObject",
    "ToyCamera",
    "ToyView",
    "ToyState",
    "ToyScene",
    "toy_records",
    "toy_surface",
    "look_at_camera",
    "render_points",
]

TOY_TABLE_NODE = 0
_SHAPE = {
    "fork": "cuboid",
    "knife": "cuboid",
    "tablespoon": "cuboid",
    "teaspoon": "cuboid",
    "plate": "cylinder",
    "bowl": "cylinder",
    "can": "cylinder",
    "cup": "handle",
    "teapot": "handle",
    "pitcher": "handle",
    "box": "cuboid",
    "obstacle": "cuboid",
}


@dataclass
class ToyObject:
    node: int
    cls: str
    instance: str
    size: np.ndarray
    points: np.ndarray
    mesh: str = ""


@dataclass
class ToyCamera:
    K: np.ndarray
    T_world_camera: np.ndarray
    width: int
    height: int


@dataclass
class ToyView:
    index: int
    K: np.ndarray
    T_world_camera: np.ndarray
    width: int
    height: int
    depth: np.ndarray
    seg: np.ndarray
    rgb: np.ndarray | None = None

    def frame(self) -> Any:
        """The view as a :class:`sgbot.sim.camera.Frame` (black RGB)."""
        rgb = self.rgb if self.rgb is not None else np.zeros((self.height, self.width, 3), np.uint8)
        return Frame(
            rgb, self.depth, self.seg, ToyCamera(self.K, self.T_world_camera, self.width, self.height)
        )


@dataclass
class ToyState:
    name: str
    poses: dict[int, np.ndarray]
    boxes: dict[int, np.ndarray]
    on_table: dict[int, bool]
    graph: Any
    views: list[ToyView] = field(default_factory=list)


@dataclass
class ToyScene:
    scene_id: str
    index: int
    split: str
    tag: str
    goal_source: str
    objects: dict[int, ToyObject]
    initial: ToyState
    goal: ToyState
    goal_spec: Any
    table: Any

    @property
    def classes(self) -> dict[int, str]:
        """``{node: class}`` of the objects (the table, node 0, not included)."""
        return {n: o.cls for n, o in self.objects.items()}


def toy_surface(cls: str, size: Sequence[float], count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` surface points of the toy solid of ``cls`` with extents ``size`` (l, w, h),
    centred on its bounding box, ``(count, 3)`` float64."""
    l, w, h = (float(s) for s in size)
    kind = _SHAPE[vocab.normalise_class(cls)]
    if kind == "cuboid":
        faces = rng.integers(0, 6, count)
        p = rng.uniform(-0.5, 0.5, (count, 3))
        axis = faces // 2
        p[np.arange(count), axis] = np.where(faces % 2 == 0, -0.5, 0.5)
        return p * [l, w, h]
    body_l = l if kind == "cylinder" else 0.78 * l
    r_x, r_y = body_l / 2, w / 2
    n_side = int(count * 0.6) if kind == "cylinder" else int(count * 0.5)
    n_cap = (count - n_side) if kind == "cylinder" else int(count * 0.3)
    t = rng.uniform(0, 2 * math.pi, n_side)
    side = np.c_[r_x * np.cos(t), r_y * np.sin(t), rng.uniform(-h / 2, h / 2, n_side)]
    rr = np.sqrt(rng.uniform(0, 1, n_cap))
    tc = rng.uniform(0, 2 * math.pi, n_cap)
    cap = np.c_[
        r_x * rr * np.cos(tc), r_y * rr * np.sin(tc), np.where(rng.random(n_cap) < 0.5, -h / 2, h / 2)
    ]
    parts = [side, cap]
    cx = 0.0
    if kind == "handle":
        n_h = count - n_side - n_cap
        hl = l - body_l
        hp = rng.uniform(-0.5, 0.5, (n_h, 3)) * [hl, 0.2 * w, 0.6 * h]
        hp[:, 0] += body_l / 2 + hl / 2
        parts.append(hp)
        cx = (l - body_l) / 2  # body centre shift so the bbox is centred
    p = np.concatenate(parts, 0)
    p[:, 0] -= cx
    lo, hi = p.min(0), p.max(0)
    return p - (lo + hi) / 2


def look_at_camera(
    eye: Sequence[float], target: Sequence[float], width: int, height: int, fov_y: float = 50.0
) -> tuple[np.ndarray, np.ndarray]:
    """``(K (3, 3), T_world_camera (4, 4))`` of an OpenCV camera (x right, y down, z forward)
    at ``eye`` looking at ``target`` with world +z up."""
    e, t = np.asarray(eye, float), np.asarray(target, float)
    z = t - e
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.c_[x, y, z]
    T[:3, 3] = e
    f = (height / 2) / math.tan(math.radians(fov_y) / 2)
    K = np.array([[f, 0, width / 2 - 0.5], [0, f, height / 2 - 0.5], [0, 0, 1.0]])
    return K, T


def render_points(
    clouds: dict[int, np.ndarray], K: np.ndarray, T_world_camera: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """Z-buffered splat (2 x 2 pixels per point) of world clouds ``{label: (N, 3)}`` into
    ``(depth float32 metres, seg int32)``; ``seg`` holds ``label + 1`` (0 background), each pixel
    the nearest point."""
    T_cw = np.linalg.inv(T_world_camera)
    us, vs, zs, ls = [], [], [], []
    for label, pts in clouds.items():
        pc = pts @ T_cw[:3, :3].T + T_cw[:3, 3]
        ok = pc[:, 2] > 1e-3
        pc = pc[ok]
        u0 = np.floor(K[0, 0] * pc[:, 0] / pc[:, 2] + K[0, 2]).astype(np.int64)
        v0 = np.floor(K[1, 1] * pc[:, 1] / pc[:, 2] + K[1, 2]).astype(np.int64)
        for du, dv in ((0, 0), (1, 0), (0, 1), (1, 1)):  # 2x2 splats close the gaps between samples
            u, v = u0 + du, v0 + dv
            inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
            us.append(u[inside]), vs.append(v[inside]), zs.append(pc[inside, 2])
            ls.append(np.full(int(inside.sum()), label + 1, np.int32))
    depth = np.zeros((height, width), np.float32)
    seg = np.zeros((height, width), np.int32)
    if not us:
        return depth, seg
    u, v, z, lab = (np.concatenate(a) for a in (us, vs, zs, ls))
    pix = v * width + u
    order = np.lexsort((z, pix))
    pix, z, lab = pix[order], z[order], lab[order]
    first = np.unique(pix, return_index=True)[1]
    depth.reshape(-1)[pix[first]] = z[first]
    seg.reshape(-1)[pix[first]] = lab[first]
    return depth, seg


def _world(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


_GROUPS = (("plate", "fork", "knife"), ("bowl", "tablespoon"), ("cup", "teaspoon"))
_OTHERS = ("teapot", "pitcher", "can", "box", "obstacle")


def _toy_classes(rng: np.random.Generator, max_objects: int) -> list[str]:
    """The classes of one scene: the plate, bowl and cup groups (each with probability 0.7 while
    they fit), filled up to three objects from the others."""
    classes: list[str] = []
    for g in rng.permutation(len(_GROUPS)):
        grp = list(_GROUPS[int(g)])
        if len(classes) + len(grp) <= max_objects and rng.random() < 0.7:
            classes += grp
    if not classes:
        classes = ["cup"]
    while len(classes) < min(3, max_objects):
        classes.append(str(rng.choice(_OTHERS)))
    return classes


def _scatter(objects: dict[int, ToyObject], table: Any, rng: np.random.Generator) -> dict[int, np.ndarray]:
    """Initial boxes: random yaw, rejection-sampled centres that do not overlap (circumradius test)."""
    boxes: dict[int, np.ndarray] = {}
    placed: list[tuple[float, float, float]] = []
    for node, o in objects.items():
        r_o = 0.5 * math.hypot(o.size[0], o.size[1])
        for _ in range(200):
            x = rng.uniform(table.xmin + r_o + 0.03, table.xmax - r_o - 0.03)
            y = rng.uniform(table.ymin + r_o + 0.03, table.ymax - r_o - 0.03)
            if all(math.hypot(x - a, y - b) > r_o + rb + 0.01 for a, b, rb in placed):
                break
        placed.append((x, y, r_o))
        boxes[node] = np.array([*o.size, x, y, table.height + o.size[2] / 2, rng.uniform(-math.pi, math.pi)])
    return boxes


def _views(
    objects: dict[int, ToyObject],
    poses: dict[int, np.ndarray],
    table: Any,
    rng: np.random.Generator,
    views: int,
    width: int,
    height: int,
) -> list[ToyView]:
    """Point-splatting renders of the objects at ``poses`` and the table top, from ``views``
    cameras spread around the front of the table."""
    gx, gy = np.meshgrid(np.linspace(table.xmin, table.xmax, 200), np.linspace(table.ymin, table.ymax, 160))
    table_pts = np.c_[gx.reshape(-1), gy.reshape(-1), np.full(gx.size, table.height)]
    clouds = {
        TOY_TABLE_NODE: table_pts,
        **{n: _world(o.points, poses[n]) for n, o in objects.items()},
    }
    vlist = []
    for v in range(int(views)):
        az = -math.pi / 2 + (v - (views - 1) / 2) * 0.5 + rng.uniform(-0.1, 0.1)
        eye = [0.9 * math.cos(az), 0.9 * math.sin(az), 0.75]
        K, T = look_at_camera(eye, [0.0, 0.0, table.height], width, height)
        depth, seg = render_points(clouds, K, T, width, height)
        vlist.append(ToyView(v, K, T, width, height, depth, seg))
    return vlist


def toy_records(
    n_scenes: int = 6,
    *,
    seed: int = 0,
    instances: int = 3,
    points: int = 1500,
    views: int = 1,
    width: int = 128,
    height: int = 96,
    test_every: int = 0,
    max_objects: int = 5,
) -> list[ToyScene]:
    """``n_scenes`` toy scenes (see the module docstring), seeded by ``(seed, index)``.

    Args:
        instances: toy instances per class (sizes drawn once per instance).
        points: canonical surface points per instance.
        views: rendered views of the initial state (goal states are not rendered).
        width, height: image size of the views, pixels.
        test_every: every ``test_every``-th scene (index % test_every == test_every - 1) is in the
            ``test`` split (0: all train).
        max_objects: objects per scene at most (>= 3).
    """
    table = TableSpec(length=1.0, width=0.8, height=0.0, margin=0.03, thickness=0.05)
    lib: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def instance(cls: str, k: int) -> tuple[str, np.ndarray, np.ndarray]:
        key = f"{cls}_{k:03d}"
        if key not in lib:
            r = np.random.default_rng([seed, 7, vocab.class_id(cls), k])
            size = np.array([r.uniform(*rg) for rg in SIZE_RANGES[cls]])
            if _SHAPE[cls] == "cylinder":
                size[1] = size[0]
            pts = toy_surface(cls, size, points, r)
            size = pts.max(0) - pts.min(0)
            lib[key] = (size, pts)
        return key, *lib[key]

    out = []
    for index in range(int(n_scenes)):
        rng = np.random.default_rng([seed, index])
        objects: dict[int, ToyObject] = {}
        for node, cls in enumerate(_toy_classes(rng, max_objects), start=1):
            key, size, pts = instance(cls, int(rng.integers(instances)))
            objects[node] = ToyObject(node, cls, key, size.copy(), pts.astype(np.float64), mesh=key)
        init_boxes = _scatter(objects, table, rng)
        classes_map = {TOY_TABLE_NODE: vocab.SUPPORT_CLASS, **{n: o.cls for n, o in objects.items()}}
        spec = commonsense_graph(classes_map, scene_id=f"toy_{index:05d}_goal")
        sizes = {n: o.size for n, o in objects.items()}
        yaw = {n: GOAL_YAW.get(o.cls, 0.0) for n, o in objects.items()}
        layout = solve_layout(spec, sizes, table, rng, yaw=yaw, restarts=2, max_iter=100)
        goal_boxes = {n: np.asarray(layout.boxes[n], float) for n in objects}
        init_poses = {n: pose_matrix(b[3], b[4], b[5], b[6]) for n, b in init_boxes.items()}
        goal_poses = {n: pose_matrix(b[3], b[4], b[5], b[6]) for n, b in goal_boxes.items()}
        on_goal = {n: n in spec for n in objects}
        init_graph = label_graph(init_boxes, classes_map, table=table)
        keep = [n for n in objects if on_goal[n]]
        goal_graph = label_graph(
            {n: goal_boxes[n] for n in keep},
            {TOY_TABLE_NODE: vocab.SUPPORT_CLASS, **{n: objects[n].cls for n in keep}},
            table=table,
        )
        vlist = _views(objects, init_poses, table, rng, views, width, height)
        split = "test" if test_every and index % test_every == test_every - 1 else "train"
        out.append(
            ToyScene(
                scene_id=f"toy_{index:05d}",
                index=index,
                split=split,
                tag="toy",
                goal_source="commonsense",
                objects=objects,
                initial=ToyState(
                    "initial", init_poses, init_boxes, {n: True for n in objects}, init_graph, vlist
                ),
                goal=ToyState("goal", goal_poses, goal_boxes, on_goal, goal_graph, []),
                goal_spec=spec,
                table=table,
            )
        )
    return out

"""Rearrangement metrics of SG-Bot (Zhai et al., ICRA 2024, Sec. IV "Metrics"), made precise.

Frames and units: world z-up, metres, radians; ``T_a_b`` maps b-frame points into frame a; an
object's frame has its origin at the centre of its bounding box with z up (see
:mod:`sgbot.sim.objects`); boxes are ``[l, w, h, cx, cy, cz, yaw]`` (extents along the object's
own x, y, z; world centre; rotation about world +z).

Per object (``i`` an object that stays on the table; obstacles taken off are not evaluated):

=========== =============================================================================================
``R_e``     geodesic angle between the predicted relative rotation of the move and the true one,
            ``R_true = R_world_goal @ R_world_initial.T`` (radians, in [0, pi]).
``t_e``     distance between where the predicted move ``T_goal_initial`` sends the object's centre
            and the true goal centre: ``|R_pred p_init + t_pred - p_goal|`` (metres; tables in cm).
            This is the paper's "comparing final positions with ground truth" (following
            StructFormer); unlike ``|t_pred - t_true|`` it does not depend on where the world
            origin is.
``R_f``     geodesic angle between the object's final rotation in the simulator and its true goal
            rotation (radians).
``t_f``     distance between the final and the true goal centre (metres; tables in cm).
``R_e_sym`` ``R_e`` and ``R_f`` modulo the object's symmetry (:data:`~sgbot.scene.boxes.SYMMETRY`;
``R_f_sym`` a box with a square footprint, within 2 mm, is 4-fold:
            :func:`~sgbot.scene.boxes.instance_symmetry`); equal to the plain error for objects
            without one.  The plain ``R_e``/``R_f`` are the paper's numbers.
``iou``     a real 3-D IoU of the final and the true goal box: the intersection of the two yawed
            footprints (shapely polygons) times the overlap of their z ranges, over the union
            volume.  The authors' ``box3d_iou`` helper returns intersection over the *smaller*
            volume instead; that quantity is :func:`~sgbot.scene.boxes.box_iom` (``iom`` in the
            results), never called IoU.
``success`` ``iou > 0.25`` and ``iou > 0.5`` (strict, as in the paper: "If IoU > sigma").
``iou_sym`` for ``z``-symmetric classes the larger of ``iou`` and the IoU with the final box turned
            to the goal box's yaw (the square box of a round object turns with it although the
            object does not change); ``iou`` otherwise.  Success rates use the plain ``iou``.
``tilt_f``  angle between the object's final z axis and world +z (radians); ``on_table_f``
            whether its final box rests on the table (:func:`~sgbot.evaluation.strict.rests_on_table`,
            only with a ``table``); ``goal_shift``/``goal_turn`` the true goal against the initial
            pose, ``final_shift``/``final_turn`` the final against the initial pose (centre
            distance, metres; rotation angle modulo the symmetry, radians): the inputs of strict
            success (:mod:`sgbot.evaluation.strict`).
=========== =============================================================================================

Per scene: goal-graph constraint accuracy of the final boxes
(:func:`sgbot.evaluation.constraints.constraint_accuracy`, the relation tests of
:mod:`sgbot.graph.relations`), the number of moves the executor made, and means of the per-object
metrics.  Aggregation over a split (:func:`sgbot.evaluation.summary.summarise`): mean over the
objects of a scene, then mean over scenes.  The paper does not state its convention; the summary
can also pool all objects (``by="object"``).

Symmetries: the table of classes, kinds and symmetry-aware rotation errors is in
:mod:`sgbot.scene.boxes` (:data:`~sgbot.scene.boxes.SYMMETRY`).

A box is the same box after 180 deg about z, so IoU needs no handling of ``d2``; see ``iou_sym``
for ``z``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.transforms import tilt_of
from sgbot.evaluation.constraints import constraint_accuracy
from sgbot.evaluation.records import IOU_THRESHOLDS, ObjectResult, SceneResult
from sgbot.evaluation.strict import rests_on_table
from sgbot.graph.core import SceneGraph
from sgbot.scene.boxes import (
    SYMMETRY_KINDS,
    as_box,
    as_pose,
    as_rotation,
    as_vector3,
    box_from_pose,
    box_iom,
    box_iou,
    instance_symmetry,
)
from sgbot.scene.table import TableSpec

__all__ = [
    "rotation_error",
    "translation_error",
    "symmetric_rotation_error",
    "PoseErrors",
    "relative_pose_errors",
    "final_pose_errors",
    "ObjectOutcome",
    "evaluate_object",
    "evaluate_scene",
]

_D2 = (np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]))
# a square prism: the quarter turns about z, each also upside down (a half turn about x)
_QUARTER = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
_D4 = tuple(
    np.linalg.matrix_power(_QUARTER, k) @ F for k in range(4) for F in (np.eye(3), np.diag([1.0, -1.0, -1.0]))
)


# ----------------------------------------------------------------------------- pose errors


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    # theta = 2 atan2(sin(theta/2), cos(theta/2)) with sin(theta/2) = |Ra - Rb|_F / (2 sqrt 2) and
    # cos(theta/2) = sqrt(1 + tr(Ra^T Rb)) / 2: accurate near 0 and near pi, unlike acos of the trace.
    s = np.linalg.norm(Ra - Rb) / (2.0 * math.sqrt(2.0))
    c = math.sqrt(max(0.0, 1.0 + float(np.trace(Ra.T @ Rb)))) / 2.0
    return float(min(math.pi, 2.0 * math.atan2(s, c)))


def rotation_error(R_a: Any, R_b: Any) -> float:
    """Geodesic angle (radians, in [0, pi]) between two rotations: the angle of ``R_a^T R_b``.

    Args:
        R_a, R_b: 3x3 rotations, or 4x4 rigid transforms (their rotation blocks).
    """
    return _angle(as_rotation(R_a, "R_a"), as_rotation(R_b, "R_b"))


def translation_error(t_a: Any, t_b: Any) -> float:
    """Euclidean distance (metres) between two points; 4x4 transforms give their translations."""
    a = np.asarray(t_a, dtype=np.float64)
    b = np.asarray(t_b, dtype=np.float64)
    a = a[:3, 3] if a.shape == (4, 4) else a
    b = b[:3, 3] if b.shape == (4, 4) else b
    return float(np.linalg.norm(as_vector3(a, "t_a") - as_vector3(b, "t_b")))


def _symmetric_angle(Ra: np.ndarray, Rb: np.ndarray, kind: str) -> float:
    if kind == "none":
        return _angle(Ra, Rb)
    if kind == "z":
        za, zb = Ra[:, 2], Rb[:, 2]
        return float(math.atan2(np.linalg.norm(np.cross(za, zb)), float(za @ zb)))
    if kind == "d2":
        return min(_angle(Ra @ S, Rb) for S in _D2)
    if kind == "d4":
        return min(_angle(Ra @ S, Rb) for S in _D4)
    raise ValueError(f"symmetry: expected one of {SYMMETRY_KINDS}, got {kind!r}")  # pragma: no cover


def symmetric_rotation_error(R_pred: Any, R_true: Any, symmetry: str | None, size: Any = None) -> float:
    """Rotation error (radians) modulo an object's symmetry: ``min_S angle(R_pred S, R_true)`` over
    the rotations ``S`` (in the object frame) that leave the object unchanged.

    Args:
        R_pred, R_true: the object's orientations in the world, ``R_world_object`` (3x3 or 4x4).
        symmetry: a class name (looked up in :data:`~sgbot.scene.boxes.SYMMETRY`) or a kind of
            :data:`~sgbot.scene.boxes.SYMMETRY_KINDS`.
            ``"z"`` gives the angle between the two object z axes (the minimum over all turns
            about the object's z); ``"d2"`` the minimum over the four rotations of a cuboid,
            ``"d4"`` over the eight of a square prism.
        size: the object's (3,) extents, metres: a box with a square footprint is ``"d4"``
            (:func:`~sgbot.scene.boxes.instance_symmetry`); ``None``: the class's kind.
    """
    return _symmetric_angle(
        as_rotation(R_pred, "R_pred"), as_rotation(R_true, "R_true"), instance_symmetry(symmetry, size)
    )


@dataclass(frozen=True)
class PoseErrors:
    """Rotation and translation error of one object.

    Attributes:
        R: geodesic rotation error, radians.
        t: centre distance, metres.
        R_sym: rotation error modulo the object's symmetry (equal to ``R`` without one), radians.
    """

    R: float
    t: float
    R_sym: float


def relative_pose_errors(
    T_goal_initial_pred: Any,
    T_world_initial: Any,
    T_world_goal: Any,
    *,
    cls: str | None = None,
    size: Any = None,
) -> PoseErrors:
    """``R_e``, ``t_e`` (and ``R_e_sym``) of one object's predicted move.

    Args:
        T_goal_initial_pred: (4, 4) the predicted move in world coordinates (``p_goal = R p + t``).
        T_world_initial: (4, 4) the object's true initial pose (object frame -> world).
        T_world_goal: (4, 4) the object's true goal pose.
        cls: the object's class, for ``R_sym`` (``None``: no symmetry).
        size: its (3,) extents, metres (a square box is ``"d4"``; ``None``: the class's kind).

    The true move is ``T_world_goal @ inv(T_world_initial)``; ``R`` is the angle between the
    predicted and the true relative rotations, ``t`` the distance between the centre the predicted
    move produces (``T_goal_initial_pred @ T_world_initial`` applied to the object's origin) and
    the true goal centre.  ``R_sym`` compares the implied goal orientation
    ``R_pred @ R_world_initial`` with ``R_world_goal`` modulo the symmetry; note that the plain
    ``R`` equals ``angle(R_pred @ R_world_initial, R_world_goal)`` too.
    """
    Tp = as_pose(T_goal_initial_pred, "T_goal_initial_pred")
    Ti = as_pose(T_world_initial, "T_world_initial")
    Tg = as_pose(T_world_goal, "T_world_goal")
    R_true = Tg[:3, :3] @ Ti[:3, :3].T
    implied = Tp @ Ti
    R = _angle(Tp[:3, :3], R_true)
    t = float(np.linalg.norm(implied[:3, 3] - Tg[:3, 3]))
    R_sym = _symmetric_angle(implied[:3, :3], Tg[:3, :3], instance_symmetry(cls, size))
    return PoseErrors(R, t, min(R_sym, R))


def final_pose_errors(
    T_world_final: Any, T_world_goal: Any, *, cls: str | None = None, size: Any = None
) -> PoseErrors:
    """``R_f``, ``t_f`` (and ``R_f_sym``): the object's final pose in the simulator against its
    true goal pose (both (4, 4) ``T_world_object``); ``size`` as in :func:`relative_pose_errors`."""
    Tf = as_pose(T_world_final, "T_world_final")
    Tg = as_pose(T_world_goal, "T_world_goal")
    R = _angle(Tf[:3, :3], Tg[:3, :3])
    R_sym = _symmetric_angle(Tf[:3, :3], Tg[:3, :3], instance_symmetry(cls, size))
    return PoseErrors(R, float(np.linalg.norm(Tf[:3, 3] - Tg[:3, 3])), min(R_sym, R))


# ----------------------------------------------------------------------------- joining it up


@dataclass
class ObjectOutcome:
    """What one object went through: the input of :func:`evaluate_object`.

    Attributes:
        node: node id.
        cls: class name of :mod:`sgbot.base.vocab`.
        size: (3,) canonical extents l, w, h (metres).
        T_world_initial: (4, 4) true initial pose.
        T_world_goal: (4, 4) true goal pose.
        T_world_final: (4, 4) pose in the simulator after execution.
        T_goal_initial_pred: (4, 4) the method's predicted move, or ``None`` when the method
            predicts none (then ``R_e``, ``t_e`` are ``None``).
        goal_box, final_box: (7,) boxes; ``None`` computes them with :func:`box_from_pose` (pass
            the simulator's mesh boxes, :meth:`sgbot.sim.scene.Scene.box`, where you have them).
        moved: whether the executor moved the object (``None``: unknown).
    """

    node: int
    cls: str
    size: Any
    T_world_initial: Any
    T_world_goal: Any
    T_world_final: Any
    T_goal_initial_pred: Any = None
    goal_box: Any = None
    final_box: Any = None
    moved: bool | None = None


def evaluate_object(o: ObjectOutcome, *, table: TableSpec | None = None) -> ObjectResult:
    """Every per-object metric of one :class:`ObjectOutcome` (see the module docstring); success
    at the paper's thresholds :data:`IOU_THRESHOLDS`; ``on_table_f`` only with a ``table``."""
    thresholds = IOU_THRESHOLDS
    cls = vocab.normalise_class(o.cls, argument=f"objects[{o.node}].cls")
    size = as_vector3(o.size, f"objects[{o.node}].size")
    gb = (
        box_from_pose(size, o.T_world_goal)
        if o.goal_box is None
        else as_box(o.goal_box, argument=f"objects[{o.node}].goal_box")
    )
    fb = (
        box_from_pose(size, o.T_world_final)
        if o.final_box is None
        else as_box(o.final_box, argument=f"objects[{o.node}].final_box")
    )
    fin = final_pose_errors(o.T_world_final, o.T_world_goal, cls=cls, size=size)
    rel = None
    if o.T_goal_initial_pred is not None:
        rel = relative_pose_errors(
            o.T_goal_initial_pred, o.T_world_initial, o.T_world_goal, cls=cls, size=size
        )
    iou = box_iou(fb, gb)
    iou_sym = iou
    if instance_symmetry(cls) == "z":  # a body of revolution's box turns with it: align the yaws
        aligned = fb.copy()
        aligned[6] = gb[6]
        iou_sym = max(iou, box_iou(aligned, gb))
    goal_from_initial = final_pose_errors(o.T_world_goal, o.T_world_initial, cls=cls, size=size)
    final_from_initial = final_pose_errors(o.T_world_final, o.T_world_initial, cls=cls, size=size)
    return ObjectResult(
        node=int(o.node),
        cls=cls,
        R_e=None if rel is None else rel.R,
        t_e=None if rel is None else rel.t,
        R_e_sym=None if rel is None else rel.R_sym,
        R_f=fin.R,
        t_f=fin.t,
        R_f_sym=fin.R_sym,
        iou=iou,
        iom=box_iom(fb, gb),
        iou_sym=iou_sym,
        success_25=bool(iou > thresholds[0]),
        success_50=bool(iou > thresholds[1]),
        moved=o.moved,
        final_box=fb,
        goal_box=gb,
        tilt_f=tilt_of(as_pose(o.T_world_final, "T_world_final")),
        on_table_f=None if table is None else rests_on_table(fb, table),
        goal_shift=goal_from_initial.t,
        goal_turn=goal_from_initial.R_sym,
        final_shift=final_from_initial.t,
        final_turn=final_from_initial.R_sym,
    )


def evaluate_scene(
    scene_id: str,
    method: str,
    objects: Iterable[ObjectOutcome],
    *,
    goal_graph: SceneGraph | None = None,
    table: TableSpec | None = None,
    removed: Iterable[int] = (),
    moves: int | None = None,
    timings: Mapping[str, float] | None = None,
    chamfer: float | None = None,
    seed: int | None = None,
    split: str | None = None,
    status: str = "ok",
    error: str | None = None,
    extra: Mapping[str, Any] | None = None,
) -> SceneResult:
    """One scene's :class:`~sgbot.evaluation.records.SceneResult` from plain arrays.

    Args:
        scene_id, method: names for the record.
        objects: one :class:`ObjectOutcome` per object of the goal (obstacles taken off the table
            go in ``removed`` instead).
        goal_graph: the goal graph; its constraint accuracy is judged on the final boxes.
        table: the table (for edges to the ``support_table`` node and each object's ``on_table_f``).
        moves: how many moves the executor made.
        timings: seconds per stage, e.g. ``{"observe": .., "imagine": .., "execute": .., "total": ..}``.
        chamfer: the scene's chamfer distance to the true goal scene (metres,
            :func:`sgbot.evaluation.fidelity.chamfer_distance`), if computed.
    """
    objs = [evaluate_object(o, table=table) for o in objects]
    nodes = [o.node for o in objs]
    if len(set(nodes)) != len(nodes):
        raise ValueError(f"objects: node ids must be unique, got {nodes}")
    acc = None
    if goal_graph is not None:
        acc = constraint_accuracy(goal_graph, {o.node: o.final_box for o in objs}, table=table)
    return SceneResult(
        scene_id=scene_id,
        method=method,
        objects=objs,
        removed=[int(r) for r in removed],
        constraint_accuracy=None if acc is None else acc.accuracy,
        constraints_satisfied=None if acc is None else acc.satisfied,
        constraints_evaluated=None if acc is None else acc.evaluated,
        moves=moves,
        timings=dict(timings or {}),
        chamfer=chamfer,
        seed=seed,
        split=split,
        status=status,
        error=error,
        extra=dict(extra or {}),
    )

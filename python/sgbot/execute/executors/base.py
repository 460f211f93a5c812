"""The executor contract: :class:`Executor` (``name`` and ``move(...) -> MoveOutcome``) and
:class:`MoveOutcome`, how one move went."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from sgbot.base.checks import as_rigid
from sgbot.base.transforms import wrap_angle

__all__ = ["Executor", "MoveOutcome", "SimExecutor", "checked_motion", "judged"]


@dataclass
class MoveOutcome:
    """How one move went.

    Attributes:
        success: the object ended within the executor's tolerance of ``target``.
        target: (4, 4) commanded ``T_world_object``. final: (4, 4) pose at the end.
        position_error: metres between final and target positions.
        rotation_error: radians between final and target orientations (yaw only for
            ``pick_place``, whose grasp fixes the object's tilt).
        steps: simulation steps run. seconds: wall time.
        message: what went wrong (empty on success), or a short note.
        blocked_by: nodes the target pose would overlap; non-empty when the executor refused
            the move (the object was not moved).
        retry: ``False`` when trying again cannot help (e.g. an object too wide for the gripper).
    """

    success: bool
    target: np.ndarray
    final: np.ndarray
    position_error: float
    rotation_error: float
    steps: int
    seconds: float
    message: str = ""
    blocked_by: tuple[int, ...] = ()
    retry: bool = True


@runtime_checkable
class Executor(Protocol):
    """The executor interface: move object ``node`` of a world (a :class:`~sgbot.execute.world.World`,
    e.g. a :class:`~sgbot.execute.world.SimWorld`) by the world-frame motion ``T_delta`` (its pose becomes ``T_delta @ T_world_object``) and say how
    it went. ``kind`` is the decision's kind (``move``, ``park``, ``temporary``); ``observation`` is
    the object's last :class:`~sgbot.observe.observation.ObjectObservation` and ``points`` its
    current cloud (world frame), for executors that grasp from what they see; ``shape`` (M, 3) is its
    imagined goal shape brought back to where it stands now (world frame, ``None`` without a match),
    for the parts no view shows (a teapot's handle turned away from the cameras)."""

    name: str

    def move(
        self,
        world: Any,
        node: int,
        T_delta: np.ndarray,
        *,
        kind: str = "move",
        observation: Any = None,
        points: np.ndarray | None = None,
        shape: np.ndarray | None = None,
    ) -> MoveOutcome: ...


def checked_motion(T: Any) -> np.ndarray:
    """``T`` as a float64 4x4 rigid transform (``ValueError`` naming ``T_delta`` otherwise)."""
    return as_rigid(np.asarray(T, dtype=np.float64), "T_delta")


class SimExecutor:
    """The frame the executors here share: :meth:`move` (the :class:`Executor` call) starts the
    clock, checks ``T_delta`` and hands over to :meth:`_carry_out`, which moves the object."""

    name = ""

    def move(
        self,
        world: Any,
        node: int,
        T_delta: np.ndarray,
        *,
        kind: str = "move",
        observation: Any = None,
        points: np.ndarray | None = None,
        shape: np.ndarray | None = None,
    ) -> MoveOutcome:
        t0 = time.perf_counter()
        T = checked_motion(T_delta)
        scene = getattr(world, "scene", None)
        if scene is not None and hasattr(scene, "objects") and int(node) not in scene.objects:
            # a segmenter may see an object the simulation does not hold (a false positive): no body to move
            return MoveOutcome(
                False,
                T,
                T,
                float("nan"),
                float("nan"),
                0,
                time.perf_counter() - t0,
                f"no object {node} in the simulated world (a segmenter's false positive?); nothing to move",
                retry=False,
            )
        return self._carry_out(world, node, T, t0, observation, points, shape=shape)

    def _carry_out(
        self,
        world: Any,
        node: int,
        T_delta: np.ndarray,
        t0: float,
        obs: Any,
        points: np.ndarray | None,
        *,
        shape: np.ndarray | None = None,
    ) -> MoveOutcome:
        """Move ``node`` by the checked ``T_delta`` (``t0``: when :meth:`move` was called; ``obs``,
        ``points``, ``shape``: its ``observation``, ``points`` and imagined ``shape``)."""
        raise NotImplementedError


def _yaw(R: np.ndarray) -> float:
    """Heading of a rotation's x axis on the table plane (no fallback for a vertical x axis)."""
    return math.atan2(R[1, 0], R[0, 0])


def judged(
    final: np.ndarray,
    target: np.ndarray,
    tolerance: tuple[float, float],
    seconds: float,
    steps: int,
    failure: str,
    note: str = "",
    *,
    symmetric: bool = False,
) -> MoveOutcome:
    """How a move that grasps (its hand fixes the object's tilt) went: success when ``failure`` is
    empty, the object ended within ``tolerance`` ``(metres, radians of yaw)`` of ``target`` (4, 4) and
    upright within 30 degrees; ``symmetric``: the object is round about its axis (its yaw is not
    judged). The message is ``failure``, else where it ended (with ``note``), or ``note`` on success."""
    pe = float(np.linalg.norm(final[:3, 3] - target[:3, 3]))
    re = 0.0 if symmetric else abs(wrap_angle(_yaw(final[:3, :3]) - _yaw(target[:3, :3])))
    tilt_ok = final[2, 2] > math.cos(math.radians(30.0))
    ok = not failure and pe < tolerance[0] and re < tolerance[1] and tilt_ok
    message = failure
    if not failure and not ok:
        message = f"ended {pe * 100:.1f} cm / {math.degrees(re):.0f} deg from the target" + (
            "" if tilt_ok else " and tipped over"
        )
        message += f" ({note})" if note else ""
    elif ok:
        message = note
    return MoveOutcome(ok, target, final, pe, re, steps, seconds, message)

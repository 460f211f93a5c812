"""Grasps for a parallel-jaw gripper (the Franka Panda hand), planned on observed point clouds.

The contract shared by grasp planning (this package) and motion (:mod:`sgbot.execute.motion`):

* a :class:`Grasp` is a pose of the gripper's tool centre point (TCP, the point midway between the
  fingertips; ``panda_grasptarget`` in the URDF) in the frame of the points it was planned on (the
  simulation's world frame, or an observation's table frame: z up, the table top at
  ``TableSpec.height``);
* the gripper frame's **z axis is the approach direction** (from the palm towards the object), its
  **y axis is the closing direction** (the line between the two finger pads), x completes a
  right-handed frame;
* ``pre_grasp`` is the same orientation backed off along −z (the approach line), where a planner
  can arrive collision-free before the straight approach.

:func:`plan_grasps` (``plan.py``) plans them: per-class candidates (``kinds.py`` on the fits of
``fits.py``) for the Panda hand (``gripper.py``), checked and scored in C++ (:mod:`sgbot.native.grasp`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sgbot.base.lazy import lazy_exports

__all__ = ["GRASP_KINDS", "Grasp", "plan_grasps", "PANDA_HAND"]

#: How a grasp holds its object: ``rim`` (a bowl's, plate's or cup's wall between the fingers),
#: ``handle`` (a cup's, teapot's or pitcher's handle), ``side`` (across a can's or box's body),
#: ``top`` (top-down across lying cutlery or a small object).
GRASP_KINDS: tuple[str, ...] = ("rim", "handle", "side", "top")


@dataclass(frozen=True)
class Grasp:
    """One grasp of one object.

    Attributes:
        pose: (4, 4) ``T_frame_gripper`` of the TCP at the grasp (frame of the planned points).
        pre_grasp: (4, 4) the TCP's pose before the straight approach (``pose`` moved back along its
            own −z by the approach distance).
        width: metres between the two contacts across the fingers (the gripper closes from its
            opening to this, then squeezes).
        score: higher is better, in [0, 1]; candidates are tried best first.
        kind: one of :data:`GRASP_KINDS`.
        opening: metres the hand is open on the approach from ``pre_grasp``: the full 0.08 m, or less
            (the contact width plus a margin) where a neighbour or the table leaves no room for it.
        drop: metres above its target at which the object is let go (0: set down; more where the
            hand has no room lower at the place, see ``plan_grasps(place=...)``).
        release_opening: metres the hand opens to let go (and retreats with); ``None``: ``opening``.
            Less where a neighbour of the place leaves no room (the pick keeps the full opening:
            a hand pre-shaped narrow closes on a thin spoon's edge and loses it): the room there.
            The Panda opens less (:data:`~sgbot.execute.executors.pick_plan.RELEASE_SLACK`).
    """

    pose: np.ndarray
    pre_grasp: np.ndarray
    width: float
    score: float
    kind: str
    opening: float = 0.08
    drop: float = 0.0
    release_opening: float | None = None

    @property
    def release(self) -> float:
        """Metres the hand opens to let go: ``release_opening``, else ``opening``."""
        return self.opening if self.release_opening is None else float(self.release_opening)


# plan_grasps loads the compiled core: on first use only.
__getattr__, __dir__ = lazy_exports(
    __name__, {"plan_grasps": "plan", "PANDA_HAND": "gripper"}, listed=__all__
)

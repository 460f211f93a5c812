"""Motion for the Franka Panda: inverse kinematics, collision checking and collision-free joint paths.

* :mod:`.panda`: the robot model of ``pybullet_data`` (joints, limits, named configurations, loading);
* :mod:`.collision`: :class:`CollisionChecker`, a kinematic copy of the arm among obstacles in its
  own PyBullet DIRECT client (checking never disturbs a simulation);
* :mod:`.ik`: :func:`solve_ik` (seeded restarts, verified by forward kinematics) and
  :func:`cartesian_path` (straight TCP lines);
* :mod:`.planner`: :func:`plan_joint_path` (OMPL RRT-Connect, seeded and bounded, shortcut and
  interpolated), :func:`interpolate`, :func:`first_collision`.

Importing this package loads neither PyBullet nor OMPL (the submodules load them on first use).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sgbot.base.lazy import lazy_exports

__all__ = [
    "CollisionChecker",
    "IKResult",
    "PlanResult",
    "cartesian_path",
    "first_collision",
    "interpolate",
    "plan_joint_path",
    "pose_error",
    "solve_ik",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "CollisionChecker": "collision",
        "IKResult": "ik",
        "cartesian_path": "ik",
        "pose_error": "ik",
        "solve_ik": "ik",
        "PlanResult": "planner",
        "first_collision": "planner",
        "interpolate": "planner",
        "plan_joint_path": "planner",
    },
    listed=__all__,
)

if TYPE_CHECKING:  # static checkers see the real names
    from sgbot.execute.motion.collision import CollisionChecker
    from sgbot.execute.motion.ik import IKResult, cartesian_path, pose_error, solve_ik
    from sgbot.execute.motion.planner import PlanResult, first_collision, interpolate, plan_joint_path

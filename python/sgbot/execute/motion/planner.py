"""Joint-space paths between two configurations: a straight line when it is free, else OMPL's
RRT-Connect (``ompl`` from PyPI), shortcut by OMPL's path simplifier and interpolated densely.

Determinism: OMPL's random numbers are seeded (``ompl.util.RNG.setSeed``) before every plan and the
planner stops after ``max_iterations`` iterations (or ``max_time`` seconds, whichever comes first:
keep ``max_time`` generous where results must repeat), so one call with the same arguments and the
same world gives the same path.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sgbot.execute.motion.panda import LOWER, UPPER

__all__ = ["PlanResult", "interpolate", "first_collision", "plan_joint_path"]

Validity = Callable[[np.ndarray], bool]


@dataclass(frozen=True)
class PlanResult:
    """A planned joint path.

    Attributes:
        path: (K, 7) radians from start to goal, at most ``max_step`` apart in every joint
            (:func:`interpolate`); ``None`` when planning failed.
        reason: why it failed ('' on success).
        seconds: wall time of planning. iterations: planner iterations (0: the straight line was free).
        planned: whether the planner ran (``False``: the straight joint line was free).
    """

    path: np.ndarray | None
    reason: str
    seconds: float
    iterations: int
    planned: bool

    @property
    def ok(self) -> bool:
        return self.path is not None


def interpolate(path: np.ndarray, max_step: float = 0.02) -> np.ndarray:
    """(M, D) the waypoints of ``path`` (K, D) with linear steps no joint exceeds ``max_step``
    radians on (the first and last waypoints kept)."""
    P = np.asarray(path, dtype=np.float64)
    if P.ndim != 2 or len(P) < 1:
        raise ValueError(f"path: expected (K, D) waypoints, got shape {P.shape}")
    if not max_step > 0:
        raise ValueError(f"max_step: expected radians > 0, got {max_step!r}")
    out = [P[:1]]
    for a, b in zip(P[:-1], P[1:]):
        n = max(1, int(math.ceil(float(np.max(np.abs(b - a))) / max_step)))
        s = np.arange(1, n + 1)[:, None] / n
        out.append(a + s * (b - a))
    return np.concatenate(out)


def first_collision(path: np.ndarray, is_valid: Validity, max_step: float = 0.02) -> int | None:
    """Index in ``interpolate(path, max_step)`` of the first invalid state, ``None`` when all are valid."""
    for k, q in enumerate(interpolate(path, max_step)):
        if not is_valid(q):
            return k
    return None


def _set_seed(seed: int) -> None:
    from ompl import util as ou  # deferred: loads ompl

    # OMPL logs an error when reseeding after its first random number; the new seed does apply
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed) + 1)  # 0 would mean "random"
    ou.setLogLevel(level)


def plan_joint_path(
    is_valid: Validity,
    q_start: Sequence[float],
    q_goal: Sequence[float],
    *,
    seed: int = 0,
    max_iterations: int = 4000,
    max_time: float = 5.0,
    resolution: float = 0.02,
    planner_range: float = 0.6,
    simplify_steps: int = 60,
    max_step: float = 0.02,
    lower: Sequence[float] = LOWER,
    upper: Sequence[float] = UPPER,
) -> PlanResult:
    """A collision-free joint path from ``q_start`` to ``q_goal`` (7 radians each).

    Args:
        is_valid: ``q (D,) -> bool``, True when the configuration is free.
        seed: OMPL's random seed. max_iterations, max_time: the planner's bounds.
        resolution: radians between the states checked along a motion (OMPL's validity-checking
            resolution, and the straight-line check's step).
        planner_range: RRT-Connect's longest extension, radians.
        simplify_steps: bound on each shortcutting pass (OMPL's reduceVertices/partialShortcutPath).
        max_step: the interpolation of the result (:func:`interpolate`).
        lower, upper: joint bounds of the search.
    """
    t0 = time.perf_counter()
    a, b = np.asarray(q_start, float), np.asarray(q_goal, float)
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    if a.shape != lo.shape or b.shape != lo.shape:
        raise ValueError(f"q_start, q_goal: expected {lo.shape[0]} joints, got {a.shape} and {b.shape}")
    for name, q in (("q_start", a), ("q_goal", b)):
        if np.any(q < lo - 1e-6) or np.any(q > hi + 1e-6):
            raise ValueError(f"{name}: outside the joint limits: {np.round(q, 3).tolist()}")
        if not is_valid(q):
            return PlanResult(
                None, f"the {name[2:]} configuration is in collision", time.perf_counter() - t0, 0, False
            )
    if first_collision(np.stack([a, b]), is_valid, resolution) is None:
        return PlanResult(interpolate(np.stack([a, b]), max_step), "", time.perf_counter() - t0, 0, False)
    path, iterations, reason = _rrt_connect(
        is_valid, a, b, lo, hi, seed, max_iterations, max_time, resolution, planner_range, simplify_steps
    )
    seconds = time.perf_counter() - t0
    if path is None:
        return PlanResult(None, reason, seconds, iterations, True)
    dense = interpolate(path, max_step)
    # OMPL checks motions at its own resolution: the waypoints handed on are checked again here
    bad = next((k for k, q in enumerate(dense) if not is_valid(q)), None)
    if bad is not None:
        return PlanResult(
            None, f"the planned path grazes an obstacle at waypoint {bad}", seconds, iterations, True
        )
    return PlanResult(dense, "", seconds, iterations, True)


def _rrt_connect(
    is_valid: Validity,
    a: np.ndarray,
    b: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    seed: int,
    max_iterations: int,
    max_time: float,
    resolution: float,
    planner_range: float,
    simplify_steps: int,
) -> tuple[np.ndarray | None, int, str]:
    """OMPL RRT-Connect + shortcutting: ``(path (K, D) or None, iterations, reason)``."""
    from ompl import base as ob  # deferred: loads ompl
    from ompl import geometric as og  # deferred: loads ompl

    _set_seed(seed)
    dim = len(a)
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for i in range(dim):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda s: bool(is_valid(np.array([s[i] for i in range(dim)]))))
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
    start, goal = space.allocState(), space.allocState()
    for i in range(dim):
        start[i], goal[i] = float(a[i]), float(b[i])
    setup.setStartAndGoalStates(start, goal)
    planner = og.RRTConnect(info)
    planner.setRange(float(planner_range))
    setup.setPlanner(planner)
    count = [0]

    def enough() -> bool:
        count[0] += 1
        return count[0] > max_iterations

    stop = ob.plannerOrTerminationCondition(
        ob.PlannerTerminationCondition(enough), ob.timedPlannerTerminationCondition(float(max_time))
    )
    from ompl import util as ou  # deferred: loads ompl

    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_WARN)  # OMPL's per-plan info lines would flood the action log's console
    try:
        status = setup.solve(stop)
    finally:
        ou.setLogLevel(level)
    if not setup.haveExactSolutionPath():
        why = "time" if count[0] <= max_iterations else "iterations"
        return None, count[0], f"no collision-free path found ({status}; stopped by {why})"
    path = setup.getSolutionPath()
    simplifier = og.PathSimplifier(info)
    simplifier.reduceVertices(path, int(simplify_steps))
    simplifier.partialShortcutPath(path, int(simplify_steps))
    simplifier.reduceVertices(path, int(simplify_steps))
    states = [path.getState(k) for k in range(path.getStateCount())]
    return np.array([[s[i] for i in range(dim)] for s in states]), count[0], ""

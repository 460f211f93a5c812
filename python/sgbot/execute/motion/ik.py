"""Inverse kinematics of the Panda's TCP: PyBullet's damped least squares with the null space pulled
towards a rest pose, restarted from a few seeds, every answer verified by forward kinematics.

:func:`solve_ik` answers a pose; :func:`cartesian_path` answers a straight TCP line as a chain of
solutions each seeded by the last, so consecutive configurations stay close (no elbow flips on an
approach or a lift).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from sgbot.base.transforms import rotation_angle, rotation_from_quaternion
from sgbot.execute.motion.collision import CollisionChecker
from sgbot.execute.motion.panda import LOWER, REST, TCP_LINK, UPPER, pybullet_pose, set_arm

__all__ = ["IKResult", "pose_error", "solve_ik", "cartesian_path", "way_out"]


@dataclass(frozen=True)
class IKResult:
    """An inverse-kinematics answer.

    Attributes:
        q: (7,) joint angles, radians, or ``None`` when no seed reached the pose.
        position_error: metres between the TCP at ``q`` (the best try) and the target.
        rotation_error: radians between their orientations.
        reason: why it failed ('' on success): out of reach, or every solution in collision.
    """

    q: np.ndarray | None
    position_error: float
    rotation_error: float
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.q is not None


def pose_error(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """``(metres, radians)`` between two (4, 4) poses."""
    return float(np.linalg.norm(A[:3, 3] - B[:3, 3])), rotation_angle(A[:3, :3].T @ B[:3, :3])


def _descend(
    checker: CollisionChecker, T: np.ndarray, seed: np.ndarray, rest: np.ndarray, guess: bool
) -> tuple[np.ndarray, float, float]:
    """Solve from ``seed``: (when ``guess``) PyBullet's null-space solve pulled towards ``rest`` for a
    first answer, then :func:`_refine`; returns ``(q, metres, radians)``."""
    q = np.asarray(seed, float)
    if guess:
        p, c, robot = checker._p, checker.client, checker.robot
        pos, quat = pybullet_pose(T)
        lower, upper = list(LOWER) + [0.0, 0.0], list(UPPER) + [0.04, 0.04]
        set_arm(c, robot, seed)
        q = np.asarray(
            p.calculateInverseKinematics(
                robot,
                TCP_LINK,
                pos,
                quat,
                lowerLimits=lower,
                upperLimits=upper,
                jointRanges=[u - lo for lo, u in zip(lower, upper)],
                restPoses=list(rest) + [0.02, 0.02],
                maxNumIterations=100,
                residualThreshold=1e-5,
                physicsClientId=c,
            )[:7]
        )
    return _refine(checker, T, np.clip(q, LOWER, UPPER), rest)


def _refine(
    checker: CollisionChecker, T: np.ndarray, q: np.ndarray, rest: np.ndarray, iterations: int = 60
) -> tuple[np.ndarray, float, float]:
    """Damped least squares on the TCP's 6-D pose error with PyBullet's Jacobian, a small pull of the
    null space towards ``rest`` and the joint limits enforced; ``(q, metres, radians)``."""
    p, c, robot = checker._p, checker.client, checker.robot
    zeros = [0.0] * 9
    lo, hi = np.asarray(LOWER), np.asarray(UPPER)
    # PyBullet's Jacobian of a fixed-base robot is in the base's frame
    R_base = rotation_from_quaternion(p.getBasePositionAndOrientation(robot, physicsClientId=c)[1])
    best = (q, math.inf, math.inf)
    for _ in range(iterations):
        Tc = checker.tcp(q)
        e_pos = T[:3, 3] - Tc[:3, 3]
        axis, angle = _axis_angle(T[:3, :3] @ Tc[:3, :3].T)
        pe, re = float(np.linalg.norm(e_pos)), float(angle)
        if pe + 0.1 * re < best[1] + 0.1 * best[2]:
            best = (q.copy(), pe, re)
        if pe < 1e-4 and re < 1e-3:
            break
        joints = [float(v) for v in q] + [checker.finger, checker.finger]
        lin, ang = p.calculateJacobian(
            robot, TCP_LINK, [0.0, 0.0, 0.0], joints, zeros, zeros, physicsClientId=c
        )
        J = np.vstack([R_base @ np.asarray(lin)[:, :7], R_base @ np.asarray(ang)[:, :7]])
        e = np.concatenate([e_pos, axis * angle])
        e *= min(1.0, 0.1 / max(pe, 1e-9), 0.5 / max(re, 1e-9))  # bounded steps: 10 cm, 0.5 rad
        JJ = J @ J.T + (0.02**2) * np.eye(6)
        dq = J.T @ np.linalg.solve(JJ, e)
        null = np.eye(7) - J.T @ np.linalg.solve(JJ, J)
        dq += null @ (0.05 * (rest - q))
        q = np.clip(q + dq, lo, hi)
    return best


def _axis_angle(R: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit axis (3,) and angle (radians) of a rotation."""
    angle = rotation_angle(R)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if np.linalg.norm(w) > 1e-9:
        return w / np.linalg.norm(w), angle
    if angle < 1e-6:
        return np.array([0.0, 0.0, 1.0]), 0.0
    # a half turn: the axis is the column of R + I with the largest norm
    M = R + np.eye(3)
    v = M[:, int(np.argmax(np.linalg.norm(M, axis=0)))]
    return v / np.linalg.norm(v), angle


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation of ``angle`` radians about a unit ``axis`` (Rodrigues)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def solve_ik(
    checker: CollisionChecker,
    T_target: np.ndarray,
    *,
    seeds: Sequence[Sequence[float]] = (),
    restarts: int = 4,
    seed: int = 0,
    position_tolerance: float = 0.002,
    rotation_tolerance: float = math.radians(2.0),
    collision_free: bool = True,
    ignore: Iterable[str] = (),
    touch: Iterable[str] = (),
    rest: Sequence[float] = REST,
    max_jump: float | None = None,
    margin: float | None = None,
) -> IKResult:
    """Joint angles that put the TCP at ``T_target`` (4, 4, world frame).

    Tries ``seeds`` in order, then :data:`REST`, then ``restarts`` random configurations (numpy
    generator seeded by ``seed``); the first answer within ``position_tolerance`` metres and
    ``rotation_tolerance`` radians (by forward kinematics), inside the joint limits and, when
    ``collision_free``, free of collisions (``ignore``/``touch``: :meth:`CollisionChecker.collisions`)
    is returned (``margin``: the checker's, or this). ``max_jump`` (radians): accept only answers
    within that of the first seed in every joint (consecutive waypoints: the first seed is tried by
    gradient steps, then by PyBullet's null-space solve). The checker's arm is left at the last try.
    """
    T = np.asarray(T_target, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"T_target: expected a finite (4, 4) pose, got shape {T.shape}")
    rng = np.random.default_rng(seed)
    tries = [(np.asarray(s, float), max_jump is None) for s in seeds]
    if max_jump is None:  # a free pose: also the rest pose and random restarts
        tries += [(np.asarray(REST, float), True)] + [
            (rng.uniform(LOWER, UPPER), True) for _ in range(int(restarts))
        ]
    else:  # a waypoint: gradient steps from the last one, then PyBullet's null-space solve from it
        tries += [(q, True) for q, _ in tries]
    if not tries:
        raise ValueError("seeds: expected at least one seed when max_jump is given")
    best = (math.inf, math.inf)
    collided: list[str] = []
    jumped = False
    for start, guess in tries:
        q, pe, re = _descend(checker, T, start, np.asarray(rest, float), guess=guess)
        if pe + 0.1 * re < best[0] + 0.1 * best[1]:
            best = (pe, re)
        if pe > position_tolerance or re > rotation_tolerance:
            continue
        if max_jump is not None and float(np.max(np.abs(q - tries[0][0]))) > max_jump:
            jumped = True
            continue
        if collision_free:
            hits = checker.collisions(q, ignore=ignore, touch=touch, first=True, margin=margin)
            if hits:
                collided.extend(hits)
                continue
        return IKResult(q, pe, re)
    if collided:
        reason = f"every solution collides ({collided[0]})"
    elif jumped:
        reason = (
            f"a joint would jump by more than {max_jump:.2f} rad (a singularity or a joint limit in the way)"
        )
    else:
        reason = f"out of reach (best {best[0] * 100:.1f} cm / {math.degrees(best[1]):.0f} deg off)"
    return IKResult(None, best[0], best[1], reason)


def cartesian_path(
    checker: CollisionChecker,
    q_start: Sequence[float],
    T_end: np.ndarray,
    *,
    step: float = 0.01,
    max_jump: float = 0.25,
    ignore: Iterable[str] = (),
    touch: Iterable[str] = (),
    margin: float | None = None,
    **tolerances: float,
) -> tuple[np.ndarray | None, str]:
    """A straight TCP line from the TCP at ``q_start`` to ``T_end`` (4, 4; positions interpolated
    linearly, orientations by slerp) as ``(K, 7)`` joint waypoints ``step`` metres apart, each solved
    from the last; ``(None, reason)`` when a waypoint is unreachable, collides, or needs a joint to
    jump by more than ``max_jump`` radians."""
    q0 = np.asarray(q_start, float)
    T0 = checker.tcp(q0)
    T1 = np.asarray(T_end, float)
    n = max(1, int(math.ceil(np.linalg.norm(T1[:3, 3] - T0[:3, 3]) / step)))
    axis, angle = _axis_angle(T0[:3, :3].T @ T1[:3, :3])
    path = [q0]
    for k in range(1, n + 1):
        s = k / n
        T = np.eye(4)
        T[:3, :3] = T0[:3, :3] @ _rotation(axis, s * angle)
        T[:3, 3] = T0[:3, 3] + s * (T1[:3, 3] - T0[:3, 3])
        r = solve_ik(
            checker,
            T,
            seeds=[path[-1]],
            rest=path[-1],
            max_jump=max_jump,
            ignore=ignore,
            touch=touch,
            margin=margin,
            **tolerances,
        )
        if not r.ok:
            return None, f"the straight line breaks at {s * 100:.0f} %: {r.reason}"
        path.append(r.q)
    return np.stack(path), ""


def way_out(
    checker: CollisionChecker, q: np.ndarray, rises: tuple[float, ...] = (0.02, 0.05, 0.10)
) -> np.ndarray | None:
    """A straight rise of the TCP from ``q`` (7,), which is in collision (a hand left touching an
    object it let go, or the table), to the first of ``rises`` (metres up) where the arm is clear:
    ``(K, 7)`` waypoints, the obstacles ``q`` touches ignored on the way; ``q[None]`` where ``q`` is
    clear already; ``None`` where no rise frees it (the planner cannot start from ``q``)."""
    hits = checker.collisions(q)
    if not hits:
        return np.asarray(q, float)[None]
    touched = {h.split(" / ", 1)[1] for h in hits if not h.split(" / ", 1)[1].startswith("link ")}
    T = checker.tcp(q)
    for rise in rises:
        up = T.copy()
        up[2, 3] += rise
        path, _ = cartesian_path(checker, q, up, ignore=touched, margin=0.0)
        if path is not None and checker.is_valid(path[-1]):
            return path
    return None

"""Panda motion: inverse kinematics checked by forward kinematics, collision checking (arm, held
object, obstacles), and OMPL paths around an obstacle the straight joint line hits, re-checked by an
independent checker."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sgbot.execute.motion import (
    CollisionChecker,
    cartesian_path,
    first_collision,
    interpolate,
    plan_joint_path,
    pose_error,
    solve_ik,
)
from sgbot.execute.motion.ik import way_out
from sgbot.execute.motion.panda import (
    HOME,
    LOWER,
    MAX_STATIONS,
    REST,
    UPPER,
    base_pose,
    station_name,
    stations,
)
from sgbot.scene.table import DEFAULT_TABLE

PYTHON_DIR = Path(__file__).resolve().parents[2] / "python"
WALL_HALF = (0.03, 0.12, 0.15)  # a thin wall standing on the table between the two hand poses


def _down(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    """The TCP pointing straight down at (x, y, z), its x axis at heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]]
    T[:3, 3] = (x, y, z)
    return T


def _checker(wall: bool = False) -> CollisionChecker:
    position, yaw = base_pose(DEFAULT_TABLE)
    checker = CollisionChecker(DEFAULT_TABLE, position, yaw)
    if wall:
        T = np.eye(4)
        T[:3, 3] = (0.0, -0.02, DEFAULT_TABLE.height + WALL_HALF[2])
        checker.add_box("wall", WALL_HALF, T)
    return checker


@pytest.fixture(scope="module")
def checker():
    with _checker() as c:
        yield c


def test_ik_reaches_poses_the_arm_can_reach_within_2mm_and_2deg(checker):
    # the oracle: poses made by forward kinematics of random configurations near the rest pose
    rng = np.random.default_rng(3)
    for k in range(8):
        q_true = np.clip(np.asarray(REST) + rng.uniform(-0.5, 0.5, 7), LOWER, UPPER)
        T = checker.tcp(q_true)
        r = solve_ik(checker, T, seed=k, collision_free=False)
        assert r.ok, r.reason
        pe, re = pose_error(checker.tcp(r.q), T)
        assert pe < 0.002 and re < math.radians(2.0)
        assert r.position_error == pytest.approx(pe, abs=1e-6)
        assert np.all(r.q >= np.asarray(LOWER) - 1e-9) and np.all(r.q <= np.asarray(UPPER) + 1e-9)


def test_ik_reports_an_unreachable_pose(checker):
    r = solve_ik(checker, _down(0.0, -1.4, 0.1), restarts=2)
    assert not r.ok and r.q is None
    assert "out of reach" in r.reason and r.position_error > 0.3
    with pytest.raises(ValueError, match="T_target"):
        solve_ik(checker, np.eye(3))


def test_ik_skips_solutions_in_collision(checker):
    r = solve_ik(checker, _down(0.1, 0.0, DEFAULT_TABLE.height + 0.003))  # fingertips in the table
    assert not r.ok and "collides" in r.reason
    assert solve_ik(checker, _down(0.1, 0.0, DEFAULT_TABLE.height + 0.003), touch=("table",)).ok


def test_an_arm_left_touching_the_table_rises_straight_out(checker):
    # the fingertips 3 mm above the table are within the checker's 4 mm margin: no planner starts there
    q = solve_ik(checker, _down(0.1, 0.0, DEFAULT_TABLE.height + 0.003), collision_free=False).q
    assert not checker.is_valid(q)
    path = way_out(checker, q)
    assert path is not None and np.allclose(path[0], q) and checker.is_valid(path[-1])
    end = checker.tcp(path[-1])[:3, 3]
    assert abs(end[0] - 0.1) < 0.002 and abs(end[1]) < 0.002
    assert 0.015 < end[2] - (DEFAULT_TABLE.height + 0.003) < 0.025  # the first rise (2 cm) freed it
    clear = solve_ik(checker, _down(0.1, 0.0, 0.2)).q
    assert np.array_equal(way_out(checker, clear), clear[None])
    with _checker(wall=True) as walled:  # buried in a wall 30 cm tall: no 10 cm rise frees it
        inside = solve_ik(walled, _down(0.0, -0.02, 0.15), collision_free=False).q
        assert way_out(walled, inside) is None


def test_the_mobile_base_stands_round_the_table_nearest_first():
    table = DEFAULT_TABLE
    shelf = (table.xmax + 0.02, table.xmax + 0.62, table.ymin, table.ymax)
    every = stations(table, shelf=shelf, limit=10)
    names = [station_name(table, s[0]) for s in every]
    assert names == [
        "behind",
        "behind, left",
        "behind, right",
        "front",
        "front, left",
        "front, right",
        "left",
        "behind, beyond the right edge",
    ]
    assert len(stations(table)) == 1 + MAX_STATIONS
    assert station_name(table, np.array([table.xmax + 0.05, 0.0, 0.0])) == "right"
    # a move at the left end: the left edge's station first, then the ends of the back and front edges
    near = [(table.xmin + 0.05, 0.0, 0.0), (table.xmin + 0.1, -0.1, 0.0)]
    assert [station_name(table, s[0]) for s in stations(table, near=near)] == [
        "behind",
        "left",
        "front, left",
        "behind, left",
    ]
    # parking in the shelf's far column: behind the shelf is nearest
    parking = [(0.3, 0.3, 0.0), (table.xmax + 0.435, 0.27, 0.0)]
    first_other = stations(table, near=parking, shelf=shelf)[1][0]
    assert station_name(table, first_other) == "behind, beyond the right edge"
    for position, yaw in every:  # facing the table's centre
        assert np.allclose([math.cos(yaw), math.sin(yaw)], -position[:2] / np.linalg.norm(position[:2]))
    assert len(stations(table, mobile=False)) == 1 and len(stations(table, (0.0, 0.5, 0.0))) == 1


def test_a_straight_tcp_line_stays_straight(checker):
    start = solve_ik(checker, _down(0.1, 0.0, 0.25)).q
    path, why = cartesian_path(checker, start, _down(0.1, 0.0, 0.1), step=0.01)
    assert path is not None, why
    assert 15 <= len(path) - 1 <= 16 and np.max(np.abs(np.diff(path, axis=0))) < 0.25
    for q in path:
        p = checker.tcp(q)[:3, 3]
        assert abs(p[0] - 0.1) < 0.002 and abs(p[1]) < 0.002


def test_a_held_object_is_checked_against_the_table(checker):
    q = solve_ik(checker, _down(0.1, 0.0, 0.08)).q
    assert checker.is_valid(q)
    hanging = np.eye(4)
    hanging[2, 3] = 0.06  # a 5 cm cube 6 cm below the TCP: 1 cm into the table
    checker.add_box("cube", (0.025, 0.025, 0.025), np.eye(4))
    try:
        checker.attach("cube", hanging)
        assert checker.held == "cube"
        assert any(c.startswith("cube / table") for c in checker.collisions(q))
        assert checker.is_valid(q, touch=("table",))
    finally:
        checker.detach()
        checker.set_pose("cube", _down(0.0, -0.3, 2.0))  # out of the way of the other tests
    assert checker.held == "" and checker.is_valid(q)


def test_a_planned_path_goes_around_a_wall_the_straight_line_hits():
    with _checker(wall=True) as c:
        qa = solve_ik(c, _down(-0.25, 0.0, 0.1)).q
        qb = solve_ik(c, _down(0.25, 0.0, 0.1)).q
        assert qa is not None and qb is not None
        assert first_collision(np.stack([qa, qb]), c.is_valid) is not None  # the straight line hits it
        r = plan_joint_path(c.is_valid, qa, qb, seed=0, max_iterations=2000, max_time=60.0)
        assert r.ok and r.planned, r.reason
        assert r.iterations <= 2001
        assert np.allclose(r.path[0], qa) and np.allclose(r.path[-1], qb)
        again = plan_joint_path(c.is_valid, qa, qb, seed=0, max_iterations=2000, max_time=60.0)
        assert np.array_equal(again.path, r.path)  # seeded: the same path
    with _checker(wall=True) as independent:  # a fresh client, states 4x denser than planned
        assert first_collision(r.path, independent.is_valid, max_step=0.005) is None


def test_planning_reports_a_goal_in_collision_and_a_free_line_needs_no_planner(checker):
    q = solve_ik(checker, _down(0.1, 0.0, 0.15)).q
    bad = solve_ik(checker, _down(0.1, 0.0, 0.0), collision_free=False).q  # hand in the table
    r = plan_joint_path(checker.is_valid, q, bad)
    assert not r.ok and "goal configuration is in collision" in r.reason
    free = plan_joint_path(checker.is_valid, np.asarray(HOME), q)
    assert free.ok and not free.planned and free.iterations == 0
    with pytest.raises(ValueError, match="q_start"):
        plan_joint_path(checker.is_valid, np.zeros(6), q)


def test_interpolation_bounds_every_joint_step():
    path = np.array([[0.0, 0.0], [0.1, -0.05], [0.1, 0.3]])
    dense = interpolate(path, 0.02)
    assert np.allclose(dense[0], path[0]) and np.allclose(dense[-1], path[-1])
    assert np.max(np.abs(np.diff(dense, axis=0))) <= 0.02 + 1e-12
    assert len(dense) == 1 + 5 + 18
    with pytest.raises(ValueError, match="max_step"):
        interpolate(path, 0.0)


def test_importing_motion_loads_neither_pybullet_nor_ompl():
    code = (
        "import sys, sgbot.execute, sgbot.execute.motion\n"
        "heavy = [m for m in ('pybullet', 'ompl') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, env={"PYTHONPATH": str(PYTHON_DIR)})

"""The grid way round the neighbours for a pushed object (sgbot.execute.executors.push_route), checked
against straight-line sweeps of its footprint over generated point walls."""

from __future__ import annotations

import numpy as np

from sgbot.execute.executors.push_route import route_corner

BOUNDS = (-0.4, 0.4, -0.3, 0.3)


def _wall(a, b, step=0.004):
    """(M, 2) points every ``step`` metres along the segment a-b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = int(np.linalg.norm(b - a) / step) + 1
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def _disc(radius, n=32):
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return radius * np.c_[np.cos(t), np.sin(t)]


def _rect(half_x, half_y, yaw=0.0):
    u = np.linspace(-1, 1, 9)
    local = np.vstack([np.c_[u * half_x, np.full(9, s * half_y)] for s in (-1, 1)])
    local = np.vstack([local, *[np.c_[np.full(9, s * half_x), u * half_y] for s in (-1, 1)]])
    c, s = np.cos(yaw), np.sin(yaw)
    return local @ np.array([[c, -s], [s, c]]).T


def _clear_for(footprint, obstacles, lane):
    """The exact check: the footprint swept from a to b in 2 mm steps keeps ``lane`` from every point."""

    def clear(a, b):
        n = int(np.linalg.norm(np.asarray(b) - a) / 0.002) + 1
        for t in np.linspace(0.0, 1.0, n):
            c = np.asarray(a) + t * (np.asarray(b) - a)
            d = np.linalg.norm(obstacles[:, None, :] - (c + footprint)[None], axis=2).min()
            if d < lane:
                return False
        return True

    return clear


def _u_wall():
    """A wall across the way with arms back towards the start at both ends: no L-shaped way."""
    return np.vstack(
        [
            _wall((0.0, -0.15), (0.0, 0.15)),
            _wall((0.0, 0.15), (-0.1, 0.15)),
            _wall((0.0, -0.15), (-0.1, -0.15)),
        ]
    )


def test_a_round_object_is_led_round_a_wall_and_every_stretch_is_clear():
    O, foot, lane = _u_wall(), _disc(0.04), 0.005
    clear = _clear_for(foot, O, lane)
    start, target = np.array([-0.05, 0.0]), np.array([0.15, 0.0])
    assert not clear(start, target)
    here, pushes = start, 0
    while pushes < 6 and np.linalg.norm(here - target) > 1e-9:
        if clear(here, target):
            here = target
        else:
            route = route_corner(here, target, O, foot, BOUNDS, lane, clear)
            assert route is not None
            corner, end = route
            assert np.allclose(end, target)
            assert np.linalg.norm(corner - here) >= 0.03 and clear(here, corner)
            here = corner
        pushes += 1
    assert np.allclose(here, target) and pushes <= 4, pushes


def test_a_box_keeps_to_its_faces():
    yaw = np.radians(67.5)  # the 8 headings of a free way are all 22.5 deg or more off its axes
    O, foot, lane = _u_wall(), _rect(0.06, 0.04, yaw), 0.005
    axes = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    clear = _clear_for(foot, O, lane)
    start, target = np.array([-0.1, 0.0]), np.array([0.2, 0.02])
    route = route_corner(start, target, O, foot, BOUNDS, lane, clear, axes=axes)
    assert route is not None
    step = route[0] - start
    along = np.abs(axes.T @ step) / np.linalg.norm(step)
    assert along.max() > np.cos(np.radians(10.0)), along  # square to a face: along one of the box axes


def test_a_crowded_target_is_come_near_and_an_enclosed_one_not_at_all():
    foot, lane = _disc(0.04), 0.005
    start, target = np.array([-0.2, 0.0]), np.array([0.1, 0.0])
    crowd = _wall((0.1, 0.045), (0.2, 0.045))  # 4.5 cm from the target's centre: inside the footprint
    clear = _clear_for(foot, crowd, lane)
    assert route_corner(start, target, crowd, foot, BOUNDS, lane, clear) is None
    route = route_corner(start, target, crowd, foot, BOUNDS, lane, clear, near=0.04)
    assert route is not None
    corner, end = route
    assert 0.0 < np.linalg.norm(end - target) <= 0.04 and clear(start, corner)
    ring = np.vstack(
        [
            _wall(a, b)
            for a, b in [
                ((-0.3, -0.1), (-0.3, 0.1)),
                ((-0.3, 0.1), (-0.1, 0.1)),
                ((-0.1, 0.1), (-0.1, -0.1)),
                ((-0.1, -0.1), (-0.3, -0.1)),
            ]
        ]
    )
    assert (
        route_corner(start, target, ring, foot, BOUNDS, lane, _clear_for(foot, ring, lane), near=0.04) is None
    )

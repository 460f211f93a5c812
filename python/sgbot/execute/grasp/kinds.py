"""Candidate grasp poses per kind (the ways a person holds each class), before the C++ check.

Each generator takes the object's cloud (world metres, z up), returns :class:`Candidates`: poses
``T_world_tcp`` (z approach, y closing; see :mod:`sgbot.execute.grasp`), the approach they are
scored against and a prior per pose in [0, 1]. The C++ check then recentres each pose between its
contacts, rejects those that collide or slip and scores the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sgbot.execute.grasp.fits import UP, find_handle, fit_circle, grasp_frames, long_axis
from sgbot.execute.grasp.gripper import PandaHand
from sgbot.native.grasp import sample_antipodal_pairs

__all__ = [
    "Candidates",
    "top_candidates",
    "rim_candidates",
    "handle_candidates",
    "side_candidates",
    "outline_candidates",
]

DOWN = -UP


@dataclass(frozen=True)
class Candidates:
    """Poses of one kind. ``poses`` (K, 4, 4); ``prior`` (K,) in [0, 1]; ``preferred_approach`` (3,)
    unit; ``silhouette``: judge contact normals on the outline seen along the approach (for objects
    thinner than the sensor's noise, e.g. lying cutlery); ``width_margin``: the contact width must stay
    this far (metres) below the hand's opening."""

    kind: str
    poses: np.ndarray
    prior: np.ndarray
    preferred_approach: np.ndarray
    silhouette: bool = False
    width_margin: float = 0.004


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross costs ~20 us on two 3-vectors (axis handling); this is the same product
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """v turned by ``angle`` about the unit ``axis`` (Rodrigues)."""
    c, s = np.cos(angle), np.sin(angle)
    return v * c + _cross(axis, v) * s + axis * np.dot(axis, v) * (1 - c)


def _pack(
    kind: str,
    poses: list,
    prior: list,
    approach: np.ndarray,
    silhouette: bool = False,
    width_margin: float = 0.004,
) -> Candidates:
    """Candidates from (approach, closing, tcp) triples of 3-vectors, framed in one batch."""
    if poses:
        A, C, T = (np.array(column, dtype=np.float64) for column in zip(*poses))
        frames = grasp_frames(A, C, T)
    else:
        frames = np.zeros((0, 4, 4))
    return Candidates(kind, frames, np.asarray(prior, dtype=np.float64), approach, silhouette, width_margin)


def top_candidates(points: np.ndarray, table_height: float, hand: PandaHand) -> Candidates:
    """Top-down across lying cutlery: stations every centimetre along the long axis, the closing
    direction across it (and turned by +-15 deg), fingertips 2 mm above the table -- or, where the
    object lies on something (a plate), 2 mm below its underside there."""
    centre, u, v = long_axis(points)
    xy = points[:, :2] - centre
    s, w = xy @ u, xy @ v
    lo, hi = float(s.min()), float(s.max())
    stations = np.arange(lo + 0.01, hi - 0.01 + 1e-9, 0.01) if hi - lo > 0.02 else np.array([(lo + hi) / 2])
    middle, half = (lo + hi) / 2, max((hi - lo) / 2, 1e-3)
    poses, prior = [], []
    for s0 in stations:
        sel = np.abs(s - s0) < 0.01
        if sel.sum() < 3:
            continue
        across = 0.5 * (w[sel].min() + w[sel].max())
        xy0 = centre + s0 * u + across * v
        underside = float(np.percentile(points[sel, 2], 20))
        tips = {table_height + 0.002}
        if underside > table_height + 0.008:
            tips.add(underside - 0.002)
        for tip in tips:
            tcp = np.array([xy0[0], xy0[1], tip + hand.fingertip_z])
            for turn in (0.0, np.radians(15), -np.radians(15)):
                closing = _rotate(np.array([v[0], v[1], 0.0]), UP, turn)
                for sign in (1.0, -1.0):
                    poses.append((DOWN, sign * closing, tcp))
                    # near the middle (the centre of mass) and square to the long axis first
                    prior.append(1.0 - 0.4 * abs(s0 - middle) / half - 0.3 * abs(turn))
    return _pack("top", poses, prior, DOWN, silhouette=True)


def rim_candidates(
    points: np.ndarray, table_height: float, hand: PandaHand, *, around: int = 24
) -> Candidates:
    """Fingers across the wall at the rim of a bowl, plate or cup: ``around`` places on the rim circle,
    approached from above vertically or tilted with the palm outside (the closing line turns with it,
    down to a near-vertical pinch of a plate's lip), two depths."""
    z = points[:, 2]
    top = float(np.percentile(z, 99.5))
    band = points[z >= top - 0.008]
    if len(band) < 8:
        return _pack("rim", [], [], DOWN)
    centre, radius = fit_circle(band[:, :2])
    poses, prior = [], []
    for phi in np.linspace(0, 2 * np.pi, around, endpoint=False):
        radial = np.array([np.cos(phi), np.sin(phi), 0.0])
        edge = np.array([centre[0], centre[1], top]) + radius * radial
        for tilt in np.radians([0.0, 12.0, 25.0, 35.0, 50.0, 70.0]):
            closing = np.cos(tilt) * radial - np.sin(tilt) * UP
            approach = -np.cos(tilt) * UP - np.sin(tilt) * radial
            for depth in (0.008, 0.014):
                tcp = edge + depth * approach
                poses.append((approach, closing, tcp))
                prior.append(1.0 - 0.3 * tilt / np.radians(70.0))
    return _pack("rim", poses, prior, DOWN)


def handle_candidates(points: np.ndarray, table_height: float, hand: PandaHand) -> Candidates:
    """Across the handle of a cup, teapot or pitcher: the closing line square to the handle's plane,
    at heights along the handle, approached towards the body horizontally or tilted down to vertical;
    contact normals judged on the handle's outline. No candidates when no handle is seen."""
    handle = find_handle(points)
    if handle is None:
        return _pack("handle", [], [], DOWN)
    h = handle.direction
    t = _cross(UP, h)
    H = handle.points
    z = H[:, 2]
    poses, prior = [], []
    z_lo, z_hi = float(z.min()), float(z.max())
    middle = 0.5 * (z_lo + z_hi)
    for z0 in np.linspace(z_lo + 0.25 * (z_hi - z_lo), z_hi - 0.1 * (z_hi - z_lo), 5):
        slab = H[np.abs(z - z0) < 0.006]
        if len(slab) < 3:
            continue
        reach = (slab[:, :2] - handle.axis.centre) @ h[:2]
        # the handle's outer grip: its farthest points from the body at this height
        outer = slab[reach >= reach.max() - 0.008]
        tcp0 = outer.mean(axis=0)
        for tilt in np.radians([0.0, 30.0, 60.0, 90.0]):
            approach = -np.cos(tilt) * h - np.sin(tilt) * UP
            for depth in (0.0, 0.006):
                for sign in (1.0, -1.0):
                    poses.append((approach, sign * t, tcp0 + depth * approach))
                    prior.append(1.0 - 0.3 * abs(z0 - middle) / max(z_hi - z_lo, 1e-3) - 0.1 * tilt)
    # the handle is a tube square to the closing line and to every approach here (all lie in the
    # handle's plane): its contacts are the sides of its outline seen along the approach. Its surface
    # normals (a 1 cm tube on 3 mm voxels, seen from one side) are too noisy to judge by.
    return _pack("handle", poses, prior, -h, silhouette=True)


def side_candidates(
    points: np.ndarray,
    normals: np.ndarray,
    table_height: float,
    hand: PandaHand,
    *,
    seed: int = 0,
    samples: int = 120,
    max_pairs: int = 60,
    num_threads: int = 1,
) -> Candidates:
    """Across a body (a can's, a box's): antipodal contact pairs sampled on the cloud (C++), each
    approached from above, at 45 deg and from the side, and backed off 0 or 2 cm from the pair's
    middle."""
    pairs = sample_antipodal_pairs(
        points, normals, samples=samples, max_width=hand.opening - 0.006, seed=seed, num_threads=num_threads
    )
    if len(pairs) > max_pairs:
        pairs = pairs[np.linspace(0, len(pairs) - 1, max_pairs).astype(int)]
    poses, prior = [], []
    for i, j in pairs:
        closing = points[j] - points[i]
        closing /= np.linalg.norm(closing)
        middle = 0.5 * (points[i] + points[j])
        down = DOWN - np.dot(DOWN, closing) * closing
        if np.linalg.norm(down) < 0.2:  # a vertical closing line: approach horizontally
            down = _cross(closing, np.array([1.0, 0.0, 0.0]))
        down /= np.linalg.norm(down)
        for turn in np.radians([0.0, 45.0, -45.0, 90.0, -90.0]):
            approach = _rotate(down, closing, turn)
            if approach[2] > 0.1:  # never from below the object
                continue
            for back in (0.0, 0.02):
                poses.append((approach, closing, middle - back * approach))
                prior.append(1.0 - 0.2 * abs(turn) / (np.pi / 2))
    return _pack("side", poses, prior, DOWN)


def outline_candidates(
    points: np.ndarray, table_height: float, hand: PandaHand, *, turns: int = 12
) -> Candidates:
    """Top-down across an upright body with vertical walls (a can, a box, a prism): the closing line
    through the footprint's middle in ``turns`` directions over half a turn (and along the footprint's
    principal axes), the pads at the top edge, where the outline seen from above holds both contacts
    even when the far wall was not seen; contact normals are judged on that outline, and the near
    wall's (the one seen) on its surface too."""
    z = points[:, 2]
    top = float(np.percentile(z, 99.5))
    rim = points[z >= top - 0.01]
    if len(rim) < 8:
        return _pack("side", [], [], DOWN, silhouette=True)
    centre, u, v = long_axis(rim)
    directions = [np.array([np.cos(a), np.sin(a), 0.0]) for a in np.linspace(0, np.pi, turns, endpoint=False)]
    directions += [np.array([u[0], u[1], 0.0]), np.array([v[0], v[1], 0.0])]
    poses, prior = [], []
    for closing in directions:
        for depth in (0.004, 0.009):
            tcp = np.array([centre[0], centre[1], top - depth])
            if tcp[2] - hand.fingertip_z < table_height + 0.002:
                continue
            poses.append((DOWN, closing, tcp))
            prior.append(0.8)
    # the far contact is the top's outline: the wall below it may stand out a little (a can's rim is
    # set in by 2-3.5 mm), so the width keeps 1 cm below the opening
    return _pack("side", poses, prior, DOWN, silhouette=True, width_margin=0.01)

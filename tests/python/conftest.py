"""Shared fixtures: small seeded clouds and rendered registration cases (cached per session)."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def yaw_cases():
    """Upright objects moved by a yaw and a shift (the rearrangement setting): asymmetric real meshes."""
    from sgbot.sim.synthetic import make_cases

    return make_cases(2, meshes=["duck", "bunny", "mug"], rotation="yaw", seed=7, width=320, height=240)


@pytest.fixture(scope="session")
def any_cases():
    """Arbitrary 3-D rotations."""
    from sgbot.sim.synthetic import make_cases

    return make_cases(2, meshes=["duck", "bunny"], rotation="any", seed=3, width=320, height=240)

"""Shared fixtures: small seeded clouds, rendered registration cases (cached per session), the object
library and two table cameras of the simulated-table tests, and one torch thread for the tiny models."""

from __future__ import annotations

import numpy as np
import pytest

from sgbot.base.threads import torch_threads
from sgbot.sim.camera import table_cameras
from sgbot.sim.objects import ObjectLibrary
from sgbot.sim.synthetic import make_cases


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def yaw_cases():
    """Upright objects moved by a yaw and a shift (the rearrangement setting): asymmetric real meshes."""
    return make_cases(2, meshes=["duck", "bunny", "mug"], rotation="yaw", seed=7, width=320, height=240)


@pytest.fixture(scope="session")
def any_cases():
    """Arbitrary 3-D rotations."""
    return make_cases(2, meshes=["duck", "bunny"], rotation="any", seed=3, width=320, height=240)


@pytest.fixture(scope="session")
def library():
    """Four seeded instances per class (the simulated-table tests' objects)."""
    return ObjectLibrary(4)


@pytest.fixture(scope="session")
def cameras():
    """Two seeded 320 x 240 views of the table (a module may define its own, e.g. at 640 x 480)."""
    return table_cameras(np.random.default_rng(5), views=2, width=320, height=240)


@pytest.fixture
def one_torch_thread():
    """Tiny models run fastest on one thread (and do not fight other processes for cores); the
    previous count comes back after the test.  Use with ``pytest.mark.usefixtures``."""
    with torch_threads(1):
        yield

"""Shared fixtures: small seeded clouds, rendered registration cases (cached per session), the object
library and two table cameras of the simulated-table tests, one torch thread for the tiny models, and a
tiny dataset with a tiny learned segmenter trained on it."""

from __future__ import annotations

from types import SimpleNamespace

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


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    """``sgbot dataset generate --scenes 4 --test 1 --width 160 --height 120`` (3 train scenes, 12
    frames): the learned segmenter's tests (a module may define its own)."""
    from sgbot.data import generate_dataset, load_records
    from sgbot.data.generate import GenerationConfig

    root = tmp_path_factory.mktemp("learned") / "data"
    config = GenerationConfig(
        scenes=4, test=1, width=160, height=120, instances=2, points=500, settle_steps=300
    )
    generate_dataset(root, config, progress=False)
    train, manifest = load_records(root, "train")
    test, _ = load_records(root, "test")
    return SimpleNamespace(root=root, train=list(train), test=list(test), manifest=manifest)


@pytest.fixture(scope="session")
def tiny_weights(tiny_data, tmp_path_factory):
    """A tiny learned segmenter (both passes) trained on ``tiny_data`` for 3 epochs."""
    import torch  # the tests of the compiled core alone need no torch

    from sgbot.observe.learned.config import tiny_recipe
    from sgbot.observe.learned.train import train_segmenter

    out = tmp_path_factory.mktemp("weights") / "tiny.pt"
    with torch.random.fork_rng():
        summary = train_segmenter(tiny_data.train, out, recipe=tiny_recipe(epochs=3), threads=1, log=None)
    return SimpleNamespace(path=out, summary=summary)

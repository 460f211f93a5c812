"""The shipped weights (``sgbot/weights``) load and imagine a valid goal scene for a fixed graph.

Skipped, with the command that makes them, while the package ships no weights yet."""

from __future__ import annotations

import numpy as np
import pytest

from sgbot.imagine.imaginer import WEIGHT_FILES, Imaginer, shipped_weights_dir

_MISSING = [n for n in WEIGHT_FILES.values() if not (shipped_weights_dir() / n).is_file()]
pytestmark = [
    pytest.mark.skipif(
        bool(_MISSING),
        reason=f"no shipped weights yet ({', '.join(_MISSING)}); "
        "make them with `sgbot train all --data DATASET --install`",
    ),
    pytest.mark.usefixtures("one_torch_thread"),
]


def test_shipped_weights_imagine_a_fixed_graph():
    from test_imagine_imaginer import TABLE, _check_scene, _observation

    from sgbot.graph import SceneGraph, satisfied

    obs = _observation()
    g = SceneGraph(
        {0: "support_table", 1: "plate", 2: "fork", 3: "knife", 4: "cup"},
        [(2, "left", 1), (3, "right", 1), (4, "behind", 1)]
        + [(k, "lying on", 0) for k in (1, 2, 3)]
        + [(4, "standing on", 0)],
    )
    for dummy in (False, True):
        im = Imaginer(dummy=dummy, seed=0)
        gs = im.imagine(obs, g)
        _check_scene(gs, obs)
        rep = satisfied(g, gs.boxes(), table=TABLE)
        assert rep.accuracy >= 0.75, rep
        again = im.imagine(obs, g)
        for n in gs.objects:
            np.testing.assert_array_equal(again.objects[n].points, gs.objects[n].points)


def test_a_reconstruction_is_not_scored_from_an_inference_file(tmp_path):
    """The shipped A file holds the decoder only; scoring A_D(A_E(x)) with an untrained encoder
    would print a meaningless number, so the model-card evaluation says why it skips it."""
    import shutil

    from sgbot.imagine.imaginer import shipped_weights_dir
    from sgbot.imagine.train.measure import evaluate_shape

    shutil.copy(shipped_weights_dir() / "atlas_shape.pt", tmp_path / "atlas_shape.ckpt")
    said = []
    res = evaluate_shape(tmp_path, [], novel_per_class=0, seed=0, log=said.append)
    assert "skipped" in res and "decoder only" in said[0]

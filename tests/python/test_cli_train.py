"""``sgbot train ...`` on toy scenes with tiny sizes: the recipe runs, resumes, exports weights
that the Imaginer loads, and bad input exits 2 with a message."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sgbot.cli.main import main

FAST = [
    "--toy",
    "3",
    "--size",
    "tiny",
    "--atlas-epochs",
    "3",
    "--prior-epochs",
    "1",
    "--graph-epochs",
    "3",
    "--no-progress",
    "--threads",
    "1",
    "--workers",
    "1",
]


@pytest.fixture(autouse=True)
def _restore_threads():
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


def test_train_all_then_resume_and_load(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "all", "--out", str(out), *FAST]) == 0
    text = capsys.readouterr().out
    for stage in ("atlas", "prior", "graph", "dummy"):
        assert f"{stage}: " in text
    for name in ("atlas_shape.pt", "atlas_prior.pt", "graph.pt", "graph_dummy.pt", "recipe.json"):
        assert (out / "weights" / name).is_file()
    info = json.loads((out / "weights" / "recipe.json").read_text())
    assert info["recipe"]["shape"]["code_dim"] == 16 and set(info["files"]) >= {"graph.pt", "atlas_shape.pt"}
    assert all(f["bytes"] > 0 for f in info["files"].values())
    # a second run loads the complete checkpoints
    assert main(["train", "all", "--out", str(out), *FAST]) == 0
    assert capsys.readouterr().out.count("loaded (already complete)") == 4
    # the exported weights imagine a scene
    from sgbot.imagine.imaginer import Imaginer

    im = Imaginer(out / "weights", points_per_object=32)
    assert im.graph_model.config.use_prior and im.prior is not None
    assert Imaginer(out / "weights", dummy=True).prior is None
    # the evaluation runs on toy test scenes and writes eval.json
    assert (
        main(
            [
                "train",
                "evaluate",
                "--toy",
                "6",
                "--out",
                str(out),
                "--novel",
                "1",
                "--no-progress",
                "--threads",
                "1",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "| sgbot |" in text and "| dummy |" in text
    res = json.loads((out / "eval.json").read_text())
    assert res["test_scenes"] == 2 and res["shape"]["novel_instances"] == 12
    for name in ("sgbot", "dummy"):
        assert 0.0 <= res[name]["iou_mean"] <= 1.0 and 0.0 <= res[name]["constraint_accuracy"] <= 1.0
        assert res[name]["objects"] > 0 and res[name]["edges"] > 0


def test_bad_input_exits_2_with_a_message(tmp_path, capsys):
    assert main(["train", "graph", "--out", str(tmp_path / "empty"), *FAST]) == 2
    err = capsys.readouterr().err
    assert "atlas_shape.ckpt" in err and "sgbot train atlas" in err
    assert (
        main(["train", "all", "--epochs", "3", "--toy", "2", "--size", "tiny", "--out", str(tmp_path)]) == 2
    )
    assert "--atlas-epochs" in capsys.readouterr().err
    assert main(["train", "atlas", "--out", str(tmp_path)]) == 2
    assert "--data" in capsys.readouterr().err
    assert main(["train", "atlas", "--data", str(tmp_path / "nothing"), "--out", str(tmp_path)]) == 2
    assert "error:" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "nonsense"])


def test_two_workers_give_the_weights_of_one(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    assert main(["train", "all", "--out", str(one), *FAST]) == 0
    assert main(["train", "all", "--out", str(two), *FAST[:-1], "2"]) == 0  # --workers 2: worker processes
    for name in ("atlas_shape.pt", "atlas_prior.pt", "graph.pt", "graph_dummy.pt"):
        a = torch.load(one / "weights" / name, weights_only=True)["model"]
        b = torch.load(two / "weights" / name, weights_only=True)["model"]
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    """A 3-scene dataset written by the real generator (tiny images), read back with load_dataset."""
    from sgbot.data import GenerationConfig, generate_dataset

    root = tmp_path_factory.mktemp("tinyds")
    cfg = GenerationConfig(
        scenes=3,
        test=1,
        width=96,
        height=72,
        views=1,
        instances=2,
        points=500,
        settle_steps=300,
        min_objects=3,
        max_objects=5,
    )
    generate_dataset(root, cfg, workers=1, progress=False)
    return root


def test_train_evaluate_and_imagine_on_a_generated_dataset(tiny_dataset, tmp_path, capsys):
    import json as _json

    out = tmp_path / "models"
    assert (
        main(
            [
                "train",
                "all",
                "--data",
                str(tiny_dataset),
                "--out",
                str(out),
                "--size",
                "tiny",
                "--no-progress",
                "--threads",
                "1",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    info = _json.loads((out / "weights" / "recipe.json").read_text())
    assert info["summary"]["graph"]["scenes"] == 2  # the two training scenes
    assert (
        main(
            [
                "train",
                "evaluate",
                "--data",
                str(tiny_dataset),
                "--out",
                str(out),
                "--novel",
                "0",
                "--no-progress",
                "--threads",
                "1",
            ]
        )
        == 0
    )
    res = _json.loads((out / "eval.json").read_text())
    assert res["test_scenes"] == 1 and res["sgbot"]["objects"] >= 1
    # the repair never breaks more edges than the network's raw layout
    for name in ("sgbot", "dummy"):
        assert res[name]["constraint_accuracy"] >= res[f"{name}-raw"]["constraint_accuracy"]
    capsys.readouterr()
    manifest = _json.loads((tiny_dataset / "manifest.json").read_text())
    test_id = manifest["splits"]["test"][0]
    dest = tmp_path / "imagined"
    assert (
        main(
            [
                "imagine",
                "--data",
                str(tiny_dataset),
                "--scene",
                test_id,
                "--weights",
                str(out / "weights"),
                "--out",
                str(dest),
                "--points",
                "64",
            ]
        )
        == 0
    )
    goal = _json.loads((dest / "goal.json").read_text())
    assert goal["source"] == "sgbot" and goal["objects"]
    with np.load(dest / "points.npz") as z:
        assert sorted(z.files) == sorted(f"node_{n}" for n in goal["objects"])
        assert all(z[k].shape[1] == 3 for k in z.files)
    assert (dest / "topdown.png").stat().st_size > 1000 and (dest / "perspective.png").stat().st_size > 1000
    # a scene folder works too; a bad one exits 2
    assert (
        main(
            [
                "imagine",
                "--scene",
                str(tiny_dataset / "scenes" / test_id),
                "--weights",
                str(out / "weights"),
                "--out",
                str(tmp_path / "i2"),
                "--dummy",
                "--points",
                "64",
            ]
        )
        == 0
    )
    assert main(["imagine", "--scene", str(tmp_path), "--out", str(tmp_path / "i3")]) == 2
    assert "scene.json" in capsys.readouterr().err

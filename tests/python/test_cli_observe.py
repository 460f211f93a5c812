"""`sgbot observe` from files: the written observation, the table frame, and bad input as exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sgbot.cli.main import main
from sgbot.data.generate import GenerationConfig, generate_scene
from sgbot.scene.table import DEFAULT_TABLE
from sgbot.sim.camera import add_noise, look_at
from sgbot.sim.scene import Scene

cv2 = pytest.importorskip("cv2")


def _write_frame(folder, frame, *, pose=False):
    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "rgb.png"), frame.rgb[:, :, ::-1])
    cv2.imwrite(str(folder / "depth.png"), np.round(frame.depth * 1000).astype(np.uint16))
    K = frame.K
    (folder / "K.json").write_text(json.dumps({"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}))
    if pose:
        (folder / "T.json").write_text(json.dumps({"T_world_camera": frame.T_world_camera.tolist()}))
    return folder


@pytest.fixture(scope="module")
def scene_frame():
    config = GenerationConfig(
        seed=11,
        scenes=2,
        test=0,
        width=160,
        height=120,
        min_objects=4,
        max_objects=5,
        instances=4,
        points=512,
    )
    generated = generate_scene(config, 0)
    scene = Scene(DEFAULT_TABLE)
    try:
        for node, model in sorted(generated.objects.items()):
            scene.add(model, generated.initial.poses[node], node=node)
        cam = look_at(np.zeros(3), 1.3, -90, 68, width=320, height=240, fov_y=50.0)
        frame = add_noise(scene.render(cam), np.random.default_rng(0))
    finally:
        scene.close()
    return generated, frame


def _args(d, *extra):
    return [
        "observe",
        "--rgb",
        str(d / "rgb.png"),
        "--depth",
        str(d / "depth.png"),
        "--intrinsics",
        str(d / "K.json"),
        *extra,
    ]


def test_observe_from_files_finds_the_table_and_the_objects(scene_frame, tmp_path, capsys):
    generated, frame = scene_frame
    d = _write_frame(tmp_path / "in", frame)
    out = tmp_path / "out"
    code = main(_args(d, "--segmenter", "geometric", "--out", str(out)))
    assert code == 0, capsys.readouterr()
    doc = json.loads((out / "observation.json").read_text())
    assert doc["table"]["frame"] == "table"
    assert abs(doc["table"]["length"] - 1.0) < 0.02 and abs(doc["table"]["width"] - 0.8) < 0.02
    visible = [n for n in generated.objects if np.count_nonzero(frame.seg == n + 1) >= 50]
    assert abs(len(doc["objects"]) - len(visible)) <= 1
    points = np.load(out / "observation.npz")
    for o in doc["objects"]:
        assert set(o) >= {"node", "cls", "confidence", "box", "n_points"}
        assert points[f"node_{o['node']}"].shape == (o["n_points"], 3)
        assert 0.0 <= o["confidence"] <= 1.0 and len(o["box"]) == 7
    # the boxes are where the objects are, in the table frame (here the world's)
    truth = [generated.initial.boxes[n][3:5] for n in visible]
    for o in doc["objects"]:
        assert min(np.linalg.norm(np.array(o["box"][3:5]) - t) for t in truth) < 0.03
    for name in ("overlay.png", "goal_graph.png", "goal_graph.json"):
        assert (out / name).stat().st_size > 0
    overlay = cv2.imread(str(out / "overlay.png"))
    assert overlay.shape[:2] == frame.rgb.shape[:2]


def test_observe_with_a_given_pose_keeps_the_world_frame(scene_frame, tmp_path):
    _, frame = scene_frame
    d = _write_frame(tmp_path / "in", frame, pose=True)
    out = tmp_path / "out"
    assert (
        main([*_args(d, "--extrinsics", str(d / "T.json")), "--segmenter", "geometric", "--out", str(out)])
        == 0
    )
    doc = json.loads((out / "observation.json").read_text())
    assert doc["table"]["frame"] == "given" and abs(doc["table"]["height"]) < 0.005


def test_an_empty_table_is_a_result_not_an_error(tmp_path):
    scene = Scene(DEFAULT_TABLE)
    try:
        frame = add_noise(
            scene.render(look_at(np.zeros(3), 1.3, -90, 68, width=160, height=120)), np.random.default_rng(1)
        )
    finally:
        scene.close()
    d = _write_frame(tmp_path / "in", frame)
    assert main(_args(d, "--segmenter", "geometric", "--out", str(tmp_path / "out"))) == 1
    assert json.loads((tmp_path / "out" / "observation.json").read_text())["objects"] == []


def test_bad_input_is_exit_2_naming_the_file(scene_frame, tmp_path, capsys):
    _, frame = scene_frame
    d = _write_frame(tmp_path / "in", frame)
    cv2.imwrite(str(d / "small.png"), np.ones((10, 10), np.uint16))
    cases = [
        (["--depth", str(d / "small.png")], "small.png"),
        (["--intrinsics", str(d / "missing.json")], "missing.json"),
        (["--extrinsics", str(d / "K.json")], "K.json"),
    ]
    for change, needle in cases:
        argv = _args(d)
        flag = change[0]
        if flag in argv:
            argv[argv.index(flag) + 1] = change[1]
        else:
            argv += change
        assert main([*argv, "--segmenter", "geometric", "--out", str(tmp_path / "o")]) == 2
        assert needle in capsys.readouterr().err

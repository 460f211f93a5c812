"""Frames from files (sgbot.observe.files): formats, round trips and one clear error per bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")


@pytest.fixture
def frame_files(tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(24, 32, 3), dtype=np.uint8)
    depth_mm = rng.integers(300, 1500, size=(24, 32)).astype(np.uint16)
    depth_mm[0, :5] = 0  # no depth
    cv2.imwrite(str(tmp_path / "rgb.png"), rgb[:, :, ::-1])
    cv2.imwrite(str(tmp_path / "depth.png"), depth_mm)
    (tmp_path / "K.json").write_text(json.dumps({"K": [[40.0, 0, 16.0], [0, 40.0, 12.0], [0, 0, 1]]}))
    T = np.eye(4)
    T[:3, 3] = [0.1, -0.5, 0.6]
    (tmp_path / "T.json").write_text(json.dumps({"T_world_camera": T.tolist()}))
    return tmp_path, rgb, depth_mm, T


def test_load_frame_round_trips_png_and_json(frame_files):
    from sgbot.observe.files import load_frame

    d, rgb, depth_mm, T = frame_files
    f = load_frame(d / "rgb.png", d / "depth.png", d / "K.json", d / "T.json")
    assert np.array_equal(f.rgb, rgb)
    assert f.depth.dtype == np.float32
    assert np.allclose(f.depth, depth_mm * 0.001, atol=1e-6)
    assert f.depth[0, 0] == 0
    assert np.allclose(f.T_world_camera, T)
    assert f.K[0, 0] == 40.0 and f.K[1, 2] == 12.0
    g = load_frame(d / "rgb.png", d / "depth.png", d / "K.json", depth_scale=0.002)
    assert g.T_world_camera is None and np.allclose(g.depth, depth_mm * 0.002, atol=1e-6)


def test_depth_formats_npy_and_exr(frame_files):
    from sgbot.data.exr import encode_exr
    from sgbot.observe.files import read_depth

    d, _, depth_mm, _ = frame_files
    metres = depth_mm.astype(np.float32) / 1000
    metres[1, 1] = np.nan
    np.save(d / "m.npy", metres)
    np.save(d / "mm.npy", depth_mm.astype(np.int32))
    (d / "z.exr").write_bytes(encode_exr({"Z": metres}))
    a, b, c = read_depth(d / "m.npy"), read_depth(d / "mm.npy"), read_depth(d / "z.exr")
    assert a[1, 1] == 0 and c[1, 1] == 0  # NaN means no depth
    assert b[1, 1] > 0  # the integer file keeps the pixel the NaN took from the float one
    assert np.allclose(np.where(a > 0, a, b), b, atol=1e-6)
    assert np.allclose(a, c, atol=1e-6)


def test_intrinsics_both_forms_and_bad_ones(tmp_path):
    from sgbot.observe.files import read_intrinsics

    (tmp_path / "a.json").write_text(json.dumps({"fx": 500, "fy": 501, "cx": 320, "cy": 240}))
    K = read_intrinsics(tmp_path / "a.json")
    assert K.tolist() == [[500, 0, 320], [0, 501, 240], [0, 0, 1]]
    cases = {
        "missing.json": None,
        "bad.json": "{not json",
        "keys.json": json.dumps({"f": 1}),
        "shape.json": json.dumps({"K": [[1, 0], [0, 1]]}),
        "skew.json": json.dumps({"K": [[500, 3, 320], [0, 500, 240], [0, 0, 1]]}),
        "negative.json": json.dumps({"fx": -5, "fy": 5, "cx": 1, "cy": 1}),
    }
    for name, text in cases.items():
        if text is not None:
            (tmp_path / name).write_text(text)
        with pytest.raises(ValueError, match="intrinsics") as err:
            read_intrinsics(tmp_path / name)
        assert name in str(err.value)


def test_bad_frames_give_one_clear_error(frame_files):
    from sgbot.observe.files import load_frame, make_frame, read_extrinsics

    d, rgb, depth_mm, _ = frame_files
    cv2.imwrite(str(d / "small.png"), depth_mm[:10, :10])
    with pytest.raises(ValueError, match="same size"):
        load_frame(d / "rgb.png", d / "small.png", d / "K.json")
    cv2.imwrite(str(d / "zero.png"), np.zeros_like(depth_mm))
    with pytest.raises(ValueError, match="no valid depth"):
        load_frame(d / "rgb.png", d / "zero.png", d / "K.json")
    with pytest.raises(ValueError, match="no valid depth"):
        make_frame(rgb, np.full(depth_mm.shape, np.nan), [[40.0, 0, 16.0], [0, 40.0, 12.0], [0, 0, 1]])
    with pytest.raises(ValueError, match="rgb: .*not a file"):
        load_frame(d / "nope.png", d / "depth.png", d / "K.json")
    (d / "T_bad.json").write_text(json.dumps({"T_world_camera": np.diag([1, 1, -1, 1]).tolist()}))
    with pytest.raises(ValueError, match="reflection"):
        read_extrinsics(d / "T_bad.json")
    (d / "T_scaled.json").write_text(json.dumps({"T_world_camera": np.diag([2, 2, 2, 1]).tolist()}))
    with pytest.raises(ValueError, match="rigid"):
        read_extrinsics(d / "T_scaled.json")
    (d / "notimage.png").write_text("hello")
    with pytest.raises(ValueError, match="not an image"):
        load_frame(d / "notimage.png", d / "depth.png", d / "K.json")
    K_out = np.array([[40.0, 0, 100.0], [0, 40.0, 12.0], [0, 0, 1]])
    with pytest.raises(ValueError, match="principal point"):
        make_frame(rgb, depth_mm / 1000.0, K_out)

"""The loader of the authors' released layout, on the hand-made fixture in tests/data/authors_layout
(written by make_fixture.py there to the layout of their dataset.md and the conventions of their code)."""

import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from sgbot.data import load_dataset
from sgbot.data.authors import AuthorsDataset
from sgbot.data.authors_files import parse_scene_name, safe_unpickle
from sgbot.data.exr import decode_exr, encode_exr, read_exr
from sgbot.sim.camera import Frame

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "authors_layout"
SCENE = "tab01_0001_2_scene-X-bowl-X"


@pytest.fixture(scope="module")
def ds():
    return load_dataset(FIXTURE)


def test_scene_names_parse():
    p = parse_scene_name("faa5d5ba_0124_5_scene-X-bowl-cup_mid")
    assert p["state"] == "mid" and p["num_objects"] == 5 and p["tag"] == "scene-X-bowl-cup"
    p = parse_scene_name("7b4a_0007_5_scene-X-bowl-X_type-X-in-X_goal")
    assert p["state"] == "goal" and p["prefix"] == "7b4a_0007_5_scene-X-bowl-X"
    assert parse_scene_name("7b4a_0007_5_scene-X-bowl-X")["state"] == "initial"
    assert parse_scene_name("not a scene") is None


def test_layout_loads_into_the_records(ds):
    assert isinstance(ds, AuthorsDataset)
    assert ds.scene_ids() == [SCENE] and ds.scene_ids("train") == [SCENE] and ds.scene_ids("test") == []
    rec = ds.scene(SCENE)
    assert rec.tag == "scene-X-bowl-X" and rec.split == "train" and rec.goal_source == "authors"
    assert rec.classes == {1: "tablespoon", 2: "bowl"}  # nodes in global-id order (5, 17); the table is 0
    assert rec.objects[2].info["global_id"] == 17
    assert len(rec.initial.views) == 2 and len(rec.goal.views) == 1
    g = rec.initial.graph
    assert sorted(g.node_ids) == [0, 1, 2]
    assert g.has_edge(1, "right", 2) and g.has_edge(2, "standing on", 0) and g.has_edge(1, "lying on", 0)
    assert rec.goal_spec.has_edge(1, "front", 2) and rec.goal_spec.has_edge(1, "close by", 2)
    assert all(rec.initial.on_table.values()) and all(rec.goal.on_table.values())


def test_poses_remove_the_scale_and_move_to_the_box_centre(ds):
    truth = json.loads((FIXTURE / "truth.json").read_text())
    rec = ds.scene(SCENE)
    for state, name in (("initial", rec.initial), ("goal", rec.goal)):
        for node, cls in ((1, "tablespoon"), (2, "bowl")):
            T = name.poses[node]
            M = np.asarray(truth["mesh_frame_poses"][state][cls])
            np.testing.assert_allclose(T[:3, :3], M[:3, :3], atol=1e-9)  # rigid: the 0.5 scale is gone
            obj = rec.objects[node]
            world = obj.points @ T[:3, :3].T + T[:3, 3]
            p6 = name.param6[node]
            lo, hi = p6[3:] - p6[:3] / 2, p6[3:] + p6[:3] / 2
            assert np.all(world >= lo - 1e-5) and np.all(
                world <= hi + 1e-5
            )  # the cloud lies in the authors' box
            np.testing.assert_allclose(world.min(0), lo, atol=3e-3)
            assert abs(name.boxes[node][6] - math.atan2(M[1, 0], M[0, 0])) < 1e-6
    assert rec.objects[2].points.shape == (5625, 3)
    np.testing.assert_allclose(rec.objects[1].size, [0.17, 0.035, 0.01], atol=1e-6)


def test_views_back_project_onto_their_objects(ds):
    """Depth + K + T_world_camera (GL camera flipped to OpenCV) put each masked pixel inside
    the object's box: the camera conventions are read right."""
    rec = ds.scene(SCENE)
    for st in (rec.initial, rec.goal):
        for v in st.views:
            f = v.frame()
            assert isinstance(f, Frame) and f.rgb.shape == (24, 32, 3) and f.depth.dtype == np.float32
            assert f.seg.dtype == np.int32
            for node in (1, 2):
                vv, uu = np.nonzero(f.seg == node + 1)
                assert len(uu) > 0, (st.name, v.index, node)
                z = f.depth[vv, uu].astype(np.float64)
                X = v.T_world_camera @ np.vstack(
                    [np.linalg.inv(v.K) @ np.stack([uu, vv, np.ones_like(uu)]) * z, np.ones(len(z))]
                )
                p6 = st.param6[node]
                inside = np.all(np.abs(X[:3].T - p6[3:]) <= p6[:3] / 2 + 1e-3, axis=1)
                assert inside.mean() > 0.9, (st.name, v.index, node, inside.mean())
            table = f.seg == 1
            assert table.any()


def test_exr_codec_matches_the_fixture_and_round_trips(tmp_path):
    chans = read_exr(FIXTURE / "raw" / "tab01" / f"{SCENE}_view-1_seg.exr")
    assert set(chans) >= {"R"} and chans["R"].shape == (24, 32)
    assert set(np.unique(chans["R"]).tolist()) <= {0.0, 3.0, 6.0, 13.0}
    rng = np.random.default_rng(0)
    for comp in ("none", "zips", "zip"):
        c = {
            "R": rng.random((17, 5)).astype(np.float32),
            "Y": rng.random((17, 5)).astype(np.float16),
            "id": rng.integers(0, 99, (17, 5)).astype(np.uint32),
        }
        back = decode_exr(encode_exr(c, compression=comp))
        assert all(np.array_equal(back[k], c[k]) and back[k].dtype == c[k].dtype for k in c)
    with pytest.raises(ValueError, match="not an OpenEXR"):
        decode_exr(b"\x89PNG....")


def test_depth_pickles_may_hold_only_arrays(tmp_path):
    ok = tmp_path / "d.pkl"
    ok.write_bytes(pickle.dumps(np.ones((2, 3), dtype=np.float32)))
    assert safe_unpickle(ok).shape == (2, 3)

    class Evil:
        def __reduce__(self):
            return (print, ("owned",))

    bad = tmp_path / "evil.pkl"
    bad.write_bytes(pickle.dumps(Evil()))
    with pytest.raises(ValueError, match="refusing"):
        safe_unpickle(bad)


def test_bad_layouts_give_clear_errors(tmp_path, ds):
    (tmp_path / "raw").mkdir()
    with pytest.raises(ValueError, match="no scene"):
        load_dataset(tmp_path)
    with pytest.raises(ValueError, match="scene_id"):
        ds.scene("tab01_0009_2_scene-X-X-X")

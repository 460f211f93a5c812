"""Scene generation: determinism, pairing rules, goal layouts that realise their goal graphs,
labels that follow the authors' relation tests, and clear errors for bad settings."""

import math

import numpy as np
import pytest

from sgbot.base import vocab
from sgbot.data.generate import GenerationConfig, generate_scene, split_of
from sgbot.data.sampling import sample_classes
from sgbot.data.writer import encode_scene
from sgbot.sim.objects import ObjectLibrary

CFG = GenerationConfig(seed=11, scenes=40, test=5, width=64, height=48, views=1, instances=6, points=64)
SCENES = (0, 1, 2, 3, 4, 5)


@pytest.fixture(scope="module")
def scenes():
    lib = ObjectLibrary(CFG.instances)
    return [generate_scene(CFG, i, library=lib) for i in SCENES]


def test_same_seed_same_bytes_and_no_state_between_scenes(scenes):
    # scene 3 made alone in a fresh library equals scene 3 made after scenes 0-2 in one library
    again = generate_scene(CFG, 3, library=ObjectLibrary(CFG.instances))
    a, b = encode_scene(scenes[3], points=CFG.points), encode_scene(again, points=CFG.points)
    assert sorted(a) == sorted(b)
    assert all(a[k] == b[k] for k in a)
    other = generate_scene(GenerationConfig(**{**CFG.to_dict(), "table": CFG.table, "seed": 12}), 3)
    assert (
        encode_scene(other, points=CFG.points)[f"scenes/{other.scene_id}/scene.json"]
        != a[f"scenes/{other.scene_id}/scene.json"]
    )


def test_pairing_rules_and_counts():
    rng = np.random.default_rng(0)
    for _ in range(300):
        classes, tag = sample_classes(rng, 3, 8)
        assert 3 <= len(classes) <= 8
        assert classes.count("obstacle") <= 2
        if "plate" in classes:
            assert "fork" in classes and "knife" in classes
        if "tablespoon" in classes:
            assert "bowl" in classes
        if "teaspoon" in classes:
            assert "cup" in classes
        assert tag.startswith("scene-") and len(tag.split("-")) == 4
        assert any(g in classes for g in ("plate", "bowl", "cup"))


def test_split_sizes_are_seeded():
    s = split_of(CFG)
    assert sum(v == "test" for v in s.values()) == CFG.test and len(s) == CFG.scenes
    assert split_of(CFG) == s


def test_goal_layouts_satisfy_their_goal_graph(scenes):
    for g in scenes:
        spec, labels = g.goal_spec, g.goal.graph
        assert g.goal_spec.meta.get("source") in ("commonsense", "variant")
        missing = [
            str(e)
            for e in spec.edges
            if e.name != "none" and not labels.has_edge(e.subject, e.relation, e.object)
        ]
        assert not missing, (g.scene_id, missing)
        for n, cls in g.classes.items():
            if n == 0:
                continue
            if cls == vocab.OBSTACLE_CLASS:  # obstacles leave the table and the goal graph
                assert n not in spec and not g.goal.on_table[n]
            else:
                assert n in spec and g.goal.on_table[n], (g.scene_id, n, cls)
        # the anchor keeps its initial pose (unless the report says it was pulled inwards)
        anchor = spec.meta.get("anchor")
        if anchor is not None and g.report["anchor_moved"] == 0.0:
            a0, a1 = g.initial.boxes[anchor], g.goal.boxes[anchor]
            assert math.hypot(a0[3] - a1[3], a0[4] - a1[4]) < 0.02, g.scene_id


def test_initial_states_rest_on_the_table_with_every_object(scenes):
    for g in scenes:
        assert all(g.initial.on_table.values()), g.scene_id
        assert sorted(g.initial.graph.node_ids) == sorted([0, *g.objects])
        assert 3 <= len(g.objects) <= 8


def _aabb(box):
    l, w, h, cx, cy, cz, yaw = box
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return l * c + w * s, w * c + l * s, cx, cy, cz


def _expected(a, b):
    """The authors' relation tests (sgbot.graph.relations), written out on the world axis-aligned boxes."""
    La, Wa, xa, ya, za = _aabb(a)
    Lb, Wb, xb, yb, zb = _aabb(b)
    out = set()
    if xa < xb - Lb / 2:
        out.add("left")
    if xa > xb + Lb / 2:
        out.add("right")
    if ya < yb - Wb / 2:
        out.add("front")
    if ya > yb + Wb / 2:
        out.add("behind")
    if math.dist((xa, ya, za), (xb, yb, zb)) <= math.hypot(Lb, Wb) / 2 + 0.05:
        out.add("close by")
    return out


def test_labels_match_the_relation_tests(scenes):
    checked = 0
    for g in scenes:
        for st in (g.initial, g.goal):
            nodes = [n for n in st.graph.node_ids if n != 0]
            for a in nodes:
                for b in nodes:
                    if a == b:
                        continue
                    got = {e.name for e in st.graph.edges_between(a, b, both_directions=False)}
                    got &= {"left", "right", "front", "behind", "close by"}
                    assert got == _expected(st.boxes[a], st.boxes[b]), (g.scene_id, st is g.goal, a, b)
                    checked += 1
            for n in nodes:  # every object on the table stands or lies on it
                sup = {e.name for e in st.graph.edges_between(n, 0, both_directions=False)}
                assert sup & {"standing on", "lying on"}, (g.scene_id, n)
    assert checked > 100


def test_boxes_poses_and_param6_agree(scenes):
    for g in scenes:
        for st in (g.initial, g.goal):
            for n, T in st.poses.items():
                model = g.objects[n]
                v = model.mesh.vertices @ T[:3, :3].T + T[:3, 3]
                p6 = st.param6[n]
                np.testing.assert_allclose(p6[:3], v.max(0) - v.min(0), atol=1e-9)
                b = st.boxes[n]
                L, W, cx, cy, cz = _aabb(b)
                assert L >= p6[0] - 1e-6 and W >= p6[1] - 1e-6  # the mesh lies inside its yawed box
                if st.on_table[n]:
                    np.testing.assert_allclose(np.sort(b[:3]), np.sort(model.size), atol=0.01)


def test_frames_have_the_configured_shape_and_ids(scenes):
    g = scenes[0]
    for st in (g.initial, g.goal):
        assert len(st.frames) == CFG.views
        f = st.frames[0]
        assert f.rgb.shape == (48, 64, 3) and f.depth.shape == (48, 64) and f.seg.shape == (48, 64)
        ids = set(np.unique(f.seg).tolist())
        assert ids <= {0, 1, *(n + 1 for n in g.objects)}
        assert 1 in ids  # the table is seen


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"scenes": -1}, "scenes"),
        ({"scenes": 3, "test": -2}, "test"),
        ({"scenes": 3, "test": 4}, "test"),
        ({"width": 0}, "width"),
        ({"min_objects": 5, "max_objects": 4}, "min_objects"),
        ({"commonsense_fraction": 1.5}, "commonsense_fraction"),
        ({"depth_sigma": -0.1}, "depth_sigma"),
        ({"views": 0}, "views"),
        ({"instances": 0}, "instances"),
        ({"seed": -3}, "seed"),
    ],
)
def test_bad_settings_name_the_setting(kwargs, word):
    with pytest.raises(ValueError, match=word):
        GenerationConfig(**{"scenes": 10, "test": 1, **kwargs})


def test_bad_index_and_unknown_config_keys():
    with pytest.raises(ValueError, match="index"):
        generate_scene(CFG, CFG.scenes)
    with pytest.raises(ValueError, match="unknown keys"):
        GenerationConfig.from_dict({"scenes": 3, "test": 1, "colour": "red"})
    assert GenerationConfig.from_dict(CFG.to_dict()) == CFG

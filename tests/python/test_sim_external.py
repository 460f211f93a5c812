"""External meshes through a manifest, tested with OBJ files the library exports."""

import json

import numpy as np
import pytest

from sgbot.sim.external import load_external_model, load_manifest, vhacd_pieces
from sgbot.sim.meshes import write_obj
from sgbot.sim.objects import ObjectLibrary, make_object
from sgbot.sim.scene import Scene

RES = 10_000  # the smallest V-HACD resolution: fast


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("external")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SGBOT_CACHE", str(tmp_path / "cache"))  # V-HACD runs once for the module
        yield _export(tmp_path)


def _export(tmp_path):
    models = {"cup": make_object("cup", 4), "box": make_object("box", 1), "plate": make_object("plate", 2)}
    folder = tmp_path / "meshes"
    for name, m in models.items():
        # millimetres, moved off-centre: the loader must scale and re-centre
        write_obj(folder / f"{name}.obj", m.mesh.scaled(1000.0).translated([10.0, -5.0, 40.0]))
    manifest = {
        "objects": [
            {"class": "cup", "mesh": "meshes/cup.obj", "scale": 0.001, "colour": "#3498db", "name": "My Mug"},
            {"class": "box", "mesh": "meshes/box.obj", "scale": [0.001, 0.001, 0.001], "collision": "hull"},
            # shallow plates are slow for V-HACD (about a minute) and nearly convex: a hull suits them
            {
                "class": "plate",
                "mesh": "meshes/plate.obj",
                "scale": 0.001,
                "colour": [0.9, 0.9, 0.85],
                "mass": 0.4,
                "collision": "hull",
            },
        ]
    }
    path = tmp_path / "objects.json"
    path.write_text(json.dumps(manifest))
    return path, models


def test_manifest_loads_scaled_centred_models(exported):
    path, models = exported
    loaded = load_manifest(path, resolution=RES)
    assert [m.key for m in loaded] == ["ext_my_mug", "ext_box", "ext_plate"]
    for m, ref in zip(loaded, models.values()):
        assert m.cls == ref.cls and m.index == -1 and m.source.endswith(".obj")
        np.testing.assert_allclose(m.size, ref.size, atol=2e-6)  # OBJ keeps 6 decimals of millimetres
        b = m.mesh.bounds
        np.testing.assert_allclose((b[0] + b[1]) / 2, 0.0, atol=1e-9)
    cup, box, plate = loaded
    assert cup.colour[:3] == pytest.approx((0x34 / 255, 0x98 / 255, 0xDB / 255))
    assert cup.collision_file is not None and len(cup.collision) >= 2  # V-HACD split the concave cup
    assert box.collision_file is None and len(box.collision) == 1 and plate.collision_file is None
    assert plate.physics.mass == 0.4 and plate.physics.lateral_friction == 0.7


def test_vhacd_is_cached_and_deterministic(tmp_path):
    mesh = make_object("cup", 4).mesh
    a, path_a = vhacd_pieces(mesh, resolution=RES, cache=tmp_path / "c1")
    b, path_b = vhacd_pieces(mesh, resolution=RES, cache=tmp_path / "c2")
    assert path_a.read_bytes() == path_b.read_bytes()
    stamp = path_a.stat().st_mtime_ns
    again, _ = vhacd_pieces(mesh, resolution=RES, cache=tmp_path / "c1")
    assert path_a.stat().st_mtime_ns == stamp and len(again) == len(a)
    with pytest.raises(ValueError, match="resolution"):
        vhacd_pieces(mesh, resolution=10)


def test_external_models_spawn_settle_and_join_the_library(exported):
    path, _ = exported
    loaded = load_manifest(path, resolution=RES)
    with Scene() as s:
        for k, m in enumerate(loaded):
            s.add(m, (-0.3 + 0.3 * k, 0.0, 0.4))
        res = s.settle(1200)
        assert res.settled
        assert all(s.on_table(n) for n in s.objects)
    lib = ObjectLibrary(3)
    lib.add_external(loaded)
    assert lib.keys("cup") == ["cup_000", "cup_001", "cup_002", "ext_my_mug"]
    assert lib.get("ext_my_mug") is loaded[0]
    pref = ObjectLibrary(3, prefer_external=True)
    pref.add_external(loaded)
    assert pref.keys("cup") == ["ext_my_mug"] and len(pref.keys("bowl")) == 3
    with pytest.raises(ValueError, match="duplicate"):
        lib.add_external(loaded[:1])


def test_bad_meshes_and_entries_name_the_file(tmp_path):
    with pytest.raises(ValueError, match="missing.obj"):
        load_external_model({"class": "cup", "mesh": "missing.obj"}, base=tmp_path)
    bad = tmp_path / "broken.obj"
    bad.write_text("v 0 0 0\nthis is not an obj file\nf 1 2 3\n")
    with pytest.raises(ValueError, match="broken.obj"):
        load_external_model({"class": "cup", "mesh": "broken.obj"}, base=tmp_path)
    garbage = tmp_path / "noise.stl"
    garbage.write_bytes(b"\x00\x01garbage" * 3)
    with pytest.raises(ValueError, match="noise.stl"):
        load_external_model({"class": "cup", "mesh": "noise.stl"}, base=tmp_path)
    write_obj(tmp_path / "ok.obj", make_object("box", 0).mesh)
    for entry, word in [
        ({"class": "spork", "mesh": "ok.obj"}, "class"),
        ({"class": "support_table", "mesh": "ok.obj"}, "class"),
        ({"class": "box", "mesh": "ok.obj", "scale": -1}, "scale"),
        ({"class": "box", "mesh": "ok.obj", "colour": "#12"}, "colour"),
        ({"class": "box", "mesh": "ok.obj", "collision": "magic"}, "collision"),
        ({"class": "box", "mesh": "ok.obj", "shininess": 3}, "unknown field"),
        ({"mesh": "ok.obj"}, "class"),
    ]:
        with pytest.raises(ValueError, match=word):
            load_external_model(entry, base=tmp_path)
    man = tmp_path / "m.json"
    man.write_text("{not json")
    with pytest.raises(ValueError, match="m.json"):
        load_manifest(man)
    man.write_text(json.dumps({"objects": [{"class": "box", "mesh": "ok.obj", "collision": "hull"}] * 2}))
    with pytest.raises(ValueError, match="duplicate name"):
        load_manifest(man)


def test_a_dataset_uses_the_external_meshes(exported, tmp_path):
    from sgbot.data import generate_dataset, load_dataset
    from sgbot.data.generate import GenerationConfig

    path, _ = exported
    cfg = GenerationConfig(
        seed=1,
        scenes=2,
        test=0,
        width=48,
        height=36,
        views=1,
        instances=2,
        points=64,
        objects=str(path),
        prefer_external=True,
        vhacd_resolution=RES,
    )
    generate_dataset(tmp_path / "ds", cfg, progress=False)
    ds = load_dataset(tmp_path / "ds")
    instances = {o.instance for sid in ds.scene_ids() for o in ds.scene(sid).objects.values()}
    classes = {o.cls for sid in ds.scene_ids() for o in ds.scene(sid).objects.values()}
    for cls, key in (("cup", "ext_my_mug"), ("box", "ext_box"), ("plate", "ext_plate")):
        if cls in classes:
            assert key in instances and not any(i.startswith(f"{cls}_") for i in instances)
    assert any(i.startswith("ext_") for i in instances)
    bad = GenerationConfig(seed=1, scenes=2, test=0, objects=str(tmp_path / "nope.json"))
    with pytest.raises(ValueError, match="nope.json"):
        generate_dataset(tmp_path / "ds2", bad, progress=False)

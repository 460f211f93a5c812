"""The objects' colours: each class's own palette by default (the colours the library always drew),
or one palette shared by every class (``GenerationConfig.colours = "shared"``, ``--colours shared``)
that changes nothing but the colours."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sgbot.base import vocab
from sgbot.cli.main import build_parser
from sgbot.data import generate_dataset
from sgbot.data.build import prepare_output
from sgbot.data.generate import GenerationConfig, generate_scene
from sgbot.sim import objects
from sgbot.sim.objects import COLOUR_MODES, SHARED_PALETTE, ObjectLibrary, make_object
from sgbot.sim.shapes import GENERATORS

JITTER = 0.025  # the colour's seeded jitter, sigma per channel


def drawn_entry(cls: str, index: int, palette_of_class: bool) -> tuple[str, np.ndarray]:
    """The palette entry and jittered colour the documented draw order gives: the instance's
    generator ``default_rng([library_seed, class id, index])`` draws the shape, then one integer
    (the entry) and three normals (the jitter)."""
    rng = np.random.default_rng([0, vocab.class_id(cls), index])
    palette_name = GENERATORS[cls](rng)[3]
    options = objects._PALETTES[palette_name] if palette_of_class else SHARED_PALETTE
    entry = options[int(rng.integers(len(options)))]
    base = np.array([int(entry[i : i + 2], 16) / 255.0 for i in (1, 3, 5)])
    return entry, np.clip(base + rng.normal(0.0, JITTER, size=3), 0.0, 1.0)


def test_class_colours_are_the_class_palette_draws_and_shared_ones_keep_the_mesh():
    for cls in ("fork", "plate", "cup", "obstacle"):
        for i in range(3):
            default, shared = make_object(cls, i), make_object(cls, i, colours="shared")
            assert make_object(cls, i, colours="class").colour == default.colour
            _, class_rgb = drawn_entry(cls, i, palette_of_class=True)
            _, shared_rgb = drawn_entry(cls, i, palette_of_class=False)
            assert np.array_equal(default.colour[:3], class_rgb) and default.colour[3] == 1.0
            assert np.array_equal(shared.colour[:3], shared_rgb)
            assert np.array_equal(default.mesh.vertices, shared.mesh.vertices)
            assert np.array_equal(default.mesh.faces, shared.mesh.faces) and default.params == shared.params


def test_the_shared_palette_is_not_tied_to_the_class():
    used = {
        cls: {drawn_entry(cls, i, palette_of_class=False)[0] for i in range(24)} for cls in ("fork", "plate")
    }
    # both classes draw from the whole palette: many entries each, most of them in common
    assert len(used["fork"]) >= 10 and len(used["plate"]) >= 10
    assert len(used["fork"] & used["plate"]) >= 6
    # forks come in colours no fork had before (the cutlery palette is silver and brass)
    assert used["fork"] - set(objects._PALETTES["cutlery"])
    # and the library really gives those colours
    lib = ObjectLibrary(4, colours="shared")
    fork = lib.get("fork_002")
    entry, rgb = drawn_entry("fork", 2, palette_of_class=False)
    assert np.array_equal(fork.colour[:3], rgb) and lib.colours == "shared"


def test_bad_colour_modes_name_the_argument():
    assert COLOUR_MODES == ("class", "shared") and GenerationConfig().colours == "class"
    with pytest.raises(ValueError, match="colours"):
        GenerationConfig(colours="rainbow")
    with pytest.raises(ValueError, match="colours"):
        ObjectLibrary(2, colours="any")
    with pytest.raises(ValueError, match="colours"):
        make_object("fork", 0, colours="")
    cfg = GenerationConfig(
        seed=1, scenes=1, test=0, width=32, height=24, instances=2, points=16, colours="shared"
    )
    with pytest.raises(ValueError, match="library"):
        generate_scene(cfg, 0, library=ObjectLibrary(2))


# ----------------------------------------------------------------------------- two tiny datasets

TINY = dict(seed=8, scenes=2, test=2, width=64, height=48, instances=3, points=32)


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    out = {}
    for mode in COLOUR_MODES:
        root = tmp_path_factory.mktemp(mode) / "ds"
        assert generate_dataset(
            root, GenerationConfig(**TINY, colours=mode), workers=1, progress=False
        ).complete
        out[mode] = root
    return out


def test_shared_colours_change_the_colours_and_nothing_else(both):
    a, b = tree(both["class"]), tree(both["shared"])
    assert sorted(a) == sorted(b)
    differ = {k for k in a if a[k] != b[k]}
    # the geometry, the depth, the masks and the labels are the same; only colours and RGB differ
    assert all(k.endswith(("rgb.png", "model.json", "scene.json", "manifest.json")) for k in differ)
    assert not any(k.endswith(("depth.png", "seg.png", ".npy", ".obj")) and k in differ for k in a)
    assert any(k.endswith("rgb.png") for k in differ)
    for scene in (p for p in a if p.endswith("scene.json")):
        sa, sb = json.loads(a[scene]), json.loads(b[scene])
        for node, obj in sa["objects"].items():
            other = sb["objects"][node]
            assert {k: v for k, v in obj.items() if k != "colour"} == {
                k: v for k, v in other.items() if k != "colour"
            }
            index = int(obj["instance"].rpartition("_")[2])
            _, rgb = drawn_entry(obj["class"], index, palette_of_class=False)
            assert np.allclose(other["colour"][:3], rgb)
        assert {k: v for k, v in sa.items() if k not in ("objects", "files")} == {
            k: v for k, v in sb.items() if k not in ("objects", "files")
        }
        assert {f for f in sa["files"] if sa["files"][f] != sb["files"][f]} <= {
            f for f in sa["files"] if "rgb" in f
        }


def test_the_manifest_records_the_colours_and_old_configs_read_as_class(both):
    ma = json.loads((both["class"] / "manifest.json").read_text())
    mb = json.loads((both["shared"] / "manifest.json").read_text())
    assert ma["config"]["colours"] == "class" and mb["config"]["colours"] == "shared"
    assert mb["counts"]["test"] == 2 and mb["counts"]["train"] == 0  # a test-only dataset
    old = {k: v for k, v in ma["config"].items() if k != "colours"}
    assert GenerationConfig.from_dict(old).colours == "class"
    with pytest.raises(ValueError, match="colours"):
        prepare_output(both["class"], GenerationConfig(**TINY, colours="shared"))
    assert prepare_output(both["shared"], GenerationConfig(**TINY, colours="shared"))[1]


def test_the_command_line_flag():
    p = build_parser(["dataset"])
    args = p.parse_args(["dataset", "generate", "--out", "x", "--colours", "shared"])
    assert args.colours == "shared"
    assert p.parse_args(["dataset", "generate", "--out", "x"]).colours == GenerationConfig().colours

"""The vocabulary: ids exactly as the authors' dataset lists them."""

import re

import pytest

from sgbot.base import vocab


def test_class_ids_match_the_authors_list():
    assert vocab.CLASSES == (
        "_scene_",
        "fork",
        "knife",
        "tablespoon",
        "teaspoon",
        "plate",
        "bowl",
        "cup",
        "teapot",
        "pitcher",
        "can",
        "box",
        "obstacle",
        "support_table",
    )
    assert vocab.NUM_CLASSES == 14
    assert vocab.class_id("_scene_") == 0 and vocab.class_id("support_table") == 13
    assert [vocab.class_name(i) for i in range(14)] == list(vocab.CLASSES)


def test_relation_ids_match_the_authors_list():
    assert vocab.RELATIONS == (
        "none",
        "left",
        "right",
        "front",
        "behind",
        "close by",
        "standing on",
        "lying on",
        "lying in",
        "symmetrical to",
    )
    assert vocab.IN_SCENE == 0 and vocab.NUM_RELATIONS == 10
    for i, r in enumerate(vocab.RELATIONS):
        assert vocab.relation_id(r) == i and vocab.relation_name(i) == r


@pytest.mark.parametrize(
    "spelling, name",
    [
        ("close_by", "close by"),
        ("Close By", "close by"),
        ("left of", "left"),
        ("in front of", "front"),
        ("standing_on", "standing on"),
        (5, "close by"),
        ("near", "close by"),
        ("_in_scene_", "none"),
    ],
)
def test_relation_spellings(spelling, name):
    assert vocab.normalise_relation(spelling) == name


def test_class_spellings():
    assert vocab.normalise_class("Support Table") == "support_table"
    assert vocab.normalise_class(" FORK ") == "fork"


@pytest.mark.parametrize("bad", ["spork", "", 3, None])
def test_unknown_class_names_the_argument(bad):
    with pytest.raises(ValueError, match="myarg"):
        vocab.normalise_class(bad, argument="myarg")


@pytest.mark.parametrize("bad", ["flying", 10, -1, True, 2.5])
def test_unknown_relation_raises(bad):
    with pytest.raises(ValueError, match="relation"):
        vocab.relation_id(bad)


@pytest.mark.parametrize("bad", [14, -1, "3"])
def test_class_name_range(bad):
    with pytest.raises(ValueError, match="class id"):
        vocab.class_name(bad)


def test_colours_cover_every_class_and_are_hex():
    assert set(vocab.CLASS_COLOURS) == set(vocab.CLASSES)
    for c in vocab.CLASSES:
        assert re.fullmatch(r"#[0-9a-f]{6}", vocab.CLASS_COLOURS[c])
        rgb = vocab.class_colour(c)
        assert len(rgb) == 3 and all(0 <= x <= 1 for x in rgb)
    # distinct colours for distinct classes
    assert len(set(vocab.CLASS_COLOURS.values())) == len(vocab.CLASSES)


def test_inverse_and_axes_are_consistent():
    for r, inv in vocab.INVERSE_RELATION.items():
        assert vocab.INVERSE_RELATION[inv] == r
        (ax, s), (ax2, s2) = vocab.RELATION_AXIS[r], vocab.RELATION_AXIS[inv]
        assert ax == ax2 and s == -s2
    assert vocab.ORDER_RELATIONS == set(vocab.RELATION_AXIS)
    for aliases in vocab.CLASS_ALIASES.values():
        assert all(a in vocab.CLASSES for a in aliases)

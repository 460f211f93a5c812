"""sgbot.base.files: JSON files several tools share."""

from __future__ import annotations

import json

import pytest

from sgbot.base.files import read_json, update_json


def test_update_json_replaces_its_keys_and_keeps_the_others(tmp_path):
    path = tmp_path / "recipe.json"
    update_json(path, {"segmenter": {"epochs": 5}})  # a missing file starts empty
    update_json(path, {"classifier": {"epochs": 3}})
    update_json(path, {"recipe": {"shape": 1}, "segmenter": {"epochs": 7}})
    assert read_json(path) == {
        "segmenter": {"epochs": 7},
        "classifier": {"epochs": 3},
        "recipe": {"shape": 1},
    }
    assert json.loads(path.read_text()) == read_json(path)


@pytest.mark.parametrize("text, word", [("[1, 2]", "list"), ("{", "not valid JSON")])
def test_update_json_refuses_a_file_that_is_not_an_object(tmp_path, text, word):
    path = tmp_path / "recipe.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=f"recipe: .*{word}"):
        update_json(path, {"a": 1}, argument="recipe")
    assert path.read_text() == text

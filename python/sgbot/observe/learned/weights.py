"""The learned segmenter's files: the shipped weights, training checkpoints, and the recipe entry.

* weights (``*.pt``, what ``python/sgbot/weights/segmenter.pt`` ships): ``format`` "sgbot-model",
  ``kind`` "segmenter", ``format_version``, the network config, the state dict and a few facts of
  the run (``meta``); loaded with ``torch.load(weights_only=True)``;
* a training checkpoint (``*.ckpt``): the same plus the optimiser, the step reached, the recipe,
  the data hash and the loss history, so a killed run resumes where its last epoch ended;
* ``recipe.json``: the shipped file holds every model's recipe; :func:`write_recipe_entry` sets the
  ``"segmenter"`` key and leaves the others as they are.

Every file is written atomically (:func:`sgbot.base.files.atomic_write`).
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from sgbot.base.files import atomic_write, update_json
from sgbot.observe.learned.config import NetConfig
from sgbot.observe.learned.net import SegmenterNet

__all__ = [
    "FORMAT",
    "KIND",
    "FORMAT_VERSION",
    "RECIPE_KEY",
    "shipped_weights",
    "save_file",
    "load_file",
    "load_net",
    "write_recipe_entry",
    "update_recipe_entry",
]

FORMAT = "sgbot-model"
KIND = "segmenter"
FORMAT_VERSION = 1
#: The key of the segmenter's entry in ``recipe.json``.
RECIPE_KEY = "segmenter"


def shipped_weights() -> Path:
    """``python/sgbot/weights/segmenter.pt``: the weights :class:`LearnedSegmenter` loads by default."""
    return Path(__file__).resolve().parents[2] / "weights" / "segmenter.pt"


def save_file(path: str | os.PathLike[str], payload: Mapping[str, Any]) -> Path:
    """Write ``payload`` (plain tensors, numbers, strings, lists, dicts) with the file header, atomically."""
    doc = {"format": FORMAT, "kind": KIND, "format_version": FORMAT_VERSION, **payload}
    buffer = io.BytesIO()
    torch.save(doc, buffer)
    return atomic_write(path, lambda fh: fh.write(buffer.getvalue()), durable=True)


def load_file(path: str | os.PathLike[str], *, argument: str = "weights") -> dict[str, Any]:
    """Read a segmenter file (weights or checkpoint) and check its header.

    Raises:
        ValueError: naming ``argument`` and the path: missing, unreadable, or not a segmenter file.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(
            f"{argument}: {str(p)!r} does not exist (train one with `sgbot train segmenter --data DIR`)"
        )
    try:
        doc = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file: say which file, not where torch failed
        raise ValueError(
            f"{argument}: {str(p)!r} is not a readable torch file ({type(exc).__name__})"
        ) from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("kind") != KIND:
        kind = doc.get("kind") if isinstance(doc, dict) else type(doc).__name__
        raise ValueError(f"{argument}: {str(p)!r} is not a segmenter file (kind {kind!r}, expected {KIND!r})")
    if doc.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{argument}: {str(p)!r} has format version {doc.get('format_version')}, this code reads {FORMAT_VERSION}"
        )
    for key in ("config", "model"):
        if key not in doc:
            raise ValueError(f"{argument}: {str(p)!r} lacks {key!r}")
    return doc


def load_net(doc: Mapping[str, Any], *, argument: str = "weights") -> SegmenterNet:
    """The network of a loaded file (eval mode).

    Raises:
        ValueError: naming ``argument`` when the config or the state dict do not fit.
    """
    config = NetConfig.from_dict(doc["config"])
    net = SegmenterNet(config)
    try:
        net.load_state_dict(doc["model"])
    except RuntimeError as exc:
        raise ValueError(
            f"{argument}: the state dict does not fit its config: {str(exc).splitlines()[0]}"
        ) from None
    return net.eval()


def write_recipe_entry(path: str | os.PathLike[str], entry: Mapping[str, Any]) -> Path:
    """Set ``recipe.json``'s ``"segmenter"`` key to ``entry``, keeping every other key."""
    return update_json(path, {RECIPE_KEY: dict(entry)}, argument="recipe")


def update_recipe_entry(path: str | os.PathLike[str], fields: Mapping[str, Any]) -> Path:
    """Set ``fields`` inside ``recipe.json``'s ``"segmenter"`` entry, keeping its other keys and
    every other entry."""
    p = Path(path)
    entry: dict[str, Any] = {}
    if p.is_file():
        entry = dict(json.loads(p.read_text()).get(RECIPE_KEY, {}))
    return write_recipe_entry(p, {**entry, **fields})

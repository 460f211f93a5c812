"""The classifier's files: the shipped weights and the ``recipe.json`` entry.

A weights file (what ``python/sgbot/weights/classifier.pt`` ships) holds ``format`` "sgbot-model",
``kind`` "classifier", ``format_version``, the patch geometry and the network config, the state
dict (batch norms not folded) and a few facts of the run (``meta``); it is read with
``torch.load(weights_only=True)``.  ``recipe.json`` holds every shipped model's recipe:
:func:`write_recipe_entry` sets the ``"classifier"`` key and leaves the others as they are.  Every
file is written atomically (:func:`sgbot.base.files.atomic_write`).
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from sgbot.base.files import atomic_write, update_json
from sgbot.observe.classify.config import RECIPE_KEY, NetConfig, PatchConfig
from sgbot.observe.classify.net import ClassifierNet

__all__ = [
    "recipe_entry",
    "FORMAT",
    "KIND",
    "FORMAT_VERSION",
    "shipped_weights",
    "save_file",
    "load_file",
    "load_net",
    "write_recipe_entry",
]

FORMAT = "sgbot-model"
KIND = "classifier"
FORMAT_VERSION = 1


def shipped_weights() -> Path:
    """``python/sgbot/weights/classifier.pt``: what :class:`InstanceClassifier` loads by default."""
    return Path(__file__).resolve().parents[2] / "weights" / "classifier.pt"


def save_file(path: str | os.PathLike[str], payload: Mapping[str, Any]) -> Path:
    """Write ``payload`` (tensors, numbers, strings, lists, dicts) with the file header, atomically."""
    doc = {"format": FORMAT, "kind": KIND, "format_version": FORMAT_VERSION, **payload}
    buffer = io.BytesIO()
    torch.save(doc, buffer)
    return atomic_write(path, lambda fh: fh.write(buffer.getvalue()), durable=True)


def load_file(path: str | os.PathLike[str], *, argument: str = "weights") -> dict[str, Any]:
    """Read a classifier weights file and check its header.

    Raises:
        ValueError: naming ``argument`` and the path: missing, unreadable, not a classifier file.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(
            f"{argument}: {str(p)!r} does not exist (train one with sgbot.observe.classify.train_classifier)"
        )
    try:
        doc = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file: say which file, not where torch failed
        raise ValueError(
            f"{argument}: {str(p)!r} is not a readable torch file ({type(exc).__name__})"
        ) from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("kind") != KIND:
        kind = doc.get("kind") if isinstance(doc, dict) else type(doc).__name__
        raise ValueError(
            f"{argument}: {str(p)!r} is not a classifier file (kind {kind!r}, expected {KIND!r})"
        )
    if doc.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{argument}: {str(p)!r} has format version {doc.get('format_version')}, this code reads {FORMAT_VERSION}"
        )
    for key in ("patch", "config", "model"):
        if key not in doc:
            raise ValueError(f"{argument}: {str(p)!r} lacks {key!r}")
    return doc


def load_net(doc: Mapping[str, Any], *, argument: str = "weights") -> tuple[ClassifierNet, PatchConfig]:
    """The network (eval mode) and patch geometry of a loaded file.

    Raises:
        ValueError: naming ``argument`` when the configs or the state dict do not fit.
    """
    patch = PatchConfig.from_dict(doc["patch"])
    net = ClassifierNet(NetConfig.from_dict(doc["config"]))
    try:
        net.load_state_dict(doc["model"])
    except RuntimeError as exc:
        raise ValueError(
            f"{argument}: the state dict does not fit its config: {str(exc).splitlines()[0]}"
        ) from None
    return net.eval(), patch


#: What :func:`recipe_entry` keeps of a training report.
_ENTRY_KEYS = (
    "recipe",
    "data_hash",
    "code_version",
    "instances",
    "per_class",
    "steps",
    "seconds",
    "cache_seconds",
    "threads",
    "bf16",
    "final_loss",
    "bytes",
)


def recipe_entry(report: Mapping[str, Any], measured: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``recipe.json`` entry of a run: the recipe and facts of a
    :func:`~sgbot.observe.classify.train.train_classifier` report (not its per-epoch history), the
    file name, and ``measured`` (accuracies, timings) when given."""
    entry = {"file": Path(str(report.get("path", "classifier.pt"))).name}
    entry.update({k: report[k] for k in _ENTRY_KEYS if k in report})
    if measured is not None:
        entry["measured"] = dict(measured)
    return entry


def write_recipe_entry(path: str | os.PathLike[str], entry: Mapping[str, Any]) -> Path:
    """Set ``recipe.json``'s ``"classifier"`` key to ``entry``, keeping every other key."""
    return update_json(path, {RECIPE_KEY: dict(entry)}, argument="recipe")

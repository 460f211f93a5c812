"""StructFormer checkpoints: :func:`save_structformer` and :func:`load_structformer`.

A checkpoint is one ``torch.save`` file (written atomically and durably): the format tag
(:data:`~sgbot.baselines.structformer.config.FORMAT`, version, kind), the code version, the model
and training configs, the weights, the training history and what data it saw.  A missing or
foreign file raises :class:`~sgbot.baselines.structformer.config.StructFormerUnavailable` with
the command that makes one.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from sgbot.base.files import atomic_write_bytes
from sgbot.base.version import code_version
from sgbot.baselines.structformer.config import (
    FORMAT,
    FORMAT_VERSION,
    KIND,
    TRAIN_COMMAND,
    StructFormerConfig,
    StructFormerTrainConfig,
    StructFormerUnavailable,
)
from sgbot.baselines.structformer.net import StructFormerNet

__all__ = ["save_structformer", "load_structformer"]


def save_structformer(
    path: str | os.PathLike[str],
    model: Any,
    *,
    train: StructFormerTrainConfig | None = None,
    info: Mapping[str, Any] | None = None,
    data: Mapping[str, Any] | None = None,
) -> Path:
    """Write a checkpoint (atomically): the model config and weights, the training config, the
    training history and what data it saw.  Returns the path."""
    info = dict(info or {})
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": KIND,
        "code_version": code_version(),
        "config": model.config.to_dict(),
        "train": (train or StructFormerTrainConfig()).to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "history": json.loads(json.dumps(info.get("history", []))),
        "summary": json.loads(
            json.dumps(
                {
                    k: info[k]
                    for k in ("steps", "seconds", "seconds_per_step", "stats", "val_scenes")
                    if k in info
                }
            )
        ),
        "data": json.loads(json.dumps(dict(data or {}))),
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    p = Path(path)
    atomic_write_bytes(p, buf.getvalue(), durable=True)
    return p


def load_structformer(path: str | os.PathLike[str]) -> tuple[Any, dict[str, Any]]:
    """``(model in eval mode, header)`` of a checkpoint written by :func:`save_structformer`.

    Raises:
        StructFormerUnavailable: the file is missing or is not a StructFormer checkpoint; the
            message names the file and the command that makes it (:data:`TRAIN_COMMAND`).
    """
    p = Path(path)
    if not p.is_file():
        raise StructFormerUnavailable(
            f"StructFormer checkpoint not found: {str(p)!r}. Train it with `{TRAIN_COMMAND}` "
            f"(e.g. `sgbot baseline-train structformer --data DIR --out {p}`), or pass checkpoint=PATH"
        )
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file
        raise StructFormerUnavailable(
            f"StructFormer checkpoint {str(p)!r} cannot be read ({type(exc).__name__}: "
            f"{exc}); retrain it with `{TRAIN_COMMAND}`"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT or payload.get("kind") != KIND:
        raise StructFormerUnavailable(
            f"{str(p)!r} is not a StructFormer checkpoint (format "
            f"{payload.get('format') if isinstance(payload, dict) else type(payload).__name__!r}); "
            f"make one with `{TRAIN_COMMAND}`"
        )
    if payload.get("format_version") != FORMAT_VERSION:
        raise StructFormerUnavailable(
            f"{str(p)!r} has format_version {payload.get('format_version')!r}, this sgbot "
            f"reads {FORMAT_VERSION}; retrain it with `{TRAIN_COMMAND}`"
        )
    try:
        cfg = StructFormerConfig.from_dict(payload["config"])
        model = StructFormerNet(cfg)
        model.load_state_dict(payload["state_dict"])
    except (KeyError, ValueError, RuntimeError) as exc:  # a config or weights of another layout
        raise StructFormerUnavailable(
            f"StructFormer checkpoint {str(p)!r} does not match this sgbot's model "
            f"({type(exc).__name__}: {str(exc)[:300]}); retrain it with `{TRAIN_COMMAND}`"
        ) from None
    model.eval()
    header = {k: v for k, v in payload.items() if k != "state_dict"}
    return model, header

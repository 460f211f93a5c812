"""Checkpoints: training state that survives a kill, and the small inference files that ship.

Two kinds of file, both written atomically (a temporary file in the same folder, then
``os.replace``), both loaded with ``torch.load(weights_only=True)`` (plain tensors, numbers,
strings, lists and dicts only):

* a **training checkpoint** (``*.ckpt``): model and optimiser state, the step reached, the model
  and training configs, a hash of the training data, the code version and the loss history.
  :func:`load_checkpoint` checks the header and says which file is wrong and what to run.
* an **inference file** (``*.pt``, what ``python/sgbot/weights/`` ships): only the modules
  imagination needs (A's decoder, B's encoder, the graph model's embeddings, decoder, data
  statistics and latent Gaussian), made by :func:`export_inference`, loaded by
  :func:`load_inference`.

Every file carries ``format`` = :data:`FORMAT`, a ``format_version``, a ``kind`` (one of
:data:`KINDS`) and the model config, so a file of the wrong kind or an older layout is refused
with a message instead of failing deep inside ``load_state_dict``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from sgbot.base.files import atomic_write
from sgbot.base.version import code_version
from sgbot.imagine.hints import hint
from sgbot.imagine.nets.atlas_config import AtlasConfig
from sgbot.imagine.nets.atlasnet import AtlasNet
from sgbot.imagine.nets.graph2box import Graph2Box
from sgbot.imagine.nets.graph_config import GraphConfig

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "KINDS",
    "CheckpointError",
    "CheckpointMissing",
    "save_checkpoint",
    "load_checkpoint",
    "export_inference",
    "load_inference",
    "INFERENCE_PREFIXES",
    "load_module_state",
    "load_atlas",
    "load_graph",
]

FORMAT = "sgbot-model"
FORMAT_VERSION = 1
#: ``kind`` values: the shape auto-encoder A, the prior auto-encoder B, Graph-to-3D with shape
#: priors and its dummy ablation (no beta).
KINDS = ("atlas-shape", "atlas-prior", "graph", "graph-dummy")
_GRAPH_INFERENCE = (
    "class_embedding.",
    "relation_embedding.",
    "dec_layout.",
    "dec_shape.",
    "box_head.",
    "shape_head.",
    "box_mean",
    "box_std",
    "alpha_mean",
    "alpha_std",
    "beta_mean",
    "beta_std",
    "scale_mean",
    "scale_std",
    "z_mean",
    "z_cov",
    "z_fitted",
)
#: State-dict key prefixes kept by :func:`export_inference`, per kind.
INFERENCE_PREFIXES: Mapping[str, tuple[str, ...]] = {
    "atlas-shape": ("decoder.",),
    "atlas-prior": ("encoder.",),
    "graph": _GRAPH_INFERENCE,
    "graph-dummy": _GRAPH_INFERENCE,
}


class CheckpointError(ValueError):
    """A missing, unreadable, corrupt or mismatched checkpoint; the message names the file and
    the command that makes a good one."""


class CheckpointMissing(CheckpointError, FileNotFoundError):
    """A checkpoint or weights file that does not exist (also a ``FileNotFoundError`` whose
    ``filename`` is the path)."""

    def __init__(self, message: str, filename: str = "") -> None:
        ValueError.__init__(self, message)
        self.filename = filename

    def __str__(self) -> str:
        return str(self.args[0])

    def __reduce__(self) -> Any:  # survive a trip through a worker process
        return (type(self), (str(self.args[0]), self.filename))


def save_checkpoint(
    path: str | os.PathLike[str],
    *,
    kind: str,
    model: torch.nn.Module,
    model_config: Mapping[str, Any],
    train_config: Mapping[str, Any] | None = None,
    optimizer: torch.optim.Optimizer | None = None,
    step: int = 0,
    total_steps: int = 0,
    complete: bool = False,
    data_hash: str = "",
    history: list[list[float]] | None = None,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Write a training checkpoint (atomically); returns its path."""
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "file": "checkpoint",
        "kind": kind,
        "model_config": dict(model_config),
        "train_config": dict(train_config or {}),
        "data_hash": str(data_hash),
        "code_version": code_version(),
        "step": int(step),
        "total_steps": int(total_steps),
        "complete": bool(complete),
        "model": {k: v.detach().clone() for k, v in model.state_dict().items()},
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "history": [list(map(float, h)) for h in (history or [])],
        "extra": dict(extra or {}),
    }
    p = Path(path)
    _write(payload, p)
    return p


def _write(payload: Mapping[str, Any], path: Path) -> None:
    """``torch.save`` the payload to ``path`` atomically and durably (:mod:`sgbot.base.files`)."""
    atomic_write(path, lambda fh: torch.save(payload, fh), durable=True)


def _config(cls: Any, header: Mapping[str, Any], path: str | os.PathLike[str], kind: str) -> Any:
    """The model config (``cls.from_dict``) of a file's header, or a CheckpointError naming the file."""
    try:
        return cls.from_dict(header["model_config"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(
            f"model file {str(path)!r}: bad model config ({exc}); re-make it with `{hint(kind)}`"
        ) from None


def _read(path: str | os.PathLike[str], kind: str | None, what: str) -> dict[str, Any]:
    p = Path(path)
    make = hint(kind)
    if not p.is_file():
        raise CheckpointMissing(f"{what} {str(p)!r} does not exist; make it with `{make}`", str(p))
    try:
        data = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, random bytes, pickle of something else ...
        raise CheckpointError(
            f"{what} {str(p)!r} is corrupt or not a torch file ({type(exc).__name__}: {exc}); "
            f"delete it and run `{make}`"
        ) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(
            f"{what} {str(p)!r} is not an sgbot model file (no format {FORMAT!r}); run `{make}`"
        )
    if data.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{what} {str(p)!r} has format version {data.get('format_version')!r}, this sgbot reads "
            f"{FORMAT_VERSION}; re-make it with `{make}`"
        )
    if kind is not None and data.get("kind") != kind:
        raise CheckpointError(
            f"{what} {str(p)!r} holds a {data.get('kind')!r} model, expected {kind!r}; "
            f"check the path or run `{make}`"
        )
    for key in ("model", "model_config"):
        if not isinstance(data.get(key), dict):
            raise CheckpointError(f"{what} {str(p)!r} has no {key!r} entry; it is damaged: run `{make}`")
    return data


def load_checkpoint(path: str | os.PathLike[str], kind: str | None = None) -> dict[str, Any]:
    """Read and check a training checkpoint (see the module docstring).

    Raises:
        CheckpointError: the file is missing, unreadable, of another kind or format version.
    """
    data = _read(path, kind, "checkpoint")
    if data.get("file") != "checkpoint":
        raise CheckpointError(
            f"checkpoint {str(path)!r} is an inference file, not a training checkpoint; "
            f"load it with sgbot.imagine.checkpoints.load_inference"
        )
    return data


def export_inference(
    checkpoint: Mapping[str, Any] | str | os.PathLike[str], path: str | os.PathLike[str]
) -> Path:
    """Write the inference file of a (complete) training checkpoint: the state-dict entries of
    :data:`INFERENCE_PREFIXES` only, float32, with the config, data hash and code version."""
    ck = load_checkpoint(checkpoint) if not isinstance(checkpoint, Mapping) else dict(checkpoint)
    kind = ck["kind"]
    keep = INFERENCE_PREFIXES[kind]
    state = {k: v for k, v in ck["model"].items() if k.startswith(keep)}
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "file": "inference",
        "kind": kind,
        "model_config": dict(ck["model_config"]),
        "train_config": dict(ck.get("train_config", {})),
        "data_hash": ck.get("data_hash", ""),
        "code_version": ck.get("code_version", ""),
        "step": ck.get("step", 0),
        "model": state,
        "extra": dict(ck.get("extra", {})),
    }
    p = Path(path)
    _write(payload, p)
    return p


def load_inference(path: str | os.PathLike[str], kind: str) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """Read an inference file (or a training checkpoint) of ``kind``: ``(header, state)`` where
    ``state`` holds the inference entries only.

    Raises:
        CheckpointError: missing, corrupt, wrong kind or version, or entries missing.
    """
    data = _read(path, kind, "model file")
    keep = INFERENCE_PREFIXES[kind]
    state = {k: v for k, v in data["model"].items() if k.startswith(keep)}
    if not state:
        raise CheckpointError(f"model file {str(path)!r} holds no {kind!r} weights; run `{hint(kind)}`")
    return data, state


def load_module_state(
    module: torch.nn.Module,
    state: Mapping[str, torch.Tensor],
    *,
    kind: str,
    path: str | os.PathLike[str],
    partial: bool,
) -> None:
    """Load ``state`` into ``module``; with ``partial`` only the inference entries must be
    present.  Any missing, unexpected or mis-shaped entry raises :class:`CheckpointError`
    naming the file (a config that does not match its weights)."""
    own = module.state_dict()
    keep = INFERENCE_PREFIXES[kind]
    need = [k for k in own if (k.startswith(keep) if partial else True)]
    missing = [k for k in need if k not in state]
    unexpected = [k for k in state if k not in own]
    shapes = [
        f"{k} {tuple(state[k].shape)} vs {tuple(own[k].shape)}"
        for k in need
        if k in state and tuple(state[k].shape) != tuple(own[k].shape)
    ]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"missing {missing[:5]}{' ...' if len(missing) > 5 else ''}")
        if unexpected:
            parts.append(f"unexpected {unexpected[:5]}{' ...' if len(unexpected) > 5 else ''}")
        if shapes:
            parts.append(f"wrong shapes {shapes[:3]}")
        raise CheckpointError(
            f"model file {str(path)!r} does not match its {kind!r} config "
            f"({'; '.join(parts)}); re-make it with `{hint(kind)}`"
        )
    module.load_state_dict({**own, **{k: state[k] for k in need}}, strict=True)


def load_atlas(path: str | os.PathLike[str], kind: str = "atlas-shape") -> tuple[Any, dict[str, Any]]:
    """An :class:`~sgbot.imagine.nets.atlasnet.AtlasNet` (eval mode) from an inference file or a
    training checkpoint of ``kind`` (``"atlas-shape"`` = A, ``"atlas-prior"`` = B) and the
    file's header.  From an inference file only the part imagination uses is loaded (A's
    decoder, B's encoder); the other part keeps its initial weights and is marked unusable
    (``model.inference_part``)."""
    if kind not in ("atlas-shape", "atlas-prior"):
        raise ValueError(f"kind: expected 'atlas-shape' or 'atlas-prior', got {kind!r}")
    header, _ = load_inference(path, kind)
    config = _config(AtlasConfig, header, path, kind)
    model = AtlasNet(config)
    partial = header.get("file") == "inference"
    load_module_state(model, header["model"], kind=kind, path=path, partial=partial)
    model.inference_part = INFERENCE_PREFIXES[kind][0].rstrip(".") if partial else None
    model.eval()
    return model, header


def load_graph(path: str | os.PathLike[str], kind: str = "graph") -> tuple[Any, dict[str, Any]]:
    """A :class:`~sgbot.imagine.nets.graph2box.Graph2Box` (eval mode) from an inference file or a
    training checkpoint of ``kind`` (``"graph"`` or ``"graph-dummy"``) and the header.  The
    latent Gaussian must have been fitted (a complete training run)."""
    if kind not in ("graph", "graph-dummy"):
        raise ValueError(f"kind: expected 'graph' or 'graph-dummy', got {kind!r}")
    header, _ = load_inference(path, kind)
    config = _config(GraphConfig, header, path, kind)
    if config.use_prior != (kind == "graph"):
        raise CheckpointError(
            f"model file {str(path)!r}: a {kind!r} file whose config has use_prior="
            f"{config.use_prior}; re-make it with `{hint(kind)}`"
        )
    model = Graph2Box(config)
    partial = header.get("file") == "inference"
    load_module_state(model, header["model"], kind=kind, path=path, partial=partial)
    if not bool(model.z_fitted):
        raise CheckpointError(
            f"model file {str(path)!r}: the latent Gaussian was never fitted (training did "
            f"not finish); finish it with `{hint(kind)}`"
        )
    model.eval()
    return model, header

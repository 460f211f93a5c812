"""FID and FID-CLIP through clean-fid, only with feature weights already on disk, and their record.

The paper's FID and FID-CLIP compare rendered rearranged scenes with rendered true goal scenes
from one viewpoint (the renders of ``sgbot evaluate --images``, :mod:`sgbot.evaluation.images`).
:func:`compute_fid` runs clean-fid's folder comparison (``mode="clean"``; FID-CLIP with
``model_name="clip_vit_b_32"``, the recipe of the authors' sister project CommonScenes) **only
with feature weights already on disk**: an explicit path, the folder in ``$SGBOT_FID_WEIGHTS``,
``~/.cache/sgbot/fid``, or the packages' own caches (clean-fid's ``/tmp/inception-2015-12-05.pt``,
OpenAI CLIP's ``~/.cache/clip/ViT-B-32.pt``).  It never downloads: without clean-fid or the
weights it returns a :class:`FidResult` with ``status="unavailable"`` and the reason.

Weight-free measures of scene fidelity (not comparable to FID) are in :mod:`sgbot.evaluation.fidelity`.
"""

from __future__ import annotations

import importlib
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "FID_MODELS",
    "FID_NAMES",
    "FID_WEIGHT_FILES",
    "IMAGE_EXTENSIONS",
    "FidResult",
    "weight_folders",
    "find_fid_weights",
    "compute_fid",
]

#: Feature models of :func:`compute_fid`: ``inception`` (FID) and ``clip`` (FID-CLIP, ViT-B/32).
FID_MODELS: tuple[str, ...] = ("inception", "clip")
#: The weight file each model needs, under the names clean-fid / OpenAI CLIP cache them.
FID_WEIGHT_FILES: Mapping[str, str] = {"inception": "inception-2015-12-05.pt", "clip": "ViT-B-32.pt"}
IMAGE_EXTENSIONS: tuple[str, ...] = ("png", "jpg", "jpeg", "bmp", "webp")
#: The name of each model's score.
FID_NAMES: Mapping[str, str] = {"inception": "FID", "clip": "FID-CLIP"}


@dataclass(frozen=True)
class FidResult:
    """A set-level FID or FID-CLIP.

    Attributes:
        name: ``"FID"`` or ``"FID-CLIP"``.
        value: the score, or ``None`` unless ``status == "ok"``.
        status: ``"ok"``, ``"unavailable"`` (no clean-fid or no weights on disk) or ``"error"``
            (found but failed while computing).
        reason: why it is not ``"ok"`` (empty when it is).
        weights: the weight file used or ``None``.
        images: ``(n_a, n_b)`` images compared.
    """

    name: str
    value: float | None
    status: str
    reason: str = ""
    weights: str | None = None
    images: tuple[int, int] = (0, 0)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "value": self.value,
            "status": self.status,
            "reason": self.reason,
            "weights": self.weights,
            "images": list(self.images),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, where: str = "fid") -> FidResult:
        if not isinstance(d, Mapping):
            raise ValueError(f"{where}: expected an object, got {type(d).__name__}")
        status = d.get("status")
        if status not in ("ok", "unavailable", "error"):
            raise ValueError(f"{where}.status: expected 'ok', 'unavailable' or 'error', got {status!r}")
        value = d.get("value")
        if status == "ok":
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
                or value < 0
            ):
                raise ValueError(
                    f"{where}.value: expected a finite number >= 0 with status 'ok', got {value!r}"
                )
            value = float(value)
        elif value is not None:
            raise ValueError(f"{where}.value: expected null with status {status!r}, got {value!r}")
        images = d.get("images") or [0, 0]
        if not (
            isinstance(images, (list, tuple)) and len(images) == 2 and all(isinstance(i, int) for i in images)
        ):
            raise ValueError(f"{where}.images: expected [n_a, n_b], got {images!r}")
        name = d.get("name")
        if name not in FID_NAMES.values():
            raise ValueError(f"{where}.name: expected 'FID' or 'FID-CLIP', got {name!r}")
        return cls(
            name=name,
            value=value,
            status=status,
            reason=str(d.get("reason") or ""),
            weights=d.get("weights"),
            images=(int(images[0]), int(images[1])),
        )


def _model(model: str) -> str:
    if model not in FID_MODELS:
        raise ValueError(f"model: expected one of {FID_MODELS}, got {model!r}")
    return model


def weight_folders(model: str) -> list[Path]:
    """Folders searched for ``model``'s weight file, in order: ``$SGBOT_FID_WEIGHTS``,
    ``~/.cache/sgbot/fid``, then the package's own cache (clean-fid: ``/tmp``; CLIP: ``~/.cache/clip``)."""
    _model(model)
    out = []
    env = os.environ.get("SGBOT_FID_WEIGHTS")
    if env:
        out.append(Path(env).expanduser())
    out.append(Path("~/.cache/sgbot/fid").expanduser())
    out.append(Path("/tmp") if model == "inception" else Path("~/.cache/clip").expanduser())
    return out


def find_fid_weights(
    model: str,
    weights: str | os.PathLike[str] | None = None,
    *,
    search: Sequence[str | os.PathLike[str]] | None = None,
) -> tuple[Path | None, str]:
    """Look for ``model``'s weight file on disk; never downloads.

    Args:
        model: ``"inception"`` or ``"clip"``.
        weights: a weight file, or a folder holding :data:`FID_WEIGHT_FILES` ``[model]``; when given,
            only it is looked at.
        search: folders to look in instead of :func:`weight_folders` (when ``weights`` is None).

    Returns:
        ``(path, "")`` when found, else ``(None, reason)`` naming the places looked at.
    """
    model = _model(model)
    fname = FID_WEIGHT_FILES[model]
    if weights is not None:
        p = Path(weights).expanduser()
        if p.is_dir():
            cand = p / fname
            return (cand, "") if cand.is_file() else (None, f"no {fname} in {str(p)!r}")
        if p.is_file():
            if model == "inception" and p.name != fname:
                return None, (
                    f"clean-fid loads the Inception weights by the file name {fname}; "
                    f"put {str(p)!r} in a folder under that name"
                )
            return p, ""
        return None, f"{str(p)!r} does not exist"
    folders = [Path(s).expanduser() for s in (weight_folders(model) if search is None else search)]
    for f in folders:
        cand = f / fname
        if cand.is_file():
            return cand, ""
    looked = ", ".join(repr(str(f)) for f in folders) or "(no folders)"
    return None, f"{fname} not found in {looked} (weights cannot be downloaded here; pass a path)"


def _import_problem(model: str) -> str:
    problems = []
    try:
        importlib.import_module("cleanfid.fid")
    except Exception as exc:  # ImportError, or a broken torchvision underneath
        problems.append(
            f"clean-fid is not importable ({type(exc).__name__}: {exc}); "
            "it needs `pip install clean-fid` with torchvision"
        )
    if model == "clip":
        try:
            importlib.import_module("clip")
        except Exception as exc:
            problems.append(f"OpenAI CLIP (module 'clip') is not importable ({type(exc).__name__}: {exc})")
    return "; ".join(problems)


def _images(folder: str | os.PathLike[str], name: str) -> tuple[Path, int]:
    p = Path(folder)
    if not p.is_dir():
        raise ValueError(f"{name}: {str(p)!r} is not a folder of images")
    n = sum(1 for f in p.rglob("*") if f.is_file() and f.suffix.lower().lstrip(".") in IMAGE_EXTENSIONS)
    if n < 2:
        raise ValueError(f"{name}: a Fréchet distance needs >= 2 images, found {n} in {str(p)!r}")
    return p, n


def compute_fid(
    images_a: str | os.PathLike[str],
    images_b: str | os.PathLike[str],
    *,
    model: str = "inception",
    weights: str | os.PathLike[str] | None = None,
    search: Sequence[str | os.PathLike[str]] | None = None,
    device: str = "cpu",
    batch_size: int = 8,
    num_workers: int = 0,
) -> FidResult:
    """FID (``model="inception"``) or FID-CLIP (``"clip"``) between two folders of rendered scenes
    with clean-fid (``mode="clean"``), only when clean-fid and the weights are on this machine.

    Args:
        images_a, images_b: folders of images (e.g. rearranged and true goal scenes, one fixed
            viewpoint); >= 2 images each, else ``ValueError``.
        model: ``"inception"`` or ``"clip"``.
        weights, search: where the weights are (:func:`find_fid_weights`).
        device: torch device name.

    Returns:
        a :class:`FidResult`; ``status="unavailable"`` with the reason when clean-fid (or CLIP) is
        not importable or the weight file is not on disk — nothing is downloaded.
    """
    model = _model(model)
    a, na = _images(images_a, "images_a")
    b, nb = _images(images_b, "images_b")
    name = FID_NAMES[model]
    path, why = find_fid_weights(model, weights, search=search)
    problem = _import_problem(model)
    reasons = [r for r in (why, problem) if r]
    if reasons:
        return FidResult(name, None, "unavailable", "; ".join(reasons), None, (na, nb))
    assert path is not None
    try:
        import torch  # deferred: torch and clean-fid load only to compute a score
        from cleanfid import fid as cfid  # deferred: clean-fid is optional and loads torch

        dev = torch.device(device)
        if model == "inception":
            from cleanfid.inception_torchscript import InceptionV3W  # deferred: as cleanfid above

            try:
                net = InceptionV3W(str(path.parent), download=False, resize_inside=False)
            except TypeError:  # older clean-fid without resize_inside
                net = InceptionV3W(str(path.parent), download=False)
            features: dict[str, Any] = {
                "model_name": "inception_v3",
                "custom_feat_extractor": net.to(dev).eval(),
            }
        else:
            from cleanfid.clip_features import CLIP_fx, img_preprocess_clip  # deferred: as cleanfid above

            features = {
                "model_name": "clip_vit_b_32",
                "custom_feat_extractor": CLIP_fx(str(path), device=device),  # a file path: no download
                "custom_fn_resize": img_preprocess_clip,
            }
        value = cfid.compute_fid(
            str(a),
            str(b),
            mode="clean",
            device=dev,
            batch_size=batch_size,
            num_workers=num_workers,
            verbose=False,
            **features,
        )
    except Exception as exc:  # a broken weight file, a version mismatch ...
        return FidResult(name, None, "error", f"{type(exc).__name__}: {exc}", str(path), (na, nb))
    return FidResult(name, float(value), "ok", "", str(path), (na, nb))

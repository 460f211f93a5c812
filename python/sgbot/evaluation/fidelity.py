"""Scene fidelity: the Fréchet distance, FID / FID-CLIP through clean-fid, and weight-free measures.

* :func:`frechet_distance` between two Gaussians ``N(mu1, S1)``, ``N(mu2, S2)``:
  ``|mu1 - mu2|^2 + tr(S1 + S2 - 2 (S1 S2)^(1/2))``, with :func:`scipy.linalg.sqrtm` and the
  usual care (an ``eps`` offset on both diagonals when the product is singular, dropping an
  imaginary part that rounding leaves, clipping a rounding-negative result to 0).
  :func:`gaussian_fit` fits ``(mu, S)`` to ``(N, D)`` features (``np.cov``, ``N - 1``), as clean-fid.
* The paper's FID and FID-CLIP compare rendered rearranged scenes with rendered true goal scenes
  from one viewpoint.  :func:`compute_fid` runs clean-fid's folder comparison (``mode="clean"``;
  FID-CLIP with ``model_name="clip_vit_b_32"``, the recipe of the authors' sister project
  CommonScenes) **only with feature weights already on disk**: an explicit path, the folder in
  ``$SGBOT_FID_WEIGHTS``, ``~/.cache/sgbot/fid``, or the packages' own caches (clean-fid's
  ``/tmp/inception-2015-12-05.pt``, OpenAI CLIP's ``~/.cache/clip/ViT-B-32.pt``).  It never
  downloads: without clean-fid or the weights it returns a :class:`FidResult` with
  ``status="unavailable"`` and the reason.
* Always available and **not comparable to the paper's FID** (different features, different
  units): :func:`layout_frechet_distance`, the Fréchet distance between per-object layout
  descriptors (:func:`layout_descriptors`: box centre offsets from the scene's anchor, world
  footprint extents, height, nearest-neighbour spacing; metres) of rearranged vs true goal scenes,
  and :func:`chamfer_distance` between a final and a true goal scene cloud (:func:`scene_cloud`).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "gaussian_fit",
    "frechet_distance",
    "frechet_distance_features",
    "chamfer_distance",
    "scene_cloud",
    "LAYOUT_FEATURES",
    "layout_anchor",
    "layout_descriptors",
    "layout_frechet_distance",
    "FID_MODELS",
    "FID_WEIGHT_FILES",
    "FidResult",
    "weight_folders",
    "find_fid_weights",
    "compute_fid",
    "IMAGE_EXTENSIONS",
]


# ----------------------------------------------------------------------------- Fréchet distance


def gaussian_fit(features: Any, *, argument: str = "features") -> tuple[np.ndarray, np.ndarray]:
    """Mean ``(D,)`` and covariance ``(D, D)`` (``N - 1`` normalisation) of ``(N, D)`` features, N >= 2."""
    try:
        x = np.asarray(features, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{argument}: expected an (N, D) array of numbers") from None
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 2 or x.shape[1] < 1:
        raise ValueError(f"{argument}: expected an (N, D) array with N >= 2 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{argument}: values must be finite")
    return x.mean(axis=0), np.atleast_2d(np.cov(x, rowvar=False))


def _gaussian_args(mu: Any, sigma: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
    m = np.atleast_1d(np.asarray(mu, dtype=np.float64))
    s = np.atleast_2d(np.asarray(sigma, dtype=np.float64))
    if m.ndim != 1 or s.shape != (m.shape[0], m.shape[0]):
        raise ValueError(
            f"mu{name}, sigma{name}: expected shapes (D,) and (D, D), got {m.shape} and {s.shape}"
        )
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(s))):
        raise ValueError(f"mu{name}, sigma{name}: values must be finite")
    if not np.allclose(s, s.T, rtol=1e-6, atol=1e-12 * max(1.0, float(np.abs(s).max()))):
        raise ValueError(f"sigma{name}: a covariance must be symmetric")
    return m, s


def _trace_sqrt_product_eigh(s1: np.ndarray, s2: np.ndarray) -> float:
    """``tr (S1 S2)^(1/2)`` as ``tr (S1^(1/2) S2 S1^(1/2))^(1/2)`` with symmetric eigen-decompositions
    (always real); the fallback when ``sqrtm`` leaves a large imaginary part."""
    w, V = np.linalg.eigh((s1 + s1.T) / 2)
    r = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T
    m = r @ s2 @ r
    return float(np.sum(np.sqrt(np.clip(np.linalg.eigvalsh((m + m.T) / 2), 0.0, None))))


def _sqrtm(a: np.ndarray) -> tuple[np.ndarray, bool]:
    """``sqrtm(a)`` and whether scipy flagged it as singular (its LinAlgWarning is consumed;
    other warnings pass on)."""
    from scipy import linalg

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = linalg.sqrtm(a)
    singular = False
    for w in caught:
        if issubclass(w.category, linalg.LinAlgWarning):
            singular = True
        else:  # pragma: no cover - nothing else is expected
            warnings.warn(w.message, w.category, stacklevel=3)
    if isinstance(out, tuple):  # pragma: no cover - old scipy with disp=False semantics
        out = out[0]
    return np.asarray(out), singular


def frechet_distance(mu1: Any, sigma1: Any, mu2: Any, sigma2: Any, *, eps: float = 1e-6) -> float:
    """Fréchet (2-Wasserstein squared) distance between ``N(mu1, sigma1)`` and ``N(mu2, sigma2)``.

    Args:
        mu1, mu2: ``(D,)`` means.
        sigma1, sigma2: ``(D, D)`` symmetric positive semi-definite covariances.
        eps: the diagonal offset added to both covariances when ``S1 S2`` is singular (scipy
            warns) or its square root is not finite.

    Returns:
        ``|mu1 - mu2|^2 + tr(S1) + tr(S2) - 2 tr((S1 S2)^(1/2))`` (units of the features squared),
        >= 0.  An imaginary part of the matrix root is dropped when it is rounding (the
        diagonal's within ``1e-3`` of 0, relative to the scale); otherwise the trace comes from
        the equivalent symmetric form ``tr (S1^(1/2) S2 S1^(1/2))^(1/2)``.
    """
    m1, s1 = _gaussian_args(mu1, sigma1, "1")
    m2, s2 = _gaussian_args(mu2, sigma2, "2")
    if m1.shape != m2.shape:
        raise ValueError(
            f"mu1, mu2: the two Gaussians must have the same dimension, got {m1.shape} and {m2.shape}"
        )
    if not (isinstance(eps, (int, float)) and eps > 0 and math.isfinite(eps)):
        raise ValueError(f"eps: expected a finite number > 0, got {eps!r}")
    diff = m1 - m2
    covmean, singular = _sqrtm(s1 @ s2)
    if singular or not np.all(np.isfinite(covmean)):
        off = np.eye(s1.shape[0]) * eps
        covmean, _ = _sqrtm((s1 + off) @ (s2 + off))
    scale = max(1.0, float(np.trace(s1) + np.trace(s2)))
    if not np.all(np.isfinite(covmean)):
        tr_covmean = _trace_sqrt_product_eigh(s1, s2)
    elif np.iscomplexobj(covmean):
        if np.allclose(np.diagonal(covmean).imag, 0.0, atol=1e-3 * scale):
            tr_covmean = float(np.trace(covmean.real))
        else:
            tr_covmean = _trace_sqrt_product_eigh(s1, s2)
    else:
        tr_covmean = float(np.trace(covmean))
    d = float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * tr_covmean)
    return max(0.0, d)


def frechet_distance_features(features_a: Any, features_b: Any, *, eps: float = 1e-6) -> float:
    """:func:`frechet_distance` between Gaussian fits of two ``(N, D)`` feature sets (N >= 2 each)."""
    ma, sa = gaussian_fit(features_a, argument="features_a")
    mb, sb = gaussian_fit(features_b, argument="features_b")
    if ma.shape != mb.shape:
        raise ValueError(
            f"features_a, features_b: feature dimensions differ ({ma.shape[0]} vs {mb.shape[0]})"
        )
    return frechet_distance(ma, sa, mb, sb, eps=eps)


# ----------------------------------------------------------------------------- point clouds


def _cloud(value: Any, name: str) -> np.ndarray:
    from sgbot.base.checks import as_points

    return as_points(value, name, min_points=1)


def chamfer_distance(points_a: Any, points_b: Any) -> float:
    """Symmetric chamfer distance (metres, not squared) between two clouds:
    ``(mean_a min_b |a - b| + mean_b min_a |a - b|) / 2``.

    Args:
        points_a, points_b: ``(N, 3)`` and ``(M, 3)`` points, N, M >= 1, one frame (world).
    """
    from scipy.spatial import cKDTree

    a, b = _cloud(points_a, "points_a"), _cloud(points_b, "points_b")
    da, _ = cKDTree(b).query(a, k=1)
    db, _ = cKDTree(a).query(b, k=1)
    return float((da.mean() + db.mean()) / 2)


def scene_cloud(
    points: Mapping[int, Any], poses: Mapping[int, Any], *, nodes: Iterable[int] | None = None
) -> np.ndarray:
    """One world-frame cloud of a scene: each node's canonical ``(N_i, 3)`` points (object frame)
    moved by its ``(4, 4)`` ``T_world_object``, stacked in node order.

    Args:
        points: ``{node: (N_i, 3)}`` in the object frame (e.g. ``ObjectRecord.points``).
        poses: ``{node: T_world_object}``.
        nodes: which nodes (default: every node of ``poses``, sorted); each needs points.
    """
    from sgbot.scene.boxes import as_pose

    keys = sorted(poses) if nodes is None else list(nodes)
    if not keys:
        raise ValueError("poses: expected at least one node")
    parts = []
    for n in keys:
        if n not in points or n not in poses:
            raise ValueError(f"points, poses: node {n!r} needs both its points and its pose")
        T = as_pose(poses[n], f"poses[{n!r}]")
        parts.append(_cloud(points[n], f"points[{n!r}]") @ T[:3, :3].T + T[:3, 3])
    return np.ascontiguousarray(np.vstack(parts))


# ----------------------------------------------------------------------------- layouts

#: Columns of :func:`layout_descriptors` (metres): centre offset from the anchor's centre along
#: world x, y, z; world footprint extents along x and y; height; xy distance to the nearest other
#: object's centre.
LAYOUT_FEATURES: tuple[str, ...] = ("dx", "dy", "dz", "L", "W", "H", "nn")


def layout_anchor(boxes: Mapping[int, Any], classes: Mapping[int, str]) -> int:
    """The scene's anchor: the plate with the lowest id, else the object with the largest
    footprint ``l * w`` (ties: lowest id) — :func:`sgbot.graph.choose_anchor` without its
    stacking test, which needs a graph."""
    from sgbot.base import vocab
    from sgbot.scene.boxes import as_box

    if not boxes:
        raise ValueError("boxes: expected at least one object")
    cls = {n: vocab.normalise_class(classes[n], argument=f"classes[{n!r}]") for n in boxes if n in classes}
    missing = [n for n in boxes if n not in cls]
    if missing:
        raise ValueError(f"classes: no class for node(s) {missing}")
    plates = sorted(n for n in boxes if cls[n] == "plate")
    if plates:
        return plates[0]
    area = {n: float(as_box(b)[0] * as_box(b)[1]) for n, b in boxes.items()}
    return sorted(area, key=lambda n: (-area[n], n))[0]


def layout_descriptors(
    boxes: Mapping[int, Any], classes: Mapping[int, str], *, anchor: int | None = None
) -> np.ndarray:
    """``(M, 7)`` descriptors (:data:`LAYOUT_FEATURES`) of every object but the anchor, in node order.

    Args:
        boxes: ``{node: [l, w, h, cx, cy, cz, yaw]}`` of the scene's objects (world frame).
        classes: ``{node: class}``.
        anchor: the reference node (default :func:`layout_anchor`).

    Footprints use the world axis-aligned extents (:func:`sgbot.graph.world_aabb`), so a turn of
    an elongated object shows while a turn of a round one does not.  A one-object scene gives
    ``(0, 7)``.
    """
    from sgbot.scene.boxes import as_box, world_aabb

    bx = {n: as_box(b, argument=f"boxes[{n!r}]") for n, b in boxes.items()}
    a = layout_anchor(bx, classes) if anchor is None else anchor
    if a not in bx:
        raise ValueError(f"anchor: node {a!r} has no box")
    nodes = sorted(bx)
    centres = np.array([bx[n][3:6] for n in nodes])
    rows = []
    for i, n in enumerate(nodes):
        if n == a:
            continue
        d = np.hypot(centres[:, 0] - centres[i, 0], centres[:, 1] - centres[i, 1])
        d[i] = np.inf
        aa = world_aabb(bx[n])
        rows.append([*(bx[n][3:6] - bx[a][3:6]), aa[0], aa[1], aa[2], float(d.min())])
    return np.array(rows, dtype=np.float64).reshape(-1, len(LAYOUT_FEATURES))


def layout_frechet_distance(
    scenes_a: Sequence[tuple[Mapping[int, Any], Mapping[int, str]]],
    scenes_b: Sequence[tuple[Mapping[int, Any], Mapping[int, str]]],
    *,
    eps: float = 1e-6,
) -> float:
    """Fréchet distance (m^2) between the layout descriptors of two sets of scenes, each scene a
    ``(boxes, classes)`` pair (e.g. rearranged final boxes vs true goal boxes).  Ours, weight-free
    and **not comparable to the paper's FID**.  Needs >= 2 descriptors on each side."""
    fa = [layout_descriptors(b, c) for b, c in scenes_a]
    fb = [layout_descriptors(b, c) for b, c in scenes_b]
    xa = np.vstack(fa) if fa else np.zeros((0, len(LAYOUT_FEATURES)))
    xb = np.vstack(fb) if fb else np.zeros((0, len(LAYOUT_FEATURES)))
    if len(xa) < 2 or len(xb) < 2:
        raise ValueError(
            f"scenes_a, scenes_b: need >= 2 non-anchor objects on each side, got {len(xa)} and {len(xb)}"
        )
    return frechet_distance_features(xa, xb, eps=eps)


# ----------------------------------------------------------------------------- FID via clean-fid

#: Feature models of :func:`compute_fid`: ``inception`` (FID) and ``clip`` (FID-CLIP, ViT-B/32).
FID_MODELS: tuple[str, ...] = ("inception", "clip")
#: The weight file each model needs, under the names clean-fid / OpenAI CLIP cache them.
FID_WEIGHT_FILES: Mapping[str, str] = {"inception": "inception-2015-12-05.pt", "clip": "ViT-B-32.pt"}
IMAGE_EXTENSIONS: tuple[str, ...] = ("png", "jpg", "jpeg", "bmp", "webp")
_NAMES = {"inception": "FID", "clip": "FID-CLIP"}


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
        if name not in _NAMES.values():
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
    import importlib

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
    name = _NAMES[model]
    path, why = find_fid_weights(model, weights, search=search)
    problem = _import_problem(model)
    reasons = [r for r in (why, problem) if r]
    if reasons:
        return FidResult(name, None, "unavailable", "; ".join(reasons), None, (na, nb))
    assert path is not None
    try:
        import torch
        from cleanfid import fid as cfid

        dev = torch.device(device)
        if model == "inception":
            from cleanfid.inception_torchscript import InceptionV3W

            try:
                net = InceptionV3W(str(path.parent), download=False, resize_inside=False)
            except TypeError:  # older clean-fid without resize_inside
                net = InceptionV3W(str(path.parent), download=False)
            net = net.to(dev).eval()
            value = cfid.compute_fid(
                str(a),
                str(b),
                mode="clean",
                model_name="inception_v3",
                custom_feat_extractor=net,
                device=dev,
                batch_size=batch_size,
                num_workers=num_workers,
                verbose=False,
            )
        else:
            from cleanfid.clip_features import CLIP_fx, img_preprocess_clip

            fx = CLIP_fx(str(path), device=device)  # clip.load accepts a file path: no download
            value = cfid.compute_fid(
                str(a),
                str(b),
                mode="clean",
                model_name="clip_vit_b_32",
                custom_feat_extractor=fx,
                custom_fn_resize=img_preprocess_clip,
                device=dev,
                batch_size=batch_size,
                num_workers=num_workers,
                verbose=False,
            )
    except Exception as exc:  # a broken weight file, a version mismatch ...
        return FidResult(name, None, "error", f"{type(exc).__name__}: {exc}", str(path), (na, nb))
    return FidResult(name, float(value), "ok", "", str(path), (na, nb))

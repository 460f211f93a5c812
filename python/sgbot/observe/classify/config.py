"""The instance classifier's recipe as data: the patch geometry, the network's shape, the training run.

Three frozen dataclasses with a JSON form (:meth:`to_dict` / :meth:`from_dict`), stored in every
weights file and in ``python/sgbot/weights/recipe.json`` under :data:`RECIPE_KEY`.  This module
loads no torch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from sgbot.base import vocab

__all__ = [
    "CLASSES",
    "RECIPE_KEY",
    "PatchConfig",
    "NetConfig",
    "TrainSettings",
    "ClassifierRecipe",
    "tiny_recipe",
]

#: The head's classes, index = output: every object class but the table, in vocabulary order
#: (11 tableware classes and ``obstacle``).
CLASSES: tuple[str, ...] = tuple(c for c in vocab.OBJECT_CLASSES if c != vocab.SUPPORT_CLASS)

#: The classifier's key in ``python/sgbot/weights/recipe.json``.
RECIPE_KEY = "classifier"


def _checked(cls: type, data: Mapping[str, Any], what: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ValueError(f"{what}: expected a mapping, got {type(data).__name__}")
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{what}: unknown keys {unknown} (known: {sorted(names)})")
    return {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}


@dataclass(frozen=True)
class PatchConfig:
    """How an instance becomes the network's input (:mod:`sgbot.observe.classify.patches`).

    Attributes:
        width, height: the input patch, pixels; the mask's major axis runs along the width.
        margin: context kept around the mask on every side, as a share of its major extent (plus
            ``margin_px``); pixels farther out are blanked.
        margin_px: context in frame pixels added to ``margin``.
        depth_clip: the relative depth and the relief are clipped to +- this many patch half heights.
        min_pixels: the data leaves out objects with fewer mask pixels in a frame.
    """

    width: int = 96
    height: int = 48
    margin: float = 0.12
    margin_px: float = 3.0
    depth_clip: float = 2.0
    min_pixels: int = 30

    def __post_init__(self) -> None:
        if int(self.width) < 8 or int(self.height) < 8 or self.width % 4 or self.height % 4:
            raise ValueError(f"width, height: expected multiples of 4, >= 8, got {self.width}, {self.height}")
        if not 0.0 <= float(self.margin) <= 1.0 or float(self.margin_px) < 0:
            raise ValueError(
                f"margin, margin_px: expected [0, 1] and >= 0, got {self.margin}, {self.margin_px}"
            )
        if not float(self.depth_clip) > 0 or int(self.min_pixels) < 1:
            raise ValueError("depth_clip, min_pixels: expected positive numbers")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PatchConfig:
        return cls(**_checked(cls, data, "patch config"))


@dataclass(frozen=True)
class NetConfig:
    """The classifier network's shape (:mod:`sgbot.observe.classify.net`).

    Attributes:
        classes: the head's classes (:data:`CLASSES`).
        widths: channels of the stem (full patch resolution) and of the stages at strides 2, 4, 8.
        scalar_width: width of the layer that embeds the scalar (size) features.
        hidden: width of the layer before the logits.
        dropout: dropout before the logits while training.
    """

    classes: tuple[str, ...] = CLASSES
    widths: tuple[int, ...] = (16, 24, 48, 96)
    scalar_width: int = 32
    hidden: int = 128
    dropout: float = 0.1

    def __post_init__(self) -> None:
        if len(self.widths) != 4 or any(int(w) < 1 for w in self.widths):
            raise ValueError(f"widths: expected 4 positive channel counts, got {self.widths}")
        if int(self.scalar_width) < 1 or int(self.hidden) < 1:
            raise ValueError("scalar_width, hidden: expected positive widths")
        if not 0.0 <= float(self.dropout) < 1.0:
            raise ValueError(f"dropout: expected a probability in [0, 1), got {self.dropout}")
        if len(self.classes) < 2 or len(set(self.classes)) != len(self.classes):
            raise ValueError(f"classes: expected two or more distinct classes, got {self.classes}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> NetConfig:
        return cls(**_checked(cls, data, "net config"))


@dataclass(frozen=True)
class TrainSettings:
    """One training run (:mod:`sgbot.observe.classify.train`).

    Attributes:
        epochs: passes over the training instances.
        batch_size: patches per optimiser step.
        lr, weight_decay: AdamW; one-cycle schedule: ``warmup_share`` of the steps linear warm-up,
            then a cosine down to ``lr / 100``.
        label_smoothing: of the cross-entropy.
        seed: the run's seed (instance order, augmentation, initial weights).
        bf16: the forward pass under bfloat16 autocast where the CPU has bf16 instructions.
        erode_share, erode_px: probability and largest radius (frame pixels) of a mask erosion or
            dilation (either way, the radius uniform in 1..erode_px): real segmenters' borders.
        cut_share, cut_fraction: probability that a strip of up to ``cut_fraction`` of the extent
            is cut off one side of the mask (a mask that misses a part).
        coarse_share: probability that the mask is rebuilt from half resolution (the blobby
            borders of a segmenter that works at 320 x 240: thin parts melt or swell).
        jitter_px, jitter_degrees, jitter_scale: shift (frame pixels), rotation and scale of the patch.
        recolour_share: probability that the object gets a random colour (its shading kept).
        hue_share, grey_share, shuffle_share: whole-patch hue rotation, greyscale, channel shuffle.
        contrast, brightness: whole-patch factors drawn from ``1 +- contrast`` / ``1 +- brightness``.
        no_depth_share: probability that the patch loses its depth (RGB and pixel size only).
    """

    epochs: int = 7
    batch_size: int = 96
    lr: float = 4e-3
    weight_decay: float = 5e-4
    warmup_share: float = 0.05
    label_smoothing: float = 0.05
    seed: int = 0
    bf16: bool = True
    erode_share: float = 0.6
    erode_px: int = 3
    cut_share: float = 0.15
    cut_fraction: float = 0.1
    coarse_share: float = 0.2
    jitter_px: float = 2.0
    jitter_degrees: float = 6.0
    jitter_scale: float = 0.06
    recolour_share: float = 0.6
    hue_share: float = 0.3
    grey_share: float = 0.1
    shuffle_share: float = 0.2
    contrast: float = 0.25
    brightness: float = 0.25
    no_depth_share: float = 0.03

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {getattr(self, name)}")
        if not self.lr > 0 or self.weight_decay < 0:
            raise ValueError(f"lr, weight_decay: expected > 0 and >= 0, got {self.lr}, {self.weight_decay}")
        if int(self.erode_px) < 0 or self.jitter_px < 0 or self.jitter_degrees < 0:
            raise ValueError("erode_px, jitter_px, jitter_degrees: expected >= 0")
        shares = [f.name for f in fields(self) if f.name.endswith("_share")]
        for name in shares + ["contrast", "brightness", "cut_fraction", "jitter_scale", "label_smoothing"]:
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ValueError(f"{name}: expected a number in [0, 1], got {getattr(self, name)}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainSettings:
        return cls(**_checked(cls, data, "train settings"))


@dataclass(frozen=True)
class ClassifierRecipe:
    """The patch geometry, the network and its training run."""

    patch: PatchConfig = field(default_factory=PatchConfig)
    net: NetConfig = field(default_factory=NetConfig)
    train: TrainSettings = field(default_factory=TrainSettings)

    def to_dict(self) -> dict[str, Any]:
        return {"patch": self.patch.to_dict(), "net": self.net.to_dict(), "train": self.train.to_dict()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ClassifierRecipe:
        d = _checked(cls, data, "classifier recipe")
        return cls(
            patch=PatchConfig.from_dict(d.get("patch", {})),
            net=NetConfig.from_dict(d.get("net", {})),
            train=TrainSettings.from_dict(d.get("train", {})),
        )


def tiny_recipe(*, epochs: int = 2, seed: int = 0) -> ClassifierRecipe:
    """A small patch and network and a short run (tests: seconds on tiny renders)."""
    return ClassifierRecipe(
        patch=PatchConfig(width=32, height=16, min_pixels=8),
        net=NetConfig(widths=(4, 8, 8, 16), scalar_width=8, hidden=16),
        train=TrainSettings(epochs=epochs, batch_size=16, seed=seed, bf16=False),
    )

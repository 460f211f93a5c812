"""The learned segmenter's recipe as data: the network's shape and the training run's settings.

Both are frozen dataclasses with a JSON form (:meth:`to_dict` / :meth:`from_dict`), stored in every
weights file and in ``python/sgbot/weights/recipe.json`` under ``"segmenter"``.  This module loads
no torch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from sgbot.base import vocab

__all__ = [
    "HEAD_CLASSES",
    "NetConfig",
    "TrainSettings",
    "RefinerConfig",
    "RefinerRecipe",
    "SegmenterRecipe",
    "tiny_recipe",
]

#: The semantic head's classes, index = output channel: the background (floor, sky and the table)
#: first, then every object class but the table, in vocabulary order.
HEAD_CLASSES: tuple[str, ...] = ("background",) + tuple(
    c for c in vocab.OBJECT_CLASSES if c != vocab.SUPPORT_CLASS
)


def _checked(cls: type, data: Mapping[str, Any], what: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ValueError(f"{what}: expected a mapping, got {type(data).__name__}")
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{what}: unknown keys {unknown} (known: {sorted(names)})")
    return {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}


@dataclass(frozen=True)
class NetConfig:
    """The encoder-decoder's shape and the image scale it works at.

    Attributes:
        classes: the semantic head's classes (:data:`HEAD_CLASSES`).
        widths: channels of the full-resolution stem and of the encoder stages at strides 2, 4, 8, 16
            (of the working resolution).
        decoder: channels of the FPN-like decoder.
        head: channels of the last full-resolution layer before the heads.
        focal_px: the focal length (pixels) the network works at: a frame is resized by
            ``focal_px / fy`` first (the dataset's 640x480 renders, fy 514.7, become 320x240), so
            objects at a given distance always cover the same number of pixels.  Training shrinks
            its frames by the whole factor nearest ``fy / focal_px`` (at least 1) and the weights
            file records the focal length that gave.
        centre_sigma: standard deviation (working pixels) of the Gaussian centre-heatmap targets.
        offset_scale: the offset head predicts (dy, dx) to the instance centre in units of this many
            working pixels (keeps the regression near unit scale).
    """

    classes: tuple[str, ...] = HEAD_CLASSES
    widths: tuple[int, ...] = (16, 24, 48, 96, 128)
    decoder: int = 32
    head: int = 24
    focal_px: float = 257.34
    centre_sigma: float = 2.0
    offset_scale: float = 16.0

    def __post_init__(self) -> None:
        if len(self.widths) != 5 or any(int(w) < 1 for w in self.widths):
            raise ValueError(f"widths: expected 5 positive channel counts, got {self.widths}")
        if self.decoder < 1 or self.head < 1:
            raise ValueError(
                f"decoder, head: expected positive channel counts, got {self.decoder}, {self.head}"
            )
        if not self.focal_px > 0 or not self.centre_sigma > 0 or not self.offset_scale > 0:
            raise ValueError("focal_px, centre_sigma, offset_scale: expected positive numbers")
        if len(self.classes) < 2 or self.classes[0] != "background":
            raise ValueError(f"classes: expected 'background' then object classes, got {self.classes}")

    @property
    def stride(self) -> int:
        """Working images are padded to a multiple of this (four stride-2 stages)."""
        return 16

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> NetConfig:
        return cls(**_checked(cls, data, "net config"))


@dataclass(frozen=True)
class TrainSettings:
    """One training run: epochs over the frames, crops, optimiser, loss weights, augmentation.

    Attributes:
        epochs: passes over the training frames (one random crop per frame and pass).
        batch_size: crops per optimiser step.
        crop: (height, width) of a training crop in working pixels.
        lr, weight_decay: AdamW; the learning rate follows a cosine from ``lr`` to ``lr / 50``
            after ``warmup_steps`` linear warm-up steps.
        grad_clip: the gradients' total norm is clipped to this.
        seed: the run's seed (crop order, crops, augmentation, initial weights).
        object_weight: per-pixel weight of object pixels in the semantic cross-entropy (background 1).
        small_area, small_boost: objects smaller than ``small_area`` working pixels (a whole object
            in its frame) weigh ``sqrt(small_area / area)`` times more, at most ``small_boost``
            (cutlery covers a tenth of a plate's pixels).
        bf16: run the forward pass under bfloat16 autocast where the CPU has bf16 instructions
            (AVX512-BF16 / AMX: about 1.7 times faster; the losses stay float32).
        centre_weight, offset_weight: weights of the heatmap MSE and the offset L1 terms.
        instance_weight: weight of the instance-class term: the cross-entropy of each object's
            mean logits (every object counts the same, a teaspoon as much as a plate).
        object_crop_share: share of crops centred on a random object pixel (the rest anywhere).
        recolour_share: probability that an object gets a random colour of its own (shape, not colour,
            must decide the class).
        hue_share, grey_share, shuffle_share: probabilities of a whole-image hue rotation, greyscale
            and channel shuffle.
        contrast, brightness: the whole crop's contrast and brightness are scaled by factors drawn
            from ``1 +- contrast`` and ``1 +- brightness``.
        no_depth_share: probability that a crop loses its depth (the net then runs on RGB alone).
        flip_share: probability of a left-right flip.
    """

    epochs: int = 5
    batch_size: int = 8
    crop: tuple[int, int] = (160, 192)
    lr: float = 3e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    grad_clip: float = 10.0
    seed: int = 0
    object_weight: float = 4.0
    small_area: float = 600.0
    small_boost: float = 3.0
    bf16: bool = True
    centre_weight: float = 200.0
    offset_weight: float = 1.0
    instance_weight: float = 0.5
    object_crop_share: float = 0.85
    recolour_share: float = 0.5
    hue_share: float = 0.5
    grey_share: float = 0.15
    shuffle_share: float = 0.3
    contrast: float = 0.25
    brightness: float = 0.2
    no_depth_share: float = 0.05
    flip_share: float = 0.5

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {getattr(self, name)}")
        if len(self.crop) != 2 or min(self.crop) < 16 or any(c % 16 for c in self.crop):
            raise ValueError(f"crop: expected (height, width), multiples of 16, got {self.crop}")
        if not self.lr > 0:
            raise ValueError(f"lr: expected > 0, got {self.lr}")
        shares = [f.name for f in fields(self) if f.name.endswith("_share")] + ["contrast", "brightness"]
        for name in shares:
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ValueError(f"{name}: expected a probability in [0, 1], got {getattr(self, name)}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainSettings:
        return cls(**_checked(cls, data, "train settings"))


@dataclass(frozen=True)
class RefinerConfig:
    """The second pass's shape (:mod:`~sgbot.observe.learned.refine`): ``width`` channels, one
    3 x 3 convolution per entry of ``dilations``."""

    width: int = 16
    dilations: tuple[int, ...] = (1, 2, 4)

    def __post_init__(self) -> None:
        if int(self.width) < 1 or not self.dilations or any(int(d) < 1 for d in self.dilations):
            raise ValueError(f"refiner config: width and dilations must be >= 1, got {self!r}")

    def to_dict(self) -> dict[str, Any]:
        return {"width": int(self.width), "dilations": [int(d) for d in self.dilations]}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RefinerConfig:
        return cls(**_checked(cls, data, "refiner config"))


@dataclass(frozen=True)
class RefinerRecipe:
    """The second pass's training run (:mod:`~sgbot.observe.learned.refine_train`), on the first
    pass's outputs for the training frames (the first pass frozen).

    Attributes:
        config: the network.
        frames: at most this many training frames: every k-th, k = the number of frames // this.
        crops_per_frame: full-resolution crops cut from each.
        crop: side of a square crop in full-resolution pixels.
        error_share: share of crops centred on a pixel the first pass gets wrong (the rest on a
            random object pixel).
        steps, batch_size, lr, weight_decay: AdamW, cosine from ``lr`` to ``lr / 50``.
        error_weight: extra loss weight of the pixels the first pass gets wrong; ``object_weight``
            the same for object pixels.
        recolour_share, hue_share, grey_share, shuffle_share, no_depth_share: augmentation
            probabilities (as the first pass's).
        seed: crops, augmentation and initial weights.
    """

    config: RefinerConfig = field(default_factory=RefinerConfig)
    frames: int = 2000
    crops_per_frame: int = 8
    crop: int = 96
    error_share: float = 0.5
    steps: int = 3000
    batch_size: int = 16
    lr: float = 3e-3
    weight_decay: float = 1e-4
    error_weight: float = 3.0
    object_weight: float = 1.0
    recolour_share: float = 0.5
    hue_share: float = 0.4
    grey_share: float = 0.1
    shuffle_share: float = 0.3
    no_depth_share: float = 0.05
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("frames", "crops_per_frame", "steps", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {getattr(self, name)}")
        if int(self.crop) < 16:
            raise ValueError(f"crop: expected >= 16 pixels, got {self.crop}")
        for name in [f.name for f in fields(self) if f.name.endswith("_share")]:
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ValueError(f"{name}: expected a probability in [0, 1], got {getattr(self, name)}")

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["config"] = self.config.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RefinerRecipe:
        d = _checked(cls, data, "refiner recipe")
        return cls(**{**d, "config": RefinerConfig.from_dict(d.get("config", {}))})


@dataclass(frozen=True)
class SegmenterRecipe:
    """The network and its training run; ``refiner`` the second pass's (``None``: none)."""

    net: NetConfig = field(default_factory=NetConfig)
    train: TrainSettings = field(default_factory=TrainSettings)
    refiner: RefinerRecipe | None = field(default_factory=RefinerRecipe)

    def to_dict(self) -> dict[str, Any]:
        refiner = None if self.refiner is None else self.refiner.to_dict()
        return {"net": self.net.to_dict(), "train": self.train.to_dict(), "refiner": refiner}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SegmenterRecipe:
        d = _checked(cls, data, "segmenter recipe")
        # recipes written before the second pass existed have no "refiner" key: they had none
        refiner = d.get("refiner")
        return cls(
            net=NetConfig.from_dict(d.get("net", {})),
            train=TrainSettings.from_dict(d.get("train", {})),
            refiner=None if refiner is None else RefinerRecipe.from_dict(refiner),
        )


def tiny_recipe(*, epochs: int = 2) -> SegmenterRecipe:
    """A small network and a short run (tests: seconds on tiny renders)."""
    return SegmenterRecipe(
        net=NetConfig(widths=(8, 8, 16, 16, 16), decoder=8, head=8),
        train=TrainSettings(epochs=epochs, batch_size=4, crop=(64, 64), warmup_steps=2),
        refiner=RefinerRecipe(
            config=RefinerConfig(width=4, dilations=(1, 2)),
            frames=8,
            crops_per_frame=2,
            crop=32,
            steps=3,
            batch_size=4,
        ),
    )

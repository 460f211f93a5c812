"""The sizes of an AtlasNet auto-encoder (:class:`AtlasConfig`), stored in every checkpoint.

Plain data, no torch: the command line and the recipe read the defaults from here
(:mod:`sgbot.imagine.nets.atlasnet` builds the networks).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from sgbot.base.checks import as_int

__all__ = ["AtlasConfig"]


def _check_widths(value: Any, name: str) -> tuple[int, ...]:
    try:
        widths = tuple(int(w) for w in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a sequence of positive ints, got {value!r}") from None
    if not widths or any(w < 1 for w in widths) or any(w != v for w, v in zip(widths, value)):
        raise ValueError(f"{name}: expected a non-empty sequence of positive ints, got {value!r}")
    return widths


@dataclass(frozen=True)
class AtlasConfig:
    """Sizes of an AtlasNet auto-encoder (stored in every checkpoint).

    Attributes:
        input_points: points per cloud fed to the encoder in training (clouds are resampled to
            this count, :func:`resample_points`); the encoder itself takes any count.
        encoder_widths: per-point MLP widths after the 3 input coordinates; the last is the
            max-pooled feature size (authors: 64, 128, 1024).
        code_dim: size of the shape code (authors: 128; Graph-to-3D's alpha and beta).
        patches: number of square patches of the decoder (authors: 25).
        decoder_widths: hidden widths of each patch MLP after its ``code_dim + 2`` inputs
            (authors: 130, 65, 32).
        train_points_per_patch: random 2-D samples per patch in training (the decoded cloud
            has ``patches * train_points_per_patch`` points).
    """

    input_points: int = 1024
    encoder_widths: tuple[int, ...] = (64, 128, 1024)
    code_dim: int = 128
    patches: int = 25
    decoder_widths: tuple[int, ...] = (130, 65, 32)
    train_points_per_patch: int = 40

    def __post_init__(self) -> None:
        for name in ("input_points", "code_dim", "patches", "train_points_per_patch"):
            as_int(getattr(self, name), f"AtlasConfig.{name}", minimum=1)
        object.__setattr__(
            self, "encoder_widths", _check_widths(self.encoder_widths, "AtlasConfig.encoder_widths")
        )
        object.__setattr__(
            self, "decoder_widths", _check_widths(self.decoder_widths, "AtlasConfig.decoder_widths")
        )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["encoder_widths"] = list(self.encoder_widths)
        d["decoder_widths"] = list(self.decoder_widths)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> AtlasConfig:
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"AtlasConfig: unknown keys {sorted(unknown)}")
        kw = dict(d)
        for k in ("encoder_widths", "decoder_widths"):
            if k in kw:
                kw[k] = tuple(kw[k])
        return cls(**kw)

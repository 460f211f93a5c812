"""The table top every scene stands on: :class:`TableSpec` (a rectangle in the world frame, with
the margin objects keep from its edge) and :data:`DEFAULT_TABLE`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgbot.scene.boxes import world_aabb

__all__ = ["TableSpec", "DEFAULT_TABLE"]


@dataclass(frozen=True)
class TableSpec:
    """A rectangular table top, axis-aligned in the world frame.

    Attributes:
        length: extent along world x, metres (> 0).
        width: extent along world y, metres (> 0).
        height: z of the top surface, metres.
        cx, cy: centre of the top, metres.
        margin: objects keep at least this far inside the edge, metres (>= 0).
        thickness: thickness of the slab used as the ``support_table`` box, metres (> 0).
    """

    length: float = 1.0
    width: float = 0.8
    height: float = 0.0
    cx: float = 0.0
    cy: float = 0.0
    margin: float = 0.02
    thickness: float = 0.05

    def __post_init__(self) -> None:
        for name in ("length", "width", "thickness"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"TableSpec.{name}: expected a finite number > 0 (metres), got {v!r}")
        for name in ("height", "cx", "cy", "margin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"TableSpec.{name}: expected a finite number (metres), got {v!r}")
        if self.margin < 0 or 2 * self.margin >= min(self.length, self.width):
            raise ValueError(
                f"TableSpec.margin: expected 0 <= margin < min(length, width)/2, got {self.margin!r}"
            )

    @property
    def xmin(self) -> float:
        return self.cx - self.length / 2

    @property
    def xmax(self) -> float:
        return self.cx + self.length / 2

    @property
    def ymin(self) -> float:
        return self.cy - self.width / 2

    @property
    def ymax(self) -> float:
        return self.cy + self.width / 2

    def box(self) -> np.ndarray:
        """The table slab as a box ``[l, w, h, cx, cy, cz, yaw]`` whose top is at ``height``."""
        return np.array(
            [self.length, self.width, self.thickness, self.cx, self.cy, self.height - self.thickness / 2, 0.0]
        )

    def contains(self, box: Any) -> bool:
        """True when the box's footprint lies inside the top, ``margin`` from the edge
        (a tolerance of 1e-9 m)."""
        a = world_aabb(box)
        eps = 1e-9
        return (
            a[3] - a[0] / 2 >= self.xmin + self.margin - eps
            and a[3] + a[0] / 2 <= self.xmax - self.margin + eps
            and a[4] - a[1] / 2 >= self.ymin + self.margin - eps
            and a[4] + a[1] / 2 <= self.ymax - self.margin + eps
        )

    def to_dict(self) -> dict[str, float]:
        return {
            k: float(getattr(self, k))
            for k in ("length", "width", "height", "cx", "cy", "margin", "thickness")
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TableSpec:
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"table: unknown keys {sorted(unknown)}")
        return cls(**{k: float(v) for k, v in data.items()})


#: The default table top: 1.0 m (x) by 0.8 m (y), top at z = 0, centred on the origin.
DEFAULT_TABLE = TableSpec(length=1.0, width=0.8, height=0.0, cx=0.0, cy=0.0, margin=0.03, thickness=0.05)

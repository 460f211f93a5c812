"""The defaults of :class:`~sgbot.imagine.imaginer.Imaginer` that ``sgbot imagine --help`` shows.

Plain data, no torch: the command line reads them from here without loading the networks.
"""

from __future__ import annotations

__all__ = ["IMAGINER_SEED", "POINTS_PER_OBJECT"]

#: Sampling seed of an :class:`~sgbot.imagine.imaginer.Imaginer`.
IMAGINER_SEED = 0
#: Points of each imagined object's cloud.
POINTS_PER_OBJECT = 2500

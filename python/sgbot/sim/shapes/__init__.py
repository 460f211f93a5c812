"""The procedural shapes of the object library: one seeded generator per object class.

:data:`GENERATORS` maps every library class to ``generator(rng) -> Built`` (:data:`parts.Built`:
visual components, convex collision pieces, the drawn shape parameters and a palette name) in a
construction frame whose bottom is at ``z = 0``; :func:`sgbot.sim.objects.make_object` joins,
centres and colours the result.  The generators live by kind: :mod:`.cutlery` (fork, knife,
spoons), :mod:`.vessels` (plate, bowl, cup, teapot, pitcher) and :mod:`.solids` (can, box,
obstacle), on the building blocks of :mod:`.parts`.  This package imports only
:mod:`sgbot.sim.meshes` (and shapely, on first use).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType

import numpy as np

from sgbot.sim.shapes.cutlery import fork, knife, spoon
from sgbot.sim.shapes.parts import Built
from sgbot.sim.shapes.solids import box, can, obstacle
from sgbot.sim.shapes.vessels import bowl, cup, pitcher, plate, teapot

__all__ = ["GENERATORS", "Built"]

#: The generator of every library class.
GENERATORS: Mapping[str, Callable[[np.random.Generator], Built]] = MappingProxyType(
    {
        "fork": fork,
        "knife": knife,
        "tablespoon": lambda r: spoon(r, False),
        "teaspoon": lambda r: spoon(r, True),
        "plate": plate,
        "bowl": bowl,
        "cup": cup,
        "teapot": teapot,
        "pitcher": pitcher,
        "can": can,
        "box": box,
        "obstacle": obstacle,
    }
)

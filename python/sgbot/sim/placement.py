"""Random, collision-free placement of objects on a :class:`~sgbot.sim.scene.Scene`'s table.

:class:`Placement` is the part of :class:`~sgbot.sim.scene.Scene` that draws poses:
:meth:`~Placement.free_spot` draws ``(x, y, yaw)`` spots whose footprints overlap no other
object's, :meth:`~Placement.scatter` places, settles and re-places a set of objects and says in
a :class:`PlacementReport` what it dropped.  Both are bounded (``tries`` draws, ``rounds``
re-placements).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sgbot.scene.boxes import box_footprint
from sgbot.sim.objects import ObjectModel

__all__ = ["Placement", "PlacementReport"]


@dataclass
class PlacementReport:
    """Outcome of :meth:`~sgbot.sim.scene.Scene.scatter`.

    Attributes:
        placed: node ids of the objects resting on the table at the end.
        dropped: ``(model key, reason)`` of each object given up on (no free spot, or it kept
            falling or tipping over).
        replaced: how many re-placements were made.
        steps: simulation steps run in all.
        settled: whether the last settle ended with every object at rest.
    """

    placed: list[int] = field(default_factory=list)
    dropped: list[tuple[str, str]] = field(default_factory=list)
    replaced: int = 0
    steps: int = 0
    settled: bool = True


class Placement:
    """Placement methods of :class:`~sgbot.sim.scene.Scene` (which provides ``table``,
    ``objects``, ``box``, ``add``, ``remove``, ``settle`` and ``on_table``)."""

    table: Any
    objects: dict[int, Any]
    _next_node: int

    def _footprint(self, model: ObjectModel, x: float, y: float, yaw: float, clearance: float) -> np.ndarray:
        size = model.size
        return box_footprint([size[0], size[1], size[2], x, y, 0.0, yaw], clearance)

    def free_spot(
        self,
        model: ObjectModel,
        rng: np.random.Generator,
        *,
        tries: int = 60,
        clearance: float = 0.01,
        region: tuple[float, float, float, float] | None = None,
        others: Iterable[np.ndarray] | None = None,
    ) -> tuple[float, float, float] | None:
        """A random ``(x, y, yaw)`` on the table where ``model``'s footprint (its box plus
        ``clearance`` metres) overlaps no other object's, or ``None`` after ``tries`` draws.
        ``region`` ``(xmin, xmax, ymin, ymax)`` limits the centre; ``others`` overrides the
        footprints to avoid (default: every object in the scene)."""
        from shapely.geometry import Polygon  # deferred: shapely loads only for placement

        t = self.table
        if others is None:
            polys = [Polygon(box_footprint(self.box(n), clearance)) for n in self.objects]
        else:
            polys = [Polygon(f) for f in others]
        for _ in range(int(tries)):
            yaw = float(rng.uniform(-math.pi, math.pi))
            fp = self._footprint(model, 0.0, 0.0, yaw, 0.0)
            hx, hy = np.abs(fp).max(axis=0)
            lo_x, hi_x = t.xmin + t.margin + hx, t.xmax - t.margin - hx
            lo_y, hi_y = t.ymin + t.margin + hy, t.ymax - t.margin - hy
            if region is not None:
                lo_x, hi_x = max(lo_x, region[0]), min(hi_x, region[1])
                lo_y, hi_y = max(lo_y, region[2]), min(hi_y, region[3])
            if lo_x > hi_x or lo_y > hi_y:
                continue
            x, y = float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y))
            cand = Polygon(self._footprint(model, x, y, yaw, clearance))
            if not any(cand.intersects(q) for q in polys):
                return (x, y, yaw)
        return None

    def scatter(
        self,
        models: Sequence[ObjectModel],
        rng: np.random.Generator,
        *,
        tries: int = 60,
        rounds: int = 3,
        clearance: float = 0.01,
        max_steps: int = 1200,
        nodes: Sequence[int] | None = None,
    ) -> PlacementReport:
        """Place ``models`` at random collision-free poses (yaw uniform) on the table, settle, and
        re-place (up to ``rounds`` times) the ones that fell off, tipped over or did not come to
        rest; objects still failing, or with no free spot in ``tries`` draws, are dropped and
        reported.  ``nodes`` gives their node ids (default: the next free ones)."""
        if nodes is not None and len(nodes) != len(models):
            raise ValueError(f"nodes: expected {len(models)} ids, got {len(nodes)}")
        report = PlacementReport()
        ids = list(nodes) if nodes is not None else [self._next_node + k for k in range(len(models))]
        pending = list(zip(ids, models))
        added: list[int] = []
        for node, model in pending:
            spot = self.free_spot(model, rng, tries=tries, clearance=clearance)
            if spot is None:
                report.dropped.append((model.key, f"no free spot on the table in {tries} tries"))
                continue
            self.add(model, spot, node=node)
            added.append(node)
        for rnd in range(rounds + 1):
            res = self.settle(max_steps)
            report.steps += res.steps
            report.settled = res.settled
            bad = [n for n in added if n in self.objects and (not self.on_table(n) or n in res.moving)]
            if not bad:
                break
            for n in bad:
                model = self.objects[n].model
                self.remove(n)
                if rnd == rounds:
                    report.dropped.append(
                        (model.key, f"still off the table or moving after {rounds} re-placements")
                    )
                    continue
                spot = self.free_spot(model, rng, tries=tries, clearance=clearance)
                if spot is None:
                    report.dropped.append((model.key, f"no free spot on the table in {tries} tries"))
                    continue
                self.add(model, spot, node=n)
                report.replaced += 1
        report.placed = [n for n in added if n in self.objects]
        return report

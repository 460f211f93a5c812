"""Settings of the execution stage: :class:`ExecutionConfig` (the loop's thresholds and bounds) and
:class:`ParkingArea` (the shelf beside the table where objects that leave the table go).

Every default of the loop is defined here, once; the command line, the demo and the evaluation read
them from these dataclasses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sgbot.base.checks import as_int
from sgbot.scene.table import TableSpec

__all__ = ["ExecutionConfig", "ParkingArea"]


@dataclass(frozen=True)
class ParkingArea:
    """Where objects that leave the table go: slots on a flat shelf beside the table.

    Slot ``k`` is at ``(x0 + (k // rows) * spacing, y0 - (k % rows) * spacing)`` on the shelf top
    ``z`` (metres, world frame). :meth:`beside` puts a shelf against the table's +x edge.

    Attributes:
        x0, y0: first slot centre, metres. spacing: distance between slot centres, metres.
        rows: slots per column (along y). columns: number of columns (slots = rows * columns).
        z: height of the shelf top, metres. extent: ``(xmin, xmax, ymin, ymax)`` of the shelf.
    """

    x0: float
    y0: float
    z: float
    spacing: float = 0.27
    rows: int = 3
    columns: int = 2
    extent: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    @classmethod
    def beside(
        cls, table: TableSpec, *, gap: float = 0.02, depth: float = 0.6, spacing: float = 0.27, rows: int = 3
    ) -> ParkingArea:
        """A shelf ``depth`` metres deep along x, ``gap`` metres right of the table, as wide as the
        table, its top level with the table top; ``rows`` slots along y."""
        xmin = table.xmax + gap
        xmax = xmin + depth
        columns = max(1, int((depth - 0.02) // spacing))
        y0 = (
            table.cy + (rows - 1) * spacing / 2
        )  # the first slot at the back, nearest a robot behind the table
        return cls(
            xmin + 0.01 + spacing / 2,
            y0,
            table.height,
            spacing,
            rows,
            columns,
            (xmin, xmax, table.ymin, table.ymax),
        )

    @property
    def slots(self) -> int:
        return self.rows * self.columns

    def slot(self, k: int) -> tuple[float, float]:
        """Centre ``(x, y)`` of slot ``k`` (metres)."""
        if not 0 <= k < self.slots:
            raise ValueError(f"k: expected a slot index in [0, {self.slots}), got {k!r}")
        return (self.x0 + (k // self.rows) * self.spacing, self.y0 - (k % self.rows) * self.spacing)


@dataclass(frozen=True)
class ExecutionConfig:
    """Settings of the execution loop (the steps are described in :mod:`sgbot.execute`).

    Attributes:
        sigma: occupancy threshold on the table plane, metres (the authors: 1e-4 on dense clouds).
        collision: also check the goal pose for convex-hull collisions (FCL).
        skip_classes: classes ignored by the occupancy and collision checks (the authors skip
            plates and the table).
        seeds, cutlery_seeds: seed presets of :func:`sgbot.match` (``cutlery_seeds`` ``None``: as
            ``seeds``; the authors' code uses ``"yaw20_flip"`` for cutlery).
        max_correspondence_distance: ICP pairing distance, metres.
        match_points: observed clouds are thinned to at most this many points (an even stride)
            before matching (0: no cap).
        fix_targets: the authors' target fix-up (scale the goal cloud to the observed height,
            align the bottoms) before matching.
        complete_shapes: the occupancy and collision checks see each other object as its observed
            cloud plus its goal cloud moved back to where it stands (the inverse of its match): a
            partial view misses the far side of an object (our addition; the authors use the
            observed cloud only).
        upright: objects stand on the table (or the parking shelf, level with it) before and
            after a move, so each match is projected to a turn about world z and a translation
            whose z lifts the object from the table top to the goal cloud's bottom. This removes
            the few degrees of tilt and the centimetres of sinking that ICP of a partial view
            leaves (the hidden bottom is not observed); ``False`` keeps the full 6-DoF result, as
            the authors do. Stacked starts are not modelled. A match that turns the object by
            more than ``upright_max_tilt`` (it lies on its side, e.g. after falling over) is kept
            whole, so that the move stands it up again.
        fallback_seeds: a match whose inlier fraction is below ``fallback_below[0]`` or whose
            inlier RMSE is above ``fallback_below[1]`` metres (a yaw-only seed cannot align an
            object lying on its side) is redone with these seeds and the better kept (``None``: never).
        place_tolerance: ``(metres, radians)`` within which an object counts as at its goal.
        anchor_tolerance: the same for the anchor (looser: it stays unless its goal differs more).
        fit_margin: symmetric objects: the unmoved cloud counts as fitting when its mean
            distance to the goal cloud is within this (metres) of the aligned cloud's.
        displaced_tolerance: a placed object whose observed cloud is on average this much
            farther (metres) from its goal cloud than when it was placed was pushed away (by a
            falling neighbour or the robot's arm) and is moved again (0: never re-checked).
        max_moves: bound on the executed moves (goal moves, parkings and temporary moves).
        max_attempts: goal moves per object that may fail before the object is given up.
        max_temporary: temporary moves per object.
        temporary_clearance: free margin around a temporary spot, metres.
        temporary_step: grid step of the temporary-spot search, metres.
        unknown: what to do with an observed object that has no goal and is not listed as
            removed: ``"error"`` (raise ``ValueError``), ``"park"`` or ``"ignore"``.
        record_images: render a top-down image after every step (``StepRecord.image``).
        num_threads: threads of the matching.
    """

    sigma: float = 0.005
    collision: bool = True
    skip_classes: tuple[str, ...] = ("plate", "support_table")
    seeds: str = "yaw20"
    cutlery_seeds: str | None = None
    max_correspondence_distance: float = 0.02
    match_points: int = 400
    fix_targets: bool = False
    complete_shapes: bool = True
    upright: bool = True
    upright_max_tilt: float = math.radians(25.0)
    fallback_seeds: str | None = "euler125_open"
    fallback_below: tuple[float, float] = (0.9, 0.006)
    place_tolerance: tuple[float, float] = (0.015, math.radians(12.0))
    anchor_tolerance: tuple[float, float] = (0.03, math.radians(20.0))
    fit_margin: float = 0.0015
    displaced_tolerance: float = 0.012
    max_moves: int = 40
    max_attempts: int = 3
    max_temporary: int = 2
    temporary_clearance: float = 0.015
    temporary_step: float = 0.02
    unknown: str = "error"
    record_images: bool = False
    num_threads: int = 1

    def __post_init__(self) -> None:
        if not (self.sigma > 0 and math.isfinite(self.sigma)):
            raise ValueError(f"sigma: expected metres > 0, got {self.sigma!r}")
        for name in ("max_moves", "max_attempts", "match_points", "max_temporary"):
            as_int(getattr(self, name), name, minimum=0)
        as_int(self.max_attempts, "max_attempts", minimum=1)
        for name in ("place_tolerance", "anchor_tolerance"):
            v = getattr(self, name)
            if len(v) != 2 or not all(x > 0 for x in v):
                raise ValueError(f"{name}: expected (metres > 0, radians > 0), got {v!r}")
        if self.unknown not in ("error", "park", "ignore"):
            raise ValueError(f"unknown: expected 'error', 'park' or 'ignore', got {self.unknown!r}")
        if not (self.temporary_step > 0 and self.temporary_clearance >= 0):
            raise ValueError(
                f"temporary_step, temporary_clearance: expected > 0 and >= 0 metres, got "
                f"{self.temporary_step!r}, {self.temporary_clearance!r}"
            )
        from sgbot.native.match import seed_rotations  # deferred: loads sgbot._core (CLI reads defaults)

        seed_rotations(self.seeds)
        if self.fallback_seeds is not None:
            seed_rotations(self.fallback_seeds)
        if self.cutlery_seeds is not None:
            seed_rotations(self.cutlery_seeds)

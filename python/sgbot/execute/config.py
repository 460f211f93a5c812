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
        refine_points: ... and to at most this many for the last planar refinement of a standing
            object's chosen fit (a cup's handle is a few dozen of 400 points; 0: no cap).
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
            object lying on its side), whose observed top differs from its goal's height by more
            than 1 cm and 15 %, or whose object's last move failed, is redone with these seeds and
            the better kept (``None``: never).
        tilt_evidence: ... but a redone match that tips a standing object over (beyond
            ``upright_max_tilt``) is kept only when its score is below this share of the first
            one's (a cup lying on its side fits an upright goal badly: measured 0.3 of the score;
            a standing object's tilted twin fits about as well).
        planar: a standing object's heading is chosen by planar fits: the match projected
            upright and turned every 10 degrees about the goal's vertical axis (the best of each
            quarter refined), the loop's prior estimate and the current pose, each refined by ICP
            over turns about z and shifts on the table, the best score kept
            (:mod:`sgbot.execute.planar`; our addition: six-DoF scores barely tell a knife from its
            half turn, planar ones do).
        heading_tie: a planar fit earlier in that list (the prior, the current pose) wins when its
            score is within this share of the best one's ...
        ambiguity_band: ... or within this share when a fit 30 degrees or more from the best
            heading also scores within it (:func:`~sgbot.execute.planar.rivals`: the view does not
            single out a heading, as for a cup whose handle no view sees; a fresh view's noise must
            not turn a placed cup away).
        free_space: planar fits that the cameras would have looked through (the whole goal cloud
            brought back by the fit puts a surface where a view saw farther, outside the object's
            mask: a cup's handle in the open) in a share more than ``free_space_slack`` above the
            least such share of the fits are dropped (:mod:`sgbot.execute.visibility`; our
            addition: a view that misses a cup's handle fits every heading, but not every heading
            hides the handle from it).
        place_tolerance: ``(metres, radians)`` within which an object counts as at its goal.
        anchor_tolerance: the same for the anchor (looser: it stays unless its goal differs more).
        fit_margin: a match within the turn tolerance (modulo the symmetry; or a turn the last move
            carried out and the view proposes again) whose centroid motion is within twice the
            place tolerance: the unmoved cloud counts as fitting when its mean
            distance to the goal cloud is within this (metres) of the aligned cloud's.
        turn_fit_margin: the same margin for a turn the last move carried out and the view proposes
            again (stricter: a cup turned the wrong way gets its true error proposed again too, and
            its aligned cloud fitted 1.2 mm better; an imagined cup's biased heading 0.4-1.1 mm, and
            0.5 mm left five such cups unplaced on the test split, docs/evaluation.md).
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
    refine_points: int = 1500
    fix_targets: bool = False
    complete_shapes: bool = True
    upright: bool = True
    upright_max_tilt: float = math.radians(25.0)
    fallback_seeds: str | None = "euler125_open"
    fallback_below: tuple[float, float] = (0.9, 0.006)
    tilt_evidence: float = 0.6
    planar: bool = True
    heading_tie: float = 0.03
    ambiguity_band: float = 0.1
    free_space: bool = True
    free_space_slack: float = 0.02
    place_tolerance: tuple[float, float] = (0.015, math.radians(12.0))
    anchor_tolerance: tuple[float, float] = (0.03, math.radians(20.0))
    fit_margin: float = 0.0015
    turn_fit_margin: float = 0.001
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
        for name in ("max_moves", "max_attempts", "match_points", "refine_points", "max_temporary"):
            as_int(getattr(self, name), name, minimum=0)
        as_int(self.max_attempts, "max_attempts", minimum=1)
        for name in ("place_tolerance", "anchor_tolerance"):
            v = getattr(self, name)
            if len(v) != 2 or not all(x > 0 for x in v):
                raise ValueError(f"{name}: expected (metres > 0, radians > 0), got {v!r}")
        if not (0 < self.tilt_evidence <= 1):
            raise ValueError(f"tilt_evidence: expected a share in (0, 1], got {self.tilt_evidence!r}")
        if not (0 <= self.free_space_slack < 1):
            raise ValueError(f"free_space_slack: expected a share in [0, 1), got {self.free_space_slack!r}")
        if not (0 <= self.ambiguity_band < 1):
            raise ValueError(f"ambiguity_band: expected a share in [0, 1), got {self.ambiguity_band!r}")
        if not (0 <= self.heading_tie < 1):
            raise ValueError(f"heading_tie: expected a share in [0, 1), got {self.heading_tie!r}")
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

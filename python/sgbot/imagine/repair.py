"""The last fix-up: imagined boxes that break edges of the goal graph or overlap, repaired by the
layout solver (:func:`satisfy_graph`).

A generative layout satisfies most edges but not all; :func:`sgbot.graph.solve_layout`, started
at the imagined centres with the boxes' own sizes and yaws and the anchor fixed, moves boxes only
as far as the violations need, and the repair is kept only when it is better.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph import satisfied, solve_layout
from sgbot.imagine.fixups import checked_box
from sgbot.scene.boxes import footprint_overlaps

__all__ = ["satisfy_graph"]


def satisfy_graph(
    boxes: Mapping[int, Any],
    graph: Any,
    table: Any,
    *,
    anchor: int | None = None,
    seed: int = 0,
    restarts: int = 0,
    drop_rounds: int = 0,
    max_iter: int = 200,
    gap: float = 0.01,
    min_overlap_area: float = 1e-4,
) -> tuple[dict[int, np.ndarray], dict[str, Any]]:
    """Repair imagined boxes that break edges of the goal graph or overlap, moving them as little as needed.

    A generative layout satisfies most edges but not all (a few centimetres on the wrong side of
    a neighbour, two footprints that touch); execution would then build a scene that does not
    match the user's graph. The layout solver (:func:`sgbot.graph.solve_layout`) is run with the
    boxes' own sizes and yaws, the anchor fixed where it is, and its first start at the imagined
    centres with hard terms only, so boxes move only as far as the violations need. The
    repair is kept only if it breaks fewer edges without adding overlaps, or as many edges with
    fewer overlaps; otherwise the boxes are returned unchanged.

    Args:
        boxes: ``{node: (7,)}`` world-frame boxes of the graph's objects (metres, radians).
        graph: the goal :class:`~sgbot.graph.SceneGraph` (``support_table`` nodes are the table).
        table: the :class:`~sgbot.graph.TableSpec`.
        anchor: the node that must not move (``None``: none).
        seed: the solver's seed (its fallback starts are seeded).
        restarts: seeded solver starts after the warm start, per round (0: the warm start only;
            seeded starts build a new layout rather than repair this one).
        drop_rounds: rounds that each set aside one edge the others make impossible (0: none;
            on the test split they bought nothing for their time).
        max_iter: optimiser iterations per solver start.
        gap: free space the solver keeps between boxes it separates, metres.
        min_overlap_area: footprints (same height level) overlapping by more than this many m^2
            count as overlapping.

    Returns:
        ``(boxes, report)``: ``report`` holds ``broken_before``/``broken_after`` (edges that do
        not hold), ``overlaps_before``/``overlaps_after``, ``applied`` and ``moved_cm``
        ``{node: distance}`` for the boxes that moved, or ``skipped`` with the reason.
    """
    out = {n: checked_box(b, f"boxes[{n}]").copy() for n, b in boxes.items()}
    cls_of = graph.classes
    table_nodes = [n for n, c in cls_of.items() if c == vocab.SUPPORT_CLASS]
    objects = [n for n in cls_of if n not in table_nodes]
    missing = [n for n in objects if n not in out]
    if missing:
        raise ValueError(f"boxes: no box for graph node(s) {missing}")
    floor = {n: round(float(out[n][5] - out[n][2] / 2), 3) for n in objects}

    def judge(bx: Mapping[int, np.ndarray]) -> tuple[int, int]:
        return _broken_and_overlapping(graph, bx, objects, floor, table, min_overlap_area)

    broken0, overlaps0 = judge(out)
    report: dict[str, Any] = {"broken_before": broken0, "overlaps_before": overlaps0, "applied": False}
    if broken0 == 0 and overlaps0 == 0:
        report.update(broken_after=0, overlaps_after=0)
        return out, report
    try:
        layout = _warm_layout(
            out,
            graph,
            objects,
            table,
            anchor,
            seed,
            restarts=restarts,
            gap=gap,
            drop_rounds=drop_rounds,
            max_iter=max_iter,
        )
    except ValueError as exc:  # e.g. a box larger than the table, or an anchor over its edge
        report.update(broken_after=broken0, overlaps_after=overlaps0, skipped=str(exc))
        return out, report
    repaired = {n: out[n].copy() for n in out}
    for n in objects:
        repaired[n][3:6] = layout.boxes[n][3:6]
    broken1, overlaps1 = judge(repaired)
    better = (broken1 < broken0 and overlaps1 <= overlaps0) or (broken1 == broken0 and overlaps1 < overlaps0)
    report.update(
        broken_after=broken1 if better else broken0, overlaps_after=overlaps1 if better else overlaps0
    )
    if not better:
        report["skipped"] = (
            f"the solver's layout breaks {broken1} edge(s) with {overlaps1} overlap(s): not better"
        )
        return out, report
    report["applied"] = True
    report["moved_cm"] = {
        str(n): round(float(np.linalg.norm(repaired[n][3:6] - out[n][3:6])) * 100, 2)
        for n in objects
        if np.linalg.norm(repaired[n][3:6] - out[n][3:6]) > 1e-6
    }
    return repaired, report


def _broken_and_overlapping(
    graph: Any,
    boxes: Mapping[int, np.ndarray],
    objects: Sequence[int],
    floor: Mapping[int, float],
    table: Any,
    min_area: float,
) -> tuple[int, int]:
    """``(edges of graph that do not hold, overlapping footprint pairs)`` of the objects' boxes;
    footprints are compared among the boxes of one height level (``floor``)."""
    rep = satisfied(graph, {n: boxes[n] for n in objects}, table=table)
    broken = sum(1 for c in rep.checks if c.holds is False)
    levels: dict[float, list[int]] = {}
    for n in objects:
        levels.setdefault(floor[n], []).append(n)
    return broken, sum(len(footprint_overlaps({n: boxes[n] for n in ns}, min_area)) for ns in levels.values())


def _warm_layout(
    boxes: Mapping[int, np.ndarray],
    graph: Any,
    objects: Sequence[int],
    table: Any,
    anchor: int | None,
    seed: int,
    *,
    restarts: int,
    gap: float,
    drop_rounds: int,
    max_iter: int,
) -> Any:
    """The layout solver started at the boxes' centres, with their sizes and yaws and the anchor
    kept where it is (:func:`satisfy_graph`)."""
    anchor_pose = None
    if anchor is not None and anchor in boxes:
        anchor_pose = (float(boxes[anchor][3]), float(boxes[anchor][4]), float(boxes[anchor][6]))
    return solve_layout(
        graph,
        {n: boxes[n][:3] for n in objects},
        table,
        seed,
        anchor=anchor if anchor_pose is not None else None,
        anchor_pose=anchor_pose,
        yaw={n: float(boxes[n][6]) for n in objects},
        yaw_jitter=0.0,
        start={n: boxes[n][3:5] for n in objects},
        restarts=restarts,
        gap=(gap, gap),
        drop_rounds=drop_rounds,
        max_iter=max_iter,
        align_jitter=0.0,
    )

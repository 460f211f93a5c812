"""Graph-only placement: a layout solver that realises a scene graph on a table.

Given a graph, object sizes and a :class:`~sgbot.scene.table.TableSpec`, :func:`solve_layout`
places every object (centre ``x, y`` and ``yaw`` on the table, ``z`` from what it rests on) so
that the relations hold *as judged by the labelling tests* of :mod:`sgbot.graph.relations`, with
no two objects overlapping and every footprint inside the table (``table.margin`` from the edge).
It is used by the dataset generator to make goal scenes and is the non-learned "graph-only
placement" baseline of the evaluation.

How it works (all bounded, all seeded):

1. Contradictions found by :func:`~sgbot.graph.validation.validate` are resolved up front: of the
   edges of each contradiction the first in graph order is kept and the others are set aside
   (they are reported, with the contradiction, if they do not happen to hold).
2. Support edges (standing on / lying on / lying in another object) stack the subject on its
   support: ``z`` follows, ``x, y`` stay over the support's footprint.  Edges to a
   ``support_table`` node hold for objects resting on the table.
3. The ``x, y`` of the free objects minimise a penalty: squared hinge violations of the
   relation tests (with ``margin`` to spare), of non-overlap (with a seeded ``gap``) and of the
   table bounds (as box bounds), plus weak springs for a tidy look (objects ordered along one
   axis are aligned on the other with a seeded offset and spaced by about the gap; everything is
   pulled gently towards the anchor).  A projected L-BFGS runs from ``restarts`` seeded starts (ordered
   by the relations, or uniform), with at most ``max_iter`` iterations each; the best result
   by (unsatisfied edges, overlaps, penalty) wins, and a perfect one stops the search.  A warm start
   (``start=``, the repair of a given layout) minimises the same penalty natively
   (:class:`sgbot.native.layout.LayoutProblem`, ``cpp/src/layout.cpp``; an 8-object repair
   55.7 -> 8.7 ms, benchmarks/README.md); the seeded starts keep the NumPy optimiser, whose
   arithmetic the dataset's layouts depend on bit for bit.
4. ``symmetrical to`` edges are snapped to equal centres; the layout is judged with
   :func:`~sgbot.graph.relations.satisfied`, and every edge that does not hold is reported with a
   reason (contradiction, an impossible support or proximity, no room on an axis, or the closest
   miss of the optimiser).

The anchor (``anchor="auto"``: the first plate, else the largest footprint) keeps
``anchor_pose`` (where it stood in the initial scene) or sits near the table centre.  Objects
that have sizes but are not in the graph (obstacles the commonsense rules removed) leave the
table: they get parking poses in a row beyond the table's +x edge and are listed in
:attr:`Layout.off_table`.

Sizes are ``(l, w, h)`` in metres in the object's own frame (``l`` along its x axis); boxes in the
result are ``[l, w, h, cx, cy, cz, yaw]`` in the world frame (z-up, +x right, +y away from the
viewer), ``yaw`` in radians about +z.

The steps, one module each (every step is a module-level function with its own docstring), and the
result types:

* :mod:`~sgbot.graph.solver.checks`: the arguments;
* :mod:`~sgbot.graph.solver.problem`: steps 1 and 2, the anchor, the yaws and the centre limits
  (a :class:`~sgbot.graph.solver.problem.Problem`);
* :mod:`~sgbot.graph.solver.terms`: the penalty's terms and its NumPy reference;
* :mod:`~sgbot.graph.solver.optimise`: the starts and the optimiser runs (step 3);
* :mod:`~sgbot.graph.solver.rounds`: the drop rounds around them;
* :mod:`~sgbot.graph.solver.report`: reasons, off-table parking and the :class:`Layout` (step 4);
* :mod:`~sgbot.graph.solver.result`: what the solver returns (:class:`Pose2D`,
  :class:`UnsatisfiedEdge`, :class:`Layout`).

Seeded draws, in order: yaw jitters, the anchor offset, the gap, then per optimisation the
spacing/alignment draws of the terms and the starts' draws.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from sgbot.graph.core import SceneGraph
from sgbot.graph.relations import DEFAULT_TESTS, RelationTests
from sgbot.graph.solver.checks import as_rng, check_options, check_sizes, check_start
from sgbot.graph.solver.problem import (
    Problem,
    choose_anchor,
    draw_yaws,
    frame_problem,
    place_anchor,
    resolve_anchor,
    resting_heights,
    set_contradictions_aside,
    support_tree,
)
from sgbot.graph.solver.report import make_layout
from sgbot.graph.solver.result import Layout, Pose2D, UnsatisfiedEdge
from sgbot.graph.solver.rounds import search
from sgbot.scene.table import TableSpec

__all__ = ["Pose2D", "UnsatisfiedEdge", "Layout", "solve_layout", "build_problem", "choose_anchor"]


def solve_layout(
    graph: SceneGraph,
    sizes: Mapping[int, Any],
    table: TableSpec,
    rng: int | np.random.Generator,
    *,
    anchor: int | str | None = "auto",
    anchor_pose: Pose2D | tuple[float, ...] | None = None,
    yaw: Mapping[int, float] | None = None,
    yaw_jitter: float = 0.05,
    gap: tuple[float, float] = (0.015, 0.04),
    align_jitter: float = 0.01,
    margin: float = 0.01,
    restarts: int = 6,
    max_iter: int = 200,
    tests: RelationTests = DEFAULT_TESTS,
    start: Mapping[int, Any] | None = None,
    drop_rounds: int = 8,
) -> Layout:
    """Place the objects of ``graph`` on ``table`` so that its relations hold.

    Args:
        graph: the goal graph.
        sizes: ``{node id: (l, w, h)}`` metres, object frame, for every object node
            (``support_table`` nodes need none: they are the table).  Ids not in the graph leave
            the table (see :attr:`Layout.off_table`).
        table: the table top.
        rng: seed or ``numpy.random.Generator``; the same seed gives the same layout.
        anchor: ``"auto"`` (:func:`choose_anchor`), a node id, or ``None`` for no fixed object.
        anchor_pose: where the anchor stands (``Pose2D`` or ``(x, y[, yaw])``); ``None``: the table
            centre plus a seeded offset of about 2 cm.
        yaw: base yaw per node in radians (default 0); a seeded jitter of ``yaw_jitter`` (standard
            deviation, radians) is added to every object but the anchor.
        gap: the free space between neighbours is drawn uniformly from this range, metres.
        align_jitter: standard deviation of the offsets between aligned neighbours, metres.
        margin: slack kept beyond each relation test, metres (so small disturbances, such as
            physics settling, do not flip a relation).
        restarts: optimiser starts at most (>= 1; 0 with ``start``: the warm start only).
        max_iter: optimiser iterations per start at most (>= 1).
        tests: relation thresholds used to judge the layout.
        start: ``{node id: (x, y)}`` world metres, a warm start (e.g. an imagined layout to
            repair): the first optimiser start of every round begins here and keeps only the hard
            terms (relations, non-overlap, table bounds; no tidiness springs, no pull to the
            centre) and a weak spring to the start, so a layout that nearly holds moves only as
            far as its violations need.
            Nodes it lacks start where the usual starts put them. ``None``: seeded starts only.
        drop_rounds: when edges stay unsatisfied, up to this many rounds each set aside one of
            them and solve again (kept if fewer edges fail); 0 keeps every edge.

    Returns:
        A :class:`Layout`; ``layout.unsatisfied`` lists every edge that does not hold and why.

    Raises:
        ValueError: naming the argument, for missing or bad sizes, an object larger than the
            table, a bad anchor or anchor pose, or bad numeric options.
    """
    # Long by its docstring (every option) only: the body is the steps, one call each, in the order
    # of their seeded draws.
    if not isinstance(graph, SceneGraph):
        raise ValueError(f"graph: expected a SceneGraph, got {type(graph).__name__}")
    if not isinstance(table, TableSpec):
        raise ValueError(f"table: expected a TableSpec, got {type(table).__name__}")
    if not isinstance(sizes, Mapping):
        raise ValueError(f"sizes: expected a mapping {{node id: (l, w, h)}}, got {type(sizes).__name__}")
    gen = as_rng(rng)
    check_options(
        restarts=restarts,
        drop_rounds=drop_rounds,
        max_iter=max_iter,
        gap=gap,
        yaw_jitter=yaw_jitter,
        align_jitter=align_jitter,
        margin=margin,
        start=start,
    )
    yaw = dict(yaw or {})
    start_xy = check_start(start)
    objects, table_nodes, size, off_sizes = check_sizes(graph, sizes, yaw)

    problem, active, static, set_aside = build_problem(  # 1. contradictions, 2. supports, the terms
        graph,
        table,
        tests,
        gen,
        objects=objects,
        table_nodes=table_nodes,
        size=size,
        anchor=anchor,
        anchor_pose=anchor_pose,
        yaw=yaw,
        yaw_jitter=yaw_jitter,
        gap=gap,
        align_jitter=align_jitter,
        margin=margin,
        max_iter=max_iter,
        start=start_xy,
    )
    found = search(problem, active, static, set_aside, restarts, drop_rounds, gen)  # 3. optimise
    return make_layout(problem, found, active, set_aside, static, off_sizes, yaw)  # 4. judge and report


def build_problem(
    graph: SceneGraph,
    table: TableSpec,
    tests: RelationTests,
    gen: np.random.Generator,
    *,
    objects: Any,
    table_nodes: Any,
    size: Any,
    anchor: int | str | None,
    anchor_pose: Pose2D | tuple[float, ...] | None,
    yaw: Mapping[int, float],
    yaw_jitter: float,
    gap: tuple[float, float],
    align_jitter: float,
    margin: float,
    max_iter: int,
    start: Any,
) -> tuple[Problem, Any, Any, Any]:
    """The steps of :func:`solve_layout` before the optimiser, in the order of their seeded draws:
    contradictions set aside, the support tree, resting heights, the anchor, yaws, the anchor's pose
    and the term arrays.  ``objects, table_nodes, size`` are :func:`check_sizes`'s; ``start`` is
    :func:`check_start`'s.  Returns ``(problem, active edges, static supports, set-aside edges)``."""
    set_aside, active = set_contradictions_aside(graph)
    parent, static = support_tree(graph, active, size, table_nodes, tests)
    bottom = resting_heights(objects, parent, size, table.height)
    anchor_id = resolve_anchor(graph, anchor, objects, parent, size, anchor_pose)
    yaws = draw_yaws(gen, objects, yaw, yaw_jitter, anchor_id)
    apose = place_anchor(gen, anchor_id, anchor_pose, yaws, table)
    if apose is not None:
        yaws[anchor_id] = apose.yaw
    problem = frame_problem(
        graph,
        table,
        tests,
        gen,
        objects=objects,
        table_nodes=table_nodes,
        size=size,
        parent=parent,
        bottom=bottom,
        anchor_id=anchor_id,
        apose=apose,
        yaws=yaws,
        gap_range=gap,
        align_jitter=align_jitter,
        margin=margin,
        max_iter=max_iter,
        start=start,
    )
    return problem, active, static, set_aside

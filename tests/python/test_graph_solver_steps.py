"""The layout solver's steps, each on its own, against small cases that can be checked by hand.

Sizes are (l, w, h) metres; the table is 1.0 x 0.8 m at height 0 with a 2 cm margin unless said.
"""

import math

import numpy as np
import pytest

from sgbot.graph import Edge, Pose2D, SceneGraph, TableSpec, solve_layout
from sgbot.graph.relations import DEFAULT_TESTS
from sgbot.graph.solver import build_problem
from sgbot.graph.solver.checks import as_rng, check_options, check_size, check_sizes, check_start
from sgbot.graph.solver.optimise import (
    Runner,
    minimize_box,
    optimise,
    push_overlaps_apart,
    ranked_start,
    seeded_start,
    warm_start_point,
)
from sgbot.graph.solver.problem import (
    centre_limits,
    choose_anchor,
    draw_yaws,
    half_extents,
    place_anchor,
    resolve_anchor,
    resting_heights,
    set_contradictions_aside,
    support_tree,
)
from sgbot.graph.solver.report import order_room, park_off_table, room_reason, unsatisfied_edges
from sgbot.graph.solver.rounds import DROPPED_REASON, Search, failing_edges, search
from sgbot.graph.solver.terms import (
    W_HARD,
    build_terms,
    close_terms,
    free_edges,
    order_terms,
    pair_terms,
    penalty,
    support_terms,
)
from sgbot.native.layout import TERM_NAMES

TABLE = TableSpec(length=1.0, width=0.8, height=0.0)
PLATE, FORK, CUP, BOWL = (0.26, 0.26, 0.02), (0.03, 0.19, 0.015), (0.09, 0.08, 0.1), (0.16, 0.16, 0.07)


def problem(graph, sizes, *, seed=0, table=TABLE, anchor="auto", anchor_pose=None, start=None, **kw):
    """The steps of solve_layout up to the Problem (same order, same draws), and what they made."""
    gen = np.random.default_rng(seed)
    objects, table_nodes, size, _ = check_sizes(graph, sizes, {})
    p, active, static, set_aside = build_problem(
        graph,
        table,
        DEFAULT_TESTS,
        gen,
        objects=objects,
        table_nodes=table_nodes,
        size=size,
        anchor=anchor,
        anchor_pose=anchor_pose,
        yaw={},
        yaw_jitter=kw.get("yaw_jitter", 0.0),
        gap=kw.get("gap", (0.02, 0.02)),
        align_jitter=kw.get("align_jitter", 0.0),
        margin=kw.get("margin", 0.01),
        max_iter=kw.get("max_iter", 200),
        start=check_start(start),
    )
    return p, gen, active, static, set_aside


# ---------------------------------------------------------------------------------------- checks
def test_checks_name_the_argument():
    g = np.random.default_rng(3)
    assert as_rng(g) is g
    assert as_rng(5).random() == np.random.default_rng(5).random()
    with pytest.raises(ValueError, match="rng"):
        as_rng(True)
    np.testing.assert_array_equal(check_size([0.1, 0.2, 0.3], 4), [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match=r"sizes\[4\].*> 0"):
        check_size((0.1, 0.0, 0.3), 4)
    ok = dict(restarts=1, drop_rounds=0, max_iter=1, gap=(0.0, 0.0), yaw_jitter=0, align_jitter=0, margin=0)
    check_options(**ok, start=None)
    check_options(**{**ok, "restarts": 0}, start={1: (0, 0)})  # 0 starts: only with a warm start
    for bad, match in (
        ({"restarts": 0}, "restarts: expected an int >= 1"),
        ({"drop_rounds": -1}, "drop_rounds"),
        ({"max_iter": 2.0}, "max_iter"),
        ({"gap": (0.03, 0.01)}, "gap"),
        ({"margin": float("nan")}, "margin"),
    ):
        with pytest.raises(ValueError, match=match):
            check_options(**{**ok, **bad}, start=None)
    assert check_start(None) == {}
    np.testing.assert_array_equal(check_start({2: [0.1, -0.2]})[2], [0.1, -0.2])


def test_check_sizes_splits_objects_tables_and_off_table_ones():
    g = SceneGraph({0: "support_table", 1: "plate", 2: "fork"}, [(1, "lying on", 0)])
    objects, tables, size, off = check_sizes(g, {2: FORK, 1: PLATE, 9: CUP}, {})
    assert (objects, tables, list(size), list(off)) == ([1, 2], [0], [1, 2], [9])
    with pytest.raises(ValueError, match=r"no \(l, w, h\) for node\(s\) \[2\]"):
        check_sizes(g, {1: PLATE}, {})
    with pytest.raises(ValueError, match=r"yaw\[1\]"):
        check_sizes(g, {1: PLATE, 2: FORK}, {1: float("inf")})


# ---------------------------------------------------------------------------------------- steps 1-2
def test_contradictions_keep_the_first_edge_and_set_the_others_aside():
    g = SceneGraph(
        {0: "plate", 1: "fork", 2: "cup", 3: "support_table"},
        [(1, "left", 0), (1, "right", 0), (2, "none", 0), (3, "left", 0), (2, "behind", 0)],
    )
    set_aside, active = set_contradictions_aside(g)
    assert set(set_aside) == {Edge(1, "right", 0), Edge(3, "left", 0)}  # table as subject: always aside
    assert set_aside[Edge(1, "right", 0)].startswith("contradiction (opposite)")
    assert active == [Edge(1, "left", 0), Edge(2, "behind", 0)]  # graph order, no 'none' edge


def test_support_tree_stacks_and_says_why_it_cannot():
    g = SceneGraph(
        {0: "support_table", 1: "bowl", 2: "fork", 3: "cup", 4: "plate"},
        [
            (2, "lying in", 1),
            (2, "lying on", 4),
            (3, "lying on", 0),
            (1, "standing on", 0),
            (2, "lying on", 0),
        ],
    )
    size = {1: np.array(BOWL), 2: np.array(FORK), 3: np.array(CUP), 4: np.array(PLATE)}
    _, active = set_contradictions_aside(g)
    parent, static = support_tree(g, active, size, [0], DEFAULT_TESTS)
    assert parent == {2: (1, "lying in")}  # the first support of the fork wins
    assert "already rests on bowl(id 1)" in static[Edge(2, "lying on", 4)]
    assert "is not flat" in static[Edge(3, "lying on", 0)]  # 0.1 m >= 0.25 x 0.09 m: the cup stands
    assert "rests on bowl(id 1), not on the table" in static[Edge(2, "lying on", 0)]
    assert Edge(1, "standing on", 0) not in static
    # heights: a fork lying in the bowl rests on the bowl's bottom; a cup on a plate on its top
    assert resting_heights([1, 2], parent, size, 0.7) == {1: 0.7, 2: 0.7}
    on_plate = {3: (4, "standing on")}
    assert resting_heights([3, 4], on_plate, size, 0.7) == {3: pytest.approx(0.72), 4: 0.7}


def test_anchor_yaws_and_pose():
    g = SceneGraph({0: "cup", 1: "plate", 2: "bowl"})
    size = {0: np.array(CUP), 1: np.array(PLATE), 2: np.array(BOWL)}
    assert resolve_anchor(g, "auto", [0, 1, 2], {}, size, None) == 1 == choose_anchor(g, size)
    assert choose_anchor(SceneGraph({0: "cup", 2: "bowl"}), size) == 2  # the largest footprint
    with pytest.raises(ValueError, match="rests on another object"):
        resolve_anchor(g, 2, [0, 1, 2], {2: (1, "standing on")}, size, None)
    with pytest.raises(ValueError, match="anchor_pose: given, but there is no anchor"):
        resolve_anchor(g, None, [0, 1, 2], {}, size, (0.0, 0.0))
    # yaws: one clipped normal draw per object but the anchor, in order
    ref = np.random.default_rng(1)
    expect = {0: 0.5 + float(np.clip(ref.normal(0, 0.05), -0.15, 0.15)), 1: 0.0}
    expect[2] = float(np.clip(ref.normal(0, 0.05), -0.15, 0.15))
    assert draw_yaws(np.random.default_rng(1), [0, 1, 2], {0: 0.5}, 0.05, 1) == expect
    # the anchor pose: the table centre plus a 2 cm normal offset, or as given (yaw kept for (x, y))
    off = np.random.default_rng(2).normal(0.0, 0.02, size=2)
    got = place_anchor(np.random.default_rng(2), 1, None, {1: 0.3}, TableSpec(cx=0.5))
    assert got == Pose2D(0.5 + float(off[0]), float(off[1]), 0.3)
    assert place_anchor(np.random.default_rng(2), 1, (0.1, 0.2), {1: 0.3}, TABLE) == Pose2D(0.1, 0.2, 0.3)
    assert place_anchor(np.random.default_rng(2), None, None, {}, TABLE) is None


def test_half_extents_and_centre_limits():
    np.testing.assert_allclose(half_extents(np.array([0.2, 0.1, 0.05]), 0.0), [0.1, 0.05])
    np.testing.assert_allclose(half_extents(np.array([0.2, 0.1, 0.05]), math.pi / 2), [0.05, 0.1])
    g = SceneGraph({0: "plate", 1: "fork"})
    size = {0: np.array(PLATE), 1: np.array(FORK)}
    H, lo, hi = centre_limits(g, [0, 1], size, {0: 0.0, 1: 0.0}, TABLE, 0, Pose2D(0.0, 0.0))
    np.testing.assert_allclose(H, [[0.13, 0.13], [0.015, 0.095]])
    np.testing.assert_allclose(lo, [[-0.5 + 0.02 + 0.13, -0.4 + 0.02 + 0.13], [-0.465, -0.285]])
    np.testing.assert_allclose(hi, -lo)
    with pytest.raises(ValueError, match="anchor_pose: the anchor plate"):
        centre_limits(g, [0, 1], size, {0: 0.0, 1: 0.0}, TABLE, 0, Pose2D(0.4, 0.0))
    with pytest.raises(ValueError, match=r"sizes\[0\]: footprint 0.260 x 0.260 m"):
        centre_limits(g, [0], size, {0: 0.0}, TableSpec(length=0.28, width=0.28), None, None)


def test_frame_problem_fixes_the_anchor_and_draws_the_gap_last():
    g = SceneGraph({0: "plate", 1: "fork", 2: "bowl", 3: "cup"}, [(1, "left", 0), (3, "standing on", 2)])
    p, gen, _, _, _ = problem(
        g, {0: PLATE, 1: FORK, 2: BOWL, 3: CUP}, anchor_pose=(0.1, 0.0), gap=(0.01, 0.03)
    )
    assert p.anchor_id == 0 and p.var.tolist() == [1, 2, 3]
    np.testing.assert_array_equal(p.centre, [0.1, 0.0])
    assert p.level == {0: -1, 1: -1, 2: -1, 3: 2}
    np.testing.assert_allclose(p.zc, [0.01, 0.0075, 0.035, 0.07 + 0.05])
    assert p.gap == float(np.random.default_rng(0).uniform(0.01, 0.03))  # the only draw so far
    boxes = p.boxes(np.zeros((4, 2)))
    assert list(boxes) == [0, 1, 2, 3]
    np.testing.assert_allclose(boxes[3], [*CUP, 0.0, 0.0, 0.12, 0.0])
    assert p.overlaps(boxes) == [(0, 1), (0, 2), (1, 2)]  # the cup is on another level


# ---------------------------------------------------------------------------------------- terms
def test_order_terms_hold_the_extent_and_draw_the_spacing():
    g = SceneGraph({0: "plate", 1: "fork", 2: "cup"}, [(1, "left", 0), (2, "behind", 0), (2, "close by", 0)])
    p, _, active, static, _ = problem(g, {0: PLATE, 1: FORK, 2: CUP}, gap=(0.01, 0.03), align_jitter=0.01)
    edges = free_edges(p, active, static)
    t = order_terms(p, edges, np.random.default_rng(7))
    ref = np.random.default_rng(7)
    u1, n1, u2, n2 = (
        ref.uniform(0.01, 0.03),
        ref.normal(0, 0.01),
        ref.uniform(0.01, 0.03),
        ref.normal(0, 0.01),
    )
    assert (t["oa"], t["ob"], t["ok"], t["os"]) == ([1, 2], [0, 0], [0, 1], [1, -1])
    assert t["oc"] == [pytest.approx(0.13 + 0.01)] * 2  # the object's half extent plus the margin
    assert t["spt"] == [0.015 + 0.13 + u1, 0.04 + 0.13 + u2]
    assert (t["alk"], t["aloff"]) == ([1, 0], [n1, n2])
    close, impossible = close_terms(p, edges)
    assert close["ca"] == [2] and not impossible
    assert close["cT"] == [pytest.approx(math.hypot(0.26, 0.26) / 2 + 0.05 - 0.01)]


def test_close_by_across_heights_and_too_large_pairs_are_impossible():
    g = SceneGraph(
        {0: "bowl", 1: "cup", 2: "plate", 3: "teapot"}, [(1, "standing on", 0), (1, "close by", 2)]
    )
    p, _, active, static, _ = problem(g, {0: BOWL, 1: (0.09, 0.08, 0.6), 2: PLATE, 3: (0.2, 0.1, 0.1)})
    _, impossible = close_terms(p, free_edges(p, active, static))
    assert "differ by" in impossible[Edge(1, "close by", 2)]
    big = SceneGraph({0: "bowl", 1: "plate"}, [(1, "close by", 0)])  # a large subject, a small object
    p, _, active, static, _ = problem(big, {0: (0.1, 0.1, 0.07), 1: (0.6, 0.6, 0.02)})
    close, _ = close_terms(p, free_edges(p, active, static))
    q, close_init, too_large = pair_terms(p, close, active, static)
    assert "too large to be close by" in too_large[Edge(1, "close by", 0)]
    assert (q["qa"], q["qb"]) == ([0], [1]) and close_init[0][:2] == (1, 0)
    assert q["qgx"] == [pytest.approx(0.05 + 0.3)]  # no slack left: the pair gap shrinks to 0


def test_support_terms_and_build_terms():
    g = SceneGraph({0: "plate", 1: "cup", 2: "fork"}, [(1, "standing on", 0), (2, "symmetrical to", 0)])
    p, _, active, static, _ = problem(g, {0: PLATE, 1: CUP, 2: FORK})
    pa, pb, plim = support_terms(p)
    assert (pa, pb) == ([1], [0])
    np.testing.assert_allclose(plim, [[0.12, 0.12]])  # the plate's half extent less the 1 cm margin
    t = build_terms(p, active, static, np.random.default_rng(0))
    assert t.arrays["sym_a"].tolist() == [2] and t.arrays["pull_nodes"].tolist() == [2]  # not the anchor
    assert (t.arrays["pair_a"].tolist(), t.arrays["pair_b"].tolist()) == ([0], [2])  # the cup is above
    assert t.arrays["pair_gap_x"].tolist() == [pytest.approx(0.13 + 0.015 + p.gap)]


def _arrays(**kw):
    return {k: np.asarray(v) for k, v in kw.items()}


def test_penalty_by_hand_and_by_finite_differences():
    ints = ("_a", "_b", "_axis", "_nodes")
    t = {k: np.zeros(0, dtype=np.int64 if k.endswith(ints) else np.float64) for k in TERM_NAMES}
    t.update(support_limit=np.zeros((0, 2)), centre=np.zeros(2))
    # one order term "0 left 1" with a clearance of 0.1: centres 0.05 apart violate it by 0.05
    t.update(
        _arrays(
            order_a=[0], order_b=[1], order_axis=[0], order_sign=[1.0], order_clear=[0.1], order_space=[0.1]
        )
    )
    P = np.array([[0.0, 0.0], [0.05, 0.0]])
    c, G = penalty(t, np.array([0, 1]), P, 0.0, 0.0, None)
    assert c == pytest.approx(W_HARD * 0.05**2)
    np.testing.assert_allclose(G, [[2 * W_HARD * 0.05, 0], [-2 * W_HARD * 0.05, 0]])
    c, _ = penalty(t, np.array([0, 1]), P, 1.0, 0.0, None)  # the spacing spring wants 0.1: 0.05 short
    assert c == pytest.approx(W_HARD * 0.05**2 + 0.05**2)
    P = np.array([[-0.2, 0.0], [0.05, 0.0]])
    assert penalty(t, np.array([0, 1]), P, 0.0, 0.0, None)[0] == 0.0  # satisfied: no hard cost
    # the gradient of every kind is the cost's derivative
    rng = np.random.default_rng(0)
    t.update(_arrays(pair_a=[0], pair_b=[2], pair_gap_x=[0.3], pair_gap_y=[0.25], pull_nodes=[1, 2]))
    t.update(_arrays(close_a=[2], close_b=[1], close_limit=[0.05], close_dz=[0.01]))
    P, home, var = rng.uniform(-0.1, 0.1, (3, 2)), rng.uniform(-0.1, 0.1, (3, 2)), np.array([1, 2])
    _, G = penalty(t, var, P, 0.5, 0.05, home)
    for i, k in np.ndindex(3, 2):
        d = np.zeros_like(P)
        d[i, k] = 1e-7
        fd = (penalty(t, var, P + d, 0.5, 0.05, home)[0] - penalty(t, var, P - d, 0.5, 0.05, home)[0]) / 2e-7
        assert G[i, k] == pytest.approx(fd, rel=1e-4, abs=1e-6)


# ---------------------------------------------------------------------------------------- optimise
def test_minimize_box_finds_a_clipped_quadratic_minimum():
    c = np.array([0.3, -2.0, 0.5])

    def fun(x):
        return float(np.sum((x - c) ** 2)), 2 * (x - c)

    x, f = minimize_box(fun, np.zeros(3), np.full(3, -1.0), np.full(3, 1.0), 100)
    np.testing.assert_allclose(x, [0.3, -1.0, 0.5], atol=1e-6)
    assert f == pytest.approx(1.0, abs=1e-9)


def test_starts_rank_by_the_order_relations_and_seat_the_anchor():
    g = SceneGraph({0: "plate", 1: "fork", 2: "knife"}, [(1, "left", 0), (0, "left", 2)])
    p, _, active, static, _ = problem(
        g, {0: PLATE, 1: FORK, 2: (0.025, 0.21, 0.012)}, anchor_pose=(0.0, 0.0), start={2: (0.3, 0.1)}
    )
    order = [(1, 0, 0, 1), (0, 2, 0, 1)]
    P = ranked_start(p, order, np.random.default_rng(4))
    P -= np.random.default_rng(4).normal(0.0, 0.02, size=P.shape)
    step = 2 * float(np.mean(p.H[:, 0])) + p.gap
    np.testing.assert_allclose(P[:, 0], [0.0, -step, step])  # fork, plate, knife from left to right
    np.testing.assert_allclose(P[:, 1], 0.0)
    terms = build_terms(p, active, static, np.random.default_rng(0))
    for attempt in (0, 1):
        P0 = seeded_start(p, terms, attempt, np.random.default_rng(attempt))
        assert P0[0].tolist() == [0.0, 0.0] and np.all((P0 >= p.lo) & (P0 <= p.hi))
    W = warm_start_point(p, terms, np.random.default_rng(0))
    assert W[0].tolist() == [0.0, 0.0] and W[2].tolist() == [0.3, 0.1]


def test_push_overlaps_apart_moves_the_smaller_box_to_the_nearest_side():
    g = SceneGraph({0: "plate", 1: "cup"})
    p, _, _, _, _ = problem(g, {0: PLATE, 1: CUP}, anchor_pose=(0.0, 0.0))
    P1 = push_overlaps_apart(p, np.array([[0.0, 0.0], [0.05, 0.01]]))
    np.testing.assert_allclose(P1, [[0.0, 0.0], [0.13 + 0.045 + p.gap + 1e-3, 0.01]])


def test_runner_snaps_symmetry_and_scores():
    g = SceneGraph({0: "plate", 1: "cup"}, [(1, "symmetrical to", 0)])
    p, _, active, static, _ = problem(g, {0: PLATE, 1: CUP}, anchor_pose=(0.0, 0.0))
    runner = Runner(p, build_terms(p, active, static, np.random.default_rng(0)), active, static)
    P = np.array([[0.0, 0.0], [0.3, 0.02]])
    runner.snap_symmetry(P)
    assert P[1].tolist() == [0.3, 0.0]  # the closer coordinate (y) is made equal
    assert runner.score(P, 1.5) == (0, 0, 0, 1.5)
    assert runner.score(np.zeros((2, 2)), 0.0)[1] == 1  # one overlap
    score, P = runner.run(np.array([[0.0, 0.0], [0.25, 0.1]]), 1.0)
    assert score[:3] == (0, 0, 0) and P[0].tolist() == [0.0, 0.0]


def test_optimise_and_the_drop_rounds():
    g = SceneGraph({0: "plate", 1: "fork"}, [(1, "left", 0)])
    p, gen, active, static, set_aside = problem(g, {0: PLATE, 1: FORK}, anchor_pose=(0.0, 0.0))
    score, P, attempts = optimise(p, active, static, 3, gen)
    assert score[:3] == (0, 0, 0) and attempts == 1 and P[1, 0] < -0.13 - 0.015
    assert failing_edges(p, P, set_aside, static) == []
    # on a table 0.45 m long, a plate fixed at its centre leaves no room for three things on its left
    g = SceneGraph(
        {0: "plate", 1: "fork", 2: "knife", 3: "cup"}, [(1, "left", 0), (2, "left", 1), (3, "left", 2)]
    )
    sizes = {0: PLATE, 1: FORK, 2: (0.025, 0.21, 0.012), 3: CUP}
    p, gen, active, static, set_aside = problem(
        g, sizes, table=TableSpec(length=0.45, width=0.8), anchor_pose=(0, 0)
    )
    found = search(p, active, static, set_aside, 2, 8, gen)
    assert isinstance(found, Search) and set(found.dropped.values()) <= {DROPPED_REASON}
    room = order_room(p, active)
    lo_x, hi_x = room[0][p.idx[3]]
    assert lo_x > hi_x  # the cup needs to be further left than the table reaches
    assert room_reason(p, Edge(3, "left", 2), room).startswith("not enough room along x (left/right)")
    unsat = unsatisfied_edges(p, p.boxes(found.P), active, set_aside, static, found)
    assert unsat and all(u.reason for u in unsat)


def test_park_off_table_puts_a_row_beyond_the_plus_x_edge():
    boxes, poses = park_off_table(TABLE, {7: np.array([0.1, 0.2, 0.3]), 8: np.array([0.2, 0.1, 0.1])}, {})
    assert poses[7] == Pose2D(0.5 + 0.1 + 0.05, -0.4 + 0.1, 0.0)
    assert poses[8] == Pose2D(0.5 + 0.1 + 0.1, pytest.approx(-0.4 + 0.2 + 0.05 + 0.05), 0.0)
    assert boxes[7][5] == pytest.approx(0.15)  # resting on the table's height (0)


def test_the_steps_compose_to_solve_layout():
    g = SceneGraph({0: "plate", 1: "fork", 2: "cup"}, [(1, "left", 0), (2, "behind", 0)])
    sizes = {0: PLATE, 1: FORK, 2: CUP, 5: (0.1, 0.1, 0.1)}
    lay = solve_layout(g, sizes, TABLE, 3, yaw_jitter=0.0, align_jitter=0.0, gap=(0.02, 0.02))
    p, gen, active, static, set_aside = problem(g, sizes, seed=3)
    found = search(p, active, static, set_aside, 6, 8, gen)
    assert lay.ok and lay.attempts == found.attempts and lay.off_table == [5]
    for k, i in enumerate(p.ids):
        assert (lay.poses[i].x, lay.poses[i].y) == (found.P[k, 0], found.P[k, 1])

"""Layout solver: layouts satisfy their graphs as judged by the labelling; failures are reported."""

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sgbot.base import vocab
from sgbot.graph import (
    Edge,
    Pose2D,
    SceneGraph,
    TableSpec,
    choose_anchor,
    commonsense_graph,
    satisfied,
    solve_layout,
    validate,
)
from sgbot.graph.solver.optimise import minimize_box
from sgbot.graph.solver.terms import WEIGHTS, penalty
from sgbot.native.layout import LayoutProblem

# Real-world sizes (l, w, h) in metres; cutlery long axis along y (as laid beside a plate).
SIZES = {
    "plate": (0.26, 0.26, 0.02),
    "fork": (0.03, 0.19, 0.015),
    "knife": (0.025, 0.21, 0.012),
    "tablespoon": (0.04, 0.18, 0.02),
    "teaspoon": (0.03, 0.13, 0.015),
    "bowl": (0.16, 0.16, 0.07),
    "cup": (0.09, 0.08, 0.1),
    "teapot": (0.2, 0.14, 0.15),
    "pitcher": (0.15, 0.12, 0.2),
    "can": (0.066, 0.066, 0.12),
    "box": (0.12, 0.08, 0.06),
    "obstacle": (0.1, 0.1, 0.1),
}
TABLE = TableSpec(length=1.0, width=0.8, height=0.0)


def sizes_for(classes, rng=None, scale=0.0):
    out = {}
    for i, c in enumerate(classes):
        if c == "support_table":
            continue
        s = np.array(SIZES[c])
        if rng is not None and scale:
            s = s * rng.uniform(1 - scale, 1 + scale)
        out[i] = tuple(s)
    return out


def assert_layout_realises(g, lay, table=TABLE):
    """Everything the solver promises, checked independently."""
    rep = satisfied(g, {k: v for k, v in lay.boxes.items() if k in g}, table=table)
    assert {u.edge for u in lay.unsatisfied} == set(rep.unsatisfied)
    assert all(u.reason for u in lay.unsatisfied)
    for i in g.node_ids:
        if g.node(i).cls != "support_table":
            assert table.contains(lay.boxes[i]), (i, lay.boxes[i])
    return rep


def dataset_sets():
    anchors = {"plate": ["fork", "knife"], "bowl": ["tablespoon"], "cup": ["teaspoon"]}
    for mask in itertools.product([0, 1], repeat=3):
        base = [x for use, (a, extra) in zip(mask, anchors.items()) if use for x in [a, *extra]]
        for others in (["teapot"], ["can", "obstacle"], ["box", "pitcher"], ["obstacle"], []):
            cl = base + others
            if 3 <= len(cl) <= 8:
                yield cl


@pytest.mark.parametrize("classes", list(dataset_sets()))
def test_commonsense_layouts_hold(classes):
    g = commonsense_graph(classes)
    rng = np.random.default_rng(len(classes))
    pose = (float(rng.uniform(-0.15, 0.15)), float(rng.uniform(-0.08, 0.08)), 0.0)
    sizes = sizes_for(classes, rng, 0.1)
    lay = solve_layout(g, sizes, TABLE, 7, anchor_pose=pose)
    rep = assert_layout_realises(g, lay)
    assert lay.ok, [(g.describe_edge(u.edge), u.reason) for u in lay.unsatisfied] + lay.overlaps
    assert rep.accuracy == 1.0
    # obstacles left the table; the anchor stayed where it stood
    assert lay.off_table == [i for i, c in enumerate(classes) if c == "obstacle"]
    for i in lay.off_table:
        assert lay.boxes[i][3] - lay.boxes[i][0] / 2 > TABLE.xmax
    a = lay.anchor
    assert a == choose_anchor(g, sizes)
    assert (lay.poses[a].x, lay.poses[a].y) == pose[:2]


def test_many_seeds_mostly_perfect_and_fast():
    """Random dataset-style scenes: at least 97 % realise their graph exactly, none is slow."""
    rng = np.random.default_rng(123)
    ok = 0
    worst = 0.0
    n = 60
    for trial in range(n):
        cl = [
            x
            for a, extra in (("plate", ["fork", "knife"]), ("bowl", ["tablespoon"]), ("cup", ["teaspoon"]))
            if rng.random() < 0.5
            for x in [a, *extra]
        ]
        while len(cl) < 3 or (len(cl) < 8 and rng.random() < 0.4):
            cl.append(str(rng.choice(["teapot", "pitcher", "can", "box", "obstacle"])))
        g = commonsense_graph(cl)
        lay = solve_layout(
            g,
            sizes_for(cl, rng, 0.15),
            TABLE,
            trial,
            anchor_pose=(rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1)),
        )
        worst = max(worst, lay.attempts)
        assert_layout_realises(g, lay)
        ok += lay.ok
    assert ok >= 0.97 * n
    assert worst <= 12  # bounded work: at most `restarts` (6) starts, each with at most one polish run


def test_same_seed_same_layout_other_seed_varies():
    cl = ["plate", "fork", "knife", "cup", "teaspoon", "teapot"]
    g = commonsense_graph(cl)
    a = solve_layout(g, sizes_for(cl), TABLE, 5, anchor_pose=(0, 0))
    b = solve_layout(g, sizes_for(cl), TABLE, np.random.default_rng(5), anchor_pose=(0, 0))
    c = solve_layout(g, sizes_for(cl), TABLE, 6, anchor_pose=(0, 0))
    for k in a.boxes:
        assert np.array_equal(a.boxes[k], b.boxes[k])
    assert any(not np.allclose(a.boxes[k], c.boxes[k]) for k in a.boxes if k != 0)
    assert a.ok and c.ok


def test_user_style_graphs():
    g = SceneGraph(
        {0: "plate", 1: "fork", 2: "knife", 3: "bowl", 4: "tablespoon", 5: "cup"},
        [
            (1, "right", 0),
            (2, "left", 0),
            (4, "behind", 3),
            (3, "left", 0),
            (5, "close by", 3),
            (5, "symmetrical to", 0),
        ],
    )
    lay = solve_layout(g, sizes_for(["plate", "fork", "knife", "bowl", "tablespoon", "cup"]), TABLE, 1)
    assert_layout_realises(g, lay)
    assert lay.ok, [(g.describe_edge(u.edge), u.reason) for u in lay.unsatisfied]


def test_stacking_and_the_table_node():
    cl = ["plate", "cup", "support_table", "fork", "teaspoon"]
    g = SceneGraph(
        dict(enumerate(cl)),
        [(0, "lying on", 2), (1, "standing on", 0), (3, "lying on", 2), (3, "left", 0), (4, "lying in", 1)],
    )
    lay = solve_layout(g, sizes_for(cl), TableSpec(height=0.7), 0)
    assert_layout_realises(g, lay, TableSpec(height=0.7))
    assert lay.ok, [(g.describe_edge(u.edge), u.reason) for u in lay.unsatisfied]
    plate, cup, spoon = lay.boxes[0], lay.boxes[1], lay.boxes[4]
    assert plate[5] - plate[2] / 2 == pytest.approx(0.7)
    assert cup[5] - cup[2] / 2 == pytest.approx(0.72)
    assert spoon[5] - spoon[2] / 2 == pytest.approx(0.72)
    assert 2 in lay.boxes and lay.poses[2] == Pose2D(0.0, 0.0, 0.0)


def test_contradictions_are_reported_with_their_reason():
    g = SceneGraph({0: "plate", 1: "fork"}, [(1, "left", 0), (1, "right", 0), (1, "close by", 0)])
    lay = solve_layout(g, sizes_for(["plate", "fork"]), TABLE, 0)
    assert_layout_realises(g, lay)
    assert [u.edge for u in lay.unsatisfied] == [Edge(1, "right", 0)]
    assert "contradiction (opposite)" in lay.unsatisfied[0].reason
    assert Edge(1, "left", 0) not in [u.edge for u in lay.unsatisfied]


def test_no_room_on_an_axis_is_explained():
    cl = ["plate", "plate", "plate", "plate"]
    g = SceneGraph(dict(enumerate(cl)), [(1, "right", 0), (2, "right", 1), (3, "right", 2)])
    lay = solve_layout(g, sizes_for(cl), TableSpec(length=0.9, width=0.8), 0, anchor_pose=(0.0, 0.0))
    assert_layout_realises(g, lay)
    assert lay.unsatisfied
    assert any("not enough room along x" in u.reason for u in lay.unsatisfied), [
        u.reason for u in lay.unsatisfied
    ]


def test_geometrically_impossible_edges_are_explained():
    cl = ["fork", "cup", "bowl", "plate", "can"]
    g = SceneGraph(dict(enumerate(cl)), [(0, "standing on", 3), (1, "lying on", 3), (2, "close by", 4)])
    sizes = sizes_for(cl)
    sizes[2] = (0.5, 0.5, 0.07)  # a huge bowl cannot be close by a can without overlapping it
    lay = solve_layout(g, sizes, TABLE, 0)
    assert_layout_realises(g, lay)
    reasons = {u.edge: u.reason for u in lay.unsatisfied}
    assert "is flat" in reasons[Edge(0, "standing on", 3)]
    assert "is not flat" in reasons[Edge(1, "lying on", 3)]
    assert "too large to be close by" in reasons[Edge(2, "close by", 4)]


def test_unsatisfiable_combination_keeps_the_rest():
    # teaspoon in front of the plate, cup behind it, and the teaspoon close by the cup: impossible
    cl = ["plate", "teaspoon", "cup"]
    g = SceneGraph(dict(enumerate(cl)), [(1, "front", 0), (2, "behind", 0), (1, "close by", 2)])
    lay = solve_layout(g, sizes_for(cl), TABLE, 0)
    assert_layout_realises(g, lay)
    assert len(lay.unsatisfied) == 1 and "set aside" in lay.unsatisfied[0].reason


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(sizes={0: (0.26, 0.26, 0.02)}), "no \\(l, w, h\\) for node\\(s\\) \\[1\\]"),
        (dict(sizes={0: (0.26, 0.26, 0.02), 1: (0, 1, 1)}), "sizes\\[1\\]"),
        (dict(sizes={0: (2.0, 0.26, 0.02), 1: (0.03, 0.19, 0.015)}), "does not fit on the table"),
        (dict(rng="seed"), "rng"),
        (dict(anchor=7), "anchor"),
        (dict(anchor_pose=(3.0, 0.0)), "anchor_pose"),
        (dict(anchor=None, anchor_pose=(0.0, 0.0)), "anchor_pose"),
        (dict(restarts=0), "restarts"),
        (dict(gap=(0.1, 0.0)), "gap"),
        (dict(table="big"), "table"),
    ],
)
def test_bad_arguments(kwargs, match):
    g = SceneGraph({0: "plate", 1: "fork"}, [(1, "left", 0)])
    args = dict(graph=g, sizes={0: (0.26, 0.26, 0.02), 1: (0.03, 0.19, 0.015)}, table=TABLE, rng=0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        solve_layout(**args)


def test_layout_to_dict_is_json():
    import json

    g = commonsense_graph(["plate", "fork", "obstacle"])
    lay = solve_layout(g, sizes_for(["plate", "fork", "obstacle"]), TABLE, 0)
    d = json.loads(json.dumps(lay.to_dict()))
    assert set(d["boxes"]) == {"0", "1", "2"} and d["off_table"] == [2] and d["unsatisfied"] == []


@st.composite
def random_problem(draw):
    n = draw(st.integers(1, 6))
    classes = [
        draw(st.sampled_from([c for c in vocab.OBJECT_CLASSES if c != "support_table"])) for _ in range(n)
    ]
    if draw(st.booleans()):
        classes.append("support_table")
    ids = list(range(len(classes)))
    edges = set()
    if len(ids) >= 2:
        for _ in range(draw(st.integers(0, 8))):
            a, b = draw(st.sampled_from(ids)), draw(st.sampled_from(ids))
            if a != b:
                edges.add((a, draw(st.integers(0, 9)), b))
    g = SceneGraph(dict(enumerate(classes)), sorted(edges))
    sizes = {
        i: (draw(st.floats(0.02, 0.3)), draw(st.floats(0.02, 0.3)), draw(st.floats(0.005, 0.25)))
        for i, c in enumerate(classes)
        if c != "support_table"
    }
    return g, sizes, draw(st.integers(0, 2**16))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_problem())
def test_random_graphs_solve_or_are_reported(problem):
    g, sizes, seed = problem
    lay = solve_layout(g, sizes, TABLE, seed, restarts=3, max_iter=100)
    # bounded: `restarts` starts (+ one polish each), then at most 8 rounds that set one conflicting edge
    # aside and re-optimise with max(2, restarts // 2) starts (+ polish), each of at most `max_iter` steps
    assert lay.attempts <= 2 * 3 + 8 * 2 * 2
    assert_layout_realises(g, lay)
    # when the graph is consistent and small objects fit, edges that fail say why
    if validate(g).ok:
        for u in lay.unsatisfied:
            assert "contradiction" not in u.reason


def test_warm_start_keeps_a_layout_that_holds_and_repairs_one_that_does_not():
    g = SceneGraph(
        {0: "support_table", 1: "plate", 2: "fork", 3: "knife"},
        [(1, "lying on", 0), (2, "left", 1), (3, "right", 1)],
    )
    sizes = {1: SIZES["plate"], 2: SIZES["fork"], 3: SIZES["knife"]}
    good = {1: (0.0, 0.0), 2: (-0.17, 0.01), 3: (0.18, -0.01)}
    kw = dict(anchor=1, anchor_pose=(0.0, 0.0, 0.0), yaw_jitter=0.0, gap=(0.01, 0.01), align_jitter=0.0)
    lay = solve_layout(g, sizes, TABLE, 0, start=good, **kw)
    assert lay.ok and lay.attempts == 1
    for n, xy in good.items():
        assert (lay.poses[n].x, lay.poses[n].y) == pytest.approx(
            xy, abs=1e-9
        )  # nothing to repair: nothing moves
    bad = {**good, 2: (-0.05, 0.01)}  # the fork inside the plate's extent
    lay = solve_layout(g, sizes, TABLE, 0, start=bad, **kw)
    assert lay.ok
    assert_layout_realises(g, lay)
    assert (lay.poses[3].x, lay.poses[3].y) == pytest.approx(
        good[3], abs=1e-6
    )  # the knife's edge held: it stays
    # the fork moved just past the plate's edge (half widths 0.13 + 0.015 and the 1 cm margin), not far
    assert -0.17 <= lay.poses[2].x <= -0.145 and lay.poses[2].y == pytest.approx(0.01, abs=1e-3)
    with pytest.raises(ValueError, match=r"start\[2\]"):
        solve_layout(g, sizes, TABLE, 0, start={2: (0.0, float("nan"))})
    with pytest.raises(ValueError, match="start"):
        solve_layout(g, sizes, TABLE, 0, start=[(0.0, 0.0)])


def _random_terms(rng: np.random.Generator, n: int) -> dict:
    """Term arrays of every kind over n nodes (the solver's internal format), seeded."""

    def idx(k):
        a = rng.integers(0, n, size=k)
        b = (a + rng.integers(1, n, size=k)) % n  # never a == b
        return a.astype(np.int64), b.astype(np.int64)

    t = {}
    t["order_a"], t["order_b"] = idx(6)
    t["order_axis"] = rng.integers(0, 2, size=6).astype(np.int64)
    t["order_sign"] = rng.choice([-1.0, 1.0], size=6)
    t["order_clear"], t["order_space"] = rng.uniform(0.02, 0.1, 6), rng.uniform(0.05, 0.2, 6)
    t["align_a"], t["align_b"] = idx(3)
    t["align_axis"] = rng.integers(0, 2, size=3).astype(np.int64)
    t["align_offset"] = rng.normal(0, 0.01, 3)
    t["close_a"], t["close_b"] = idx(2)
    t["close_limit"], t["close_dz"] = rng.uniform(0.05, 0.1, 2), rng.uniform(-0.03, 0.03, 2)
    t["sym_a"], t["sym_b"] = idx(2)
    t["support_a"], t["support_b"] = idx(2)
    t["support_limit"] = rng.uniform(0.01, 0.04, (2, 2))
    t["pair_a"], t["pair_b"] = idx(8)
    t["pair_gap_x"], t["pair_gap_y"] = rng.uniform(0.1, 0.3, 8), rng.uniform(0.1, 0.3, 8)
    t["pull_nodes"] = np.arange(1, n, dtype=np.int64)
    t["centre"] = rng.uniform(-0.1, 0.1, 2)
    return t


@pytest.mark.parametrize("seed", range(10))
def test_native_layout_cost_matches_the_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    n = 7
    t = _random_terms(rng, n)
    native = LayoutProblem(n, WEIGHTS, t)
    var = np.arange(1, n, dtype=np.int64)
    for soft, pull, with_home in ((0.0, 0.0, True), (1.0, 0.05, False), (0.3, 0.0, True)):
        P = rng.uniform(-0.2, 0.2, (n, 2))
        home = rng.uniform(-0.2, 0.2, (n, 2)) if with_home else None
        c_ref, G_ref = penalty(t, var, P, soft, pull, home)
        c, G = native.cost(P, soft, pull, home, var)
        assert c_ref > 0
        assert c == pytest.approx(c_ref, rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(G, G_ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_native_minimiser_follows_the_numpy_one(seed):
    rng = np.random.default_rng(100 + seed)
    n = 6
    t = _random_terms(rng, n)
    var = np.arange(1, n, dtype=np.int64)
    lo, hi = np.full((n, 2), -0.3), np.full((n, 2), 0.3)
    P0 = rng.uniform(-0.2, 0.2, (n, 2))

    def fun(xv):
        P = P0.copy()
        P[var] = xv.reshape(-1, 2)
        c, G = penalty(t, var, P, 0.0, 0.0, P0)
        return c, G[var].ravel()

    x_ref, f_ref = minimize_box(fun, P0[var].ravel(), lo[var].ravel(), hi[var].ravel(), 200)
    P, f, iterations, evaluations = LayoutProblem(n, WEIGHTS, t).minimize(P0, var, lo, hi, 0.0, 0.0, P0, 200)
    assert 1 <= iterations <= 200 and evaluations > iterations
    np.testing.assert_array_equal(P[0], P0[0])  # the fixed row
    assert np.all((P >= -0.3) & (P <= 0.3))
    assert f <= fun(P0[var].ravel())[0]
    # same algorithm, same cost: the same minimum (rounding may part the paths near a kink)
    assert f == pytest.approx(f_ref, rel=1e-6, abs=1e-9)
    np.testing.assert_allclose(P[var].ravel(), x_ref, atol=1e-6)


def test_native_layout_problem_rejects_bad_terms():
    t = _random_terms(np.random.default_rng(0), 4)
    bad = dict(t, order_a=t["order_a"] + 10)
    with pytest.raises(ValueError, match="order_a"):
        LayoutProblem(4, WEIGHTS, bad)
    with pytest.raises(TypeError, match="pair_gap_x"):
        LayoutProblem(4, WEIGHTS, dict(t, pair_gap_x=t["pair_gap_x"].astype(np.float32)))
    with pytest.raises(ValueError, match="differ in length"):
        LayoutProblem(4, WEIGHTS, dict(t, pair_gap_y=t["pair_gap_y"][:-1]))
    p = LayoutProblem(4, WEIGHTS, t)
    with pytest.raises(ValueError, match=r"P must have shape \(4, 2\)"):
        p.cost(np.zeros((3, 2)), 0.0, 0.0, None, np.arange(4))
    with pytest.raises(ValueError, match="P0 must be finite"):
        p.minimize(
            np.full((4, 2), np.nan), np.arange(4), np.zeros((4, 2)), np.ones((4, 2)), 0.0, 0.0, None, 10
        )
    with pytest.raises(ValueError, match="missing centre"):
        LayoutProblem(4, WEIGHTS, {k: v for k, v in t.items() if k != "centre"})
    with pytest.raises(ValueError, match="weights"):
        LayoutProblem(4, WEIGHTS[:4], t)
    with pytest.raises(ValueError, match="variable"):
        p.cost(np.zeros((4, 2)), 0.0, 0.0, None, np.array([0, 4]))
    with pytest.raises(ValueError, match="max_iter"):
        p.minimize(np.zeros((4, 2)), np.arange(4), np.zeros((4, 2)), np.ones((4, 2)), 0.0, 0.0, None, 0)

"""Graph-to-3D with shape priors: yaw bins, triplet GCN, batching, losses, latent Gaussian,
the dummy variant, and graph samples built from dataset-like records."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sgbot.base import vocab
from sgbot.graph import SceneGraph
from sgbot.imagine.nets.gcn import TripletGCN
from sgbot.imagine.nets.graph2box import Graph2Box
from sgbot.imagine.nets.graph_config import GraphConfig
from sgbot.imagine.nets.graph_data import GraphBatch, bins_to_yaw, yaw_to_bins

TINY = GraphConfig(embed_dim=8, hidden_dim=16, layers=2, latent_dim=4, code_dim=6)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _sample(rng: np.random.Generator, code_dim: int = 6, n_obj: int = 3) -> dict[str, np.ndarray]:
    """A goal graph with a table (node 0) and ``n_obj`` objects, with boxes, yaw, alpha, beta."""
    g = SceneGraph(
        {0: "support_table", **{i: c for i, c in zip(range(1, n_obj + 1), ["plate", "fork", "knife", "cup"])}}
    )
    g.add_edge(2, "left", 1)
    if n_obj >= 3:
        g.add_edge(3, "right", 1)
    for i in range(1, n_obj + 1):
        g.add_edge(i, "lying on", 0)
    t = g.to_tensors()
    n = len(t.node_ids)
    obj = np.array([c not in (0, vocab.class_id("support_table")) for c in t.classes.tolist()])
    return {
        "classes": t.classes,
        "triples": t.triples,
        "obj_mask": obj,
        # boxes follow the class (plus noise): learnable from the graph alone
        "boxes": (0.02 * t.classes[:, None] * np.arange(1, 7) + rng.normal(0, 0.005, (n, 6))).astype(
            np.float32
        ),
        "yaw": rng.uniform(-math.pi, math.pi, n).astype(np.float32),
        "alpha": rng.normal(size=(n, code_dim)).astype(np.float32),
        "beta": rng.normal(size=(n, code_dim)).astype(np.float32),
        "log_scale": rng.normal(-2, 0.3, n).astype(np.float32),
        "has_prior": obj.copy(),
    }


def test_yaw_bins_round_trip_and_centres():
    yaw = torch.tensor([0.0, math.pi / 2, -math.pi / 2, math.pi - 1e-4, -math.pi, 0.3, -2.9, 7.0])
    k, off = yaw_to_bins(yaw, 24)
    assert k.dtype == torch.long and int(k.min()) >= 0 and int(k.max()) < 24
    assert float(off.min()) >= -0.5 and float(off.max()) < 0.5
    back = bins_to_yaw(k, off, 24)
    diff = torch.remainder(back - yaw + math.pi, 2 * math.pi) - math.pi
    assert float(diff.abs().max()) < 1e-5
    # 0 and +-pi/2 are bin centres (offset 0): the dataset's goal headings are exact classes
    assert [int(x) for x in k[:3]] == [12, 18, 6]
    assert float(off[:3].abs().max()) < 1e-6


def test_triplet_gcn_shapes_and_isolated_nodes():
    torch.manual_seed(0)
    gcn = TripletGCN(5, 3, 7, 2)
    obj = torch.randn(4, 5)
    pred = torch.randn(2, 3)
    edges = torch.tensor([[0, 1], [1, 2]])
    h, p = gcn(obj, pred, edges)
    assert h.shape == (4, 7) and p.shape == (2, 7)
    assert torch.isfinite(h).all()
    # messages only flow along edges: node 3 (isolated) does not depend on the others
    obj2 = obj.clone()
    obj2[0] += 1.0
    h2, _ = gcn(obj2, pred, edges)
    assert torch.equal(h2[3], h[3])
    assert not torch.equal(h2[1], h[1])


def test_collate_offsets_triples(rng):
    a, b = _sample(rng, n_obj=2), _sample(rng, n_obj=3)
    batch = GraphBatch.collate([a, b])
    na = len(a["classes"])
    assert batch.classes.shape == (na + len(b["classes"]),)
    assert batch.num_graphs == 2
    np.testing.assert_array_equal(batch.triples[: len(a["triples"])].numpy(), a["triples"])
    tb = batch.triples[len(a["triples"]) :].numpy()
    np.testing.assert_array_equal(tb[:, [0, 2]], b["triples"][:, [0, 2]] + na)
    np.testing.assert_array_equal(tb[:, 1], b["triples"][:, 1])
    assert int(batch.obj_mask.sum()) == 5
    with pytest.raises(ValueError, match="samples"):
        GraphBatch.collate([])


def test_forward_shapes_loss_terms_and_determinism(rng):
    torch.manual_seed(0)
    m = Graph2Box(TINY)
    b = GraphBatch.collate([_sample(rng), _sample(rng)])
    out = m(b, generator=torch.Generator().manual_seed(0))
    n = b.classes.shape[0]
    assert out["box_n"].shape == (n, 6)
    assert out["yaw_logits"].shape == (n, 24) and out["yaw_offset"].shape == (n, 24)
    assert float(out["yaw_offset"].detach().abs().max()) <= 0.5
    assert out["alpha_n"].shape == (n, TINY.code_dim)
    assert out["mu"].shape == (n, TINY.latent_dim)
    loss, terms = m.loss(b, out)
    assert loss.ndim == 0 and set(terms) == {
        "box",
        "shape",
        "yaw_bin",
        "yaw_off",
        "kl",
        "relation",
        "overlap",
        "prior",
        "total",
    }
    assert terms["total"] == pytest.approx(float(loss.detach()))
    again = m(b, generator=torch.Generator().manual_seed(0))
    assert torch.equal(again["box_n"], out["box_n"])


def test_prior_changes_the_output_only_with_use_prior(rng):
    s = _sample(rng)
    s2 = dict(s, beta=s["beta"] + 1.0)
    for use_prior, changes in ((True, True), (False, False)):
        torch.manual_seed(0)
        m = Graph2Box(GraphConfig(**{**TINY.to_dict(), "use_prior": use_prior}))
        z = torch.zeros(len(s["classes"]), TINY.latent_dim)
        o1 = m.decode(GraphBatch.collate([s]), z)["box_n"]
        o2 = m.decode(GraphBatch.collate([s2]), z)["box_n"]
        assert (not torch.equal(o1, o2)) == changes
    dummy = Graph2Box(GraphConfig(**{**TINY.to_dict(), "use_prior": False}))
    full = Graph2Box(TINY)
    assert dummy.dec_layout.convs[0].net1[0].in_features < full.dec_layout.convs[0].net1[0].in_features


def test_training_steps_reduce_the_loss_and_fit_the_latent(rng):
    from sgbot.imagine.train.config import TrainConfig
    from sgbot.imagine.train.training import train_graph

    samples = [_sample(np.random.default_rng(i)) for i in range(6)]
    # the synthetic boxes ignore the edges and overlap: reconstruction terms only
    cfg = GraphConfig(
        **{
            **TINY.to_dict(),
            "mirror_augment": False,
            "relation_weight": 0.0,
            "overlap_weight": 0.0,
            "prior_weight": 0.0,
        }
    )
    res0 = train_graph(samples, config=cfg, train=TrainConfig(epochs=1, batch_size=3, lr=3e-3))
    res = train_graph(samples, config=cfg, train=TrainConfig(epochs=40, batch_size=3, lr=3e-3, grad_clip=5.0))
    assert res.steps_run == 80
    assert res.extra["final_terms"]["box"] < 0.6 * res0.extra["final_terms"]["box"]
    assert res.history[-1][1] < res.history[0][1]
    m = res.model
    assert bool(m.z_fitted) and res.extra["latent_nodes"] == 18
    # the fitted Gaussian is the mean / covariance of the encoder means
    with torch.no_grad():
        mu, _ = m.encode(GraphBatch.collate(samples))
        mu = mu[GraphBatch.collate(samples).obj_mask]
    torch.testing.assert_close(m.z_mean, mu.mean(0))
    torch.testing.assert_close(
        m.z_cov, torch.cov(mu.T) + 1e-4 * torch.eye(TINY.latent_dim), rtol=1e-4, atol=1e-6
    )
    draws = m.sample_latent(4000, torch.Generator().manual_seed(0))
    torch.testing.assert_close(
        draws.mean(0), m.z_mean, atol=0.15 * float(m.z_cov.diag().max().sqrt()) + 1e-3, rtol=0
    )


def test_generate_is_seeded_and_gives_positive_sizes(rng):
    torch.manual_seed(0)
    m = Graph2Box(TINY)
    b = GraphBatch.collate([_sample(rng)])
    o1 = m.generate(b, torch.Generator().manual_seed(5))
    o2 = m.generate(b, torch.Generator().manual_seed(5))
    o3 = m.generate(b, torch.Generator().manual_seed(6))
    assert torch.equal(o1["boxes"], o2["boxes"]) and torch.equal(o1["alpha"], o2["alpha"])
    assert not torch.equal(o1["boxes"][b.obj_mask], o3["boxes"][b.obj_mask])
    assert float(o1["boxes"][:, :3].min()) >= 1e-3
    assert float(o1["yaw"].abs().max()) <= math.pi


def test_config_checks():
    assert GraphConfig.from_dict(TINY.to_dict()) == TINY
    assert TINY.prior_dim == 7 and GraphConfig(code_dim=6, prior_scale=False).prior_dim == 6
    assert GraphConfig(use_prior=False).prior_dim == 0
    with pytest.raises(ValueError, match="hidden_dim"):
        GraphConfig(hidden_dim=0)
    with pytest.raises(ValueError, match="kl_weight"):
        GraphConfig(kl_weight=-1.0)
    with pytest.raises(ValueError, match="use_prior"):
        GraphConfig(use_prior=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="frame"):
        GraphConfig(frame="anchor")
    with pytest.raises(ValueError, match="mirror_probability"):
        GraphConfig(mirror_probability=1.5)
    assert GraphConfig.from_dict({k: v for k, v in TINY.to_dict().items() if k != "frame"}).frame == "table"


def test_graph_sample_from_toy_records():
    from sgbot.imagine.train.samples import graph_sample
    from sgbot.imagine.train.toy import toy_records

    recs = toy_records(2, seed=1, views=1)
    r = recs[0]
    alpha = {str(o.instance): np.full(6, float(k), np.float32) for k, o in enumerate(r.objects.values())}
    node0 = sorted(r.goal_spec.node_ids)[1]
    beta = {(r.scene_id, node0): (np.ones(6, np.float32), 0.05)}
    s = graph_sample(r, alpha=alpha, beta=beta, table=r.table, code_dim=6)
    ids = s["node_ids"].tolist()
    assert ids[-1] == -1 and s["classes"][-1] == vocab.SCENE_CLASS_ID  # the _scene_ root is last
    objs = [n for n in r.goal_spec.node_ids if r.goal_spec.node(n).cls != "support_table"]
    assert sorted(int(ids[i]) for i in np.flatnonzero(s["obj_mask"])) == sorted(objs)
    for n in objs:
        i = ids.index(n)
        gb = r.goal.boxes[n]
        np.testing.assert_allclose(
            s["boxes"][i],
            [gb[0], gb[1], gb[2], gb[3] - r.table.cx, gb[4] - r.table.cy, gb[5] - r.table.height],
            atol=1e-6,
        )
        np.testing.assert_allclose(s["alpha"][i], alpha[str(r.objects[n].instance)])
    i0 = ids.index(node0)
    assert s["has_prior"][i0] and s["log_scale"][i0] == pytest.approx(math.log(0.05))
    assert s["has_prior"].sum() == 1
    with pytest.raises(ValueError, match="alpha"):
        graph_sample(r, alpha={}, beta=beta, table=r.table, code_dim=6)
    with pytest.raises(ValueError, match="frame"):
        graph_sample(r, alpha=alpha, beta=beta, table=r.table, code_dim=6, frame="anchor")

    # centroid frame: the same scene moved so that its objects' mean (cx, cy) is 0; the table
    # node moves with them, heights and sizes stay
    c = graph_sample(r, alpha=alpha, beta=beta, table=r.table, code_dim=6, frame="centroid")
    m = s["obj_mask"]
    centre = np.mean(
        [[r.goal.boxes[n][3] - r.table.cx, r.goal.boxes[n][4] - r.table.cy] for n in objs], axis=0
    )
    np.testing.assert_allclose(c["boxes"][m][:, 3:5].mean(0), 0.0, atol=1e-6)
    placed = s["classes"] != vocab.SCENE_CLASS_ID
    np.testing.assert_allclose(c["boxes"][placed, 3:5], s["boxes"][placed, 3:5] - centre, atol=1e-6)
    np.testing.assert_array_equal(c["boxes"][~placed], s["boxes"][~placed])
    table_rows = [i for i, k in enumerate(s["classes"].tolist()) if k == vocab.class_id("support_table")]
    assert table_rows and np.abs(c["boxes"][table_rows, 3:5] - s["boxes"][table_rows, 3:5]).max() > 1e-4
    np.testing.assert_array_equal(c["boxes"][:, [0, 1, 2, 5]], s["boxes"][:, [0, 1, 2, 5]])


def _layout_sample() -> dict[str, np.ndarray]:
    """Plate at the centre, fork left of it, spoon in front, cup behind, with true boxes."""
    g = SceneGraph(
        {0: "support_table", 1: "plate", 2: "fork", 3: "tablespoon", 4: "cup"},
        [(2, "left", 1), (3, "front", 1), (4, "behind", 1), (3, "close by", 1)]
        + [(k, "lying on", 0) for k in (1, 2, 3)]
        + [(4, "standing on", 0)],
    )
    t = g.to_tensors()
    boxes = {
        0: [1.0, 0.8, 0.05, 0, 0, -0.025],
        1: [0.24, 0.24, 0.02, 0.0, 0.0, 0.01],
        2: [0.19, 0.025, 0.01, -0.16, 0.0, 0.005],
        3: [0.18, 0.04, 0.01, 0.0, -0.16, 0.005],
        4: [0.11, 0.08, 0.1, 0.05, 0.2, 0.05],
    }
    yaw = {0: 0.0, 1: 0.0, 2: math.pi / 2, 3: 0.0, 4: 0.0}
    ids = t.node_ids.tolist()
    n = len(ids)
    b = np.zeros((n, 6), np.float32)
    y = np.zeros(n, np.float32)
    for i, nid in enumerate(ids):
        if nid in boxes:
            b[i], y[i] = boxes[nid], yaw[nid]
    obj = np.array([nid in (1, 2, 3, 4) for nid in ids])
    return {
        "classes": t.classes,
        "triples": t.triples,
        "obj_mask": obj,
        "boxes": b,
        "yaw": y,
        "alpha": np.zeros((n, 6), np.float32),
        "beta": np.zeros((n, 6), np.float32),
        "log_scale": np.zeros(n, np.float32),
        "has_prior": obj.copy(),
        "node_ids": t.node_ids,
    }


def _holds_all(sample: dict[str, np.ndarray]) -> list[bool]:
    from sgbot.graph import relation_holds

    ids = sample["node_ids"].tolist()
    out = []
    for s_, r, o in sample["triples"].tolist():
        name = vocab.RELATIONS[r]
        if name not in ("left", "right", "front", "behind", "close by") or ids[o] < 0:
            continue
        box = lambda i: np.r_[sample["boxes"][i], sample["yaw"][i]]  # noqa: E731
        out.append(relation_holds(name, box(s_), box(o)))
    return out


def test_mirrored_samples_keep_every_relation_true():
    from sgbot.imagine.nets.graph_data import mirror_sample

    s = _layout_sample()
    assert _holds_all(s) == [True] * 4
    for x, y in ((True, False), (False, True), (True, True)):
        m = mirror_sample(s, x=x, y=y)
        assert _holds_all(m) == [True] * 4
        swap = {
            **({"left": "right", "right": "left"} if x else {}),
            **({"front": "behind", "behind": "front"} if y else {}),
        }
        want = [swap.get(vocab.RELATIONS[r], vocab.RELATIONS[r]) for r in s["triples"][:, 1]]
        assert [vocab.RELATIONS[r] for r in m["triples"][:, 1]] == want
        np.testing.assert_array_equal(m["yaw"], s["yaw"])
        np.testing.assert_array_equal(m["boxes"][:, :3], s["boxes"][:, :3])
    assert mirror_sample(s, x=False, y=False)["boxes"] is s["boxes"]
    np.testing.assert_array_equal(s["boxes"][:, 3], _layout_sample()["boxes"][:, 3])  # input untouched


def test_relation_loss_is_zero_when_the_edges_hold_and_pushes_towards_them():
    torch.manual_seed(0)
    m = Graph2Box(GraphConfig(**{**TINY.to_dict(), "relation_margin": 0.0}))
    s = _layout_sample()
    b = GraphBatch.collate([s])
    true_n = m.normalise_boxes(b.boxes)
    assert float(m.relation_loss(b, true_n)) == 0.0
    bad = b.boxes.clone()
    ids = s["node_ids"].tolist()
    bad[ids.index(2), 3] = 0.3  # the fork right of the plate: "fork left plate" fails by 0.3 + 0.12 m
    x = m.normalise_boxes(bad).requires_grad_(True)
    loss = m.relation_loss(b, x)
    assert float(loss.detach()) == pytest.approx((0.3 + 0.12) / 0.1 / 4, rel=1e-5)  # mean over the 4 edges
    loss.backward()
    assert float(x.grad[ids.index(2), 3]) > 0  # descending moves the fork left


def test_overlap_loss_counts_overlapping_footprints_of_the_same_scene_only():
    torch.manual_seed(0)
    m = Graph2Box(GraphConfig(**{**TINY.to_dict(), "relation_margin": 0.0}))
    s = _layout_sample()
    b = GraphBatch.collate([s])
    assert float(m.overlap_loss(b, m.normalise_boxes(b.boxes))) == 0.0  # the true layout is free
    ids = s["node_ids"].tolist()
    bad = b.boxes.clone()
    bad[ids.index(4), 3:5] = torch.tensor([0.0, 0.05])  # the cup onto the plate
    # footprints 0.24 x 0.24 and 0.11 x 0.08: overlap x (0.24 + 0.11)/2, y (0.24 + 0.08)/2 - 0.05
    want = min(0.175, 0.11) / 0.1 / 6  # mean over the 6 object pairs
    assert float(m.overlap_loss(b, m.normalise_boxes(bad))) == pytest.approx(want, rel=1e-5)
    two = GraphBatch.collate([s, s])  # pairs across scenes do not count
    assert float(m.overlap_loss(two, m.normalise_boxes(two.boxes))) == 0.0

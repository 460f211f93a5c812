"""AtlasNet A/B: chamfer loss against a brute-force oracle, encoder invariance, decoder shapes,
normalisation, resampling, and a few training steps that lower the loss."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sgbot.imagine.nets.atlas_config import AtlasConfig
from sgbot.imagine.nets.atlasnet import (
    AtlasNet,
    PatchDecoder,
    PointNetEncoder,
    chamfer_distance,
    normalise_canonical,
    normalise_partial,
    resample_points,
    square_grid,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


TINY = AtlasConfig(
    input_points=64,
    encoder_widths=(16, 32),
    code_dim=8,
    patches=3,
    decoder_widths=(16, 8),
    train_points_per_patch=10,
)


def _chamfer_oracle(a: np.ndarray, b: np.ndarray) -> float:
    d = np.array([[np.sum((p - q) ** 2) for q in b] for p in a])
    return float(d.min(axis=1).mean() + d.min(axis=0).mean())


def test_chamfer_matches_brute_force_oracle(rng):
    a = rng.normal(size=(3, 17, 3))
    b = rng.normal(size=(3, 11, 3))
    got = chamfer_distance(torch.from_numpy(a), torch.from_numpy(b), reduce=False).numpy()
    want = np.array([_chamfer_oracle(a[i], b[i]) for i in range(3)])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    mean = chamfer_distance(torch.from_numpy(a), torch.from_numpy(b))
    assert mean.ndim == 0 and float(mean) == pytest.approx(want.mean(), rel=1e-9)


def test_chamfer_is_zero_on_identical_clouds_and_symmetric(rng):
    a = torch.from_numpy(rng.normal(size=(2, 20, 3)))
    b = torch.from_numpy(rng.normal(size=(2, 9, 3)))
    assert float(chamfer_distance(a, a)) == 0.0
    assert float(chamfer_distance(a, b)) == pytest.approx(float(chamfer_distance(b, a)), rel=1e-12)


def test_chamfer_gradient_matches_finite_differences(rng):
    a = torch.from_numpy(rng.normal(size=(1, 6, 3))).requires_grad_(True)
    b = torch.from_numpy(rng.normal(size=(1, 5, 3)))
    chamfer_distance(a, b).backward()
    eps = 1e-6
    num = np.zeros((6, 3))
    base = a.detach().numpy()[0]
    for i in range(6):
        for j in range(3):
            p, m = base.copy(), base.copy()
            p[i, j] += eps
            m[i, j] -= eps
            num[i, j] = (_chamfer_oracle(p, b.numpy()[0]) - _chamfer_oracle(m, b.numpy()[0])) / (2 * eps)
    np.testing.assert_allclose(a.grad.numpy()[0], num, atol=1e-6)


def test_chamfer_rejects_bad_shapes():
    with pytest.raises(ValueError, match="a:"):
        chamfer_distance(torch.zeros(2, 5, 2), torch.zeros(2, 5, 3))
    with pytest.raises(ValueError, match="batch sizes"):
        chamfer_distance(torch.zeros(2, 5, 3), torch.zeros(3, 5, 3))


@torch.no_grad()
def test_encoder_is_permutation_invariant(rng):
    torch.manual_seed(0)
    enc = PointNetEncoder((16, 32, 64), 8)
    x = torch.from_numpy(rng.normal(size=(2, 50, 3)).astype(np.float32))
    perm = torch.from_numpy(rng.permutation(50))
    a, b = enc(x), enc(x[:, perm])
    assert a.shape == (2, 8)
    assert torch.equal(a, b)


@torch.no_grad()
def test_decoder_shapes_ranges_and_grid():
    torch.manual_seed(0)
    m = AtlasNet(TINY)
    code = torch.randn(4, TINY.code_dim)
    g = torch.Generator().manual_seed(1)
    train_out = m.decode(code, generator=g)
    assert train_out.shape == (4, TINY.patches * TINY.train_points_per_patch, 3)
    grid_out = m.decode(code, 7)
    assert grid_out.shape == (4, TINY.patches * 7, 3)
    assert grid_out.dtype == torch.float32
    assert float(grid_out.abs().max()) <= 1.0
    # the grid decode is deterministic; the random one depends on the generator
    assert torch.equal(m.decode(code, 7), grid_out)
    again = m.decode(code, generator=torch.Generator().manual_seed(1))
    assert torch.equal(again, train_out)
    grid = square_grid(10, 2)
    assert grid.shape == (2, 10, 2) and float(grid.min()) >= 0 and float(grid.max()) <= 1
    assert square_grid(1).shape == (1, 1, 2)
    with pytest.raises(ValueError, match="code"):
        m.decoder(torch.zeros(2, 5), square_grid(4, TINY.patches))


def test_same_seed_same_model():
    torch.manual_seed(3)
    a = AtlasNet(TINY)
    torch.manual_seed(3)
    b = AtlasNet(TINY)
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert ka == kb and torch.equal(va, vb)


def test_config_checks_and_round_trip():
    assert AtlasConfig.from_dict(TINY.to_dict()) == TINY
    with pytest.raises(ValueError, match="encoder_widths"):
        AtlasConfig(encoder_widths=(16, 0))
    with pytest.raises(ValueError, match="patches"):
        AtlasConfig(patches=0)
    with pytest.raises(ValueError, match="unknown keys"):
        AtlasConfig.from_dict({"bottleneck": 3})


def test_normalisation_fills_the_unit_sphere_and_inverts(rng):
    pts = rng.normal(size=(200, 3)) * [0.2, 0.05, 0.01] + [0.3, -0.1, 0.8]
    for fn in (normalise_canonical, normalise_partial):
        q, centre, scale = fn(pts)
        assert np.linalg.norm(q, axis=1).max() == pytest.approx(1.0)
        np.testing.assert_allclose(q * scale + centre, pts, atol=1e-12)
        np.testing.assert_allclose(centre, (pts.min(0) + pts.max(0)) / 2)
    # orientation is kept (no canonicalisation): a rotated cloud normalises to a rotated cloud
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    q1, _, s1 = normalise_partial(pts)
    q2, _, s2 = normalise_partial(pts @ R.T)
    np.testing.assert_allclose(q2, q1 @ R.T, atol=1e-12)
    assert s1 == pytest.approx(s2)
    with pytest.raises(ValueError, match="points"):
        normalise_partial(np.zeros((0, 3)))


def test_resample_points(rng):
    pts = rng.normal(size=(30, 3))
    a = resample_points(pts, 10, np.random.default_rng(0))
    assert a.shape == (10, 3)
    assert len({tuple(r) for r in a}) == 10  # without replacement
    b = resample_points(pts, 50, np.random.default_rng(0))
    assert b.shape == (50, 3)
    assert {tuple(r) for r in b} == {tuple(r) for r in pts}  # every point, then repeats
    np.testing.assert_array_equal(resample_points(pts, 10, np.random.default_rng(0)), a)
    with pytest.raises(ValueError, match="rng"):
        resample_points(pts, 10, 0)  # type: ignore[arg-type]


def test_a_few_training_steps_reduce_the_chamfer_loss(rng):
    from sgbot.imagine.train.config import TrainConfig
    from sgbot.imagine.train.training import train_atlas

    clouds = [rng.normal(size=(80, 3)) * [0.1, 0.03, 0.02] for _ in range(6)]
    cfg = AtlasConfig(
        input_points=64,
        encoder_widths=(16, 32),
        code_dim=8,
        patches=3,
        decoder_widths=(32, 16),
        train_points_per_patch=20,
    )
    short = train_atlas(clouds, config=cfg, train=TrainConfig(epochs=1, batch_size=6, lr=3e-3))
    long = train_atlas(clouds, config=cfg, train=TrainConfig(epochs=60, batch_size=6, lr=3e-3))
    assert long.steps_run == 60
    assert long.extra["chamfer"] < 0.5 * short.extra["chamfer"]
    assert long.history[-1][1] < long.history[0][1]


def test_encoder_training_path_matches_the_plain_max_pool(rng):
    """The winner-only recomputation of the widest layer gives the plain max-pool's value and
    gradients (double precision: to rounding)."""
    torch.manual_seed(0)
    enc = PointNetEncoder((16, 32, 64), 8).double()
    x = torch.from_numpy(rng.normal(size=(3, 50, 3)))
    fast = enc(x)
    g_fast = torch.autograd.grad(fast.square().sum(), list(enc.parameters()))
    plain = enc.head(enc.point_mlp(x).max(dim=1).values)
    g_plain = torch.autograd.grad(plain.square().sum(), list(enc.parameters()))
    torch.testing.assert_close(fast, plain, rtol=0, atol=1e-12)
    for a, b in zip(g_fast, g_plain):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-12)
    with torch.no_grad():
        torch.testing.assert_close(enc(x), fast.detach(), rtol=0, atol=1e-12)
        # the inference path (ReLU after the max-pool) gives the plain max-pool's numbers exactly
        assert torch.equal(enc(x), enc.head(enc.point_mlp(x).max(dim=1).values))


def test_decoder_inference_path_equals_the_autograd_path():
    """Without gradients the decoder runs its layers in place: the same numbers, bit for bit."""
    torch.manual_seed(0)
    dec = PatchDecoder(16, 5, (12, 8, 6))
    code, uv = torch.randn(3, 16), torch.rand(5, 7, 2)
    with_grad = dec(code, uv)
    assert with_grad.requires_grad
    with torch.no_grad():
        assert torch.equal(dec(code, uv), with_grad.detach())

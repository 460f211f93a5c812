"""Fréchet distance closed forms, weight-free fidelity measures, and FID's unavailable paths."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest

from sgbot.evaluation import fid as FID
from sgbot.evaluation import fidelity as F


def standardised(rng, n, d):
    """n samples in d dims with sample mean exactly 0 and sample covariance exactly I."""
    x = rng.normal(size=(n, d))
    x -= x.mean(axis=0)
    L = np.linalg.cholesky(np.atleast_2d(np.cov(x, rowvar=False)))
    return x @ np.linalg.inv(L).T


def test_identical_sets_give_zero(rng):
    x = rng.normal(size=(200, 6)) @ rng.normal(size=(6, 6))
    assert F.frechet_distance_features(x, x) == pytest.approx(0.0, abs=1e-9)
    mu, S = F.gaussian_fit(x)
    assert F.frechet_distance(mu, S, mu, S) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("m1,s1,m2,s2", [(0.0, 1.0, 0.0, 1.0), (1.0, 2.0, -0.5, 0.5), (3.0, 0.1, 3.0, 4.0)])
def test_one_dimensional_closed_form(m1, s1, m2, s2, rng):
    expected = (m1 - m2) ** 2 + (s1 - s2) ** 2
    assert F.frechet_distance([m1], [[s1**2]], [m2], [[s2**2]]) == pytest.approx(expected, abs=1e-12)
    z = standardised(rng, 50, 1)
    a, b = m1 + s1 * z, m2 + s2 * standardised(rng, 80, 1)
    assert F.frechet_distance_features(a, b) == pytest.approx(expected, abs=1e-9)
    # 1-D input is read as (N, 1)
    assert F.frechet_distance_features(a.ravel(), b.ravel()) == pytest.approx(expected, abs=1e-9)


def test_shifted_diagonal_gaussians(rng):
    mu1, mu2 = np.array([0.0, 1.0, -2.0]), np.array([0.5, 1.0, 1.0])
    s1, s2 = np.array([1.0, 0.2, 3.0]), np.array([2.0, 0.2, 1.0])
    expected = np.sum((mu1 - mu2) ** 2) + np.sum((s1 - s2) ** 2)
    assert F.frechet_distance(mu1, np.diag(s1**2), mu2, np.diag(s2**2)) == pytest.approx(expected, rel=1e-12)
    a = mu1 + standardised(rng, 100, 3) * s1
    b = mu2 + standardised(rng, 60, 3) * s2
    assert F.frechet_distance_features(a, b) == pytest.approx(expected, rel=1e-9)


def test_same_covariance_leaves_the_mean_term(rng):
    A = rng.normal(size=(4, 4))
    S = A @ A.T + 0.1 * np.eye(4)
    mu = rng.normal(size=4)
    assert F.frechet_distance(mu, S, mu + [1, 2, 0, 0], S) == pytest.approx(5.0, rel=1e-9)


def test_matches_the_symmetric_form_and_is_rotation_invariant(rng):
    A, B = rng.normal(size=(5, 5)), rng.normal(size=(5, 5))
    S1, S2 = A @ A.T, B @ B.T
    mu1, mu2 = rng.normal(size=5), rng.normal(size=5)
    d = F.frechet_distance(mu1, S1, mu2, S2)
    exact = np.sum((mu1 - mu2) ** 2) + np.trace(S1) + np.trace(S2) - 2 * F._trace_sqrt_product_eigh(S1, S2)
    assert d == pytest.approx(exact, rel=1e-9)
    Q, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    assert F.frechet_distance(Q @ mu1, Q @ S1 @ Q.T, Q @ mu2, Q @ S2 @ Q.T) == pytest.approx(d, rel=1e-9)


def test_singular_covariances_use_the_offset(rng):
    # features on a plane in 3-D: rank-2 covariances, a singular product
    basis = rng.normal(size=(2, 3))
    a = rng.normal(size=(40, 2)) @ basis
    b = rng.normal(size=(30, 2)) @ basis + [0.3, 0.0, 0.0]
    d = F.frechet_distance_features(a, b)
    ma, Sa = F.gaussian_fit(a)
    mb, Sb = F.gaussian_fit(b)
    exact = np.sum((ma - mb) ** 2) + np.trace(Sa) + np.trace(Sb) - 2 * F._trace_sqrt_product_eigh(Sa, Sb)
    assert math.isfinite(d) and d == pytest.approx(exact, abs=1e-4)


def test_frechet_bad_input():
    with pytest.raises(ValueError, match="N >= 2"):
        F.gaussian_fit(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="same dimension"):
        F.frechet_distance(np.zeros(2), np.eye(2), np.zeros(3), np.eye(3))
    with pytest.raises(ValueError, match="symmetric"):
        F.frechet_distance(np.zeros(2), [[1, 0.5], [0, 1]], np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match="dimensions differ"):
        F.frechet_distance_features(np.zeros((3, 2)), np.zeros((3, 4)))


# ----------------------------------------------------------------------------- weight-free measures


def test_chamfer_distance_known_cases():
    a = np.array([[0.0, 0, 0], [1, 0, 0]])
    assert F.chamfer_distance(a, a) == 0.0
    assert F.chamfer_distance(a, a + [0, 0, 0.01]) == pytest.approx(0.01)
    # one extra point 1 m away: a->b 0, b->a (0 + 0 + 1)/3; halved
    b = np.vstack([a, [[3.0, 0, 0]]])
    assert F.chamfer_distance(a, b) == pytest.approx((0 + 2 / 3) / 2)
    with pytest.raises(ValueError, match="points_b"):
        F.chamfer_distance(a, np.zeros((0, 3)))


def test_scene_cloud_moves_each_object():
    pts = {1: np.array([[0.1, 0.0, 0.0]]), 2: np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]])}
    T1 = np.eye(4)
    T1[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T2 = np.eye(4)
    T2[:3, 3] = [1, 2, 3]
    cloud = F.scene_cloud(pts, {2: T2, 1: T1})
    np.testing.assert_allclose(cloud, [[0, 0.1, 0], [1, 2, 3], [1, 2, 3.1]], atol=1e-15)
    with pytest.raises(ValueError, match="node 3"):
        F.scene_cloud(pts, {3: T2})


def scene(shift=0.0):
    boxes = {
        1: [0.24, 0.24, 0.02, 0.0, 0.0, 0.01, 0.0],
        2: [0.18, 0.02, 0.01, -0.2 + shift, 0.0, 0.005, math.pi / 2],
        3: [0.2, 0.02, 0.01, 0.2, 0.0, 0.005, math.pi / 2],
        4: [0.08, 0.08, 0.1, 0.0, 0.25, 0.05, 0.0],
    }
    return boxes, {1: "plate", 2: "fork", 3: "knife", 4: "cup"}


def test_layout_descriptors_relative_to_the_anchor():
    boxes, cls = scene()
    assert F.layout_anchor(boxes, cls) == 1
    d = F.layout_descriptors(boxes, cls)
    assert d.shape == (3, len(F.LAYOUT_FEATURES))
    # the fork: 20 cm left of the plate, footprint 2 x 18 cm (turned 90 deg), 20 cm from the plate
    np.testing.assert_allclose(d[0], [-0.2, 0.0, -0.005, 0.02, 0.18, 0.01, 0.2], atol=1e-12)
    # without a plate the largest footprint anchors
    no_plate = {k: v for k, v in boxes.items() if k != 1}
    assert F.layout_anchor(no_plate, cls) == 4


def test_layout_frechet_distance_zero_for_the_same_layouts_and_grows_with_error():
    same = [scene(), scene(0.01), scene(-0.02)]
    assert F.layout_frechet_distance(same, same) == pytest.approx(0.0, abs=1e-12)
    off = [scene(0.05), scene(0.06), scene(0.03)]
    farther = [scene(0.15), scene(0.16), scene(0.13)]
    d1, d2 = F.layout_frechet_distance(off, same), F.layout_frechet_distance(farther, same)
    assert 0 < d1 < d2
    with pytest.raises(ValueError, match="need >= 2"):
        F.layout_frechet_distance([], same)


# ----------------------------------------------------------------------------- FID: never downloads


@pytest.fixture
def no_network(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("tried to open a network connection")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)


def images(folder, n):
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        (folder / f"{i}.png").write_bytes(b"\x89PNG\r\n\x1a\n")  # only counted, never decoded here
    return folder


def test_find_weights(tmp_path):
    path, why = FID.find_fid_weights("inception", search=[tmp_path])
    assert path is None and "inception-2015-12-05.pt not found" in why and str(tmp_path) in why
    (tmp_path / "inception-2015-12-05.pt").write_bytes(b"x")
    assert FID.find_fid_weights("inception", search=[tmp_path]) == (tmp_path / "inception-2015-12-05.pt", "")
    assert FID.find_fid_weights("inception", tmp_path)[0] == tmp_path / "inception-2015-12-05.pt"
    other = tmp_path / "mine.pt"
    other.write_bytes(b"x")
    path, why = FID.find_fid_weights("inception", other)
    assert path is None and "by the file name" in why
    assert FID.find_fid_weights("clip", other) == (other, "")  # CLIP loads any file path
    path, why = FID.find_fid_weights("clip", tmp_path / "missing.pt")
    assert path is None and "does not exist" in why
    with pytest.raises(ValueError, match="model"):
        FID.find_fid_weights("vgg")


def test_weight_folders_follow_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("SGBOT_FID_WEIGHTS", str(tmp_path))
    assert FID.weight_folders("inception")[0] == tmp_path
    assert FID.weight_folders("clip")[-1].name == "clip"


@pytest.mark.parametrize("model,name", [("inception", "FID"), ("clip", "FID-CLIP")])
def test_fid_unavailable_without_weights_reports_why(tmp_path, no_network, model, name):
    a, b = images(tmp_path / "a", 3), images(tmp_path / "b", 2)
    r = FID.compute_fid(a, b, model=model, search=[tmp_path / "empty"])
    assert r.name == name and r.status == "unavailable" and r.value is None and not r.ok
    assert FID.FID_WEIGHT_FILES[model] in r.reason
    assert r.images == (3, 2)
    assert FID.FidResult.from_dict(r.to_dict()) == r


def test_fid_reports_a_missing_clean_fid_even_with_weights(tmp_path, no_network):
    import importlib.util

    (tmp_path / "inception-2015-12-05.pt").write_bytes(b"not a model")
    r = FID.compute_fid(images(tmp_path / "a", 2), images(tmp_path / "b", 2), weights=tmp_path)
    if importlib.util.find_spec("cleanfid") is None:
        assert r.status == "unavailable" and "clean-fid" in r.reason
    else:  # clean-fid present: the bogus file fails to load, reported as an error, not raised
        assert r.status in ("error", "unavailable") and r.reason


def test_fid_bad_image_folders(tmp_path):
    with pytest.raises(ValueError, match="images_a"):
        FID.compute_fid(tmp_path / "nope", tmp_path)
    with pytest.raises(ValueError, match=">= 2 images"):
        FID.compute_fid(images(tmp_path / "a", 2), images(tmp_path / "b", 1))


def test_fid_result_schema():
    with pytest.raises(ValueError, match="value"):
        FID.FidResult.from_dict({"name": "FID", "status": "ok", "value": None})
    with pytest.raises(ValueError, match="status"):
        FID.FidResult.from_dict({"name": "FID", "status": "maybe", "value": None})
    r = FID.FidResult.from_dict({"name": "FID", "status": "ok", "value": 12.5, "images": [90, 90]})
    assert r.ok and r.value == 12.5


def test_exactly_singular_product_takes_the_offset_without_warnings():
    # scipy flags sqrtm(diag(1, 0)) as singular; the eps offset gives the closed form to ~eps
    S1, S2 = np.diag([1.0, 0.0]), np.diag([4.0, 0.0])
    assert F.frechet_distance([0, 0], S1, [0, 0], S1) == pytest.approx(0.0, abs=1e-5)
    assert F.frechet_distance([0, 0], S1, [1, 0], S2) == pytest.approx(1 + (1 - 2) ** 2, abs=1e-5)
    assert F.frechet_distance([0, 0], np.zeros((2, 2)), [3, 4], np.zeros((2, 2))) == pytest.approx(
        25.0, abs=1e-5
    )

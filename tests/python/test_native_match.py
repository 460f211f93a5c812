"""sgbot.match on real meshes: partial PyBullet depth views (1 mm noise) against dense goal clouds."""

from __future__ import annotations

import numpy as np
import pytest

import sgbot
from sgbot.sim.synthetic import add_s


@pytest.mark.parametrize("seeds", ["euler125", "euler125_open", "yaw20", "yaw20_flip"])
def test_recovers_yaw_and_shift_for_every_preset(yaw_cases, seeds):
    for case in yaw_cases:
        result = sgbot.match(case.P, case.Q, seeds=seeds)
        assert add_s(result.T, case.T_true, case.model) < 0.01, (seeds, case.name)
        assert result.inlier_fraction > 0.9


def test_recovers_arbitrary_rotations_with_the_open_grid(any_cases):
    # Arbitrary 3-D turns of a partial view need more seeds than the paper grid's 24 rotations.
    recovered = [
        add_s(sgbot.match(c.P, c.Q, seeds="euler125_open").T, c.T_true, c.model) < 0.01 for c in any_cases
    ]
    assert np.mean(recovered) >= 0.75, recovered


def test_T_maps_P_onto_Q_by_the_documented_convention(yaw_cases):
    case = yaw_cases[0]
    result = sgbot.match(case.P, case.Q)
    moved = case.P @ result.T[:3, :3].T + result.T[:3, 3]
    np.testing.assert_allclose(moved, result.apply(case.P))
    np.testing.assert_allclose(sgbot.transform_points(result.T, case.P), moved)
    distances, _ = sgbot.KDTree(case.Q).query(moved)
    assert np.sqrt(np.mean(distances**2)) < 0.006  # on the goal cloud, metres
    assert result.T[3].tolist() == [0, 0, 0, 1]
    assert np.allclose(result.R @ result.R.T, np.eye(3))
    assert result.seeds_tried == 24  # the paper's 125 Euler triples hold 24 rotations


def test_identical_for_one_and_two_threads_and_across_runs(any_cases):
    case = any_cases[0]
    one = sgbot.match(case.P, case.Q, num_threads=1)
    two = sgbot.match(case.P, case.Q, num_threads=2)
    again = sgbot.match(case.P, case.Q, num_threads=1)
    assert np.array_equal(one.T, two.T) and np.array_equal(one.T, again.T)
    assert one.seed_index == two.seed_index and one.iterations == two.iterations


def test_batch_equals_one_by_one(yaw_cases):
    Ps, Qs = [c.P for c in yaw_cases], [c.Q for c in yaw_cases]
    batch = sgbot.match_batch(Ps, Qs, num_threads=2)
    for result, P, Q in zip(batch, Ps, Qs):
        assert np.array_equal(result.T, sgbot.match(P, Q).T)


def test_T_init_refines_a_guess(yaw_cases):
    case = yaw_cases[1]
    guess = case.T_true.copy()
    guess[:3, 3] += [0.004, -0.003, 0.002]
    result = sgbot.match(case.P, case.Q, seeds="identity", T_init=guess)
    assert add_s(result.T, case.T_true, case.model) < 0.004


def test_seed_presets():
    assert sgbot.seed_rotations("euler125").shape == (125, 3, 3)
    assert sgbot.seed_rotations("yaw20_flip").shape == (40, 3, 3)
    R = sgbot.seed_rotations("euler125_open")
    assert np.allclose(np.einsum("kji,kjl->kil", R, R), np.eye(3))
    with pytest.raises(ValueError, match="seeds must be one of"):
        sgbot.seed_rotations("nope")
    with pytest.raises(ValueError, match=r"seeds\[0\] must be a rotation"):
        sgbot.seed_rotations(np.ones((1, 3, 3)))
    with pytest.raises(ValueError, match=r"\(K, 3, 3\)"):
        sgbot.seed_rotations(np.eye(3))


def test_custom_seed_array_indexes_the_given_seeds(yaw_cases):
    case = yaw_cases[0]
    yaws = sgbot.seed_rotations("yaw20")
    result = sgbot.match(case.P, case.Q, seeds=np.concatenate([yaws, yaws]))
    assert result.seeds_tried == 20 and 0 <= result.seed_index < 20
    np.testing.assert_array_equal(result.seed_rotation, yaws[result.seed_index])


def test_degenerate_but_valid_inputs_are_well_defined(rng):
    line = np.outer(np.linspace(0, 0.1, 50), [1.0, 0.0, 0.0])  # collinear: rotation about it is free
    result = sgbot.match(line, line + [0.0, 0.0, 0.01])
    assert np.isfinite(result.T).all()
    np.testing.assert_allclose(result.apply(line)[:, 1:].mean(axis=0), [0.0, 0.01], atol=1e-6)
    single = sgbot.match(np.zeros((1, 3)), rng.normal(size=(30, 3)))  # N = 1
    assert np.isfinite(single.T).all()

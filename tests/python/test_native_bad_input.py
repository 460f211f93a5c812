"""Every public core function turns bad input into a ValueError/TypeError that names the argument --
never a crash -- including a property-based fuzz over arrays of every awkward kind."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import sgbot

GOOD = np.random.default_rng(0).uniform(size=(40, 3))

BAD_POINTS = [
    (np.zeros((5, 2)), ValueError, r"shape \(N, 3\)"),
    (np.zeros((5, 3, 1)), ValueError, r"shape \(N, 3\)"),
    (np.zeros(3), ValueError, r"shape \(N, 3\)"),
    (np.vstack([GOOD[:4], [[0.0, np.nan, 0.0]]]), ValueError, "finite"),
    (np.vstack([[[0.0, np.inf, 0.0]], GOOD[:4]]), ValueError, "finite"),
    (np.zeros((2, 3), dtype=complex), TypeError, "real numbers"),
    (np.array([["a", "b", "c"]]), TypeError, "real numbers"),
    (np.zeros((2, 3), dtype=bool), TypeError, "real numbers"),
    ([[1, 2, 3], [4, 5]], TypeError, "array"),
]

CALLS = {
    "match P": lambda x: sgbot.match(x, GOOD),
    "match Q": lambda x: sgbot.match(GOOD, x),
    "voxel_downsample": lambda x: sgbot.voxel_downsample(x, 0.1),
    "remove_statistical_outliers": lambda x: sgbot.remove_statistical_outliers(x),
    "farthest_point_sample": lambda x: sgbot.farthest_point_sample(x, 4),
    "KDTree": lambda x: sgbot.KDTree(x),
    "KDTree.query": lambda x: sgbot.KDTree(GOOD).query(x),
    "nearest_distances": lambda x: sgbot.nearest_distances([x], [GOOD]),
    "ConvexHull": lambda x: sgbot.ConvexHull(x),
}
NAMES = {"match P": "P", "match Q": "Q", "KDTree.query": "x", "nearest_distances": r"goals\[0\]"}


@pytest.mark.parametrize("call", list(CALLS))
@pytest.mark.parametrize("value, error, message", BAD_POINTS)
def test_bad_points_are_named(call, value, error, message):
    name = NAMES.get(call, "points")
    with pytest.raises(error, match=message) as info:
        CALLS[call](value)
    if "array" not in message:
        assert info.match(name)


@pytest.mark.parametrize("call", ["match P", "match Q", "farthest_point_sample", "ConvexHull"])
def test_empty_clouds_where_points_are_needed(call):
    with pytest.raises(ValueError, match="at least"):
        CALLS[call](np.zeros((0, 3)))


def _empty_results_hold(call, result):
    """What each call documents for an empty (0, 3) cloud: empty out, or +inf distances."""
    if call == "voxel_downsample":
        return result.shape == (0, 3)
    if call == "remove_statistical_outliers":  # (kept points, their indices)
        kept, index = result
        return kept.shape == (0, 3) and index.shape == (0,)
    if call == "KDTree":  # an empty tree: every query point has no neighbour (+inf, index -1)
        d, i = result.query(GOOD, k=2)
        return (
            len(result) == 0
            and d.shape == i.shape == (len(GOOD), 2)
            and np.all(np.isinf(d))
            and np.all(i == -1)
        )
    if call == "KDTree.query":  # no query points: (0, k) distances and indices
        d, i = result
        return d.shape == i.shape == (0, 1)
    if call == "nearest_distances":  # (C, M) = (1, 1): +inf for an empty cloud
        return result.shape == (1, 1) and np.isinf(result[0, 0])
    raise AssertionError(call)


@pytest.mark.parametrize(
    "call", ["voxel_downsample", "remove_statistical_outliers", "KDTree", "KDTree.query", "nearest_distances"]
)
def test_empty_clouds_give_documented_empty_results(call):
    result = CALLS[call](np.zeros((0, 3)))  # no error: empty in, empty (or +inf) out
    assert _empty_results_hold(call, result), result


def test_non_contiguous_and_fortran_arrays_are_accepted_and_equal():
    big = np.random.default_rng(1).uniform(size=(80, 6))
    strided = big[::2, ::2]
    assert not strided.flags.c_contiguous
    np.testing.assert_array_equal(
        sgbot.voxel_downsample(strided, 0.2), sgbot.voxel_downsample(np.ascontiguousarray(strided), 0.2)
    )
    fortran = np.asfortranarray(GOOD)
    assert np.array_equal(sgbot.match(fortran, GOOD + 0.01).T, sgbot.match(GOOD, GOOD + 0.01).T)
    assert np.array_equal(sgbot.KDTree(GOOD).query(fortran)[1], sgbot.KDTree(GOOD).query(GOOD)[1])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(max_correspondence_distance=0.0), "max_correspondence_distance"),
        (dict(max_correspondence_distance=np.nan), "max_correspondence_distance"),
        (dict(max_iterations=0), "max_iterations"),
        (dict(num_threads=-1), "num_threads"),
        (dict(num_threads=1.5), "num_threads"),
        (dict(coarse_points=-3), "coarse_points"),
        (dict(coarse_distance_factor=0.5), "coarse_distance_factor"),
        (dict(seeds="nope"), "seeds"),
        (dict(seeds=np.zeros((2, 3, 3))), "seeds"),
        (dict(T_init=np.ones((4, 4))), "T_init"),
    ],
)
def test_match_options_are_checked(kwargs, message):
    with pytest.raises((ValueError, TypeError), match=message):
        sgbot.match(GOOD, GOOD, **kwargs)


def test_match_batch_lengths_must_agree():
    with pytest.raises(ValueError, match="same length"):
        sgbot.match_batch([GOOD], [GOOD, GOOD])
    with pytest.raises(ValueError, match=r"Qs\[1\]"):
        sgbot.match_batch([GOOD, GOOD], [GOOD, np.zeros((3, 2))])


def test_kdtree_and_occupancy_parameters_are_checked():
    tree = sgbot.KDTree(GOOD)
    with pytest.raises(ValueError, match="k: expected an int >= 1, got 0"):
        tree.query(GOOD, k=0)
    with pytest.raises(ValueError, match="r must be"):
        tree.query_radius(GOOD, -1.0)
    with pytest.raises(ValueError, match="sigma"):
        sgbot.check_occupancy(GOOD, [GOOD], sigma=-0.01)
    with pytest.raises(ValueError, match="skip"):
        sgbot.nearest_distances([GOOD], [GOOD], skip=np.zeros((2, 2), dtype=bool))


def test_the_extension_itself_checks_strictly():
    from sgbot import _core

    with pytest.raises(TypeError, match="float64"):
        _core._voxel_downsample(np.zeros((4, 3), np.float32), 0.1)
    with pytest.raises(ValueError, match="C-contiguous"):
        _core._voxel_downsample(np.asfortranarray(np.zeros((4, 3))), 0.1)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        _core._KDTree(np.zeros((4, 2)), 16)


arrays = st.sampled_from([np.float64, np.float32, np.int32, np.uint8, np.bool_, np.complex128]).flatmap(
    lambda dtype: hnp.arrays(dtype, hnp.array_shapes(min_dims=1, max_dims=3, min_side=0, max_side=6))
)


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(value=arrays, call=st.sampled_from(sorted(CALLS)))
def test_fuzz_never_crashes(value, call):
    try:
        CALLS[call](value)
    except (ValueError, TypeError):
        pass


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    depth=hnp.arrays(
        np.float32,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=8),
        elements=st.floats(-1, 5, width=32) | st.just(np.float32(np.nan)),
    ),
    erode=st.integers(0, 3),
    seed=st.integers(0, 3),
)
def test_fuzz_backproject(depth, erode, seed):
    labels = np.random.default_rng(seed).integers(-1, 3, size=depth.shape).astype(np.int32)
    K = np.array([[100.0, 0, depth.shape[1] / 2], [0, 100.0, depth.shape[0] / 2], [0, 0, 1]])
    clouds = sgbot.backproject(depth, K, labels=labels, erode_pixels=erode)
    total = sum(len(c) for c in clouds.values())
    assert total <= int(((labels >= 0) & (depth >= 0.2) & (depth <= 1.8)).sum())
    assert all(np.isfinite(c).all() for c in clouds.values())

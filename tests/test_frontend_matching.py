"""Matching: mutual NN + ratio test on L2, Hamming on packed bits, guided matching inside a radius."""
import numpy as np
import pytest

from frontend.features import Features
from frontend.matching import (NearestNeighbourMatcher, guided_matches, hamming_distances, l2_distances,
                               match_descriptors, match_features, match_guided, pair_distances)


def unit_rows(rng, n, d=64):
    x = rng.normal(size=(n, d)).astype(np.float32)
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def features(xy, desc, binary=False):
    xy = np.asarray(xy, np.float32)
    return Features(xy, np.ones(len(xy), np.float32), desc, binary, (640, 480))


def test_l2_distances_match_numpy():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(7, 16)), rng.normal(size=(5, 16))
    expected = np.linalg.norm(a[:, None] - b[None], axis=2)
    np.testing.assert_allclose(l2_distances(a, b).numpy(), expected, rtol=1e-4, atol=1e-4)


def test_mutual_nn_recovers_a_permutation_despite_noise_and_outliers():
    rng = np.random.default_rng(1)
    desc0 = unit_rows(rng, 300)
    perm = rng.permutation(300)
    noisy = desc0[perm] + 0.05 * rng.normal(size=desc0.shape).astype(np.float32)
    desc1 = np.vstack([noisy / np.linalg.norm(noisy, axis=1, keepdims=True), unit_rows(rng, 100)])  # + outliers
    m = match_descriptors(desc0, desc1, binary=False, ratio=0.9)
    assert len(m) == 300
    # desc1[k] = desc0[perm[k]], so desc0[i] sits at the k with perm[k] == i
    inverse = np.argsort(perm)
    np.testing.assert_array_equal(m.index1, inverse[m.index0])
    assert m.distance.max() < 0.6


def test_ratio_test_rejects_an_ambiguous_match_and_keeps_a_distinct_one():
    rng = np.random.default_rng(2)
    q = unit_rows(rng, 2)
    twins = q[0] + 0.05 * unit_rows(rng, 2)
    twins /= np.linalg.norm(twins, axis=1, keepdims=True)
    desc1 = np.vstack([twins, q[1]])  # two equally close candidates for query 0, one clear one for query 1
    strict = match_descriptors(q, desc1, binary=False, ratio=0.8, mutual=False)
    assert strict.index0.tolist() == [1] and strict.index1.tolist() == [2]
    loose = match_descriptors(q, desc1, binary=False, ratio=None, mutual=False)
    assert sorted(loose.index0.tolist()) == [0, 1]


def test_distance_cap_and_mutual_check():
    a = np.array([[1.0, 0.0], [0.0, 1.0]], np.float32)
    b = np.array([[0.8, 0.6], [0.99, 0.14]], np.float32)  # both closest to a[0]
    m = match_descriptors(a, b, binary=False, ratio=None, mutual=True)
    assert m.index0.tolist() == [0] and m.index1.tolist() == [1]  # a[1]→b[0] is not mutual
    assert len(match_descriptors(a, b, binary=False, ratio=None, max_distance=0.1)) == 0


def test_hamming_distance_counts_bits_and_matches_binary_descriptors():
    rng = np.random.default_rng(3)
    a = rng.integers(0, 256, (40, 32), dtype=np.uint8)
    b = rng.integers(0, 256, (30, 32), dtype=np.uint8)
    expected = np.unpackbits(a[:, None] ^ b[None], axis=2).sum(2)
    np.testing.assert_array_equal(hamming_distances(a, b).numpy(), expected)
    odd0, odd1 = rng.integers(0, 256, (5, 3), dtype=np.uint8), rng.integers(0, 256, (6, 3), dtype=np.uint8)
    np.testing.assert_array_equal(hamming_distances(odd0, odd1).numpy(),
                                  np.unpackbits(odd0[:, None] ^ odd1[None], axis=2).sum(2))

    flipped = a.copy()
    flipped[:, 0] ^= 0b101  # 2 bits changed per descriptor
    perm = rng.permutation(40)
    m = match_descriptors(a, flipped[perm], binary=True, ratio=0.8)
    np.testing.assert_array_equal(perm[m.index1], m.index0)
    assert len(m) == 40 and np.all(m.distance == 2)


def test_match_features_refuses_mixed_descriptor_kinds():
    rng = np.random.default_rng(4)
    f = features([[1, 1]], unit_rows(rng, 1, 32))
    g = features([[1, 1]], rng.integers(0, 256, (1, 32), dtype=np.uint8), binary=True)
    with pytest.raises(ValueError):
        match_features(f, g)


def test_guided_matching_respects_the_radius():
    rng = np.random.default_rng(5)
    desc = unit_rows(rng, 3)
    current = features([[100, 100], [200, 100], [300, 300]], desc)
    predicted = np.array([[103, 100], [200, 112], [300, 300]], np.float32)  # 3 px, 12 px, 0 px away
    m = match_guided(predicted, desc, current, radius=5.0)
    assert m.index0.tolist() == [0, 2] and m.index1.tolist() == [0, 2]
    per_prediction = match_guided(predicted, desc, current, radius=np.array([5.0, 15.0, 5.0]))
    assert per_prediction.index0.tolist() == [0, 1, 2]


def test_guided_matching_picks_by_descriptor_within_radius_and_ratio_tests_the_neighbourhood():
    rng = np.random.default_rng(6)
    d = unit_rows(rng, 4)
    # prediction 0 at (50, 50): its true match is 6 px away, a decoy with a different descriptor is closer
    current = features([[52, 50], [56, 50], [400, 400]], np.vstack([d[1], d[0], d[0]]))
    m = match_guided(np.array([[50, 50]]), d[:1], current, radius=8.0)
    assert m.index1.tolist() == [1]  # the far, identical twin at (400, 400) is out of radius, so no ambiguity
    m_all = match_guided(np.array([[50, 50]]), d[:1], current, radius=1000.0)
    assert len(m_all) == 0  # inside a huge radius the twin makes it ambiguous


def test_guided_matching_gives_a_keypoint_to_one_prediction_only():
    rng = np.random.default_rng(7)
    d = unit_rows(rng, 2)
    current = features([[10, 10]], d[:1])
    near_copy = d[0] + 0.3 * d[1]
    refs = np.vstack([near_copy / np.linalg.norm(near_copy), d[0]])
    m = match_guided(np.array([[10, 11], [11, 10]]), refs, current, radius=3.0)
    assert m.index0.tolist() == [1] and m.index1.tolist() == [0]
    both = match_guided(np.array([[10, 11], [11, 10]]), refs, current, radius=3.0, unique=False)
    assert sorted(both.index0.tolist()) == [0, 1]


def test_empty_inputs_give_empty_matches():
    rng = np.random.default_rng(8)
    assert len(match_descriptors(np.zeros((0, 8), np.float32), unit_rows(rng, 3, 8), binary=False)) == 0
    empty = Features.empty(8, False, (64, 64))
    assert len(match_guided(np.array([[1.0, 1.0]]), unit_rows(rng, 1, 8), empty, radius=3)) == 0


def tracker_scene(rng, binary, n_query, n_train):
    """Keypoints (query) each near the prediction of the map point (train) it re-observes, with noisy descriptors."""
    source = rng.integers(0, n_train, n_query)
    if binary:
        train = rng.integers(0, 256, (n_train, 32), dtype=np.uint8)
        query = train[source].copy()
        query[:, :3] ^= rng.integers(0, 256, (n_query, 3), dtype=np.uint8)
    else:
        train = unit_rows(rng, n_train, 256)
        noisy = train[source] + 0.06 * rng.normal(size=(n_query, 256)).astype(np.float32)
        query = noisy / np.linalg.norm(noisy, axis=1, keepdims=True)
    train_xy = rng.uniform([0, 0], [640, 480], (n_train, 2))
    return query, train_xy[source] + rng.normal(0, 3, (n_query, 2)), train, train_xy


@pytest.mark.parametrize("binary", [False, True])
def test_tracker_matcher_equals_the_dense_evaluation_matchers(binary):
    """The sparse tracker matcher and the dense evaluation functions are independent implementations of the same
    rules (ratio 0.85, the distance caps, one-to-one): their pairs must be identical, at the tracker's scale."""
    rng = np.random.default_rng(9)
    query, query_xy, train, train_xy = tracker_scene(rng, binary, 1000, 1500)
    tracker = NearestNeighbourMatcher()
    cap = tracker.max_hamming if binary else tracker.max_distance
    plain = tracker.match(query, train)
    dense = match_descriptors(query, train, binary=binary, ratio=tracker.ratio, max_distance=cap)
    assert len(plain) > 300
    assert {tuple(p) for p in plain} == set(zip(dense.index0.tolist(), dense.index1.tolist()))
    for radius in (15.0, 40.0):
        guided = tracker.match_guided(query, query_xy, train, train_xy, radius)
        reference = guided_matches(train_xy, train, query_xy, query, binary=binary, radius=radius,
                                   ratio=tracker.ratio, max_distance=cap, unique=True)
        assert len(guided) > 400
        assert {tuple(p) for p in guided} == set(zip(reference.index1.tolist(), reference.index0.tolist()))


@pytest.mark.parametrize("binary", [False, True])
def test_pair_distances_equal_the_distance_of_each_pair(binary):
    rng = np.random.default_rng(10)
    query, _, train, _ = tracker_scene(rng, binary, 300, 200)
    iq, it = rng.integers(0, 300, 5000), rng.integers(0, 200, 5000)  # many blocks of gathered rows
    got = pair_distances(query, train, iq, it)
    if binary:
        expected = np.unpackbits(query[iq] ^ train[it], axis=1).sum(1)
        np.testing.assert_array_equal(got, expected)
    else:
        np.testing.assert_allclose(got, np.linalg.norm(query[iq] - train[it], axis=1), atol=1e-3)
        one_gather = np.einsum("ij,ij->i", query[iq], train[it])  # the unblocked computation, bit for bit
        np.testing.assert_array_equal(got, np.sqrt(np.maximum(2.0 - 2.0 * one_gather, 0.0)))

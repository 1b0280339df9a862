"""Property tests for the S^3 maths (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from skillgraph.skills import manifold as mf

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
vec4 = arrays(np.float64, 4, elements=finite).filter(lambda v: np.linalg.norm(v) > 0.1)
small_vec3 = arrays(np.float64, 3, elements=st.floats(-0.9, 0.9)).filter(lambda v: np.linalg.norm(v) < 1.5)


def unit(v):
    return v / np.linalg.norm(v)


@settings(max_examples=200, deadline=None)
@given(vec4, vec4)
def test_exp_of_log_is_identity_modulo_antipode(p, q):
    p, q = unit(p), unit(q)
    back = mf.exp_map(p, mf.log_map(p, q))
    assert min(np.linalg.norm(back - q), np.linalg.norm(back + q)) < 1e-9


@settings(max_examples=200, deadline=None)
@given(vec4, small_vec3)
def test_log_of_exp_is_identity(p, v):
    p = unit(p)
    np.testing.assert_allclose(mf.log_map(p, mf.exp_map(p, v)), v, atol=1e-9)


@given(vec4, vec4)
def test_log_of_the_antipode_equals_log_of_the_point(p, q):
    p, q = unit(p), unit(q)
    np.testing.assert_allclose(mf.log_map(p, -q), mf.log_map(p, q), atol=1e-12)
    assert np.linalg.norm(mf.log_map(p, q)) <= np.pi / 2 + 1e-12


@given(vec4, vec4)
def test_distance_is_the_norm_of_log_and_symmetric(p, q):
    p, q = unit(p), unit(q)
    d = mf.distance(p, q)
    assert abs(d - np.linalg.norm(mf.log_map(p, q))) < 1e-9
    assert abs(d - mf.distance(q, p)) < 1e-12


@settings(max_examples=200, deadline=None)
@given(vec4, vec4, small_vec3, small_vec3)
def test_transport_preserves_norms_and_inner_products(p, q, u, v):
    p, q = unit(p), unit(q)
    tu, tv = mf.transport(u, p, q), mf.transport(v, p, q)
    assert abs(np.dot(tu, tv) - np.dot(u, v)) < 1e-9
    assert abs(np.linalg.norm(tu) - np.linalg.norm(u)) < 1e-9


def test_transport_moves_the_geodesic_direction_onto_itself():
    p = unit(np.array([0.1, 0.2, 0.3, 0.9]))
    q = mf.exp_map(p, np.array([0.3, -0.2, 0.1]))
    w = mf.log_map(p, q)
    # The geodesic's direction at q is -log_q(p); transport carries w there.
    np.testing.assert_allclose(mf.transport(w, p, q), -mf.log_map(q, p), atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(vec4, vec4, small_vec3)
def test_the_transport_matrix_is_transport_as_a_matrix_alone_and_in_a_batch(p, q, u):
    p, q = unit(p), unit(q)
    m = mf.transport_matrix(p, q)
    assert m.shape == (3, 3)
    np.testing.assert_allclose(m @ u, mf.transport(u, p, q), atol=1e-12)  # columns, not rows
    batch = mf.transport_matrix(np.stack([p, q, p]), np.stack([q, p, p]))
    assert batch.shape == (3, 3, 3)
    np.testing.assert_array_equal(batch[0], m)  # batched: the same numbers, bit for bit
    np.testing.assert_allclose(batch[1] @ m, np.eye(3), atol=1e-9)  # back again
    np.testing.assert_allclose(batch[2], np.eye(3), atol=1e-12)


def test_frechet_mean_of_one_point_and_of_a_symmetric_set():
    p = unit(np.array([0.3, -0.1, 0.4, 0.8]))
    np.testing.assert_allclose(mf.frechet_mean(p[None]), p, atol=1e-12)
    offsets = np.array([[0.2, 0, 0], [-0.2, 0, 0], [0, 0.15, 0], [0, -0.15, 0], [0, 0, 0.1], [0, 0, -0.1]])
    pts = mf.exp_map(p, offsets)
    pts[1] *= -1  # an antipodal representative must not move the mean
    mean = mf.frechet_mean(pts, init=unit(p + 0.05))
    assert mf.distance(mean, p) < 1e-9


def test_weighted_frechet_mean_follows_the_weights():
    a = np.array([0.0, 0.0, 0.0, 1.0])
    b = mf.exp_map(a, np.array([0.4, 0.0, 0.0]))
    m = mf.frechet_mean(np.stack([a, b]), weights=np.array([3.0, 1.0]))
    np.testing.assert_allclose(mf.log_map(a, m), [0.1, 0, 0], atol=1e-9)


def test_batches_broadcast():
    rng = np.random.default_rng(0)
    p = mf.normalize(rng.normal(size=(5, 4)))
    q = mf.normalize(rng.normal(size=(5, 4)))
    batch = mf.log_map(p, q)
    for i in range(5):
        np.testing.assert_allclose(batch[i], mf.log_map(p[i], q[i]))


def test_bad_inputs():
    with pytest.raises(ValueError):
        mf.normalize(np.zeros(4))
    with pytest.raises(ValueError):
        mf.frechet_mean(np.ones((3, 3)))
    with pytest.raises(ValueError):
        mf.frechet_mean(np.ones((2, 4)), weights=np.array([0.0, 0.0]))

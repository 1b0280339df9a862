"""EM on R^d x S^3 and GMR."""

from __future__ import annotations

import numpy as np
import pytest

from skillgraph.skills import manifold as mf
from skillgraph.skills.gmm import DegenerateDataError, ManifoldGMM, fit_gmm
from skillgraph.skills.gmr import GMRModel


def _known_mixture() -> ManifoldGMM:
    rng = np.random.default_rng(1)
    k, d = 3, 6
    means_e = np.array([[0.0] * 6, [0.3, 0.0, 0.1, 0.3, 0.0, 0.1], [-0.2, 0.3, 0.0, -0.2, 0.3, 0.0]])
    means_q = mf.normalize(np.array([[0, 0, 0, 1.0], [0.3, 0, 0, 0.95], [0, -0.4, 0.1, 0.9]]))
    covs = []
    for _ in range(k):
        a = rng.normal(size=(d + 3, d + 3)) * 0.02
        covs.append(a @ a.T + 1e-4 * np.eye(d + 3))
    return ManifoldGMM(np.array([0.5, 0.3, 0.2]), means_e, means_q, np.array(covs))


def test_em_recovers_a_known_mixture():
    truth = _known_mixture()
    e, q, labels = truth.sample(3000, np.random.default_rng(2))
    res = fit_gmm(e, q, 3, init="kmeans", seed=0, reg=1e-8)
    assert res.converged
    # Match fitted components to true ones by their Euclidean means.
    order = [int(np.argmin(np.linalg.norm(res.gmm.means_e - m, axis=1))) for m in truth.means_e]
    assert sorted(order) == [0, 1, 2]
    g = res.gmm
    np.testing.assert_allclose(g.priors[order], truth.priors, atol=0.03)
    np.testing.assert_allclose(g.means_e[order], truth.means_e, atol=0.01)
    assert np.all(mf.distance(g.means_q[order], truth.means_q) < 0.01)
    # Sampling error of a covariance from ~600-1500 samples is a few per cent of its scale.
    for j, k in enumerate(order):
        err = np.linalg.norm(g.covs[k] - truth.covs[j]) / np.linalg.norm(truth.covs[j])
        assert err < 0.15, (j, err)


def test_log_likelihood_is_monotone_within_tolerance():
    rng = np.random.default_rng(3)
    e, q, _ = _known_mixture().sample(1500, rng)
    # A deliberately poor start (random "times"), so EM has work to do.
    res = fit_gmm(e, q, 3, times=rng.random(len(e)))
    ll = np.array(res.log_likelihood)
    assert res.iterations >= 2
    assert np.all(np.diff(ll) > -1e-3 * np.abs(ll[1:])), np.diff(ll).min()
    assert ll[-1] > ll[0]


def test_time_init_is_deterministic_and_needs_times():
    e, q, _ = _known_mixture().sample(600, np.random.default_rng(4))
    t = np.linspace(0, 1, 600, endpoint=False)
    a = fit_gmm(e, q, 3, times=t)
    b = fit_gmm(e, q, 3, times=t)
    np.testing.assert_array_equal(a.gmm.covs, b.gmm.covs)
    with pytest.raises(ValueError, match="times"):
        fit_gmm(e, q, 3, init="time")
    with pytest.raises(ValueError, match="init"):
        fit_gmm(e, q, 3, init="random", times=t)


def test_degenerate_data_is_refused():
    e, q, _ = _known_mixture().sample(300, np.random.default_rng(5))
    bad = e.copy()
    bad[7, 2] = np.nan
    with pytest.raises(DegenerateDataError, match="NaN"):
        fit_gmm(bad, q, 2, init="kmeans")
    with pytest.raises(DegenerateDataError, match="too few"):
        fit_gmm(e[:20], q[:20], 4, init="kmeans")
    with pytest.raises(DegenerateDataError, match="constant"):
        fit_gmm(np.ones_like(e), q, 2, init="kmeans")
    with pytest.raises(DegenerateDataError, match="zero norm"):
        fit_gmm(e, np.zeros_like(q), 2, init="kmeans")


def test_gmr_on_one_component_equals_gaussian_conditioning():
    rng = np.random.default_rng(6)
    a = rng.normal(size=(9, 9)) * 0.1
    cov = a @ a.T + 0.01 * np.eye(9)
    mu_e = rng.normal(size=6) * 0.1
    mu_q = mf.normalize(np.array([0.1, 0.2, -0.1, 0.95]))
    gmm = ManifoldGMM(np.array([1.0]), mu_e[None], mu_q[None], cov[None])
    model = GMRModel.from_gmm(gmm, n_in=3)
    x = rng.normal(size=(5, 3)) * 0.05
    out_e, q, h, out_cov = model.predict(x, return_cov=True)
    s_ii, s_oi, s_oo = cov[:3, :3], cov[3:, :3], cov[3:, 3:]
    gain = s_oi @ np.linalg.inv(s_ii)
    for i in range(5):
        m = gain @ (x[i] - mu_e[:3])
        np.testing.assert_allclose(out_e[i], mu_e[3:] + m[:3], atol=1e-12)
        np.testing.assert_allclose(q[i], mf.exp_map(mu_q, m[3:]), atol=1e-9)
        cond = s_oo - gain @ s_oi.T
        # The orientation block is transported from mu_q to the output mean; norms are kept.
        np.testing.assert_allclose(out_cov[i][:3, :3], cond[:3, :3], atol=1e-12)
        np.testing.assert_allclose(np.trace(out_cov[i][3:, 3:]), np.trace(cond[3:, 3:]), atol=1e-9)
    np.testing.assert_allclose(h, 1.0)


def test_gmr_batch_equals_single_queries():
    truth = _known_mixture()
    model = GMRModel.from_gmm(truth, n_in=3)
    x = np.random.default_rng(7).normal(size=(20, 3)) * 0.2
    be, bq, _ = model.predict(x)
    for i in range(20):
        se, sq, _ = model.predict(x[i])
        np.testing.assert_allclose(be[i], se, atol=1e-12)
        np.testing.assert_allclose(bq[i], sq, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(bq, axis=1), 1.0, atol=1e-12)


def test_gmr_output_is_the_weighted_frechet_mean_of_the_conditionals():
    truth = _known_mixture()
    model = GMRModel.from_gmm(truth, n_in=3)
    x = np.array([0.1, 0.1, 0.05])
    _, q, h = model.predict(x)
    diff = x - truth.means_e[:, :3]
    qk = np.stack([mf.exp_map(truth.means_q[k], (model.gain[k] @ diff[k])[3:]) for k in range(3)])
    np.testing.assert_allclose(q, mf.frechet_mean(qk, h), atol=1e-10)
    # Also for conditionals much further apart than a skill's (~0.3 rad): the early stop keeps its promise.
    rng = np.random.default_rng(8)
    from skillgraph.skills.gmr import weighted_frechet_mean_batch
    base = mf.normalize(rng.normal(size=4))
    pts = mf.exp_map(base, rng.normal(size=(5, 200, 3)) * 0.15)
    w = rng.random((200, 5))
    w /= w.sum(axis=1, keepdims=True)
    fast = weighted_frechet_mean_batch(pts, w)
    for n in range(0, 200, 17):
        exact = mf.frechet_mean(pts[:, n], w[n], tol=1e-14)
        assert mf.distance(fast[n], exact) < 1e-9

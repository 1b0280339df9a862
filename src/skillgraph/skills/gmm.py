"""Gaussian mixture on the product manifold R^d x S^3, fitted by EM.

A sample is a Euclidean part ``e`` (d values; for skills: goal-centred current
position and next position, d = 6) and a unit quaternion ``q`` (x, y, z, w). Each
component k has a prior, a Euclidean mean, a quaternion mean and a covariance in the
(d + 3)-dimensional tangent space at its mean (see ``manifold`` for the tangent
convention): a sample's tangent coordinates are ``(e - mu_e, log_{mu_q}(q))``.

EM: E-step responsibilities from tangent-space Gaussians at each mean; M-step priors,
weighted Euclidean means, weighted Frechet means of the quaternions (warm-started at
the previous mean) and tangent covariances at the new means, plus ``reg * I``.
The log-likelihood is tracked per iteration. (On S^3 the M-step is the usual
tangent-space approximation, so monotonicity holds up to a small tolerance.)
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from skillgraph.errors import SkillgraphError
from skillgraph.skills import manifold as mf

log = logging.getLogger(__name__)

LOG_2PI = float(np.log(2.0 * np.pi))


class DegenerateDataError(SkillgraphError, ValueError):
    """Data a mixture cannot be fitted to: NaN/inf, too few samples, no spread, a collapsed component."""


@dataclass
class ManifoldGMM:
    """K Gaussians on R^d x S^3. Shapes: priors (K,), means_e (K, d), means_q (K, 4), covs (K, d+3, d+3)."""

    priors: np.ndarray
    means_e: np.ndarray
    means_q: np.ndarray
    covs: np.ndarray

    @property
    def n_components(self) -> int:
        return int(self.priors.shape[0])

    @property
    def dim_e(self) -> int:
        return int(self.means_e.shape[1])

    @property
    def dim_tangent(self) -> int:
        return self.dim_e + 3

    def copy(self) -> ManifoldGMM:
        return ManifoldGMM(self.priors.copy(), self.means_e.copy(), self.means_q.copy(), self.covs.copy())

    def tangent(self, e: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Tangent coordinates of samples at every component: (N, K, d + 3)."""
        de = e[:, None, :] - self.means_e[None, :, :]
        dq = mf.log_map(self.means_q[None, :, :], q[:, None, :])
        return np.concatenate([de, dq], axis=-1)

    def component_log_prob(self, e: np.ndarray, q: np.ndarray) -> np.ndarray:
        """log(prior_k) + log N_k(sample) for every sample and component: (N, K)."""
        diff = self.tangent(e, q)
        chol = np.linalg.cholesky(self.covs)  # (K, D, D)
        # K is small: invert each triangular factor once, then one einsum whitens all samples.
        z = np.einsum("kij,nkj->nki", np.linalg.inv(chol), diff)
        maha = np.sum(z * z, axis=-1)
        log_det = 2.0 * np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=-1)
        out: np.ndarray = np.log(self.priors)[None, :] - 0.5 * (maha + log_det[None, :] + self.dim_tangent * LOG_2PI)
        return out

    def log_likelihood(self, e: np.ndarray, q: np.ndarray) -> float:
        """Mean log-density per sample."""
        return float(np.mean(_logsumexp(self.component_log_prob(e, q), axis=1)))

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Draw n samples: (e (n, d), q (n, 4), component labels (n,))."""
        labels = rng.choice(self.n_components, size=n, p=self.priors)
        e = np.empty((n, self.dim_e))
        q = np.empty((n, 4))
        for k in range(self.n_components):
            idx = np.flatnonzero(labels == k)
            if idx.size == 0:
                continue
            t = rng.multivariate_normal(np.zeros(self.dim_tangent), self.covs[k], size=idx.size)
            e[idx] = self.means_e[k] + t[:, : self.dim_e]
            q[idx] = mf.exp_map(self.means_q[k], t[:, self.dim_e:])
        return e, q, labels


@dataclass
class FitResult:
    gmm: ManifoldGMM
    log_likelihood: list[float] = field(default_factory=list)  # mean per sample, per iteration
    iterations: int = 0
    converged: bool = False


def _logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    m = np.max(a, axis=axis, keepdims=True)
    out: np.ndarray = (m + np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True))).squeeze(axis)
    return out


def check_data(e: np.ndarray, q: np.ndarray, n_components: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate and normalise training data, or raise DegenerateDataError saying why."""
    e = np.asarray(e, dtype=float)
    q = np.asarray(q, dtype=float)
    if e.ndim != 2 or q.ndim != 2 or q.shape[1] != 4 or len(e) != len(q):
        raise DegenerateDataError(f"expected e (N, d) and q (N, 4) of equal N, got {e.shape} and {q.shape}")
    if not (np.isfinite(e).all() and np.isfinite(q).all()):
        bad = int(np.sum(~np.isfinite(e).all(axis=1) | ~np.isfinite(q).all(axis=1)))
        raise DegenerateDataError(f"{bad} samples contain NaN/inf")
    norms = np.linalg.norm(q, axis=1)
    if np.any(norms < 1e-6):
        raise DegenerateDataError("a quaternion sample has zero norm")
    q = q / norms[:, None]
    d = e.shape[1] + 3
    if n_components < 1:
        raise DegenerateDataError(f"need at least one component, got K={n_components}")
    if len(e) < n_components * (d + 1):
        raise DegenerateDataError(
            f"{len(e)} samples are too few for K={n_components} components in {d} dimensions "
            f"(need at least {n_components * (d + 1)})")
    if np.max(np.std(e, axis=0)) < 1e-6:
        raise DegenerateDataError("the Euclidean data are constant: the demonstrations do not move")
    return e, q


def _m_step(e: np.ndarray, q: np.ndarray, resp: np.ndarray, prev_means_q: np.ndarray | None,
            reg: float) -> ManifoldGMM:
    n, k = resp.shape
    nk = resp.sum(axis=0)
    d = e.shape[1] + 3
    min_mass = d + 1.0  # a component needs at least a full-rank worth of samples
    if np.any(nk < 1e-8):
        bad = int(np.argmin(nk))
        raise DegenerateDataError(f"component {bad} has no samples (collapsed); try fewer components")
    priors = nk / n
    means_e = (resp.T @ e) / nk[:, None]
    means_q = np.stack([
        mf.frechet_mean(q, resp[:, j], init=prev_means_q[j] if prev_means_q is not None else None)
        for j in range(k)
    ])
    gmm = ManifoldGMM(priors, means_e, means_q, np.empty((k, d, d)))
    diff = gmm.tangent(e, q)  # (N, K, D) at the new means
    for j in range(k):
        w = resp[:, j][:, None]
        gmm.covs[j] = (diff[:, j, :] * w).T @ diff[:, j, :] / nk[j] + reg * np.eye(d)
    if np.any(nk < min_mass):
        log.debug("components with little mass: %s", np.round(nk, 2).tolist())
    return gmm


def _time_init(times: np.ndarray, k: int) -> np.ndarray:
    """One-hot responsibilities from the normalised time of each sample within its demo."""
    labels = np.minimum((np.asarray(times) * k).astype(int), k - 1)
    resp = np.zeros((len(times), k))
    resp[np.arange(len(times)), labels] = 1.0
    return resp


def _kmeans_init(e: np.ndarray, q: np.ndarray, k: int, rng: np.random.Generator, iters: int = 20) -> np.ndarray:
    """k-means (Lloyd) on Euclidean data + quaternion log at the data's mean, seeded."""
    x = np.concatenate([e, mf.log_map(mf.frechet_mean(q), q)], axis=1)
    x = (x - x.mean(axis=0)) / (x.std(axis=0) + 1e-9)
    centres = x[rng.choice(len(x), size=k, replace=False)]
    labels = np.zeros(len(x), dtype=int)
    for _ in range(iters):
        labels = np.argmin(((x[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
        for j in range(k):
            members = x[labels == j]
            centres[j] = members.mean(axis=0) if len(members) else x[rng.integers(len(x))]
    resp = np.zeros((len(x), k))
    resp[np.arange(len(x)), labels] = 1.0
    return resp


def fit_gmm(e: np.ndarray, q: np.ndarray, n_components: int = 4, *, times: np.ndarray | None = None,
            init: str = "time", seed: int = 0, reg: float = 1e-5, max_iter: int = 200,
            tol: float = 1e-7) -> FitResult:
    """Fit a mixture on R^d x S^3 by EM.

    ``times`` (N,) in [0, 1] (normalised time within each demonstration) drives the
    default time-based initialisation; ``init="kmeans"`` uses seeded k-means instead.
    Stops when the mean log-likelihood improves by less than ``tol`` (absolute).
    Raises DegenerateDataError on NaN/inf, too few samples, constant data or a
    component that collapses.
    """
    e, q = check_data(e, q, n_components)
    if init == "time":
        if times is None:
            raise ValueError("init='time' needs the normalised time of each sample (times=...)")
        resp = _time_init(times, n_components)
    elif init == "kmeans":
        resp = _kmeans_init(e, q, n_components, np.random.default_rng(seed))
    else:
        raise ValueError(f"init must be 'time' or 'kmeans', got {init!r}")
    gmm = _m_step(e, q, resp, None, reg)
    result = FitResult(gmm)
    for it in range(1, max_iter + 1):
        logp = gmm.component_log_prob(e, q)
        norm = _logsumexp(logp, axis=1)
        ll = float(np.mean(norm))
        if not np.isfinite(ll):
            raise DegenerateDataError(f"log-likelihood became {ll} at iteration {it}")
        result.log_likelihood.append(ll)
        if len(result.log_likelihood) > 1 and abs(ll - result.log_likelihood[-2]) < tol:
            result.converged = True
            break
        resp = np.exp(logp - norm[:, None])
        gmm = _m_step(e, q, resp, gmm.means_q, reg)
        result.gmm = gmm
    result.iterations = len(result.log_likelihood)
    return result

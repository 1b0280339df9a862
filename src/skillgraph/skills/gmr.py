"""Gaussian mixture regression on R^d_in x (R^d_out x S^3), vectorised over queries.

The input is the first ``n_in`` Euclidean dimensions (for skills: the goal-centred
current position); the output is the remaining Euclidean dimensions plus the
quaternion. Per component, the output is Gaussian-conditioned in the tangent space at
the component's mean:

    m_k(x) = Sigma_oi Sigma_ii^-1 (x - mu_i),   out_e_k = mu_oe + m_k[:d_out],
    q_k = exp_{mu_q}(m_k[d_out:]),              Sigma_k^c = Sigma_oo - Sigma_oi Sigma_ii^-1 Sigma_io

and the mixture's output is the responsibility-weighted mean of the Euclidean parts and
the weighted Frechet mean of the q_k; the quaternion covariance (``return_cov``) moves
each conditional covariance by parallel transport from mu_q,k to q_k and on to the mean.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, overload

import numpy as np

from skillgraph.skills import manifold as mf
from skillgraph.skills.gmm import ManifoldGMM

FRECHET_ITERATIONS = 8  # at most; the conditionals sit close together and converge in 1-3
# Stop once every query's Karcher step is below this (S^3 arc length). Near the mean the
# iteration's error shrinks far faster than linearly (a 1e-5 step is followed by ~1e-12),
# so a step below 1e-7 leaves the estimate within ~1e-10 of the mean (1e-12 for the close
# conditionals of a skill): no extra pass to
# "confirm" convergence. Checked against a full-precision mean in tests/unit/test_gmm.py.
FRECHET_TOL = 1e-7


def weighted_frechet_mean_batch(q_k: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Per query n, the weighted Frechet mean of q_k[:, n] with weights h[n]: (K, N, 4), (N, K) -> (N, 4).

    Starts from the weighted chordal mean (hemisphere-aligned, normalised), which for
    nearby points is already within ~1e-5 of the Karcher mean, then takes Karcher steps
    until the largest is below FRECHET_TOL (usually one).
    """
    ref = q_k[np.argmax(h, axis=1), np.arange(h.shape[0])]  # (N, 4): highest-weight conditional
    sign = np.where(np.sum(q_k * ref[None], axis=-1) < 0.0, -1.0, 1.0)  # (K, N)
    mu = np.einsum("nk,kn,knd->nd", h, sign, q_k)
    mu /= np.linalg.norm(mu, axis=-1, keepdims=True)
    for _ in range(FRECHET_ITERATIONS):
        step = np.einsum("nk,knd->nd", h, mf.log_map(mu[None], q_k))
        mu = mf.exp_map(mu, step)
        if np.max(np.abs(step)) < FRECHET_TOL:
            break
    mean: np.ndarray = mu / np.linalg.norm(mu, axis=-1, keepdims=True)
    return mean


@dataclass(frozen=True)
class GMRModel:
    """Per-component quantities precomputed once from a mixture, reused for every query."""

    n_in: int
    means_in: np.ndarray  # (K, n_in)
    means_out_e: np.ndarray  # (K, d_out)
    means_q: np.ndarray  # (K, 4)
    log_priors: np.ndarray  # (K,)
    chol_in_inv: np.ndarray  # (K, n_in, n_in) inverse of the Cholesky factor of Sigma_ii
    log_det_in: np.ndarray  # (K,)
    gain: np.ndarray  # (K, d_out + 3, n_in) = Sigma_oi Sigma_ii^-1
    cond_cov: np.ndarray  # (K, d_out + 3, d_out + 3)

    @classmethod
    def from_gmm(cls, gmm: ManifoldGMM, n_in: int = 3) -> GMRModel:
        if not 0 < n_in < gmm.dim_e:
            raise ValueError(f"n_in must be in (0, {gmm.dim_e}), got {n_in}")
        s = gmm.covs
        s_ii = s[:, :n_in, :n_in]
        s_oi = s[:, n_in:, :n_in]
        s_oo = s[:, n_in:, n_in:]
        chol = np.linalg.cholesky(s_ii)
        gain = np.linalg.solve(s_ii, np.swapaxes(s_oi, 1, 2)).swapaxes(1, 2)  # S_oi S_ii^-1 (S_ii symmetric)
        cond = s_oo - gain @ np.swapaxes(s_oi, 1, 2)
        return cls(
            n_in=n_in,
            means_in=gmm.means_e[:, :n_in].copy(),
            means_out_e=gmm.means_e[:, n_in:].copy(),
            means_q=gmm.means_q.copy(),
            log_priors=np.log(gmm.priors),
            chol_in_inv=np.linalg.inv(chol),
            log_det_in=2.0 * np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1),
            gain=gain,
            cond_cov=0.5 * (cond + np.swapaxes(cond, 1, 2)),
        )

    @property
    def d_out(self) -> int:
        return int(self.means_out_e.shape[1])

    def responsibilities(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """h_k(x) (N, K) and x - mu_in,k (K, N, n_in) (component-major: matmul-friendly)."""
        diff = x[None, :, :] - self.means_in[:, None, :]
        z = diff @ np.swapaxes(self.chol_in_inv, 1, 2)  # (K, N, n_in): whitened
        logp = (self.log_priors[:, None] - 0.5 * self.log_det_in[:, None]) - 0.5 * np.sum(z * z, axis=-1)
        logp -= logp.max(axis=0, keepdims=True)
        h = np.exp(logp)
        h /= h.sum(axis=0, keepdims=True)
        return h.T, diff

    @overload
    def predict(self, x: np.ndarray, return_cov: Literal[False] = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ...

    @overload
    def predict(self, x: np.ndarray,
                return_cov: Literal[True]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        ...

    @overload
    def predict(self, x: np.ndarray, return_cov: bool) -> tuple[np.ndarray, ...]:
        ...

    def predict(self, x: np.ndarray, return_cov: bool = False) -> tuple[np.ndarray, ...]:
        """Condition on inputs ``x`` (N, n_in) or (n_in,).

        Returns ``(out_e, q, h)`` — Euclidean outputs (N, d_out), quaternions (N, 4) and
        responsibilities (N, K) — and, with ``return_cov``, the output covariance
        (N, d_out + 3, d_out + 3) in the tangent space at the returned mean.
        """
        x = np.asarray(x, dtype=float)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        h, diff = self.responsibilities(x)
        m = diff @ np.swapaxes(self.gain, 1, 2)  # (K, N, d_out + 3)
        d = self.d_out
        out_e_k = self.means_out_e[:, None, :] + m[..., :d]  # (K, N, d_out)
        q_k = mf.exp_map(self.means_q[:, None, :], m[..., d:])  # (K, N, 4)
        out_e = np.einsum("nk,knd->nd", h, out_e_k)
        mu = weighted_frechet_mean_batch(q_k, h)
        if not return_cov:
            return (out_e[0], mu[0], h[0]) if single else (out_e, mu, h)
        cov = self._output_cov(h, out_e, np.swapaxes(out_e_k, 0, 1), mu, np.swapaxes(q_k, 0, 1))
        return (out_e[0], mu[0], h[0], cov[0]) if single else (out_e, mu, h, cov)

    def _output_cov(self, h: np.ndarray, out_e: np.ndarray, out_e_k: np.ndarray, mu: np.ndarray,
                    q_k: np.ndarray) -> np.ndarray:
        n, k = h.shape
        d = self.d_out
        dim = d + 3
        cov = np.zeros((n, dim, dim))
        for j in range(k):
            # Move component j's conditional covariance from T_{mu_q,j} to T_{q_j} to T_mu.
            a = mf.transport_matrix(self.means_q[j][None].repeat(n, 0), q_k[:, j])
            b = mf.transport_matrix(q_k[:, j], mu)
            t = np.tile(np.eye(dim), (n, 1, 1))
            t[:, d:, d:] = b @ a
            c = t @ self.cond_cov[j][None] @ np.swapaxes(t, 1, 2)
            dev = np.concatenate([out_e_k[:, j] - out_e, mf.log_map(mu, q_k[:, j])], axis=1)
            cov += h[:, j, None, None] * (c + dev[:, :, None] * dev[:, None, :])
        return cov

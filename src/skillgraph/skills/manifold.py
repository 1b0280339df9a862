"""Unit quaternions on S^3 and the product manifold R^n x S^3, vectorised with numpy.

Conventions (stated once, used everywhere in the project):

* Quaternions are arrays ``(..., 4)`` in **(x, y, z, w)** order.
* A tangent vector at a base point ``p`` is a **3-vector** ``v``: the tangent space
  T_p S^3 is identified with R^3 by left translation, i.e. the embedded tangent vector
  is ``p * (v, 0)`` (Hamilton product with the pure quaternion ``(v, 0)``). Because left
  multiplication by a unit quaternion is an isometry of S^3, this identification keeps
  lengths: ``|v|`` is the geodesic (arc) length on S^3, which is **half** the rotation
  angle between the orientations ("half-angle" convention).
* ``exp_p(v) = p * (sin|v| v/|v|, cos|v|)`` and ``log_p(q) = log_e(p^-1 q)`` with
  ``log_e(r) = arccos(r_w) r_xyz / |r_xyz|``.
* Antipodal fix: q and -q are the same orientation; ``log_p`` uses whichever of the two
  lies in p's hemisphere (<p, q> >= 0), so logs stay below pi/2 in norm.
"""

from __future__ import annotations

import numpy as np

EPS = 1e-12


def normalize(q: np.ndarray) -> np.ndarray:
    """Scale quaternions to unit norm; raises ValueError on (near-)zero or non-finite ones."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(q)) or np.any(n < 1e-9):
        raise ValueError("cannot normalise a zero or non-finite quaternion")
    out: np.ndarray = q / n
    return out


def conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of unit quaternions."""
    out = np.array(q, dtype=float)
    out[..., :3] *= -1.0
    return out


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b, broadcasting over leading axes."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return _hamilton(a[..., 0], a[..., 1], a[..., 2], a[..., 3], b[..., 0], b[..., 1], b[..., 2], b[..., 3])


def _hamilton(ax: np.ndarray | float, ay: np.ndarray | float, az: np.ndarray | float, aw: np.ndarray | float,
              bx: np.ndarray | float, by: np.ndarray | float, bz: np.ndarray | float,
              bw: np.ndarray | float) -> np.ndarray:
    # Component-wise into one preallocated array: GMR calls this in its inner loop, and
    # np.stack/moveaxis cost more than the arithmetic for small batches.
    shape = np.broadcast_shapes(np.shape(ax), np.shape(bx))
    out = np.empty(shape + (4,))
    out[..., 0] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 1] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 2] = aw * bz + ax * by - ay * bx + az * bw
    out[..., 3] = aw * bw - ax * bx - ay * by - az * bz
    return out


def relative(base: np.ndarray, q: np.ndarray) -> np.ndarray:
    """base^-1 * q without materialising the conjugate."""
    base = np.asarray(base, dtype=float)
    q = np.asarray(q, dtype=float)
    return _hamilton(-base[..., 0], -base[..., 1], -base[..., 2], base[..., 3],
                     q[..., 0], q[..., 1], q[..., 2], q[..., 3])


def same_hemisphere(q: np.ndarray, base: np.ndarray) -> np.ndarray:
    """``q`` or ``-q``, whichever has a non-negative inner product with ``base``."""
    q = np.asarray(q, dtype=float)
    sign = np.where(np.sum(q * base, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    return q * sign


def log_identity(r: np.ndarray) -> np.ndarray:
    """Log map at the identity (0, 0, 0, 1): unit quaternion -> 3-vector (antipodal fix applied)."""
    r = np.asarray(r, dtype=float)
    w = r[..., 3:]
    vec = np.where(w < 0.0, -r[..., :3], r[..., :3])
    s = np.sqrt(np.sum(vec * vec, axis=-1, keepdims=True))
    theta = np.arctan2(s, np.abs(w))  # robust for small and large angles
    return vec * np.where(s > EPS, theta / np.maximum(s, EPS), 1.0)


def exp_identity(v: np.ndarray) -> np.ndarray:
    """Exp map at the identity: 3-vector -> unit quaternion."""
    v = np.asarray(v, dtype=float)
    n = np.sqrt(np.sum(v * v, axis=-1, keepdims=True))
    sinc = np.where(n > EPS, np.sin(n) / np.maximum(n, EPS), 1.0 - n**2 / 6.0)
    out = np.empty(v.shape[:-1] + (4,))
    out[..., :3] = v * sinc
    out[..., 3:] = np.cos(n)
    return out


def log_map(base: np.ndarray, q: np.ndarray) -> np.ndarray:
    """log_base(q) as 3-vectors (see module docstring); broadcasts over leading axes.

    Fused (relative rotation and log in one pass over components): GMR's Frechet mean
    calls this for every query and component, and the temporaries of the composed
    version cost more than the arithmetic.
    """
    base = np.asarray(base, dtype=float)
    q = np.asarray(q, dtype=float)
    bx, by, bz, bw = base[..., 0], base[..., 1], base[..., 2], base[..., 3]
    qx, qy, qz, qw = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rw = bw * qw + bx * qx + by * qy + bz * qz
    rx = bw * qx - bx * qw - by * qz + bz * qy
    ry = bw * qy + bx * qz - by * qw - bz * qx
    rz = bw * qz - bx * qy + by * qx - bz * qw
    s = np.sqrt(rx * rx + ry * ry + rz * rz)
    theta = np.arctan2(s, np.abs(rw))
    scale = np.where(s > EPS, theta / np.maximum(s, EPS), 1.0)
    # Antipodal fix: log of -r when r is in the far hemisphere. Exactly on the equator
    # (rw == 0) both geodesics are equally short; pick the one whose first non-zero vector
    # component is positive, so log(q) == log(-q) there too.
    first = np.where(rx != 0.0, rx, np.where(ry != 0.0, ry, rz))
    flip = np.where(rw == 0.0, first < 0.0, rw < 0.0)
    scale = np.where(flip, -scale, scale)
    out = np.empty(np.shape(rx) + (3,))
    out[..., 0] = rx * scale
    out[..., 1] = ry * scale
    out[..., 2] = rz * scale
    return out


def exp_map(base: np.ndarray, v: np.ndarray) -> np.ndarray:
    """exp_base(v): 3-vectors in T_base S^3 -> unit quaternions (fused like ``log_map``)."""
    base = np.asarray(base, dtype=float)
    v = np.asarray(v, dtype=float)
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    n = np.sqrt(vx * vx + vy * vy + vz * vz)
    sinc = np.where(n > EPS, np.sin(n) / np.maximum(n, EPS), 1.0 - n * n / 6.0)
    return _hamilton(base[..., 0], base[..., 1], base[..., 2], base[..., 3], vx * sinc, vy * sinc, vz * sinc,
                     np.cos(n))


def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic distance on S^3 modulo the antipode (= half the rotation angle), in [0, pi/2]."""
    # |log| via atan2 rather than arccos(|<a, b>|): arccos loses half the digits near 0.
    d: np.ndarray = np.linalg.norm(log_map(a, b), axis=-1)
    return d


def _embed(base: np.ndarray, v: np.ndarray) -> np.ndarray:
    """3-vector tangent coordinates at ``base`` -> tangent vector in R^4."""
    return multiply(base, np.concatenate([v, np.zeros(v.shape[:-1] + (1,))], axis=-1))


def transport(v: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Parallel transport of tangent 3-vectors from T_src to T_dst along the geodesic.

    Done in the R^4 embedding with the sphere's closed form
    PT(u) = u - <w, u> / d^2 (w + w'), w = log_src(dst), w' = log_dst(src) (both embedded),
    then expressed in dst's 3-vector coordinates. Preserves norms and inner products.
    ``dst`` is first moved to src's hemisphere so the geodesic is the short one.
    """
    src = np.asarray(src, dtype=float)
    dst = same_hemisphere(np.asarray(dst, dtype=float), src)
    v = np.asarray(v, dtype=float)
    u = _embed(src, v)
    w = _embed(src, log_map(src, dst))
    w_back = _embed(dst, log_map(dst, src))
    d2 = np.sum(w * w, axis=-1, keepdims=True)
    coef = np.where(d2 > EPS, np.sum(w * u, axis=-1, keepdims=True) / np.maximum(d2, EPS), 0.0)
    u_dst = u - coef * (w + w_back)
    return multiply(conjugate(dst), u_dst)[..., :3]


def transport_matrix(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The 3x3 matrix of ``transport`` from T_src to T_dst (for moving covariances: A S A^T)."""
    src = np.asarray(src, dtype=float)[..., None, :]  # one geodesic for the three basis vectors
    dst = np.asarray(dst, dtype=float)[..., None, :]
    eye = np.broadcast_to(np.eye(3), np.broadcast_shapes(src.shape[:-2], dst.shape[:-2]) + (3, 3))
    rows: np.ndarray = transport(eye, src, dst)  # row i: the image of basis vector i
    return np.swapaxes(rows, -1, -2)


def frechet_mean(q: np.ndarray, weights: np.ndarray | None = None, init: np.ndarray | None = None,
                 tol: float = 1e-10, max_iter: int = 100) -> np.ndarray:
    """Weighted Frechet (Karcher) mean of quaternions ``q`` (N, 4), modulo the antipode.

    Iterates mu <- exp_mu(sum_i w_i log_mu(q_i) / sum_i w_i) until the update is below
    ``tol``. ``init`` defaults to the highest-weight sample. Weights must be >= 0 with a
    positive sum.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4 or len(q) == 0:
        raise ValueError(f"frechet_mean expects (N, 4) quaternions, got shape {q.shape}")
    w = np.ones(len(q)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (len(q),) or np.any(w < 0) or not np.isfinite(w).all() or w.sum() <= 0:
        raise ValueError("frechet_mean weights must be finite, non-negative and not all zero")
    w = w / w.sum()
    mu: np.ndarray = q[int(np.argmax(w))] if init is None else np.asarray(init, dtype=float)
    mu = mu / np.linalg.norm(mu)
    for _ in range(max_iter):
        step = np.sum(w[:, None] * log_map(mu, q), axis=0)
        mu = exp_map(mu, step)
        mu = mu / np.linalg.norm(mu)
        if np.linalg.norm(step) < tol:
            break
    return mu

"""The paper's law for a stack of independent problems at once (Monte-Carlo, sweeps).

:func:`gpm_velocity_batch` gives what B calls of :func:`~cdprfollow.control.laws.gpm_velocity`
give (to round-off), vectorised over the batch: orthogonal factorisations written as array
operations, certified problem by problem against the truncated-SVD law, with an SVD fallback.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdprfollow.control._checks import _damping, _first_bad, _rtol
from cdprfollow.control.laws import DEFAULT_RTOL, gpm_velocity
from cdprfollow.errors import ModelError

Array = NDArray[np.float64]


def _batch_vector(f: str, name: str, value: ArrayLike, b: int) -> Array:
    try:
        g = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelError(f"{f}: {name} must be a real scalar or a ({b},) array of reals > 0, "
                         f"got {value!r}") from None
    if g.ndim == 0:
        g = np.full(b, float(g))
    if g.shape != (b,):
        raise ModelError(f"{f}: {name} must be a scalar or have shape ({b},), got {g.shape}")
    if not (np.all(g > 0.0) and np.all(np.isfinite(g))):
        i = int(np.argmin((g > 0.0) & np.isfinite(g)))
        raise ModelError(f"{f}: {name} must be finite and > 0, got {g[i]!r} for problem {i}")
    return g


def gpm_velocity_batch(J1: ArrayLike, e1: ArrayLike, J2: ArrayLike, e2: ArrayLike,
                       lambda1: float | ArrayLike, gain_ratio: float | ArrayLike, *,
                       rtol: float = DEFAULT_RTOL, damping: float = 0.0) -> Array:
    """:func:`gpm_velocity` for B independent problems in one vectorised call.

    Same law, same truncation rule and the same results as B calls of :func:`gpm_velocity`
    (to round-off), for Monte-Carlo studies and sweeps. Two paths:

    * the fast path (``damping == 0``) works on all problems at once with orthogonal
      factorisations written as array operations over the batch (no LAPACK call per
      problem): Gram–Schmidt with reorthogonalisation of J1's rows (J1 = L Q1), the
      projection of J2 on ker J1 (M = J2 − J2 Q1ᵀ Q1, twice), a Gram–Schmidt of M's rows that
      drops round-off-level rows (M ≈ G Q2), and the least squares with G by a second
      Gram–Schmidt. Each problem is then *certified* to give what the truncated-SVD law
      gives: J1 well conditioned (κ1 = ‖L‖_F ‖L⁻¹‖_F ≤ 1e4, so nothing of J1 is truncated),
      the kept part of M well conditioned (κ2 = ‖M‖_F ‖G⁻¹‖_F ≤ 1e4) with its smallest
      singular value (≥ 1/‖G⁻¹‖_F) above the SVD threshold rtol·‖M‖_F, and only round-off
      dropped from M (residuals of at most 16 eps κ1 κ2 ‖M‖_F in all, the level at which
      the computed M carries round-off: directions the SVD rule truncates too). No normal
      equations are formed.
    * problems that are not certified (rank-deficient or ill-conditioned J1, singular values
      of J2 P1 near the threshold), and every problem when ``damping > 0``, are solved with
      ``np.linalg.svd`` on their stack: J1 = U Σ Vᵀ (full V), J2 V with the columns outside
      ker J1 masked to zero, one more stacked SVD.

    Args:
        J1: shape (B, k1, m).
        e1: shape (B, k1).
        J2: shape (B, k2, m).
        e2: shape (B, k2).
        lambda1: λ1 (1/s), scalar or shape (B,), > 0.
        gain_ratio: r_λ, scalar or shape (B,), > 0.
        rtol: relative singular-value threshold of both pseudo-inverses.
        damping: damped least squares on J2 P1 only (see :func:`gpm_velocity`).

    Returns:
        Cable velocities, shape (B, m) (m/s).

    Raises:
        ModelError: inconsistent shapes, gains not > 0, or non-finite input (the message
            names the problem index).
    """
    f = "gpm_velocity_batch"
    j1 = np.asarray(J1, dtype=np.float64)
    j2 = np.asarray(J2, dtype=np.float64)
    v1 = np.asarray(e1, dtype=np.float64)
    v2 = np.asarray(e2, dtype=np.float64)
    if j1.ndim != 3 or min(j1.shape) < 1:
        raise ModelError(f"{f}: J1 must have shape (B, k1, m) with B, k1, m >= 1, got "
                         f"{j1.shape}")
    b, k1, m = j1.shape
    if j2.ndim != 3 or j2.shape[0] != b or j2.shape[2] != m or j2.shape[1] < 1:
        raise ModelError(f"{f}: J2 must have shape ({b}, k2, {m}) with k2 >= 1, got "
                         f"{j2.shape}")
    k2 = j2.shape[1]
    if v1.shape != (b, k1):
        raise ModelError(f"{f}: e1 must have shape ({b}, {k1}), got {v1.shape}")
    if v2.shape != (b, k2):
        raise ModelError(f"{f}: e2 must have shape ({b}, {k2}), got {v2.shape}")
    lam = _batch_vector(f, "lambda1", lambda1, b)
    ratio = _batch_vector(f, "gain_ratio", gain_ratio, b)
    rtol = _rtol(f, rtol)
    damping = _damping(f, damping)
    for name, a in (("J1", j1), ("e1", v1), ("J2", j2), ("e2", v2)):
        ok = np.isfinite(a).reshape(b, -1).all(axis=1)
        if not ok.all():
            i = int(np.argmin(ok))
            raise ModelError(f"{f}: {name}[{i}] must be finite, got {_first_bad(a[i])}")
    if damping > 0.0 or k1 >= m:
        return _gpm_batch_svd(j1, v1, j2, v2, lam, ratio, rtol, damping)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        out, certified = _gpm_batch_orthogonal(j1, v1, j2, v2, lam, ratio, rtol)
    rest = np.flatnonzero(~certified)
    if rest.size > _FEW:
        out[rest] = _gpm_batch_svd(j1[rest], v1[rest], j2[rest], v2[rest], lam[rest],
                                   ratio[rest], rtol, 0.0)
    else:
        for i in rest.tolist():
            out[i] = gpm_velocity(j1[i], v1[i], j2[i], v2[i], lam[i], ratio[i], rtol=rtol)
    return out


_CERT_KAPPA = 1e4
"""Largest certified condition bound (Frobenius) of J1 and of the kept part of J2 P1."""
_FEW = 16
"""Up to this many uncertified problems are solved one by one rather than as a stack."""
_DROP_RTOL = 1e-8
"""Rows of J2 P1 whose Gram–Schmidt residual is below this fraction of ‖J2 P1‖_F are dropped."""


def _mgs_rows(x: Array, drop: Array | float, passes: int) -> tuple[Array, Array, Array]:
    """Row-wise modified Gram–Schmidt over a batch-last stack, in place.

    Args:
        x: (k, n, B); overwritten by the orthonormal rows q_i (zero where dropped).
        drop: (B,) absolute threshold: a row whose residual norm is not above it is dropped.
        passes: 1, or 2 for reorthogonalisation.

    Returns:
        ``(q, g, res)``: q (k, n, B); g (k, k, B) lower triangular with x ≈ g q (column i
        zero when row i is dropped); res (k, B) the residual norm of each row.
    """
    k, _, b = x.shape
    g = np.zeros((k, k, b))
    res = np.empty((k, b))
    for i in range(k):
        r = x[i]
        if passes == 2 and i:
            c = np.einsum("knb,nb->kb", x[:i], r)
            r -= np.einsum("kb,knb->nb", c, x[:i])
            g[i, :i] += c
        nrm = np.sqrt(np.einsum("nb,nb->b", r, r))
        res[i] = nrm
        keep = nrm > drop
        r *= np.divide(1.0, nrm, out=np.zeros(b), where=keep)
        g[i, i] = nrm * keep
        if i + 1 < k:
            rest = x[i + 1:]
            c = np.einsum("knb,nb->kb", rest, r)
            rest -= np.einsum("kb,nb->knb", c, r)
            g[i + 1:, i] = c
    return x, g, res


def _lower_inverse(g: Array) -> Array:
    """Inverse of lower-triangular g (k, k, B); zero diagonal entries give zero rows/columns."""
    k, _, b = g.shape
    inv = np.zeros_like(g)
    for i in range(k):
        d = g[i, i]
        d_inv = np.divide(1.0, d, out=np.zeros(b), where=d != 0.0)
        if i:
            row = -np.einsum("jb,jkb->kb", g[i, :i], inv[:i])
            row[i] += 1.0
            np.multiply(row, d_inv, out=inv[i])
        else:
            inv[0, 0] = d_inv
    return inv


def _gpm_batch_orthogonal(j1: Array, v1: Array, j2: Array, v2: Array, lam: Array,
                          ratio: Array, rtol: float) -> tuple[Array, NDArray[np.bool_]]:
    """Fast path of :func:`gpm_velocity_batch`: ``(l̇ (B, m), certified (B,))``."""
    eps = np.finfo(np.float64).eps
    # Batch-last layout: every operation runs over contiguous length-B vectors.
    a1 = np.ascontiguousarray(j1.transpose(1, 2, 0))                 # (k1, m, B)
    a2 = np.ascontiguousarray(j2.transpose(1, 2, 0))                 # (k2, m, B)
    e1, e2 = v1.T, v2.T
    # J1 = L Q1 (rows of Q1 orthonormal to eps), J1⁺ e1 = Q1ᵀ L⁻¹ e1.
    norm_j1 = np.sqrt(np.einsum("inb,inb->b", a1, a1))
    q1, lower, _ = _mgs_rows(a1, 0.0, passes=2)
    lower_inv = _lower_inverse(lower)
    kappa1 = norm_j1 * np.sqrt(np.einsum("ijb,ijb->b", lower_inv, lower_inv))
    c1 = np.einsum("ijb,jb->ib", lower_inv, e1)
    x1 = np.einsum("kb,knb->nb", c1, q1)
    # M = J2 P1 = J2 − (J2 Q1ᵀ) Q1, projected twice; J2 J1⁺ e1 = (J2 Q1ᵀ) c1.
    cross = np.einsum("inb,knb->ikb", a2, q1)
    mm = a2 - np.einsum("ikb,knb->inb", cross, q1)
    again = np.einsum("inb,knb->ikb", mm, q1)
    mm -= np.einsum("ikb,knb->inb", again, q1)
    cross += again
    e2t = ratio * e2 - np.einsum("ikb,kb->ib", cross, c1)
    norm_m = np.sqrt(np.einsum("inb,inb->b", mm, mm))
    drop = _DROP_RTOL * norm_m
    q2, g2, res2 = _mgs_rows(mm, drop, passes=1)                     # M ≈ G Q2
    dropped_res = res2 * (res2 <= drop)
    dropped = np.sqrt(np.einsum("kb,kb->b", dropped_res, dropped_res))
    # min ‖G y − ẽ2‖: Gᵀ = H Q3 (rows), G = Q3ᵀ Hᵀ, y = H⁻ᵀ Q3 ẽ2, z = Q2ᵀ y.
    q3, h, _ = _mgs_rows(np.ascontiguousarray(g2.transpose(1, 0, 2)), 0.0, passes=1)
    h_inv = _lower_inverse(h)
    y = np.einsum("jib,jb->ib", h_inv, np.einsum("knb,nb->kb", q3, e2t))
    x1 += np.einsum("kb,knb->nb", y, q2)
    x1 *= -lam
    # Certification against the truncated-SVD law (see gpm_velocity_batch).
    h_inv_norm = np.sqrt(np.einsum("ijb,ijb->b", h_inv, h_inv))
    smallest_kept = np.divide(1.0, h_inv_norm, out=np.full(h_inv_norm.shape, np.inf),
                              where=h_inv_norm > 0.0)
    kappa2 = norm_m * h_inv_norm
    certified = ((kappa1 <= _CERT_KAPPA)
                 & (kappa2 <= _CERT_KAPPA)
                 & (dropped <= 16.0 * eps * kappa1 * kappa2 * norm_m)
                 & (smallest_kept - dropped > rtol * norm_m)
                 & np.isfinite(x1).all(axis=0))
    return np.ascontiguousarray(x1.T), certified


def _gpm_batch_svd(j1: Array, v1: Array, j2: Array, v2: Array, lam: Array, ratio: Array,
                   rtol: float, damping: float) -> Array:
    """Reference path of :func:`gpm_velocity_batch`: stacked SVDs (any rank, any damping)."""
    b, k1, m = j1.shape
    if b == 0:
        return np.zeros((0, m))
    p = min(k1, m)
    u1, s1, vt1 = np.linalg.svd(j1, full_matrices=True)       # (B,k1,k1) (B,p) (B,m,m)
    keep1 = s1 > (rtol * s1[:, :1])
    inv1 = np.divide(1.0, s1, out=np.zeros_like(s1), where=keep1)
    c1 = inv1 * np.einsum("bji,bj->bi", u1[:, :, :p], v1)      # (B,p)
    j2v = j2 @ vt1.transpose(0, 2, 1)                          # J2 V, (B,k2,m)
    e2t = ratio[:, None] * v2 - np.einsum("bij,bj->bi", j2v[:, :, :p], c1)
    kernel = np.ones((b, m))
    kernel[:, :p] = ~keep1
    mk = j2v * kernel[:, None, :]
    u2, s2, vt2 = np.linalg.svd(mk, full_matrices=False)      # (B,k2,q) (B,q) (B,q,m)
    keep2 = s2 > (rtol * s2[:, :1])
    if damping > 0.0:
        inv2 = np.where(keep2, s2 / (s2 * s2 + damping * damping), 0.0)
    else:
        inv2 = np.divide(1.0, s2, out=np.zeros_like(s2), where=keep2)
    y = inv2 * np.einsum("bji,bj->bi", u2, e2t)
    c = np.einsum("bij,bi->bj", vt2, y) * kernel
    c[:, :p] += c1
    out = -lam[:, None] * np.einsum("bij,bi->bj", vt1, c)
    if not np.all(np.isfinite(out)):
        i = int(np.argmin(np.isfinite(out).all(axis=1)))
        raise ModelError(f"gpm_velocity_batch: the command of problem {i} overflowed although "
                         f"its inputs are finite; rescale the tasks")
    return out

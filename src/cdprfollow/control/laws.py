"""Control laws that fuse prioritised tasks into cable velocities (paper §II-C, eq. 20–24).

Every law here maps task Jacobians ``J_k`` (k_k × m, from cable velocities to task-error
rates) and task errors to a vector of m cable velocities l̇ (m/s):

* :func:`gpm_velocity` — the paper's law, eq. (23)/(24), Mansard and Chaumette's choice of
  the secondary term (eq. 21); the hot path, built on two direct LAPACK calls;
* :func:`gpm_velocity_batch` — the same for a stack of independent problems at once,
  vectorised over the batch (certified against the SVD law, SVD fallback);
* :func:`classic_gpm_velocity` — the classic gradient projection baseline (Liégeois);
* :func:`stack_of_tasks` — the recursive N-task priority law of which eq. (22) is the
  two-task case;
* :func:`saturate`, :func:`rate_limit` — what bounds the command: none of the laws bounds
  its output, a caller must.

Pseudo-inverses are truncated SVD pseudo-inverses (as in ViSP): singular values
σ_i ≤ rtol·σ_max are treated as zero. This matters: J2 P1 is rank-deficient by construction
(rank 3 of 6 for an 8-cable robot, whose ker(Aᵀ) has dimension 2), and numpy's default
``pinv`` threshold (max(k, n)·eps ≈ 1e-15, relative) keeps its round-off singular values
and returns commands of 10³–10¹⁴ (docs/design.md §2). Nothing here forms normal equations (JᵀJ),
which would square the condition number.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import blas, lapack

from cdprfollow.errors import ConvergenceError, ModelError

Array = NDArray[np.float64]

DEFAULT_RTOL = 1e-6
"""Default relative singular-value threshold of every pseudo-inverse (ViSP's value)."""

_dgesvd = lapack.dgesvd
_dgelss = lapack.dgelss
_dgemv = blas.dgemv
_vdot = np.vdot


# -- validation ---------------------------------------------------------------------------------


def _matrix(func: str, name: str, value: ArrayLike) -> Array:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != 2:
        raise ModelError(f"{func}: {name} must be a 2-D matrix, got shape {a.shape}")
    return a


def _first_bad(a: Array) -> str:
    bad = np.argwhere(~np.isfinite(a))[0]
    return f"{a[tuple(bad)]!r} at index {tuple(int(i) for i in bad)}"


def _require_finite(func: str, name: str, a: Array) -> None:
    if not np.all(np.isfinite(a)):
        raise ModelError(f"{func}: {name} must be finite, got {_first_bad(a)}")


def _gain(func: str, name: str, value: float) -> float:
    try:
        g = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{func}: {name} must be a real number > 0, got {value!r}") from None
    if not (g > 0.0 and math.isfinite(g)):
        raise ModelError(f"{func}: {name} must be finite and > 0, got {value!r}")
    return g


def _rtol(func: str, value: float) -> float:
    try:
        r = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{func}: rtol must be a real number in [0, 1), got {value!r}") from None
    if not 0.0 <= r < 1.0:
        raise ModelError(f"{func}: rtol must be in [0, 1) (relative singular-value threshold), "
                         f"got {value!r}")
    return r


def _damping(func: str, value: float) -> float:
    try:
        d = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{func}: damping must be a real number >= 0, got {value!r}") from None
    if not (d >= 0.0 and math.isfinite(d)):
        raise ModelError(f"{func}: damping must be finite and >= 0, got {value!r}")
    return d


def _check_pair(func: str, j_name: str, j: Array, e_name: str, e: Array, m: int) -> None:
    if j.ndim != 2 or j.shape[0] < 1 or j.shape[1] != m:
        raise ModelError(f"{func}: {j_name} must have shape (k, {m}) with k >= 1 (one column "
                         f"per cable), got {j.shape}")
    if e.shape != (j.shape[0],):
        raise ModelError(f"{func}: {e_name} must have shape ({j.shape[0]},) to match "
                         f"{j_name} {j.shape}, got {e.shape}")


# -- pseudo-inverses ----------------------------------------------------------------------------


def truncated_pinv(m: ArrayLike, rtol: float = DEFAULT_RTOL) -> Array:
    """Moore–Penrose pseudo-inverse by truncated SVD.

    Singular values σ_i ≤ rtol·σ_max are treated as zero (ViSP's ``vpMatrix::pseudoInverse``
    rule), so round-off singular values of a rank-deficient matrix never reach the result.

    Args:
        m: matrix, shape (k, n); any units.
        rtol: relative threshold in [0, 1).

    Returns:
        The pseudo-inverse, shape (n, k), in the inverse units of ``m``. Zeros if ``m`` is
        empty or all zero.

    Raises:
        ModelError: ``m`` is not a finite 2-D matrix, or ``rtol`` is out of range.
    """
    a = _matrix("truncated_pinv", "m", m)
    rtol = _rtol("truncated_pinv", rtol)
    if a.size == 0:
        return np.zeros((a.shape[1], a.shape[0]))
    _require_finite("truncated_pinv", "m", a)
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    keep = s > rtol * s[0]
    if not keep.any():
        return np.zeros((a.shape[1], a.shape[0]))
    return (vt[keep].T / s[keep]) @ u[:, keep].T


def _solve_truncated(m: Array, b: Array, rtol: float, damping: float) -> Array:
    """Min-norm ``x = M⁺ b`` with a truncated (and optionally damped) SVD.

    With damping δ > 0 the kept singular values are inverted as σ/(σ² + δ²) (damped least
    squares); truncation still removes σ ≤ rtol·σ_max first.
    """
    u, s, vt = np.linalg.svd(m, full_matrices=False)
    if s.size == 0 or not s[0] > 0.0:
        return np.zeros(m.shape[1])
    keep = s > rtol * s[0]
    sk = s[keep]
    inv = sk / (sk * sk + damping * damping) if damping > 0.0 else 1.0 / sk
    return vt[keep].T @ (inv * (u[:, keep].T @ b))


# -- the paper's law ----------------------------------------------------------------------------


def _diagnose(func: str, j1: Array, v1: Array, j2: Array, v2: Array) -> None:
    """Raise a ModelError naming the first non-finite input (called only on the slow path)."""
    for name, a in (("J1", j1), ("e1", v1), ("J2", j2), ("e2", v2)):
        _require_finite(func, name, a)


def gpm_velocity(J1: ArrayLike, e1: ArrayLike, J2: ArrayLike, e2: ArrayLike, lambda1: float,
                 gain_ratio: float, *, rtol: float = DEFAULT_RTOL,
                 damping: float = 0.0) -> Array:
    """Cable velocities of the two-task gradient projection law, eq. (23)/(24).

    ``l̇ = −λ1 ( J1⁺ e1 + (J2 P1)⁺ (r_λ e2 − J2 J1⁺ e1) )``, ``P1 = I − J1⁺ J1``.

    This is eq. (22) with ė_i = −λ_i e_i and Mansard and Chaumette's secondary term (eq. 21):
    the part of T2 that T1 already achieves (J2 J1⁺ ė1) is compensated. When J1 has full row
    rank, ``J1 l̇ = −λ1 e1`` exactly whatever e2 (strict priority); T2 gets the rest.

    How it is computed: one full SVD ``J1 = U Σ Vᵀ`` gives J1⁺ and an orthonormal basis N of
    ker(J1) (the columns of V beyond the numerical rank), so P1 = N Nᵀ is never formed and
    ``(J2 P1)⁺ = N (J2 N)⁺``: only the small (k2 × (m − rank J1)) matrix J2 N is inverted,
    by LAPACK's SVD least-squares solver (``dgelss``) with the same relative threshold. Both
    pseudo-inverses are truncated SVDs, so P1 stays an exact projector and the primary task
    exact; J2 P1 is rank-deficient by construction and its round-off singular values are
    dropped. No normal equations are formed.

    The output is not bounded by the law: saturate it (:func:`saturate`) before sending it.

    Args:
        J1: Jacobian of the main task, shape (k1, m): ė1 = J1 l̇ (e.g. eq. 16, J1 = L1 A⁺;
            error units per metre of cable).
        e1: main-task error, shape (k1,) (e.g. eq. 12, m).
        J2: Jacobian of the secondary task, shape (k2, m): ė2 = J2 l̇ (e.g. eq. 19).
        e2: secondary-task error, shape (k2,) (e.g. eq. 17, m and rad).
        lambda1: gain λ1 of the main task (1/s), > 0.
        gain_ratio: r_λ = λ2/λ1, > 0.
        rtol: relative singular-value threshold of both pseudo-inverses, in [0, 1).
        damping: damping δ ≥ 0 of a damped least-squares inverse of J2 P1 only (units of
            J2's singular values); 0 (default) is the plain truncated pseudo-inverse. J1⁺ is
            never damped: that would break the exactness of the main task.

    Returns:
        Cable velocities l̇, shape (m,) (m/s).

    Raises:
        ModelError: a shape or a gain is invalid, or an input contains NaN/inf, or the
            command overflows.
        ConvergenceError: LAPACK's SVD did not converge (finite input; practically never).
    """
    f = "gpm_velocity"
    j1 = np.asarray(J1, dtype=np.float64)
    j2 = np.asarray(J2, dtype=np.float64)
    v1 = np.asarray(e1, dtype=np.float64)
    v2 = np.asarray(e2, dtype=np.float64)
    if j1.ndim != 2 or j2.ndim != 2 or v1.ndim != 1 or v2.ndim != 1 or not j1.size:
        _gpm_shapes(f, j1, v1, j2, v2)
    k1, m = j1.shape
    k2 = j2.shape[0]
    if j2.shape[1] != m or v1.shape[0] != k1 or v2.shape[0] != k2 or not k2:
        _gpm_shapes(f, j1, v1, j2, v2)
    try:
        lam = float(lambda1)
        ratio = float(gain_ratio)
    except (TypeError, ValueError):
        lam = ratio = math.nan
    if not (0.0 < lam < math.inf and 0.0 < ratio < math.inf):
        lam = _gain(f, "lambda1", lambda1)
        ratio = _gain(f, "gain_ratio", gain_ratio)
    if rtol != DEFAULT_RTOL:
        rtol = _rtol(f, rtol)
    if damping != 0.0:
        damping = _damping(f, damping)

    # LAPACK's SVD may not return on NaN/inf input, so every input is checked first: one dot
    # product each is finite iff the array is (barring overflow of a huge but finite array,
    # which only sends us to the exact, slower scan).
    huge = not (_vdot(j1, j1) + _vdot(j2, j2) + _vdot(v1, v1) + _vdot(v2, v2)) < math.inf
    if huge:
        _diagnose(f, j1, v1, j2, v2)

    # J1ᵀ = U Σ Wᵀ, i.e. J1 = W Σ Uᵀ: U (m × m) holds J1's right singular vectors, its
    # columns beyond the numerical rank r an orthonormal basis N of ker(J1).
    u, s, wt, info = _dgesvd(j1.T)
    sl = s.tolist()
    smax = sl[0]
    if info != 0 or not math.isfinite(smax):
        raise ConvergenceError(f"{f}: the SVD of J1 did not converge (LAPACK info={info})")
    p = len(sl)
    tol = rtol * smax
    r = 0
    while r < p and sl[r] > tol:
        r += 1
    c1 = (wt[:p] if p < k1 else wt).dot(v1)              # J1⁺ e1 in U coordinates
    if r == p:
        c1 /= s
    else:
        c1 *= np.array([1.0 / x for x in sl[:r]] + [0.0] * (p - r))
    # J2 U, Fortran-ordered: its blocks J2 U_r and J2 N are contiguous for BLAS/LAPACK.
    j2u = u.T.dot(j2.T).T
    if huge and not np.all(np.isfinite(j2u)):
        raise ModelError(f"{f}: J2 (max |J2| {np.abs(j2).max():.3g}) overflows in J2 N; "
                         f"rescale the task")
    e2t = _dgemv(-1.0, j2u[:, :p], c1, ratio, v2)       # ẽ2 = r_λ e2 − J2 J1⁺ e1
    n_ker = m - r
    if n_ker > 0:
        if damping == 0.0:
            if k2 < n_ker:
                e2t = np.concatenate((e2t, np.zeros(n_ker - k2)))
            # Min-norm least squares by SVD with the same relative threshold: (J2 N)⁺ ẽ2.
            _, x, _, _, _, info2 = _dgelss(j2u[:, r:], e2t, rtol)
            if info2 != 0:
                raise ConvergenceError(f"{f}: the SVD of J2 P1 did not converge "
                                       f"(LAPACK info={info2})")
            z = x[:n_ker]
        else:
            z = _solve_truncated(j2u[:, r:], e2t, rtol, damping)
        if r == p:
            c = np.concatenate((c1, z))
        else:
            c = np.zeros(m)
            c[:p] = c1
            c[r:] += z
        out = _dgemv(-lam, u, c)
    else:
        out = _dgemv(-lam, u[:, :p], c1)
    if not math.isfinite(sum(out.tolist())) and not np.all(np.isfinite(out)):
        raise ModelError(f"{f}: the command overflowed although every input is finite "
                         f"(max |J1| {np.abs(j1).max():.3g}, max |e1| {np.abs(v1).max():.3g}, "
                         f"max |J2| {np.abs(j2).max():.3g}, max |e2| {np.abs(v2).max():.3g}); "
                         f"rescale the tasks")
    return out


def _gpm_shapes(f: str, j1: Array, v1: Array, j2: Array, v2: Array) -> None:
    """Raise the ModelError that describes a shape mismatch of the GPM inputs."""
    if j1.ndim != 2 or j1.shape[0] < 1 or j1.shape[1] < 1:
        raise ModelError(f"{f}: J1 must be a (k1, m) matrix with k1, m >= 1 (m cables), got "
                         f"shape {j1.shape}")
    m = j1.shape[1]
    _check_pair(f, "J1", j1, "e1", v1, m)
    _check_pair(f, "J2", j2, "e2", v2, m)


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
                          ratio: Array, rtol: float) -> tuple[Array, Array]:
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


# -- baselines and generalisations --------------------------------------------------------------


def classic_gpm_velocity(J1: ArrayLike, e1: ArrayLike, J2: ArrayLike, e2: ArrayLike,
                         lambda1: float, lambda2: float, *,
                         rtol: float = DEFAULT_RTOL) -> Array:
    """The classic gradient projection baseline: ``l̇ = −λ1 J1⁺ e1 − λ2 P1 J2⁺ e2``.

    Liégeois' form ``l̇ = J1⁺ ė1 + P1 z`` with the secondary task mapped to cable space as
    ``z = −λ2 J2⁺ e2`` (ViSP's ``vpServo::secondaryTask`` returns ``−λ P1 e2`` with e2 already
    in joint space). Unlike eq. (21)–(24) it does not compensate what T1 already does to T2
    (no ``− J2 J1⁺ ė1`` term) and projects J2⁺ e2 instead of inverting J2 P1, so T2 converges
    only approximately and with coupled rates; the main task is exact in both.

    Args:
        J1: main-task Jacobian, (k1, m).
        e1: main-task error, (k1,).
        J2: secondary-task Jacobian, (k2, m).
        e2: secondary-task error, (k2,).
        lambda1: gain of the main task (1/s), > 0.
        lambda2: gain of the secondary task (1/s), > 0.
        rtol: relative singular-value threshold of J1⁺ and J2⁺.

    Returns:
        Cable velocities, shape (m,) (m/s).
    """
    f = "classic_gpm_velocity"
    j1 = _matrix(f, "J1", J1)
    j2 = _matrix(f, "J2", J2)
    v1 = np.asarray(e1, dtype=np.float64)
    v2 = np.asarray(e2, dtype=np.float64)
    m = j1.shape[1]
    _check_pair(f, "J1", j1, "e1", v1, m)
    _check_pair(f, "J2", j2, "e2", v2, m)
    l1 = _gain(f, "lambda1", lambda1)
    l2 = _gain(f, "lambda2", lambda2)
    rtol = _rtol(f, rtol)
    _diagnose(f, j1, v1, j2, v2)
    j1p = truncated_pinv(j1, rtol)
    z = truncated_pinv(j2, rtol) @ v2
    projected = z - j1p @ (j1 @ z)                   # P1 z without forming P1
    return -l1 * (j1p @ v1) - l2 * projected


def stack_of_tasks(jacobians: Sequence[ArrayLike], desired_rates: Sequence[ArrayLike], *,
                   rtol: float = DEFAULT_RTOL, damping: float = 0.0) -> Array:
    """Recursive N-task priority law (Siciliano–Slotine; Mansard–Chaumette).

    ``q̇_k = q̇_{k−1} + (J_k P_{k−1})⁺ (ė_k − J_k q̇_{k−1})``, ``q̇_0 = 0``, ``P_0 = I``, with
    P_k the projector on the kernel of the stacked ``[J_1; …; J_k]``. With two tasks and
    ė_1 = −λ1 e1, ė_2 = −λ1 r_λ e2 this is eq. (22)–(24), i.e. :func:`gpm_velocity`.

    Projector update: each P_k is carried as an orthonormal basis N_k of the kernel
    (P_k = N_k N_kᵀ, never formed). One SVD per level, ``J_k N_{k−1} = U Σ Vᵀ``, gives both
    ``(J_k P_{k−1})⁺ = N_{k−1} (J_k N_{k−1})⁺`` (truncated at rtol·σ_max) and the next basis
    ``N_k = N_{k−1} V_⊥`` from the right singular vectors beyond the numerical rank. A product
    of orthonormal matrices, N_k stays orthonormal to round-off and P_k an exact projector,
    which a subtractive update ``P_k = P_{k−1} − (J_k P_{k−1})⁺ (J_k P_{k−1})`` does not
    guarantee. Directions a task cannot use (σ ≤ rtol·σ_max) stay free for the next one.

    Args:
        jacobians: J_1 … J_N, each (k_i, m), highest priority first.
        desired_rates: ė_1 … ė_N, each (k_i,) (e.g. −λ_i e_i).
        rtol: relative singular-value threshold of every level.
        damping: damped least squares on levels 2…N (never on the first, which must stay
            exact).

    Returns:
        q̇_N, shape (m,).
    """
    f = "stack_of_tasks"
    if len(jacobians) != len(desired_rates) or len(jacobians) == 0:
        raise ModelError(f"{f}: expected as many desired rates as Jacobians (at least one), "
                         f"got {len(jacobians)} Jacobians and {len(desired_rates)} rates")
    rtol = _rtol(f, rtol)
    damping = _damping(f, damping)
    js = [_matrix(f, f"jacobians[{i}]", j) for i, j in enumerate(jacobians)]
    m = js[0].shape[1]
    rates = []
    for i, (j, e) in enumerate(zip(js, desired_rates)):
        v = np.asarray(e, dtype=np.float64)
        _check_pair(f, f"jacobians[{i}]", j, f"desired_rates[{i}]", v, m)
        _require_finite(f, f"jacobians[{i}]", j)
        _require_finite(f, f"desired_rates[{i}]", v)
        rates.append(v)
    q = np.zeros(m)
    basis = np.eye(m)                                # N_0: the whole cable space
    for level, (j, v) in enumerate(zip(js, rates)):
        if basis.shape[1] == 0:
            break
        jn = j @ basis
        u, s, vt = np.linalg.svd(jn, full_matrices=True)
        rank = 0
        if s.size and s[0] > 0.0:
            rank = int(np.count_nonzero(s > rtol * s[0]))
        residual = v - j @ q
        if rank:
            sk = s[:rank]
            d = damping if level > 0 else 0.0
            inv = sk / (sk * sk + d * d) if d > 0.0 else 1.0 / sk
            q = q + basis @ (vt[:rank].T @ (inv * (u[:, :rank].T @ residual)))
        basis = basis @ vt[rank:].T
    return q


# -- bounding the command -----------------------------------------------------------------------


def saturate(velocity: ArrayLike, max_abs: float | ArrayLike) -> tuple[Array, float]:
    """Uniform scaling so that every |l̇_i| ≤ max_abs (the direction is preserved).

    None of the laws in this module bounds its output; this is how a caller does it. Uniform
    scaling keeps the ratios between cables, hence the direction of the platform twist and
    the priority between tasks (every task is slowed by the same factor).

    Args:
        velocity: cable velocities (m/s), shape (m,).
        max_abs: bound (m/s), > 0; a scalar or one bound per cable.

    Returns:
        ``(scaled velocity, scale)`` with scale in (0, 1] (1: not saturated), for logging.
    """
    v = np.asarray(velocity, dtype=np.float64)
    bound = np.asarray(max_abs, dtype=np.float64)
    if not (np.all(bound > 0) and np.all(np.isfinite(bound))):
        raise ModelError(f"saturate: max_abs must be finite and > 0, got {max_abs!r}")
    try:
        bound = np.broadcast_to(bound, v.shape)
    except ValueError:
        raise ModelError(f"saturate: max_abs must be a scalar or have the shape of velocity "
                         f"{v.shape}, got shape {np.shape(max_abs)}") from None
    _require_finite("saturate", "velocity", v)
    mag = np.abs(v)
    over = mag > bound
    if not over.any():
        return v.copy(), 1.0
    scale = float(np.min(bound[over] / mag[over]))
    return v * scale, scale


def rate_limit(velocity: ArrayLike, previous: ArrayLike, max_accel: float | ArrayLike,
               dt: float) -> Array:
    """Limit the change of the command: every |l̇_i − l̇_i,prev| ≤ max_accel·dt.

    The change is scaled uniformly (its direction is preserved), as in :func:`saturate`.

    Args:
        velocity: new command (m/s), shape (m,).
        previous: previous command (m/s), shape (m,).
        max_accel: bound on |d l̇_i / dt| (m/s²), > 0; scalar or one per cable.
        dt: time since the previous command (s), > 0.

    Returns:
        The limited command (m/s), shape (m,).
    """
    v = np.asarray(velocity, dtype=np.float64)
    prev = np.asarray(previous, dtype=np.float64)
    if prev.shape != v.shape:
        raise ModelError(f"rate_limit: previous must have the shape of velocity {v.shape}, "
                         f"got {prev.shape}")
    step = _gain("rate_limit", "dt", dt)
    accel = np.asarray(max_accel, dtype=np.float64)
    if not (np.all(accel > 0) and np.all(np.isfinite(accel))):
        raise ModelError(f"rate_limit: max_accel must be finite and > 0, got {max_accel!r}")
    _require_finite("rate_limit", "previous", prev)
    limited, _ = saturate(v - prev, accel * step)
    return prev + limited

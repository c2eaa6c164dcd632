"""Control laws that fuse prioritised tasks into cable velocities (paper §II-C, eq. 20–24).

Every law here maps task Jacobians ``J_k`` (k_k × m, from cable velocities to task-error
rates) and task errors to a vector of m cable velocities l̇ (m/s):

* :func:`gpm_velocity` — the paper's law, eq. (23)/(24), Mansard and Chaumette's choice of
  the secondary term (eq. 21); the hot path, built on two direct LAPACK calls;
* :func:`classic_gpm_velocity` — the classic gradient projection baseline (Liégeois);
* :func:`stack_of_tasks` — the recursive N-task priority law of which eq. (22) is the
  two-task case;
* :func:`kernel_task_velocity` — one more task of lower priority in a known kernel (the
  controller's tension task in ker Âᵀ);
* :func:`regulated_error_for` — the main task's regulated error for which a law affine in it
  gives a prescribed error rate through another Jacobian (``gpm-preview``'s exact reading rate).

Elsewhere in :mod:`cdprfollow.control`: the same law for a stack of problems
(:mod:`~cdprfollow.control.batch`), what bounds the command (:mod:`~cdprfollow.control.limits`:
none of the laws bounds its output, a caller must) and the registry of the controller's fusion
laws (:mod:`~cdprfollow.control.fusion`).

Pseudo-inverses are truncated SVD pseudo-inverses (as in ViSP): singular values
σ_i ≤ rtol·σ_max are treated as zero. This matters: J2 P1 is rank-deficient by construction
(rank 3 of 6 for an 8-cable robot, whose ker(Aᵀ) has dimension 2), and numpy's default
``pinv`` threshold (max(k, n)·eps ≈ 1e-15, relative) keeps its round-off singular values
and returns commands of 10³–10¹⁴ (docs/design.md §2). Nothing here forms normal equations (JᵀJ),
which would square the condition number.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import blas, lapack

from cdprfollow.control._checks import (_check_pair, _damping, _gain, _matrix, _require_finite,
                                        _rtol)
from cdprfollow.errors import ConvergenceError, ModelError

Array = NDArray[np.float64]

DEFAULT_RTOL = 1e-6
"""Default relative singular-value threshold of every pseudo-inverse (ViSP's value)."""

_dgesvd = lapack.dgesvd
_dgelss = lapack.dgelss
_dgemv = blas.dgemv
_vdot = np.vdot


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
            # j2u and e2t are this call's temporaries: LAPACK may work in them (no copies).
            _, x, _, _, _, info2 = _dgelss(j2u[:, r:], e2t, rtol, overwrite_a=1,
                                           overwrite_b=1)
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


def kernel_task_velocity(velocity: ArrayLike, basis: ArrayLike, J: ArrayLike,
                         desired_rate: ArrayLike, *, rtol: float = DEFAULT_RTOL) -> Array:
    """Add a lower-priority task inside a known kernel: ``q̇ + N (J N)⁺ (ė* − J q̇)``.

    One level of :func:`stack_of_tasks` when the null space of the tasks above is known as an
    orthonormal basis N (P = N Nᵀ, so ``(J P)⁺ = N (J N)⁺``): only the small matrix J N is
    inverted, by LAPACK's SVD least squares (``dgelss``) with the relative threshold rtol. The
    controller's tension task uses it with N̂ the basis of ker(Âᵀ), the null space of
    [J1; J2] = L Â⁺ (L has full column rank).

    Args:
        velocity: q̇ of the tasks above (m/s), shape (m,).
        basis: N, orthonormal columns (m, k) spanning the kernel of the tasks above.
        J: Jacobian of the new task, (k3, m).
        desired_rate: ė* of the new task (e.g. −λ3 e3), (k3,).
        rtol: relative singular-value threshold of (J N)⁺.

    Returns:
        The command with the new task added, shape (m,); ``velocity`` unchanged when the SVD
        does not converge (the tasks above are never disturbed).
    """
    q = np.asarray(velocity, dtype=np.float64)
    n_hat = np.asarray(basis, dtype=np.float64)
    j = np.asarray(J, dtype=np.float64)
    jn = j @ n_hat
    rhs = np.asarray(desired_rate, dtype=np.float64) - j @ q
    _, sol, _, _, _, info = _dgelss(jn, np.concatenate((rhs, np.zeros(max(
        0, jn.shape[1] - rhs.shape[0])))), cond=rtol)
    z = sol[:jn.shape[1]] if info == 0 else np.zeros(jn.shape[1])
    return q + n_hat @ z


def regulated_error_for(velocity: Callable[[Array], Array], jacobian: ArrayLike,
                        error: ArrayLike, lambda1: float, *, rcond: float = 1e-9,
                        damping: float = 0.0, prior: ArrayLike | None = None) -> Array:
    """The regulated error r with ``J l̇(r) = −λ1 e`` for a law l̇ affine in r.

    Eq. (24) is affine in the main task's regulated error r (``l̇(r) = M r + b``; b the
    secondary task's part) and makes ``J1 l̇ = −λ1 r`` exactly for the J1 it is given. When the
    readings' rates follow another Jacobian J (the interaction matrix of the surface the
    sensors have read, not eq. (4)'s plane parallel to the platform), this r gives
    ``J l̇(r) = −λ1 e``: the law's own structure kept (its null space, the secondary's term),
    the main task's exponential decay (eq. 23) restored on the true rates. M and b come from
    k + 1 evaluations of ``velocity`` (k = len(e)); ``r = (J M)⁻¹ (−λ1 e − J b)``, and
    r = e where J equals the law's J1 (J M = −λ1 I, J b = 0).

    Args:
        velocity: r ↦ l̇ (m/s), (k,) ↦ (m,), affine (eq. 24 with everything but r fixed).
        jacobian: J, (k, m): ė = J l̇.
        error: e, (k,).
        lambda1: λ1 (1/s), > 0.
        rcond: J M is refused when its reciprocal condition number is below this.
        damping: μ ≥ 0 (1/s, the units of J M's singular values): r minimises
            ``‖J M r + J b + λ1 e‖² + μ² ‖r − r0‖²``, the exact r where J M is well away
            from μ, r0 along its directions of singular value σ ≪ μ (the factor σ²/(σ² + μ²)).
            Where J reaches one error only through a large motion (a laser over a crease:
            pitching the platform lifts the leading reading little, so holding all the
            readings takes a fast turn), the exact r asks for it; the damped one does not.
            0: exact.
        prior: r0, (k,); None: zeros. Used only with ``damping``.

    Returns:
        r, (k,).

    Raises:
        ModelError: shapes that disagree, a non-finite result, or J M singular (J cannot
            reach every error through this law).
    """
    e = np.asarray(error, dtype=np.float64)
    j = np.asarray(jacobian, dtype=np.float64)
    lam = _gain("regulated_error_for", "lambda1", lambda1)
    if not (isinstance(damping, (int, float)) and 0.0 <= damping < math.inf):
        raise ModelError(f"regulated_error_for: damping must be finite and >= 0, got "
                         f"{damping!r}")
    k = e.shape[0] if e.ndim == 1 else -1
    if k < 1 or j.ndim != 2 or j.shape[0] != k:
        raise ModelError(f"regulated_error_for: expected e of shape (k,) and J of shape (k, m), "
                         f"got {e.shape} and {j.shape}")
    b = np.asarray(velocity(np.zeros(k)), dtype=np.float64)
    if b.shape != (j.shape[1],):
        raise ModelError(f"regulated_error_for: the law returned shape {b.shape}, expected "
                         f"({j.shape[1]},) (the columns of J)")
    m = np.column_stack([np.asarray(velocity(col), dtype=np.float64) - b
                         for col in np.eye(k)])
    jm = j @ m
    finite = bool(np.isfinite(jm).all())
    if damping > 0.0:  # one SVD serves the rank check and the damped solve
        u, sv, vt = np.linalg.svd(jm) if finite else (None, np.zeros(k), None)
    else:
        sv = np.linalg.svd(jm, compute_uv=False) if finite else np.zeros(k)
    if not sv[-1] > rcond * sv[0]:
        raise ModelError(f"regulated_error_for: J M is singular (σ_min/σ_max = "
                         f"{sv[-1] / sv[0] if sv[0] > 0 else 0.0:.1e}); the law cannot reach "
                         f"every error through J")
    rhs = -lam * e - j @ b
    if damping > 0.0:
        r0 = np.zeros(k) if prior is None else np.asarray(prior, dtype=np.float64)
        if r0.shape != (k,) or not np.isfinite(r0).all():
            raise ModelError(f"regulated_error_for: prior must be finite with shape ({k},), "
                             f"got {r0.tolist()}")
        assert u is not None and vt is not None
        r = (r0 + vt.T @ ((sv / (sv * sv + damping * damping)) * (u.T @ (rhs - jm @ r0)))
             ).astype(np.float64)
    else:
        r = np.linalg.solve(jm, rhs).astype(np.float64)
    if not np.isfinite(r).all():
        raise ModelError("regulated_error_for: the regulated error is not finite")
    return r

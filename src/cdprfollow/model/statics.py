"""Elastic statics of a CDPR on plain arrays: tensions, net wrench, stiffness, equilibrium.

Elastic cables (Rousseau et al., ICRA 2023, §II-C; docs/design.md §1):
``t_i = EA_i · max(0, l_i − L0_i) / L0_i`` with ``L0_i`` the unstretched length. The net
wrench on the platform (F_p, moment about O_p) is the negative gradient of the potential
energy ``V = Σ ½ (EA_i/L0_i) max(0, l_i − L0_i)² − m g·(position of the centre of mass)``
with respect to the body twist, and the stiffness matrix ``K = −∂w/∂δ`` (for
``T → T exp(δ^)``) is its Hessian at an equilibrium.

The constant arrays of one robot are gathered once in an :class:`ElasticModel`
(:func:`elastic_model`); the functions take it with plain arrays and do not check their
inputs (:class:`cdprfollow.model.cdpr.Cdpr`'s methods of the same names check, then call
them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dgesv as _dgesv
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

from cdprfollow.errors import ConvergenceError
from cdprfollow.model import cables, spatial

Array = NDArray[np.float64]

_EPS = float(np.finfo(float).eps)
_ONES3 = np.ones(3)
MAX_STEP_M = 0.1
"""Newton / Gauss–Newton step limit on the translation (m)."""
MAX_STEP_RAD = 0.3
"""Newton / Gauss–Newton step limit on the rotation (rad)."""


@dataclass(frozen=True, eq=False)
class ElasticModel:
    """The constant arrays of one robot's elastic statics (see :func:`elastic_model`).

    Attributes:
        exit_points: (m, 3) exit points in F_w (m).
        anchors: (m, 3) anchors in F_p (m).
        stiffness: (m,) axial stiffness EA (N).
        center_of_mass: (3,) centre of mass in F_p (m).
        weight_w: the weight ``m g`` in F_w (3,), N.
        weight: ``m |g|`` (N).
        com_skew: ``[c]×`` (3×3), m.
        gravity_map: ``[I; [c]×]`` (6×3): gravity's wrench about O_p is
            ``gravity_map @ Rᵀ(m g)``.
        row_map: the map of :func:`cables.row_map` (6m × 3m).
        geometric_map: the map of :func:`geometric_stiffness_map` (36 × (4m + 3)).
        radius: platform radius ρ (m): largest anchor distance to the anchors' centroid,
            at least 1 mm; scales moments against forces in the tolerances.
        floor_ea: round-off floor (N) of the net wrench, ``16 eps (‖EA‖ + m|g|)``:
            ``t_i = EA_i (l_i/L0_i − 1)`` loses ``eps·EA_i``, and ``l_i/L0_i ≈ 1``.
    """

    exit_points: Array
    anchors: Array
    stiffness: Array
    center_of_mass: Array
    weight_w: Array
    weight: float
    com_skew: Array
    gravity_map: Array
    row_map: Array
    geometric_map: Array
    radius: float
    floor_ea: float


def elastic_model(exit_points: Array, anchors: Array, stiffness: Array, mass: float,
                  center_of_mass: Array, gravity: Array) -> ElasticModel:
    """Gather (and derive) the constant arrays of a robot's statics.

    Args:
        exit_points: (m, 3) exit points in F_w (m).
        anchors: (m, 3) anchors in F_p (m).
        stiffness: (m,) EA of each cable (N).
        mass: platform mass (kg).
        center_of_mass: (3,) centre of mass in F_p (m).
        gravity: (3,) gravity acceleration in F_w (m/s²).

    Returns:
        :class:`ElasticModel`.
    """
    weight = mass * float(np.linalg.norm(gravity))
    com_skew = spatial.skew(center_of_mass)
    radius = float(np.max(np.linalg.norm(anchors - anchors.mean(axis=0), axis=1)))
    return ElasticModel(
        exit_points=exit_points, anchors=anchors, stiffness=stiffness,
        center_of_mass=center_of_mass, weight_w=mass * gravity, weight=weight,
        com_skew=com_skew, gravity_map=np.vstack([np.eye(3), spatial.skew(center_of_mass)]),
        row_map=cables.row_map(anchors),
        geometric_map=geometric_stiffness_map(anchors, center_of_mass),
        radius=max(radius, 1e-3),
        floor_ea=16.0 * _EPS * (float(np.linalg.norm(stiffness)) + weight),
    )


class ElasticState(NamedTuple):
    """The intermediate arrays of :func:`evaluate`, reused by the stiffness."""

    tensions: Array
    """(m,) tensions t (N)."""
    stretch: Array
    """(m,) ``l − L0`` (m)."""
    lengths: Array
    """(m,) cable lengths l (m)."""
    e: Array
    """(m, 3) ``e_i = Rᵀ(p − a_i)`` (m)."""
    a: Array
    """(m, 6) the matrix A of eq. (14)."""
    kt: Array
    """(m,) ``EA/L0`` of the taut cables, 0 for the slack ones (N/m)."""
    gravity_p: Array
    """(3,) the weight in F_p, ``Rᵀ m g`` (N)."""


def geometric_stiffness_map(anchors: Array, com: Array) -> Array:
    """Matrix P with ``(P @ q).reshape(6, 6)`` = geometric + gravity stiffness.

    ``q = (τ_1..τ_m, τ_1 e_1, …, τ_m e_m, m g_p)``; the stiffness is
    ``Σ τ_i [[I, [e_i]×], [[b_i]×, [b_i]× [e_i]×]] − [[0, [m g_p]×], [0, [c]× [m g_p]×]]``,
    linear in q. Built once per robot by applying that formula to the unit vectors of q.

    Args:
        anchors: (m, 3) anchors in F_p (m).
        com: (3,) centre of mass in F_p (m).

    Returns:
        P, shape (36, 4m + 3).
    """
    m = anchors.shape[0]
    n = 4 * m + 3
    out = np.zeros((36, n))
    c_x = spatial.skew(com)
    for j in range(n):
        blk = np.zeros((6, 6))
        if j < m:
            blk[:3, :3] = np.eye(3)
            blk[3:, :3] = spatial.skew(anchors[j])
        elif j < 4 * m:
            i, axis = divmod(j - m, 3)
            ex = spatial.skew(np.eye(3)[axis])
            blk[:3, 3:] = ex
            blk[3:, 3:] = spatial.skew(anchors[i]) @ ex
        else:
            gx = spatial.skew(np.eye(3)[j - 4 * m])
            blk[:3, 3:] = -gx
            blk[3:, 3:] = -c_x @ gx
        out[:, j] = blk.ravel()
    return out


# ---------------------------------------------------------------------------- evaluation


def elastic_tensions(lengths: Array, l0: Array, ea: Array) -> Array:
    """``t_i = EA_i · max(0, l_i − L0_i) / L0_i`` (N): cables pull only.

    Args:
        lengths: (m,) cable lengths l (m).
        l0: (m,) unstretched lengths L0 (m).
        ea: (m,) EA (N).
    """
    stretch = lengths - l0
    # Same operations as evaluate(), so both give the same bits.
    return (ea / l0) * (stretch > 0.0) * stretch + 0.0


def unstretched_lengths(lengths: Array, tensions: Array, ea: Array) -> Array:
    """``L0_i = l_i / (1 + t_i / EA_i)`` (m): the unstretched lengths giving ``tensions``.

    Args:
        lengths: (m,) cable lengths l (m).
        tensions: (m,) tensions ≥ 0 (N).
        ea: (m,) EA (N).
    """
    return lengths / (1.0 + tensions / ea)


def evaluate(model: ElasticModel, pose: Array, l0: Array,
             k: Array) -> tuple[Array, ElasticState]:
    """Net wrench at ``pose`` and the intermediate arrays :func:`stiffness` needs.

    A cable of zero length gives a non-finite wrench; callers check
    (:func:`cables.check_lengths`).

    Args:
        model: the robot's constants.
        pose: T_wp (4×4).
        l0: (m,) unstretched lengths (m).
        k: ``EA / L0`` (m,), N/m.

    Returns:
        ``(w, state)``: ``W t + gravity wrench`` (6,) in N and N·m, and the
        :class:`ElasticState`.
    """
    r = pose[:3, :3]
    e = (pose[:3, 3] - model.exit_points) @ r  # rows: (Rᵀ(p − a_i))ᵀ
    d = e + model.anchors
    lengths = np.sqrt((d * d) @ _ONES3)
    a = (model.row_map @ (d / lengths[:, None]).ravel()).reshape(-1, 6)
    stretch = lengths - l0
    kt = k * (stretch > 0.0)
    t = kt * stretch
    gp = model.weight_w @ r
    w = model.gravity_map @ gp - t @ a
    return w, ElasticState(t, stretch, lengths, e, a, kt, gp)


def geometric_stiffness(model: ElasticModel, state: ElasticState) -> tuple[Array, Array]:
    """``(τ, Σ τ_i [I; [b_i]×][I, [e_i]×] + K_g)`` with ``τ_i = t_i / l_i``, see
    :func:`stiffness`."""
    t, _, lengths, e, _, _, gp = state
    tau = t / lengths
    q = np.concatenate([tau, (tau[:, None] * e).ravel(), gp])
    return tau, (model.geometric_map @ q).reshape(6, 6)


def stiffness(model: ElasticModel, state: ElasticState) -> Array:
    """Stiffness ``K = −∂w/∂δ`` for ``T → T exp(δ^)`` from :func:`evaluate`'s state::

        K = Σ (k'_i − τ_i) a_iᵀ a_i + Σ τ_i [I; [b_i]×] [I, [e_i]×] + K_g,

    with ``a_i`` the row of A, ``k'_i = EA_i/L0_i`` if taut else 0, ``τ_i = t_i / l_i``,
    ``e_i = Rᵀ(p − a_i)``; the first two terms are the elastic and geometric stiffness of
    the cables, ``K_g = −[[0, [m g_p]×], [0, [c]× [m g_p]×]]`` that of gravity
    (``g_p = Rᵀ g``). The last two terms are linear in ``(τ_i, τ_i e_i, m g_p)`` and are
    applied as one precomputed matrix (:func:`geometric_stiffness_map`).

    Returns:
        K (6×6); blocks in N/m, N and N·m/rad.
    """
    tau, geo = geometric_stiffness(model, state)
    a, kt = state.a, state.kt
    return geo + (a.T * (kt - tau)) @ a


def potential_energy(model: ElasticModel, pose: Array,
                     state: ElasticState) -> tuple[float, float]:
    """Potential energy V (J), elastic plus gravity's, and its round-off scale (J)."""
    t, stretch = state.tensions, state.stretch
    elastic = 0.5 * float(t @ stretch)
    gravity = -float(model.weight_w @ (pose[:3, 3] + pose[:3, :3] @ model.center_of_mass))
    return elastic + gravity, 64.0 * _EPS * (abs(elastic) + abs(gravity))


def net_wrench(model: ElasticModel, pose: Array, l0: Array) -> Array:
    """Net wrench of the elastic cables and gravity (F_p, about O_p), shape (6,), N and N·m.

    Raises:
        ModelError: an anchor on its exit point.
    """
    cables.cable_vectors(model.exit_points, model.anchors, pose[:3, :3], pose[:3, 3])
    w, _ = evaluate(model, pose, l0, model.stiffness / l0)
    return w


def stiffness_matrix(model: ElasticModel, pose: Array, l0: Array) -> Array:
    """Stiffness ``K = −∂(net_wrench)/∂δ`` (6×6) at ``pose``, see :func:`stiffness`.

    Raises:
        ModelError: an anchor on its exit point.
    """
    cables.cable_vectors(model.exit_points, model.anchors, pose[:3, :3], pose[:3, 3])
    _, state = evaluate(model, pose, l0, model.stiffness / l0)
    return stiffness(model, state)


# ---------------------------------------------------------------------------- equilibrium


def elastic_equilibrium(model: ElasticModel, l0: Array, pose: Array, tol: float = 1e-9,
                        max_iter: int = 30) -> tuple[Array, Array]:
    """Quasi-static pose where the elastic cable forces balance gravity (Newton).

    The algorithm of :meth:`cdprfollow.model.cdpr.Cdpr.elastic_equilibrium`: each iteration
    takes the semi-smooth Newton direction (:func:`newton_direction`), or a
    Levenberg–Marquardt one (:func:`lm_direction`) when that does not descend the energy,
    limits it to :data:`MAX_STEP_M` and :data:`MAX_STEP_RAD`, and backtracks
    (:func:`_line_search`).

    Args:
        model: the robot's constants.
        l0: (m,) unstretched lengths (m), > 0.
        pose: starting pose T_wp (4×4), a checked pose.
        tol: relative tolerance on the net force (``tol · m|g|``, N) and moment
            (``tol · m|g| · ρ``, N·m), never below ``model.floor_ea``.
        max_iter: iteration limit.

    Returns:
        ``(T_wp, tensions)``: the equilibrium pose (4×4) and the tensions (m,), N.

    Raises:
        ConvergenceError: no equilibrium found.
        ModelError: an anchor reaches its exit point.
    """
    k = model.stiffness / l0
    rho2 = model.radius * model.radius
    w, state = evaluate(model, pose, l0, k)
    tol_f = max(float(tol) * model.weight, model.floor_ea)
    tol_f2, tol_m2 = tol_f * tol_f, tol_f * tol_f * rho2
    it = 0
    while True:
        fx, fy, fz, mx, my, mz = w.tolist()
        fn2 = fx * fx + fy * fy + fz * fz
        mn2 = mx * mx + my * my + mz * mz
        if fn2 <= tol_f2 and mn2 <= tol_m2:
            return (pose.copy() if it == 0 else pose), state.tensions + 0.0  # no −0.0
        if not math.isfinite(fn2 + mn2):
            cables.cable_vectors(model.exit_points, model.anchors, pose[:3, :3],
                                 pose[:3, 3])  # a zero-length cable: raises
            break
        if it == max_iter:
            break
        it += 1
        step = _limited_step(model, w, state, k)
        found = _line_search(model, pose, l0, k, w, state, step, fn2 + mn2 / rho2, rho2)
        if found is None:
            break
        pose, w, state = found
    n_slack = int(np.sum(state.lengths <= l0))
    raise ConvergenceError(
        f"Cdpr.elastic_equilibrium: no equilibrium after {it} iteration(s) "
        f"(max_iter={max_iter}); net force {np.linalg.norm(w[:3]):.3g} N, net moment "
        f"{np.linalg.norm(w[3:]):.3g} N·m, {n_slack} of {len(l0)} cables slack. "
        "Check that the unstretched_lengths can hold the platform (not all slack) and "
        "start from an initial_pose near the equilibrium."
    )


def _limited_step(model: ElasticModel, w: Array, state: ElasticState, k: Array) -> Array:
    """The Newton (else Levenberg–Marquardt) direction, scaled within the step limits."""
    delta = newton_direction(model, w, state, k)
    if delta is None or float(w @ delta) <= 0.0:  # not a descent direction of V
        delta = lm_direction(stiffness(model, state), w, state.a, k)
    vx, vy, vz, ox, oy, oz = delta.tolist()
    f = min(1.0, MAX_STEP_M / max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-300),
            MAX_STEP_RAD / max(math.sqrt(ox * ox + oy * oy + oz * oz), 1e-300))
    return f * delta if f < 1.0 else delta


def _line_search(model: ElasticModel, pose: Array, l0: Array, k: Array, w: Array,
                 state: ElasticState, step: Array, merit: float, rho2: float
                 ) -> tuple[Array, Array, ElasticState] | None:
    """Backtracking along ``step`` (halved up to 30 times); None when nothing is accepted.

    Accepted on a fourfold decrease of the merit ``‖f‖² + ‖m‖²/ρ²`` when no cable changed
    side, else on an Armijo decrease of the potential energy, or of the merit once the
    energy change is below its round-off.
    """
    energy: float | None = None  # V at ``pose`` and its round-off, computed on first need
    e_scale = 0.0
    for _ in range(30):
        pose1 = spatial.exp_step(pose, step)
        w1, state1 = evaluate(model, pose1, l0, k)
        gx, gy, gz, hx, hy, hz = w1.tolist()
        merit1 = gx * gx + gy * gy + gz * gz + (hx * hx + hy * hy + hz * hz) / rho2
        # Smooth regime (no cable changed side): Newton's residual decrease suffices.
        same_side = not ((state1.stretch > 0.0) != (state.stretch > 0.0)).any()
        if merit1 <= 0.25 * merit and same_side:
            return pose1, w1, state1
        if math.isfinite(merit1):
            # Otherwise the energy decides: an Armijo decrease, or, when the change is
            # below the energy's round-off (at convergence), a residual decrease.
            if energy is None:
                energy, e_scale = potential_energy(model, pose, state)
            e1, _ = potential_energy(model, pose1, state1)
            if e1 <= energy - 1e-4 * float(w @ step):
                return pose1, w1, state1
            if abs(e1 - energy) <= e_scale and merit1 < merit:
                return pose1, w1, state1
        step = 0.5 * step
    return None


def newton_direction(model: ElasticModel, w: Array, state: ElasticState,
                     k: Array) -> Array | None:
    """Newton step of the net wrench, aware of the cables' kinks (semi-smooth Newton).

    Cables pull only, so the net wrench is piecewise smooth, with a kink wherever a cable
    goes taut or slack. In order of cost:

    1. the plain Newton step ``K δ = w``, when the cables it predicts taut
       (``s + A δ > 0``, s the stretches) are the ones taut now and K is stable
       (positive definite symmetric part);
    2. otherwise the step that solves the piecewise-linear model of the wrench,
       ``w_g − Aᵀ(k_S ∘ (s + A δ)) − K_base δ = 0`` (``w_g`` gravity's wrench,
       ``K_base`` the stiffness without its elastic term), for a taut set S re-predicted
       from ``s + A δ`` until it repeats, again on a stable piece (a descending
       platform whose cables all start slack settles in two or three 6×6 solves);
    3. if S does not settle, the minimiser of the Gauss–Newton piecewise-quadratic
       model of the energy (:func:`minimise_model`): exact kinks, elastic stiffness and
       gravity's, but not the cables' geometric stiffness, which is proportional to the
       current tensions and meaningless far from equilibrium (with stiff cables a
       millimetre off gives 10⁶ N); a descent direction of the energy.

    Returns:
        The step δ (6,), or None when no step could be formed.
    """
    t, s, _, _, a, kt, _ = state
    tau, geo = geometric_stiffness(model, state)
    base = geo - (a.T * tau) @ a
    taut = s > 0.0
    k_s, rhs = kt, w
    for j in range(5):
        m_s = base + (a.T * k_s) @ a
        _, _, x, info = _dgesv(m_s, rhs)
        if info == 0:
            predicted = (s + a @ x) > 0.0
            if not (predicted != taut).any():
                # A stable piece (positive definite symmetric part) has a minimum there;
                # otherwise the solution may be a saddle of the energy: use step 3.
                if _dpotrf(m_s + m_s.T)[1] == 0:
                    return x
                break
            taut = predicted
        elif j == 0 and not taut.all():
            taut = np.ones_like(taut)
        else:
            break
        k_s = k * taut
        rhs = w + (t - k_s * s) @ a  # = w_g − Aᵀ (k_S ∘ s)
    gp = state.gravity_p
    sg = spatial.skew(gp)
    k_g = np.zeros((6, 6))
    k_g[:3, 3:] = -sg
    k_g[3:, 3:] = -model.com_skew @ sg
    return minimise_model(w + t @ a, s, a, k, 0.5 * (k_g + k_g.T))


def lm_direction(kk: Array, w: Array, a: Array, k: Array) -> Array:
    """Energy-descent step ``(K_s + μ K_ref) δ = w`` when no Newton step is a descent one.

    ``K_s`` is the symmetric part of the stiffness ``kk`` and ``K_ref = Aᵀ diag(k) A`` the
    elastic stiffness the robot would have with every cable taut (positive definite away
    from singular poses); μ grows ×10 from 1e-6 until the matrix is positive definite, so
    ``w·δ > 0``.

    Args:
        kk: stiffness K (6×6).
        w: net wrench (6,).
        a: the matrix A (m, 6).
        k: ``EA / L0`` (m,), N/m.

    Returns:
        δ (6,).
    """
    k_ref = (a.T * k) @ a
    ks = 0.5 * (kk + kk.T)
    mu = 1e-6
    for _ in range(10):
        try:
            c = np.linalg.cholesky(ks + mu * k_ref)
        except np.linalg.LinAlgError:
            mu *= 10.0
            continue
        return np.linalg.solve(c.T, np.linalg.solve(c, w))
    # A itself is singular: plain scaled gradient step.
    return w / max(float(np.trace(k_ref)), 1e-12)


def minimise_model(w_g: Array, s: Array, a: Array, k: Array, b: Array) -> Array | None:
    """Minimise the piecewise-quadratic model of the energy by semi-smooth Newton.

    ``Φ(δ) = ½ Σ k_i max(0, s_i + a_i·δ)² + ½ δᵀ B δ − w_g·δ`` (cables pull only; their
    stretches are linear in δ), with an Armijo line search on Φ. On a segment where no
    cable changes side Φ is quadratic, so a full step that keeps the taut set is the exact
    minimiser. Where the Hessian of the current piece is not positive definite (too few taut
    cables), it is shifted by ``μ Aᵀ diag(k) A`` (:func:`_model_factor`).

    Args:
        w_g: gravity's wrench (6,), N and N·m.
        s: current stretches ``l − L0`` (m,), m.
        a: the matrix A (m, 6).
        k: ``EA/L0`` (m,), N/m.
        b: symmetric non-elastic stiffness (6, 6), here gravity's.

    Returns:
        The step δ (6,), or None when the model has no usable Hessian.
    """
    k_ref = (a.T * k) @ a
    delta = np.zeros(6)
    z = s
    zp = np.maximum(z, 0.0)
    phi = 0.5 * float(k @ (zp * zp))
    for j in range(20):
        taut = z > 0.0
        grad = (k * zp) @ a + b @ delta - w_g
        c, shifted = _model_factor(b + (a.T * (k * taut)) @ a, k_ref,
                                   all_slack_start=j == 0 and not taut.any())
        if c is None:
            return None
        step = -_dpotrs(c, grad)[0]
        slope = float(grad @ step)
        if slope >= 0.0:
            return delta
        alpha = 1.0
        for _ in range(40):
            d1 = delta + alpha * step
            z1 = s + a @ d1
            zp1 = np.maximum(z1, 0.0)
            phi1 = 0.5 * float(k @ (zp1 * zp1)) + 0.5 * float(d1 @ b @ d1) - float(w_g @ d1)
            if phi1 <= phi + 1e-4 * alpha * slope:
                break
            alpha *= 0.5
        else:
            return delta
        delta, z, zp, phi = d1, z1, zp1, phi1
        if alpha == 1.0 and not shifted and not ((z > 0.0) != taut).any():
            return delta
    return delta


def _model_factor(hess: Array, k_ref: Array,
                  all_slack_start: bool) -> tuple[Array | None, bool]:
    """Cholesky factor of ``hess``, shifted by ``μ K_ref`` when not positive definite.

    From an all-slack start μ = 1, i.e. every cable counted taut, is the step that drops the
    platform until the cables catch it; otherwise the smallest sufficient μ of 1e-9, 1e-8, …

    Returns:
        ``(factor or None when no μ up to 1e6 works, whether it was shifted)``.
    """
    c, info = _dpotrf(hess)
    if info == 0:
        return c, False
    mu = 1.0 if all_slack_start else 1e-9
    for _ in range(16):
        c, info = _dpotrf(hess + mu * k_ref)
        if info == 0:
            return c, True
        mu *= 10.0
    return None, True

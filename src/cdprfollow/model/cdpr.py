"""Geometry and kinematics of a cable-driven parallel robot (CDPR) with m ≥ 6 cables.

The model is the classic straight-cable one (Rousseau et al., ICRA 2023, §II-C and their
ref. [20]): cable *i* runs straight from its exit point ``a_i`` (a pulley, fixed in F_w) to its
anchor ``b_i`` (fixed on the platform, in F_p). Everything is quasi-static; there are no
dynamics here.

Conventions (docs/design.md §1):

* poses are ``T_wp`` (4×4, F_p → F_w); F_w has z up, F_p has its origin at the centre of the
  platform's bottom face and **z_p pointing down**, so the level pose has
  ``ʷR_p = diag(1, −1, −1)``;
* twists and wrenches are ordered (linear, angular) and expressed in F_p: the platform twist
  ``v_p = (v, ω)`` is the *body* twist of :func:`cdprfollow.model.spatial.integrate_twist`, a wrench
  is (force, moment about O_p);
* ``u_i`` is the unit vector from the exit point to the anchor; cables pull the anchor back
  towards the exit point, so a tension ``t_i ≥ 0`` applies the force ``−t_i u_i``.

Key relations (paper eq. 13–14)::

    l̇ = A v_p,            A[i] = [u_iᵀ, (b_i × u_i)ᵀ]           (u_i, b_i in F_p)
    W = −Aᵀ,              W t + w_g = 0  (static balance)

:class:`Cdpr` holds the robot and checks every input. Its geometry and kinematics (inverse
and forward kinematics, A, W, gravity's wrench, the self-stress basis) are here, on the
array kernel of :mod:`cdprfollow.model.cables`; its elastic statics (elastic tensions, net
wrench, stiffness, elastic equilibrium) are thin methods over
:mod:`cdprfollow.model.statics`, its tension distribution (feasibility margin, balancing
tensions) over :mod:`cdprfollow.model.tensions`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dgelss as _dgelss

from cdprfollow.errors import ConvergenceError, ModelError
from cdprfollow.model import cables, spatial, statics
from cdprfollow.model import tensions as _tensions
from cdprfollow.model.tensions import (
    TensionFeasibility,
    vertex_tension_margin,
    vertex_tension_margins,
)

__all__ = ["Cdpr", "TensionFeasibility", "shared_exit_points", "vertex_tension_margin", "vertex_tension_margins"]

Array = NDArray[np.float64]

_log = logging.getLogger(__name__)

_EPS = float(np.finfo(float).eps)
_COINCIDENT_M = cables.COINCIDENT_M


def _as_readonly(x: Array) -> Array:
    out = np.array(x, dtype=float, copy=True)
    out.setflags(write=False)
    return out


def _check_points(name: str, value: ArrayLike) -> Array:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(
            f"Cdpr.{name}: expected an (m, 3) array of numbers (m), got {value!r}"
        ) from exc
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ModelError(f"Cdpr.{name}: expected shape (m, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = sorted({int(i) + 1 for i in np.argwhere(~np.isfinite(arr))[:, 0]})
        raise ModelError(f"Cdpr.{name}: values must be finite; cable(s) {bad} are not")
    return arr


def _closest_pair(pts: Array) -> tuple[int, int, float]:
    """The two closest points of ``pts`` (0-based indices, i < j) and their distance (m)."""
    diff = pts[:, None, :] - pts[None, :, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    dist[np.diag_indices(len(pts))] = np.inf
    i, j = sorted(int(k) for k in np.unravel_index(int(np.argmin(dist)), dist.shape))
    return i, j, float(dist[i, j])


def _check_distinct(name: str, pts: Array) -> None:
    """Refuse two cables sharing a point of ``pts`` (the anchors: the platform would have a
    cable pair acting at one point, which the straight-cable model allows, but a coincident
    anchor is almost always a typing error in a table of platform points)."""
    i, j, d = _closest_pair(pts)
    if d < _COINCIDENT_M:
        raise ModelError(
            f"Cdpr.{name}: cables {i + 1} and {j + 1} share the point {pts[i].tolist()} "
            f"(closer than {_COINCIDENT_M} m); give each cable its own point"
        )


_NOTED_SHARED: set[tuple[tuple[int, int], ...]] = set()
"""Shared-exit-point patterns already noted in the log (noted once per process)."""


def shared_exit_points(exit_points: ArrayLike) -> list[tuple[int, int]]:
    """Pairs of cables (1-based, i < j) whose exit points coincide (closer than 1 nm).

    Published models of real robots often give each pair of cables one exit point (one
    corner pulley per pair, e.g. the CAROCA model in CASPR's library): the straight-cable
    kinematics and ``A`` stay well defined, since the anchors differ.
    """
    a = np.asarray(exit_points, dtype=float)
    diff = a[:, None, :] - a[None, :, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    close = np.argwhere(np.triu(dist < _COINCIDENT_M, k=1))
    return [(int(i) + 1, int(j) + 1) for i, j in close]


def _note_shared_exit_points(a: Array) -> None:
    pairs = tuple(shared_exit_points(a))
    if pairs and pairs not in _NOTED_SHARED:
        _NOTED_SHARED.add(pairs)
        shown = ", ".join(f"{i}&{j}" for i, j in pairs)
        _log.info("Cdpr.exit_points: cables %s share an exit point (allowed: their anchors "
                  "differ)", shown)


def _check_positive_scalar(name: str, value: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"Cdpr.{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(x) or x <= 0.0:
        raise ModelError(f"Cdpr.{name}: expected a finite value > 0, got {value!r}")
    return x


def _check_vector(name: str, value: ArrayLike, n: int, unit: str) -> Array:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name}: expected {n} numbers ({unit}), got {value!r}") from exc
    if arr.shape != (n,):
        raise ModelError(f"{name}: expected shape ({n},) ({unit}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name}: values must be finite, got {arr.tolist()}")
    return arr





def _check_stiffness(value: ArrayLike, m: int) -> Array:
    """EA per cable (N): a scalar broadcast to the m cables, or m values, all finite > 0."""
    try:
        ea = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(
            f"Cdpr.stiffness: expected a number or {m} numbers (EA, N), got {value!r}"
        ) from exc
    if ea.ndim == 0:
        ea = np.full(m, float(ea))
    if ea.shape != (m,):
        raise ModelError(
            f"Cdpr.stiffness: expected a scalar or shape ({m},) (EA per cable, N), got "
            f"shape {ea.shape}"
        )
    if not np.all(np.isfinite(ea)) or np.any(ea <= 0.0):
        raise ModelError(
            f"Cdpr.stiffness: every EA must be finite and > 0 N, got {ea.tolist()}"
        )
    return ea


def _check_tension_limits(tension_min: float, tension_max: float) -> tuple[float, float]:
    try:
        tmin, tmax = float(tension_min), float(tension_max)
    except (TypeError, ValueError) as exc:
        raise ModelError(
            f"Cdpr.tension_min/tension_max: expected numbers (N), got "
            f"{tension_min!r}, {tension_max!r}"
        ) from exc
    if not (math.isfinite(tmin) and math.isfinite(tmax) and 0.0 <= tmin < tmax):
        raise ModelError(
            "Cdpr.tension_min/tension_max: expected finite 0 ≤ tension_min < tension_max "
            f"(N), got tension_min={tension_min!r}, tension_max={tension_max!r}"
        )
    return tmin, tmax


def _check_platform_size(value: Iterable[float] | None) -> tuple[float, float, float] | None:
    if value is None:
        return None
    try:
        size = tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ModelError(
            f"Cdpr.platform_size: expected three lengths (m) or None, got {value!r}"
        ) from exc
    if len(size) != 3 or not all(math.isfinite(v) and v > 0.0 for v in size):
        raise ModelError(
            f"Cdpr.platform_size: expected three finite lengths > 0 (m), got {value!r}"
        )
    return size


def _least_squares(a: Array, b: Array) -> Array:
    """Minimum-norm least-squares solution of a x ≈ b (a m×n with m ≥ n), by LAPACK's SVD
    solver (as ``numpy.linalg.lstsq`` with its default cut-off, without its overhead)."""
    _, x, _, _, _, info = _dgelss(a, b, cond=np.finfo(float).eps * max(a.shape))
    if info != 0:
        raise ConvergenceError(f"least squares: LAPACK dgelss did not converge (info={info})")
    return x[:a.shape[1]]


@dataclass(frozen=True, eq=False)
class Cdpr:
    """An m-cable CDPR (m ≥ 6): geometry, kinematics and quasi-static cable statics.

    Attributes:
        exit_points: (m, 3) cable exit points (pulleys) ``a_i`` in F_w (m).
        anchors: (m, 3) anchor points ``b_i`` on the platform, in F_p (m).
        mass: platform mass (kg).
        center_of_mass: (3,) centre of mass in F_p (m).
        stiffness: (m,) axial stiffness ``EA_i`` of each cable (N); a scalar is broadcast.
        tension_min: lowest admissible tension (N).
        tension_max: highest admissible tension (N).
        gravity: gravity acceleration in F_w (m/s²).
        platform_size: the platform's bounding box (length along x_p, width along y_p,
            height along z_p), m, or None when unknown. F_p has its origin at the
            bottom-face centre and z_p down, so the box spans ``z_p ∈ [−height, 0]``. Not
            used by the kinematics or statics; it is the body the simulation draws (the
            rendered camera's occluder) and the robot presets declare
            (:mod:`cdprfollow.model.robots`).

    All arrays are stored as read-only float copies. Instances compare equal when every
    field is equal (arrays element-wise); they are not hashable.
    """

    exit_points: Array
    anchors: Array
    mass: float
    center_of_mass: Array
    stiffness: Array
    tension_min: float = 0.0
    tension_max: float = 80.0
    gravity: Array = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    platform_size: tuple[float, float, float] | None = None
    # Derived constants of the hot paths, set by __post_init__ (not constructor arguments).
    _statics: statics.ElasticModel = field(init=False, repr=False, compare=False)
    _weight_w: Array = field(init=False, repr=False, compare=False)
    _weight: float = field(init=False, repr=False, compare=False)
    _com_skew: Array = field(init=False, repr=False, compare=False)
    _row_map: Array = field(init=False, repr=False, compare=False)
    _radius: float = field(init=False, repr=False, compare=False)

    # ------------------------------------------------------------------ construction

    def __post_init__(self) -> None:
        a = _check_points("exit_points", self.exit_points)
        b = _check_points("anchors", self.anchors)
        m = a.shape[0]
        if m < 6:
            raise ModelError(
                f"Cdpr.exit_points: a 6-DoF platform needs at least 6 cables, got {m}"
            )
        if b.shape[0] != m:
            raise ModelError(
                f"Cdpr.anchors: expected one anchor per cable, i.e. shape ({m}, 3) to match "
                f"exit_points, got {b.shape}"
            )
        _note_shared_exit_points(a)
        _check_distinct("anchors", b)
        mass = _check_positive_scalar("mass", self.mass)
        com = _check_vector("Cdpr.center_of_mass", self.center_of_mass, 3, "m, in F_p")
        ea = _check_stiffness(self.stiffness, m)
        tmin, tmax = _check_tension_limits(self.tension_min, self.tension_max)
        g = _check_vector("Cdpr.gravity", self.gravity, 3, "m/s², in F_w")

        set_ = object.__setattr__
        set_(self, "exit_points", _as_readonly(a))
        set_(self, "anchors", _as_readonly(b))
        set_(self, "mass", mass)
        set_(self, "center_of_mass", _as_readonly(com))
        set_(self, "stiffness", _as_readonly(ea))
        set_(self, "tension_min", tmin)
        set_(self, "tension_max", tmax)
        set_(self, "gravity", _as_readonly(g))
        set_(self, "platform_size", _check_platform_size(self.platform_size))
        # Derived constants of the hot paths, shared with the statics.
        st = statics.elastic_model(self.exit_points, self.anchors, self.stiffness, mass,
                                   self.center_of_mass, self.gravity)
        set_(self, "_statics", st)
        set_(self, "_weight_w", st.weight_w)
        set_(self, "_weight", st.weight)
        set_(self, "_com_skew", st.com_skew)
        set_(self, "_row_map", st.row_map)
        set_(self, "_radius", st.radius)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Cdpr):
            return NotImplemented
        return bool(
            np.array_equal(self.exit_points, other.exit_points)
            and np.array_equal(self.anchors, other.anchors)
            and self.mass == other.mass
            and np.array_equal(self.center_of_mass, other.center_of_mass)
            and np.array_equal(self.stiffness, other.stiffness)
            and self.tension_min == other.tension_min
            and self.tension_max == other.tension_max
            and np.array_equal(self.gravity, other.gravity)
            and self.platform_size == other.platform_size
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def n_cables(self) -> int:
        """Number of cables m."""
        return int(self.exit_points.shape[0])

    @property
    def weight(self) -> float:
        """Magnitude of the platform's weight ``m |g|`` (N)."""
        return self._weight

    # ------------------------------------------------------------------ kinematics

    def _cables(self, r: Array, p: Array) -> tuple[Array, Array, Array]:
        """Cable vectors in F_p: ``e_i = Rᵀ(p − a_i)``, lengths, unit vectors ``u_i``."""
        return cables.cable_vectors(self.exit_points, self.anchors, r, p)

    def cable_directions(self, rotation: Array, position: Array) -> tuple[Array, Array]:
        """Lengths and unit directions in F_p at ``(ʷR_p, ʷp)``, without checking the pose.

        For a caller that builds the pose itself every tick (the controller, from the
        camera's estimate): ``rotation`` must already be a rotation matrix. Otherwise use
        :meth:`inverse_kinematics`, which checks.

        Args:
            rotation: ʷR_p (3×3).
            position: ʷp, the origin of F_p in F_w (m).

        Returns:
            ``(lengths, u_p)``: lengths (m,) in m and unit vectors (m, 3) in F_p.

        Raises:
            ModelError: an anchor on its exit point (undefined direction).
        """
        _, lengths, u = self._cables(rotation, position)
        return lengths, u

    def _rows(self, u: Array) -> Array:
        """The matrix A of eq. (14) from the unit vectors u_i in F_p."""
        return cables.jacobian_rows(self._row_map, u)

    def cable_vectors(self, T_wp: ArrayLike) -> tuple[Array, Array]:
        """Lengths and directions of the straight, inelastic cables (paper eq. 14, [20]).

        Args:
            T_wp: platform pose (4×4, F_p → F_w).

        Returns:
            ``(lengths, u_w)``: lengths (m,) in m, and unit vectors (m, 3) from each exit point
            to its anchor, in F_w.
        """
        t = spatial.check_pose("Cdpr.cable_vectors: T_wp", T_wp)
        r = t[:3, :3]
        _, lengths, u = self._cables(r, t[:3, 3])
        return lengths, u @ r.T

    def inverse_kinematics(self, T_wp: ArrayLike) -> tuple[Array, Array]:
        """Cable lengths and directions at a pose, directions in F_p (paper eq. 14, [20]).

        Args:
            T_wp: platform pose (4×4, F_p → F_w).

        Returns:
            ``(lengths, u_p)``: lengths (m,) in m, and unit vectors (m, 3) from each exit point
            to its anchor, expressed in F_p.
        """
        t = spatial.check_pose("Cdpr.inverse_kinematics: T_wp", T_wp)
        _, lengths, u = self._cables(t[:3, :3], t[:3, 3])
        return lengths, u

    def jacobian(self, T_wp: ArrayLike) -> Array:
        """Forward Jacobian A of eq. (14): ``l̇ = A v_p`` (eq. 13).

        Row i is ``[u_iᵀ, (b_i × u_i)ᵀ]`` with u_i and b_i in F_p, and ``v_p = (v, ω)`` the
        body twist of the platform in F_p (as in :func:`spatial.integrate_twist`).

        Args:
            T_wp: platform pose (4×4).

        Returns:
            A, shape (m, 6); translation columns dimensionless, rotation columns in m.
        """
        _, u = self.inverse_kinematics(T_wp)
        return self._rows(u)

    def forward_kinematics(
        self,
        lengths: ArrayLike,
        initial_pose: ArrayLike,
        tol: float = 1e-10,
        max_iter: int = 50,
    ) -> Array:
        """Platform pose of given rigid cable lengths (least squares when m > 6).

        Levenberg–Marquardt on the body-twist increment, with A (eq. 14) as the Jacobian of
        the lengths, warm-started from ``initial_pose``. With m > 6 cables lengths that no pose
        reaches exactly (incompatible lengths) give the least-squares pose; the remaining
        length residual is ``inverse_kinematics(T)[0] − lengths``. The solution is the one the
        iteration reaches from ``initial_pose`` (forward kinematics has several branches).

        Args:
            lengths: (m,) cable lengths (m).
            initial_pose: starting guess T_wp (4×4).
            tol: convergence threshold on the step ``‖(δv, ρ δω)‖`` (m), ρ the platform radius.
            max_iter: iteration limit.

        Returns:
            T_wp (4×4).

        Raises:
            ConvergenceError: no convergence in ``max_iter`` iterations (the message gives the
                length residual).
        """
        m = self.n_cables
        target = _check_vector("Cdpr.forward_kinematics: lengths", lengths, m, "m")
        if np.any(target <= 0.0):
            raise ModelError(
                f"Cdpr.forward_kinematics: lengths must be > 0 m, got {target.tolist()}"
            )
        pose = spatial.check_pose("Cdpr.forward_kinematics: initial_pose", initial_pose).copy()
        rho = self._radius
        scale = np.array([1.0, 1.0, 1.0, rho, rho, rho])
        _, l_cur, u = self._cables(pose[:3, :3], pose[:3, 3])
        res = l_cur - target
        cost = float(res @ res)
        mu = 0.0
        step = np.inf
        for _ in range(max_iter):
            a = self._rows(u) / scale  # columns in m: δ = (ν, ρ φ)
            if mu == 0.0:
                x = _least_squares(a, -res)
            else:
                aug = np.vstack([a, math.sqrt(mu) * np.eye(6)])
                x = _least_squares(aug, np.concatenate([-res, np.zeros(6)]))
            delta = x / scale
            f = min(1.0, statics.MAX_STEP_M / max(float(np.linalg.norm(delta[:3])), 1e-300),
                    statics.MAX_STEP_RAD / max(float(np.linalg.norm(delta[3:])), 1e-300))
            step = float(np.linalg.norm(x)) * f
            pose_new = spatial.exp_step(pose, f * delta)
            try:
                _, l_new, u_new = self._cables(pose_new[:3, :3], pose_new[:3, 3])
            except ModelError:
                l_new = None
            if l_new is not None:
                res_new = l_new - target
                cost_new = float(res_new @ res_new)
            if l_new is not None and np.isfinite(cost_new) and cost_new <= cost:
                pose, u, res, cost = pose_new, u_new, res_new, cost_new
                mu = 0.0 if mu < 1e-9 else mu * 0.1
                if step <= tol:
                    return pose
            else:
                if step <= tol:  # the step is at round-off level: already converged
                    return pose
                mu = 1e-3 if mu == 0.0 else mu * 10.0
        raise ConvergenceError(
            f"Cdpr.forward_kinematics: no convergence in max_iter={max_iter} iterations "
            f"(last step {step:.3g} m, tol={tol}); length residual ‖l(T) − lengths‖ = "
            f"{math.sqrt(cost):.3g} m. Start from a closer initial_pose, raise max_iter, or "
            "check that the lengths belong to this robot."
        )

    # ------------------------------------------------------------------ static balance

    def gravity_wrench(self, T_wp: ArrayLike) -> Array:
        """Wrench of gravity on the platform: force and moment about O_p, in F_p.

        Args:
            T_wp: platform pose (4×4).

        Returns:
            ``(f, m)``, shape (6,), N and N·m.
        """
        t = spatial.check_pose("Cdpr.gravity_wrench: T_wp", T_wp)
        f = self._weight_w @ t[:3, :3]  # Rᵀ (m g)
        return np.concatenate([f, self._com_skew @ f])

    def wrench_matrix(self, T_wp: ArrayLike) -> Array:
        """Wrench matrix W = −Aᵀ: the platform wrench (in F_p, moment about O_p) per unit tension.

        Static balance is ``W t + gravity_wrench(T_wp) = 0``.

        Args:
            T_wp: platform pose (4×4).

        Returns:
            W, shape (6, m).
        """
        return -self.jacobian(T_wp).T

    def internal_tension_basis(self, T_wp: ArrayLike) -> Array:
        """Orthonormal basis of ker(Aᵀ): the self-stress tensions that produce no wrench.

        Computed by SVD of A; singular values below ``σ_max · max(m, 6) · eps`` count as zero.

        Args:
            T_wp: platform pose (4×4).

        Returns:
            N, shape (m, m − rank A), i.e. (m, m − 6) away from singular poses; ``Nᵀ N = I``
            and ``Aᵀ N = 0``.
        """
        a = self.jacobian(T_wp)
        u, s, _ = np.linalg.svd(a, full_matrices=True)
        rank = int(np.sum(s > s[0] * max(a.shape) * _EPS))
        return u[:, rank:].copy()
    # ------------------------------------------------------------------ elastic statics

    def _check_unstretched(self, where: str, value: ArrayLike) -> Array:
        l0 = np.asarray(value, dtype=float)
        if l0.shape != (self.n_cables,) or not (l0.min() > 0.0 and math.isfinite(l0.max())):
            _check_vector(f"{where}: unstretched_lengths", value, self.n_cables, "m")
            raise ModelError(f"{where}: unstretched_lengths must be > 0 m, got {l0.tolist()}")
        return l0

    def elastic_tensions(self, T_wp: ArrayLike, unstretched_lengths: ArrayLike) -> Array:
        """Tensions of elastic cables: ``t_i = EA_i · max(0, l_i − L0_i) / L0_i``.

        Cables pull only: a slack cable (``l_i ≤ L0_i``) carries nothing
        (:func:`statics.elastic_tensions`).

        Args:
            T_wp: platform pose (4×4).
            unstretched_lengths: (m,) unstretched lengths L0 (m).

        Returns:
            (m,) tensions (N).
        """
        l0 = self._check_unstretched("Cdpr.elastic_tensions", unstretched_lengths)
        lengths, _ = self.inverse_kinematics(T_wp)
        return statics.elastic_tensions(lengths, l0, self.stiffness)

    def unstretched_for(self, T_wp: ArrayLike, tensions: ArrayLike) -> Array:
        """Unstretched lengths ``L0_i = l_i / (1 + t_i / EA_i)`` that give ``tensions`` at T_wp.

        If ``tensions`` balance gravity at T_wp (e.g. from :meth:`tension_distribution`), T_wp
        is an elastic equilibrium of these lengths (:meth:`elastic_equilibrium`).

        Args:
            T_wp: platform pose (4×4).
            tensions: (m,) tensions ≥ 0 (N).

        Returns:
            (m,) unstretched lengths (m).
        """
        t = _check_vector("Cdpr.unstretched_for: tensions", tensions, self.n_cables, "N")
        if np.any(t < 0.0):
            raise ModelError(
                f"Cdpr.unstretched_for: tensions must be ≥ 0 N (cables pull only), got "
                f"{t.tolist()}"
            )
        lengths, _ = self.inverse_kinematics(T_wp)
        return statics.unstretched_lengths(lengths, t, self.stiffness)

    def net_wrench(self, T_wp: ArrayLike, unstretched_lengths: ArrayLike) -> Array:
        """Net wrench of the elastic cables and gravity on the platform (F_p, about O_p).

        Zero at an elastic equilibrium; it is the residual of :meth:`elastic_equilibrium`
        (:func:`statics.net_wrench`).

        Args:
            T_wp: platform pose (4×4).
            unstretched_lengths: (m,) unstretched lengths L0 (m).

        Returns:
            ``W t + gravity_wrench``, shape (6,), N and N·m.
        """
        t = spatial.check_pose("Cdpr.net_wrench: T_wp", T_wp)
        l0 = self._check_unstretched("Cdpr.net_wrench", unstretched_lengths)
        return statics.net_wrench(self._statics, t, l0)

    def stiffness_matrix(self, T_wp: ArrayLike, unstretched_lengths: ArrayLike) -> Array:
        """Stiffness ``K = −∂(net_wrench)/∂δ`` for the body-twist increment ``T → T exp(δ^)``.

        Elastic, geometric (tension) and gravity terms (:func:`statics.stiffness`); symmetric
        positive definite at a stable equilibrium. A slack cable contributes nothing (at
        ``l_i = L0_i`` exactly the one-sided derivative of the slack side is used).

        Args:
            T_wp: platform pose (4×4).
            unstretched_lengths: (m,) unstretched lengths L0 (m).

        Returns:
            K, shape (6, 6); blocks in N/m, N and N·m/rad.
        """
        t = spatial.check_pose("Cdpr.stiffness_matrix: T_wp", T_wp)
        l0 = self._check_unstretched("Cdpr.stiffness_matrix", unstretched_lengths)
        return statics.stiffness_matrix(self._statics, t, l0)

    def elastic_equilibrium(
        self,
        unstretched_lengths: ArrayLike,
        initial_pose: ArrayLike,
        tol: float = 1e-9,
        max_iter: int = 30,
    ) -> tuple[Array, Array]:
        """Quasi-static pose where the elastic cable forces balance gravity.

        Newton's method on the 6-vector body-twist increment with the analytic stiffness
        matrix (:meth:`stiffness_matrix`), warm-started from ``initial_pose``. The net wrench
        is only piecewise smooth (cables pull only), so a step that crosses a kink solves the
        piecewise-linear model instead, re-predicting which cables are taut (semi-smooth
        Newton, see :func:`statics.newton_direction`); a tick in which every cable starts
        slack (a descending platform) still takes two iterations. Steps are limited to 0.1 m
        and 0.3 rad and accepted on a fourfold residual decrease when no cable changed side,
        else on an Armijo decrease of the potential energy, or of the residual once the
        energy change is below its round-off (backtracking otherwise). A step that does not
        descend the energy is replaced by a Levenberg–Marquardt one. No scipy.optimize, no
        loop over cables: warm-started from the previous control tick it takes 1–2 Newton
        steps (:func:`statics.elastic_equilibrium`).

        Args:
            unstretched_lengths: (m,) unstretched lengths L0 (m).
            initial_pose: starting pose T_wp (4×4), e.g. the previous equilibrium.
            tol: relative tolerance: converged when the net force is below ``tol · m|g|`` (N)
                and the net moment below ``tol · m|g| · ρ`` (N·m), ρ the platform radius;
                never below the round-off floor of the cable model,
                ``16 eps (‖EA‖ + m|g|)`` (very stiff cables).
            max_iter: iteration limit.

        Returns:
            ``(T_wp, tensions)``: the equilibrium pose (4×4) and the cable tensions (m,), N.

        Raises:
            ConvergenceError: no equilibrium found (e.g. the cables are too long for the
                platform to hang from them).
        """
        l0 = self._check_unstretched("Cdpr.elastic_equilibrium", unstretched_lengths)
        pose = spatial.check_pose("Cdpr.elastic_equilibrium: initial_pose", initial_pose)
        return statics.elastic_equilibrium(self._statics, l0, pose, tol, max_iter)

    # ------------------------------------------------------------------ tension distribution

    def tension_feasibility(self, T_wp: ArrayLike, margin: float = 0.0) -> TensionFeasibility:
        """Largest tension margin of a balancing distribution at T_wp (a linear program).

        Solves ``max s`` subject to ``W t + w_g = 0`` and
        ``tension_min + s ≤ t_i ≤ tension_max − s``: by vertex enumeration in the null space
        of Aᵀ when it is small (:func:`vertex_tension_margin`), else with HiGHS
        (:func:`tensions.tension_feasibility`).

        Args:
            T_wp: platform pose (4×4).
            margin: required margin (N); ``feasible`` is ``margin_found ≥ margin``
                (within 1e-9 N).

        Returns:
            :class:`TensionFeasibility`.
        """
        return _tensions.tension_feasibility(self.jacobian(T_wp), self.gravity_wrench(T_wp),
                                             self.tension_min, self.tension_max, margin)

    def tension_distribution(
        self, T_wp: ArrayLike, reference: ArrayLike | None = None
    ) -> Array:
        """Balancing tensions within [tension_min, tension_max], closest to ``reference``.

        Solves ``min ‖t − t_ref‖²`` s.t. ``W t + w_g = 0``, ``tension_min ≤ t ≤ tension_max``
        (:func:`tensions.tension_distribution`): the balancing tensions are ``t = t_p + N z``
        (``t_p`` the minimum-norm solution, N the basis of :meth:`internal_tension_basis`),
        and the projection of ``t_ref`` onto the feasible polytope in z is found exactly by a
        primal active-set method started from the max-margin point of
        :meth:`tension_feasibility`. The default reference is mid-range,
        ``(tension_min + tension_max) / 2`` for every cable, the same target as Pott's
        closed-form method, here with the bounds enforced.

        Args:
            T_wp: platform pose (4×4).
            reference: (m,) desired tensions (N), default mid-range.

        Returns:
            (m,) tensions (N).

        Raises:
            InfeasibleError: no tension vector within the limits balances gravity at T_wp.
        """
        ref = None if reference is None else _check_vector(
            "Cdpr.tension_distribution: reference", reference, self.n_cables, "N")
        return _tensions.tension_distribution(self.jacobian(T_wp), self.gravity_wrench(T_wp),
                                              self.tension_min, self.tension_max, ref)

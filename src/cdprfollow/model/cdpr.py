"""Geometry and statics of a cable-driven parallel robot (CDPR) with m ≥ 6 cables.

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

Elastic cables: ``t_i = EA_i · max(0, l_i − L0_i) / L0_i`` with ``L0_i`` the unstretched
length. The net wrench on the platform is the negative gradient of the potential energy
``V = Σ ½ (EA_i/L0_i) max(0, l_i − L0_i)² − m g·(position of the centre of mass)`` with respect
to the body twist, and the stiffness matrix ``K = −∂w/∂δ`` is its Hessian at an equilibrium.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dgelss as _dgelss
from scipy.linalg.lapack import dgesv as _dgesv
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs
from scipy.optimize import linprog

from cdprfollow.errors import ConvergenceError, InfeasibleError, ModelError
from cdprfollow.model import spatial

Array = NDArray[np.float64]

_EPS = float(np.finfo(float).eps)
_ONES3 = np.ones(3)
_COINCIDENT_M = 1e-9
"""Two exit points (or two anchors) closer than this (m) are treated as the same point."""
"""Largest accepted ``max |RᵀR − I|`` of a pose given by a caller."""
_MAX_STEP_M = 0.1
"""Newton / Gauss–Newton step limit on the translation (m)."""
_MAX_STEP_RAD = 0.3
"""Newton / Gauss–Newton step limit on the rotation (rad)."""
_LP_TOL_N = 1e-9
"""Slack (N) allowed on the LP margin when deciding feasibility (HiGHS works to ~1e-9)."""


def _as_readonly(x: Array) -> Array:
    out = np.array(x, dtype=float, copy=True)
    out.setflags(write=False)
    return out


def _skew3(x: float, y: float, z: float) -> Array:
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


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


def _check_distinct(name: str, pts: Array) -> None:
    diff = pts[:, None, :] - pts[None, :, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    dist[np.diag_indices(len(pts))] = np.inf
    i, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
    if dist[i, j] < _COINCIDENT_M:
        i, j = sorted((int(i), int(j)))
        raise ModelError(
            f"Cdpr.{name}: cables {i + 1} and {j + 1} share the point {pts[i].tolist()} "
            f"(closer than {_COINCIDENT_M} m); give each cable its own point"
        )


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




def _exp_step(pose: Array, delta: Array) -> Array:
    """``T @ exp([ν, φ]^)`` for ``delta = (ν, φ)``: :func:`spatial.integrate_twist` with dt = 1.

    Scalar Rodrigues formulas and one 4×4 product (the hot path of
    :meth:`Cdpr.elastic_equilibrium`); the last row stays exactly (0, 0, 0, 1).
    """
    vx, vy, vz, x, y, z = delta.tolist()
    th2 = x * x + y * y + z * z
    if th2 < 1e-12:
        a, b, c = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
    else:
        th = math.sqrt(th2)
        s, co = math.sin(th), math.cos(th)
        a, b, c = s / th, (1.0 - co) / th2, (th - s) / (th2 * th)
    # exp([φ]×) = I + a k + b k², V = I + b k + c k², with k = [φ]× and k² = φφᵀ − θ² I.
    xy, xz, yz = x * y, x * z, y * z
    kv0, kv1, kv2 = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    dot = x * vx + y * vy + z * vz
    return pose @ np.array(
        [
            [1.0 + b * (x * x - th2), -a * z + b * xy, a * y + b * xz,
             vx + b * kv0 + c * (x * dot - th2 * vx)],
            [a * z + b * xy, 1.0 + b * (y * y - th2), -a * x + b * yz,
             vy + b * kv1 + c * (y * dot - th2 * vy)],
            [-a * y + b * xz, a * x + b * yz, 1.0 + b * (z * z - th2),
             vz + b * kv2 + c * (z * dot - th2 * vz)],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@dataclass(frozen=True, eq=False)
class TensionFeasibility:
    """Result of :meth:`Cdpr.tension_feasibility` (compared by identity: it holds an array).

    Attributes:
        feasible: whether a balancing distribution exists within
            ``[tension_min + margin_required, tension_max − margin_required]``.
        margin: the largest s (N) such that a balancing distribution exists in
            ``[tension_min + s, tension_max − s]``; negative when the pose is not
            wrench-feasible, ``-inf`` when no tension vector balances gravity at all
            (singular pose).
        tensions: a distribution achieving ``margin`` (N), shape (m,); the least-squares
            balancing tensions when ``margin`` is ``-inf``.
    """

    feasible: bool
    margin: float
    tensions: np.ndarray


def _least_squares(a: Array, b: Array) -> Array:
    """Minimum-norm least-squares solution of a x ≈ b (a m×n with m ≥ n), by LAPACK's SVD
    solver (as ``numpy.linalg.lstsq`` with its default cut-off, without its overhead)."""
    _, x, _, _, _, info = _dgelss(a, b, cond=np.finfo(float).eps * max(a.shape))
    if info != 0:
        raise ConvergenceError(f"least squares: LAPACK dgelss did not converge (info={info})")
    return x[:a.shape[1]]


@lru_cache(maxsize=8)
def _vertex_sets(rows: int, size: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(rows), size)), dtype=np.intp)


def vertex_tension_margin(a: np.ndarray, g: np.ndarray, tension_min: float, tension_max: float,
                          max_vertices: int = 5000) -> tuple[float, np.ndarray] | None:
    """Largest margin s of :meth:`Cdpr.tension_feasibility` and its tensions, by vertex enumeration.

    The balancing tensions are t = t_p + N z (t_p the least-norm solution of Aᵀ t = g, N an
    orthonormal basis of ker Aᵀ), so the LP ``max s`` subject to
    ``tension_min + s ≤ t ≤ tension_max − s`` lives in k + 1 = m − 5 variables (3 for eight
    cables). Its optimum is a vertex: k + 1 active constraints out of 2m, all enumerated and
    solved at once (560 systems of 3×3 for eight cables, ≈ 5× faster than HiGHS through linprog).

    Args:
        a: forward Jacobian A (m×6) at the pose.
        g: the wrench the cables must balance (6,), as in ``Aᵀ t = g``.
        tension_min: lowest admissible tension (N).
        tension_max: highest admissible tension (N).
        max_vertices: above this many candidate vertices, give up (None).

    Returns:
        (margin (N), tensions (N) achieving it), or None when the pose is singular
        (rank Aᵀ < 6), the enumeration too large or no vertex found — the caller then solves
        the LP.
    """
    res = vertex_tension_margins(a[None], g[None], tension_min, tension_max, max_vertices)
    if res is None or not math.isfinite(res[0][0]):
        return None
    return float(res[0][0]), res[1][0]


def vertex_tension_margins(a: np.ndarray, g: np.ndarray, tension_min: float,
                           tension_max: float, max_vertices: int = 5000
                           ) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`vertex_tension_margin` for a batch of poses at once.

    Args:
        a: forward Jacobians, shape (B, m, 6).
        g: wrenches to balance, shape (B, 6).
        tension_min: lowest admissible tension (N).
        tension_max: highest admissible tension (N).
        max_vertices: above this many candidate vertices per pose, give up (None).

    Returns:
        (margins (B,) in N, tensions (B, m) in N), NaN where a pose is singular or has no
        vertex (solve the LP there); None when the enumeration is too large for any pose.
    """
    b, m, n = a.shape
    k = m - n
    if k == 0 or math.comb(2 * m, k + 1) > max_vertices:
        return None
    u, sv, vt = np.linalg.svd(np.swapaxes(a, 1, 2))        # Aᵀ = U Σ Vᵀ, batched
    singular = sv[:, -1] <= 1e-9 * sv[:, 0]
    sv = np.where(singular[:, None], 1.0, sv)
    coeff = np.einsum("bji,bj->bi", u, g) / sv
    t_p = np.einsum("bij,bi->bj", vt[:, :n], coeff)         # least-norm balancing tensions
    basis = np.swapaxes(vt[:, n:], 1, 2)                    # (B, m, k), orthonormal ker Aᵀ
    ones = np.ones((b, m, 1))
    gmat = np.concatenate([np.concatenate([-basis, ones], 2),
                           np.concatenate([basis, ones], 2)], 1)
    h = np.concatenate([t_p - tension_min, tension_max - t_p], 1)
    sets = _vertex_sets(2 * m, k + 1)
    gs, hs = gmat[:, sets], h[:, sets]                      # (B, C, k+1, k+1), (B, C, k+1)
    if k + 1 == 3:  # eight cables: Cramer's rule, vectorised (LAPACK per 3×3 is slower)
        c0 = np.cross(gs[..., 1, :], gs[..., 2, :])
        c1 = np.cross(gs[..., 2, :], gs[..., 0, :])
        c2 = np.cross(gs[..., 0, :], gs[..., 1, :])
        det = np.einsum("...i,...i->...", gs[..., 0, :], c0)
        ok = np.abs(det) > 1e-12
        inv_det = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        x = (c0 * hs[..., 0:1] + c1 * hs[..., 1:2] + c2 * hs[..., 2:3]) * inv_det[..., None]
    else:
        ok = np.abs(np.linalg.det(gs)) > 1e-12
        gs = np.where(ok[..., None, None], gs, np.eye(k + 1))   # keep the batch solvable
        x = np.linalg.solve(gs, hs[..., None])[..., 0]
    feasible = ok & (np.einsum("bcj,bij->bci", x, gmat) <= h[:, None, :] + 1e-9).all(-1)
    score = np.where(feasible, x[..., -1], -np.inf)
    best = np.argmax(score, axis=1)
    x_best = x[np.arange(b), best]
    margins = np.where(feasible.any(axis=1) & ~singular, x_best[:, -1], np.nan)
    tensions = t_p + np.einsum("bik,bk->bi", basis, x_best[:, :-1])
    return margins, tensions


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

    All arrays are stored as read-only float copies. Instances compare equal when every
    field is equal (arrays element-wise); they are not hashable.
    """

    exit_points: np.ndarray
    anchors: np.ndarray
    mass: float
    center_of_mass: np.ndarray
    stiffness: np.ndarray
    tension_min: float = 0.0
    tension_max: float = 80.0
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))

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
        _check_distinct("exit_points", a)
        _check_distinct("anchors", b)
        mass = _check_positive_scalar("mass", self.mass)
        com = _check_vector("Cdpr.center_of_mass", self.center_of_mass, 3, "m, in F_p")
        try:
            ea = np.asarray(self.stiffness, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ModelError(
                f"Cdpr.stiffness: expected a number or {m} numbers (EA, N), got "
                f"{self.stiffness!r}"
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
        try:
            tmin, tmax = float(self.tension_min), float(self.tension_max)
        except (TypeError, ValueError) as exc:
            raise ModelError(
                f"Cdpr.tension_min/tension_max: expected numbers (N), got "
                f"{self.tension_min!r}, {self.tension_max!r}"
            ) from exc
        if not (math.isfinite(tmin) and math.isfinite(tmax) and 0.0 <= tmin < tmax):
            raise ModelError(
                "Cdpr.tension_min/tension_max: expected finite 0 ≤ tension_min < tension_max "
                f"(N), got tension_min={self.tension_min!r}, tension_max={self.tension_max!r}"
            )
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
        # Derived constants of the hot paths.
        set_(self, "_weight_w", mass * g)
        set_(self, "_weight", mass * float(np.linalg.norm(g)))
        set_(self, "_com_skew", _skew3(*com))
        # [I; [c]×]: gravity wrench about O_p of the force Rᵀ(m g) applied at c.
        set_(self, "_gravity_map", np.vstack([np.eye(3), _skew3(*com)]))
        # Block-diagonal [I; [b_i]×]: A.ravel() = H @ u.ravel()  (row i of A = H_i u_i).
        h = np.zeros((6 * m, 3 * m))
        for i in range(m):
            h[6 * i : 6 * i + 3, 3 * i : 3 * i + 3] = np.eye(3)
            h[6 * i + 3 : 6 * i + 6, 3 * i : 3 * i + 3] = _skew3(*b[i])
        set_(self, "_row_map", h)
        set_(self, "_geometric_map", _geometric_stiffness_map(b, com))
        radius = float(np.max(np.linalg.norm(b - b.mean(axis=0), axis=1)))
        set_(self, "_radius", max(radius, 1e-3))
        # Round-off floor (N) of the net wrench of elastic cables: t_i = EA_i (l_i/L0_i − 1)
        # loses eps·EA_i, and l_i/L0_i ≈ 1.
        set_(self, "_floor_ea", 16.0 * _EPS * (float(np.linalg.norm(ea)) + self._weight))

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
        e = (p - self.exit_points) @ r  # rows: (p − a_i)ᵀ R = (Rᵀ(p − a_i))ᵀ
        d = e + self.anchors
        lengths = np.sqrt(np.einsum("ij,ij->i", d, d))
        if lengths.min() < _COINCIDENT_M:
            i = int(np.argmin(lengths))
            raise ModelError(
                f"Cdpr: the pose puts anchor {i + 1} on its exit point (cable length "
                f"{lengths[i]:.3g} m); the cable direction is undefined there"
            )
        return e, lengths, d / lengths[:, None]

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
        return (self._row_map @ u.ravel()).reshape(-1, 6)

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
            f = min(1.0, _MAX_STEP_M / max(float(np.linalg.norm(delta[:3])), 1e-300),
                    _MAX_STEP_RAD / max(float(np.linalg.norm(delta[3:])), 1e-300))
            step = float(np.linalg.norm(x)) * f
            pose_new = _exp_step(pose, f * delta)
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

    # ------------------------------------------------------------------ statics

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

    def elastic_tensions(self, T_wp: ArrayLike, unstretched_lengths: ArrayLike) -> Array:
        """Tensions of elastic cables: ``t_i = EA_i · max(0, l_i − L0_i) / L0_i``.

        Cables pull only: a slack cable (``l_i ≤ L0_i``) carries nothing.

        Args:
            T_wp: platform pose (4×4).
            unstretched_lengths: (m,) unstretched lengths L0 (m).

        Returns:
            (m,) tensions (N).
        """
        l0 = self._check_unstretched("Cdpr.elastic_tensions", unstretched_lengths)
        lengths, _ = self.inverse_kinematics(T_wp)
        stretch = lengths - l0
        # Same operations as the equilibrium solver, so both give the same bits.
        return (self.stiffness / l0) * (stretch > 0.0) * stretch + 0.0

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
        return lengths / (1.0 + t / self.stiffness)

    def _check_unstretched(self, where: str, value: ArrayLike) -> Array:
        l0 = np.asarray(value, dtype=float)
        if l0.shape != (self.n_cables,) or not (l0.min() > 0.0 and math.isfinite(l0.max())):
            _check_vector(f"{where}: unstretched_lengths", value, self.n_cables, "m")
            raise ModelError(f"{where}: unstretched_lengths must be > 0 m, got {l0.tolist()}")
        return l0

    def _elastic_eval(
        self, pose: Array, l0: Array, k: Array
    ) -> tuple[Array, tuple[Array, ...]]:
        """Net wrench at ``pose`` and the intermediate arrays :meth:`_stiffness` needs.

        ``k = EA / L0`` (N/m). Returns ``(w, (t, stretch, lengths, e, a, kt, m g_p))``.
        A cable of zero length (anchor on its exit point) gives a non-finite w; callers check
        (:meth:`_cables` explains it).
        """
        r = pose[:3, :3]
        e = (pose[:3, 3] - self.exit_points) @ r  # rows: (Rᵀ(p − a_i))ᵀ
        d = e + self.anchors
        lengths = np.sqrt((d * d) @ _ONES3)
        a = (self._row_map @ (d / lengths[:, None]).ravel()).reshape(-1, 6)
        stretch = lengths - l0
        kt = k * (stretch > 0.0)
        t = kt * stretch
        gp = self._weight_w @ r
        w = self._gravity_map @ gp - t @ a
        return w, (t, stretch, lengths, e, a, kt, gp)

    def _stiffness(self, state: tuple[Array, ...]) -> Array:
        """Stiffness ``K = −∂w/∂δ`` for ``T → T exp(δ^)`` from :meth:`_elastic_eval`'s state::

            K = Σ (k'_i − τ_i) a_iᵀ a_i + Σ τ_i [I; [b_i]×] [I, [e_i]×] + K_g,

        with ``a_i`` the row of A, ``k'_i = EA_i/L0_i`` if taut else 0, ``τ_i = t_i / l_i``,
        ``e_i = Rᵀ(p − a_i)``; the first two terms are the elastic and geometric stiffness of
        the cables, ``K_g = −[[0, [m g_p]×], [0, [c]× [m g_p]×]]`` that of gravity
        (``g_p = Rᵀ g``). The last two terms are linear in ``(τ_i, τ_i e_i, m g_p)`` and are
        applied as one precomputed matrix.
        """
        tau, geo = self._geometric_stiffness(state)
        a, kt = state[4], state[5]
        return geo + (a.T * (kt - tau)) @ a

    def _geometric_stiffness(self, state: tuple[Array, ...]) -> tuple[Array, Array]:
        """``(τ, Σ τ_i [I; [b_i]×][I, [e_i]×] + K_g)``, see :meth:`_stiffness`."""
        t, _, lengths, e, _, _, gp = state
        tau = t / lengths
        q = np.concatenate([tau, (tau[:, None] * e).ravel(), gp])
        return tau, (self._geometric_map @ q).reshape(6, 6)

    def _newton_direction(
        self, w: Array, state: tuple[Array, ...], k: Array
    ) -> Array | None:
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
           model of the energy (:func:`_minimise_model`): exact kinks, elastic stiffness and
           gravity's, but not the cables' geometric stiffness, which is proportional to the
           current tensions and meaningless far from equilibrium (with stiff cables a
           millimetre off gives 10⁶ N); a descent direction of the energy.

        Returns:
            The step δ (6,), or None when no step could be formed.
        """
        t, s, _, _, a, kt, _ = state
        tau, geo = self._geometric_stiffness(state)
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
        gp = state[6]
        sg = _skew3(gp[0], gp[1], gp[2])
        k_g = np.zeros((6, 6))
        k_g[:3, 3:] = -sg
        k_g[3:, 3:] = -self._com_skew @ sg
        return _minimise_model(w + t @ a, s, a, k, 0.5 * (k_g + k_g.T))

    def _energy(self, pose: Array, state: tuple[Array, ...]) -> tuple[float, float]:
        """Potential energy (J), elastic plus gravity's, and its round-off scale (J)."""
        t, stretch = state[0], state[1]
        elastic = 0.5 * float(t @ stretch)
        gravity = -float(self._weight_w @ (pose[:3, 3] + pose[:3, :3] @ self.center_of_mass))
        return elastic + gravity, 64.0 * _EPS * (abs(elastic) + abs(gravity))

    def net_wrench(self, T_wp: ArrayLike, unstretched_lengths: ArrayLike) -> Array:
        """Net wrench of the elastic cables and gravity on the platform (F_p, about O_p).

        Zero at an elastic equilibrium; it is the residual of :meth:`elastic_equilibrium`.

        Args:
            T_wp: platform pose (4×4).
            unstretched_lengths: (m,) unstretched lengths L0 (m).

        Returns:
            ``W t + gravity_wrench``, shape (6,), N and N·m.
        """
        t = spatial.check_pose("Cdpr.net_wrench: T_wp", T_wp)
        l0 = self._check_unstretched("Cdpr.net_wrench", unstretched_lengths)
        self._cables(t[:3, :3], t[:3, 3])  # rejects a zero-length cable
        w, _ = self._elastic_eval(t, l0, self.stiffness / l0)
        return w

    def stiffness_matrix(self, T_wp: ArrayLike, unstretched_lengths: ArrayLike) -> Array:
        """Stiffness ``K = −∂(net_wrench)/∂δ`` for the body-twist increment ``T → T exp(δ^)``.

        Elastic, geometric (tension) and gravity terms; symmetric positive definite at a
        stable equilibrium. A slack cable contributes nothing (at ``l_i = L0_i`` exactly the
        one-sided derivative of the slack side is used).

        Args:
            T_wp: platform pose (4×4).
            unstretched_lengths: (m,) unstretched lengths L0 (m).

        Returns:
            K, shape (6, 6); blocks in N/m, N and N·m/rad.
        """
        t = spatial.check_pose("Cdpr.stiffness_matrix: T_wp", T_wp)
        l0 = self._check_unstretched("Cdpr.stiffness_matrix", unstretched_lengths)
        self._cables(t[:3, :3], t[:3, 3])  # rejects a zero-length cable
        _, state = self._elastic_eval(t, l0, self.stiffness / l0)
        return self._stiffness(state)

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
        Newton, see :meth:`_newton_direction`); a tick in which every cable starts slack (a
        descending platform) still takes two iterations. Steps are limited to 0.1 m and
        0.3 rad and accepted on a fourfold residual decrease when no cable changed side, else
        on an Armijo decrease of the potential energy, or of the residual once the energy
        change is below its round-off (backtracking otherwise). A step that does not descend
        the energy is replaced by a Levenberg–Marquardt one. No scipy.optimize, no loop over
        cables: warm-started from the previous control tick it takes 1–2 Newton steps.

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
        k = self.stiffness / l0
        rho2 = self._radius * self._radius
        w, state = self._elastic_eval(pose, l0, k)
        tol_f = max(float(tol) * self._weight, self._floor_ea)
        tol_f2, tol_m2 = tol_f * tol_f, tol_f * tol_f * rho2
        it = 0
        while True:
            fx, fy, fz, mx, my, mz = w.tolist()
            fn2 = fx * fx + fy * fy + fz * fz
            mn2 = mx * mx + my * my + mz * mz
            if fn2 <= tol_f2 and mn2 <= tol_m2:
                return (pose.copy() if it == 0 else pose), state[0] + 0.0  # no −0.0
            if not math.isfinite(fn2 + mn2):
                self._cables(pose[:3, :3], pose[:3, 3])  # a zero-length cable: raises
                break
            if it == max_iter:
                break
            it += 1
            delta = self._newton_direction(w, state, k)
            if delta is None or float(w @ delta) <= 0.0:  # not a descent direction of V
                delta = self._lm_direction(self._stiffness(state), w, state, k)
            vx, vy, vz, ox, oy, oz = delta.tolist()
            f = min(1.0, _MAX_STEP_M / max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-300),
                    _MAX_STEP_RAD / max(math.sqrt(ox * ox + oy * oy + oz * oz), 1e-300))
            step = f * delta if f < 1.0 else delta
            merit = fn2 + mn2 / rho2
            energy = None
            for _ in range(30):
                pose1 = _exp_step(pose, step)
                w1, state1 = self._elastic_eval(pose1, l0, k)
                gx, gy, gz, hx, hy, hz = w1.tolist()
                merit1 = gx * gx + gy * gy + gz * gz + (hx * hx + hy * hy + hz * hz) / rho2
                # Smooth regime (no cable changed side): Newton's residual decrease suffices.
                same_side = not ((state1[1] > 0.0) != (state[1] > 0.0)).any()
                if merit1 <= 0.25 * merit and same_side:
                    break
                if math.isfinite(merit1):
                    # Otherwise the energy decides: an Armijo decrease, or, when the change is
                    # below the energy's round-off (at convergence), a residual decrease.
                    if energy is None:
                        energy, e_scale = self._energy(pose, state)
                    e1, _ = self._energy(pose1, state1)
                    if e1 <= energy - 1e-4 * float(w @ step):
                        break
                    if abs(e1 - energy) <= e_scale and merit1 < merit:
                        break
                step = 0.5 * step
            else:
                break
            pose, w, state = pose1, w1, state1
        lengths = state[2]
        n_slack = int(np.sum(lengths <= l0))
        raise ConvergenceError(
            f"Cdpr.elastic_equilibrium: no equilibrium after {it} iteration(s) "
            f"(max_iter={max_iter}); net force {np.linalg.norm(w[:3]):.3g} N, net moment "
            f"{np.linalg.norm(w[3:]):.3g} N·m, {n_slack} of {self.n_cables} cables slack. "
            "Check that the unstretched_lengths can hold the platform (not all slack) and "
            "start from an initial_pose near the equilibrium."
        )

    def _lm_direction(self, kk: Array, w: Array, state: tuple[Array, ...], k: Array) -> Array:
        """Energy-descent step ``(K_s + μ K_ref) δ = w`` when no Newton step is a descent one.

        ``K_s`` is the symmetric part of the stiffness and ``K_ref = Aᵀ diag(EA/L0) A`` the
        elastic stiffness the robot would have with every cable taut (positive definite away
        from singular poses); μ grows ×10 from 1e-6 until the matrix is positive definite, so
        ``w·δ > 0``.
        """
        a = state[4]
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

    # ------------------------------------------------------------------ tension distribution

    def tension_feasibility(self, T_wp: ArrayLike, margin: float = 0.0) -> TensionFeasibility:
        """Largest tension margin of a balancing distribution at T_wp (a linear program).

        Solves ``max s`` subject to ``W t + w_g = 0`` and
        ``tension_min + s ≤ t_i ≤ tension_max − s``: by vertex enumeration in the null space
        of Aᵀ when it is small (:func:`vertex_tension_margin`), else with HiGHS.

        Args:
            T_wp: platform pose (4×4).
            margin: required margin (N); ``feasible`` is ``margin_found ≥ margin``
                (within 1e-9 N).

        Returns:
            :class:`TensionFeasibility`.
        """
        req = float(margin)
        if not math.isfinite(req):
            raise ModelError(
                f"Cdpr.tension_feasibility: margin must be finite (N), got {margin!r}"
            )
        a = self.jacobian(T_wp)
        g = self.gravity_wrench(T_wp)
        fast = vertex_tension_margin(a, g, self.tension_min, self.tension_max)
        if fast is not None:
            s, tensions = fast
            return TensionFeasibility(feasible=s >= req - _LP_TOL_N, margin=s, tensions=tensions)
        m = self.n_cables
        cost = np.zeros(m + 1)
        cost[-1] = -1.0
        eye = np.eye(m)
        ones = np.ones((m, 1))
        a_ub = np.vstack([np.hstack([eye, ones]), np.hstack([-eye, ones])])
        b_ub = np.concatenate([np.full(m, self.tension_max), np.full(m, -self.tension_min)])
        a_eq = np.hstack([a.T, np.zeros((6, 1))])
        res = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=g,
                      bounds=[(None, None)] * (m + 1), method="highs")
        if res.status == 0:
            s = float(res.x[-1])
            return TensionFeasibility(
                feasible=s >= req - _LP_TOL_N, margin=s, tensions=np.asarray(res.x[:m])
            )
        if res.status == 2:  # no tension vector balances gravity: singular pose
            t_ls = np.linalg.lstsq(a.T, g, rcond=None)[0]
            return TensionFeasibility(feasible=False, margin=-np.inf, tensions=t_ls)
        raise ConvergenceError(
            f"Cdpr.tension_feasibility: the linear program failed ({res.message})"
        )

    def tension_distribution(
        self, T_wp: ArrayLike, reference: ArrayLike | None = None
    ) -> Array:
        """Balancing tensions within [tension_min, tension_max], closest to ``reference``.

        Solves ``min ‖t − t_ref‖²`` s.t. ``W t + w_g = 0``, ``tension_min ≤ t ≤ tension_max``:
        the balancing tensions are ``t = t_p + N z`` (``t_p`` the minimum-norm solution, N the
        basis of :meth:`internal_tension_basis`), and the projection of ``t_ref`` onto the
        feasible polytope in z is found exactly by a primal active-set method started from the
        max-margin point of :meth:`tension_feasibility`. The default reference is mid-range,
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
        m = self.n_cables
        tmin, tmax = self.tension_min, self.tension_max
        if reference is None:
            ref = np.full(m, 0.5 * (tmin + tmax))
        else:
            ref = _check_vector("Cdpr.tension_distribution: reference", reference, m, "N")
        a = self.jacobian(T_wp)
        g = self.gravity_wrench(T_wp)
        uu, s, vt = np.linalg.svd(a, full_matrices=True)
        rank = int(np.sum(s > s[0] * max(a.shape) * _EPS))
        t_p = uu[:, :rank] @ ((vt[:rank] @ g) / s[:rank])
        gap = float(np.linalg.norm(a.T @ t_p - g))
        if gap > 1e-9 * (1.0 + float(np.linalg.norm(g))):
            raise InfeasibleError(
                f"Cdpr.tension_distribution: no tension vector balances gravity at this pose "
                f"(A has rank {rank} < 6; wrench gap {gap:.3g}); move away from the singularity"
            )
        n = uu[:, rank:]
        if n.shape[1] == 0:
            t = t_p
            if np.any(t < tmin - 1e-9) or np.any(t > tmax + 1e-9):
                raise InfeasibleError(
                    f"Cdpr.tension_distribution: the unique balancing tensions "
                    f"{t.round(3).tolist()} N leave [{tmin}, {tmax}] N at this pose"
                )
            return np.clip(t, tmin, tmax)
        feas = self.tension_feasibility(T_wp)
        if not feas.feasible:
            raise InfeasibleError(
                f"Cdpr.tension_distribution: the pose is not wrench-feasible with tensions in "
                f"[{tmin}, {tmax}] N (best margin {feas.margin:.3g} N); move the platform, "
                "lighten it or widen the tension limits"
            )
        z = _project_polytope(
            z0=n.T @ (ref - t_p),
            start=n.T @ (feas.tensions - t_p),
            g=np.vstack([n, -n]),
            h=np.concatenate([tmax - t_p, t_p - tmin]),
        )
        return np.clip(t_p + n @ z, tmin, tmax)

    # ------------------------------------------------------------------ variants

    def with_errors(
        self,
        rng: np.random.Generator,
        exit_point_std: float,
        anchor_std: float,
        stiffness_rel_std: float,
    ) -> Cdpr:
        """A copy with random geometric and stiffness errors (a "true" robot for simulation).

        Every coordinate of every exit point and anchor gets independent Gaussian noise of
        standard deviation ``exit_point_std`` / ``anchor_std`` (m); each EA is multiplied by a
        mean-one log-normal factor whose relative standard deviation is ``stiffness_rel_std``
        (so it stays positive). Mass, centre of mass, tension limits and gravity are kept.
        Cable length offsets (winch zero errors) are not geometry and are not drawn here: the
        caller adds them to the commanded lengths.

        Args:
            rng: random generator (``np.random.default_rng(seed)``).
            exit_point_std: σ of the exit-point errors (m).
            anchor_std: σ of the anchor errors (m).
            stiffness_rel_std: relative σ of EA (dimensionless, e.g. 0.05).

        Returns:
            A new :class:`Cdpr`.
        """
        if not isinstance(rng, np.random.Generator):
            raise ModelError(
                "Cdpr.with_errors: rng must be a numpy Generator "
                f"(np.random.default_rng(seed)), got {type(rng).__name__}"
            )
        stds = {"exit_point_std": exit_point_std, "anchor_std": anchor_std,
                "stiffness_rel_std": stiffness_rel_std}
        for name, val in stds.items():
            if not (isinstance(val, (int, float, np.floating, np.integer))
                    and math.isfinite(float(val)) and float(val) >= 0.0):
                raise ModelError(
                    f"Cdpr.with_errors: {name} must be a finite number ≥ 0, got {val!r}"
                )
        m = self.n_cables
        sigma = math.sqrt(math.log1p(float(stiffness_rel_std) ** 2))
        factor = np.exp(rng.normal(-0.5 * sigma * sigma, sigma, size=m)) if sigma > 0 else 1.0
        return Cdpr(
            exit_points=self.exit_points + rng.normal(0.0, float(exit_point_std), size=(m, 3)),
            anchors=self.anchors + rng.normal(0.0, float(anchor_std), size=(m, 3)),
            mass=self.mass,
            center_of_mass=self.center_of_mass,
            stiffness=self.stiffness * factor,
            tension_min=self.tension_min,
            tension_max=self.tension_max,
            gravity=self.gravity,
        )


def _geometric_stiffness_map(anchors: Array, com: Array) -> Array:
    """Matrix P with ``(P @ q).reshape(6, 6)`` = geometric + gravity stiffness.

    ``q = (τ_1..τ_m, τ_1 e_1, …, τ_m e_m, m g_p)``; the stiffness is
    ``Σ τ_i [[I, [e_i]×], [[b_i]×, [b_i]× [e_i]×]] − [[0, [m g_p]×], [0, [c]× [m g_p]×]]``,
    linear in q. Built once per robot by applying that formula to the unit vectors of q.
    """
    m = anchors.shape[0]
    n = 4 * m + 3
    out = np.zeros((36, n))
    c_x = _skew3(*com)
    for j in range(n):
        blk = np.zeros((6, 6))
        if j < m:
            blk[:3, :3] = np.eye(3)
            blk[3:, :3] = _skew3(*anchors[j])
        elif j < 4 * m:
            i, axis = divmod(j - m, 3)
            ex = _skew3(*np.eye(3)[axis])
            blk[:3, 3:] = ex
            blk[3:, 3:] = _skew3(*anchors[i]) @ ex
        else:
            gx = _skew3(*np.eye(3)[j - 4 * m])
            blk[:3, 3:] = -gx
            blk[3:, 3:] = -c_x @ gx
        out[:, j] = blk.ravel()
    return out


def _minimise_model(w_g: Array, s: Array, a: Array, k: Array, b: Array) -> Array | None:
    """Minimise the piecewise-quadratic model of the energy by semi-smooth Newton.

    ``Φ(δ) = ½ Σ k_i max(0, s_i + a_i·δ)² + ½ δᵀ B δ − w_g·δ`` (cables pull only; their
    stretches are linear in δ), with an Armijo line search on Φ. On a segment where no
    cable changes side Φ is quadratic, so a full step that keeps the taut set is the exact
    minimiser.
    Where the Hessian of the current piece is not positive definite (too few taut cables), it
    is shifted by ``μ Aᵀ diag(k) A``.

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
        hess = b + (a.T * (k * taut)) @ a
        c, info = _dpotrf(hess)
        shifted = info != 0
        if shifted:
            # Not positive definite (too few taut cables): shift by μ K_ref. From an all-slack
            # start μ = 1, i.e. every cable counted taut, is the step that drops the platform
            # until the cables catch it; otherwise the smallest sufficient μ of 1e-9, 1e-8, …
            mu = 1.0 if j == 0 and not taut.any() else 1e-9
            for _ in range(16):
                c, info = _dpotrf(hess + mu * k_ref)
                if info == 0:
                    break
                mu *= 10.0
            else:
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


def _project_polytope(z0: Array, start: Array, g: Array, h: Array) -> Array:
    """``argmin ½‖z − z0‖²`` s.t. ``g z ≤ h`` by a primal active-set method.

    ``start`` must be (nearly) feasible. Finite termination for this strictly convex QP; the
    working set holds linearly independent active constraints.
    """
    z = start.astype(float).copy()
    scale = 1.0 + float(np.max(np.abs(h)))
    tol = 1e-12 * scale
    work: list[int] = []
    for _ in range(50 * (len(h) + 1)):
        if work:
            gw = g[work]
            q, _ = np.linalg.qr(gw.T)
            step = z0 - z
            step = step - q @ (q.T @ step)
        else:
            gw = None
            step = z0 - z
        if float(np.linalg.norm(step)) <= tol:
            if gw is None:
                return z
            lam = np.linalg.lstsq(gw.T, z0 - z, rcond=None)[0]
            j = int(np.argmin(lam))
            if lam[j] >= -tol:
                return z
            work.pop(j)
            continue
        gp = g @ step
        alpha, block = 1.0, -1
        for j in np.flatnonzero(gp > tol * 1e-3):
            if j in work:
                continue
            a_j = max(0.0, float(h[j] - g[j] @ z)) / float(gp[j])
            if a_j < alpha:
                alpha, block = a_j, int(j)
        z = z + alpha * step
        if block >= 0:
            work.append(block)
    raise ConvergenceError(
        "Cdpr.tension_distribution: the active-set projection did not terminate "
        "(degenerate constraints); report this pose"
    )

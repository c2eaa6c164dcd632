"""The two tasks of the paper: their errors and interaction matrices (§II-A, §II-C).

In the style of pink and mink, a task is an object with ``error(...)``,
``interaction_matrix(...)`` (the matrix L with ė = L v_p, v_p the platform twist (v, ω) in
F_p) and ``jacobian(a_pinv, ...)`` (J = L A⁺, from cable velocities, eq. 16 and 19), and
the task protocol (:class:`Task`) the controller uses: ``compute(estimate)`` gives the error
and the Jacobian from the tick's one :class:`~cdprfollow.control.estimate.Estimate`
(``compute_error`` and ``compute_jacobian`` give each alone), as a :class:`TaskValue`:

* :class:`DistanceTask` — T1, the distance sensors: e1 = s − s* (eq. 12), L1 from eq. (4)
  or from the sign-corrected eq. (2) with surface normals;
* :class:`CentroidDistanceTask` — T1 with a sensor lost: the distance of the usable sensors'
  centroid, one row;
* :class:`PoseTask` — T2, the camera: e2 = (ʷt_p − ʷt_p*, θu(ᵖ*R_p)) (eq. 5, 6, 17) and
  ᵖL2 = blockdiag(ʷR_p, L_θu) (eq. 7–9, corrected), with the waypoint's velocity as a
  feed-forward;
* :class:`~cdprfollow.control.tension.TensionTask` (its own module) — the third-priority
  regulation of the internal tensions;
* :func:`estimate_plane` — the local plane seen by three or more distance sensors, from which
  the full interaction matrix takes its normal when none is given.

Frames (docs/design.md §1): F_p has its origin on the platform's bottom face and z_p pointing
down along the sensor beams; the nominal upright pose has ʷR_p = diag(1, −1, −1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdprfollow.control._checks import _gain
from cdprfollow.model import spatial
from cdprfollow.errors import ModelError

if TYPE_CHECKING:
    from cdprfollow.control.estimate import Estimate

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TaskValue:
    """One task's error and Jacobian at one tick.

    Attributes:
        error: e, the task error (logged).
        jacobian: J with ė = J l̇, (k, m), per metre of cable.
        regulated: the error the law drives to zero, e − ė*/λ when the task has a
            feed-forward ė* (the waypoint's velocity for T2); ``error`` otherwise.
    """

    error: Array
    jacobian: Array
    regulated: Array


class Task(Protocol):
    """The task protocol: error and Jacobian from the tick's estimate (pink/mink style)."""

    def compute(self, estimate: Estimate) -> TaskValue:
        """The task's error and Jacobian at ``estimate``."""
        ...


class _ComputeParts:
    """``compute_error`` and ``compute_jacobian`` from ``compute`` (one evaluation each)."""

    def compute(self, estimate: Estimate) -> TaskValue:  # pragma: no cover - overridden
        raise NotImplementedError

    def compute_error(self, estimate: Estimate) -> Array:
        """The task error e at ``estimate``."""
        return self.compute(estimate).error

    def compute_jacobian(self, estimate: Estimate) -> Array:
        """The task Jacobian J (ė = J l̇) at ``estimate``."""
        return self.compute(estimate).jacobian

Model = Literal["constant", "full"]
Beam = Literal["ray", "normal"]

_COLLINEAR_RTOL = 1e-8
"""Points whose second principal extent is below this fraction of the first are collinear."""


def _unit(name: str, value: ArrayLike) -> Array:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ModelError(f"{name}: expected a finite 3-vector, got {value!r}")
    n = float(np.linalg.norm(v))
    if n == 0.0:
        raise ModelError(f"{name}: expected a non-zero 3-vector, got (0, 0, 0)")
    return v / n


def _positions(name: str, value: ArrayLike) -> Array:
    p = np.array(value, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 3:
        raise ModelError(f"{name}: expected an (n, 3) array of sensor positions O_pS_i in F_p "
                         f"(m) with n >= 3, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ModelError(f"{name}: sensor positions must be finite, got {p.tolist()}")
    return p


def _principal_extents(points: Array) -> tuple[Array, Array]:
    """Singular values and right singular vectors of the centred point cloud."""
    centred = points - points.mean(axis=0)
    _, s, vt = np.linalg.svd(centred, full_matrices=True)
    return np.concatenate((s, np.zeros(3 - s.size))), vt


def _check_not_collinear(name: str, points: Array) -> None:
    s, _ = _principal_extents(points)
    if not s[1] > _COLLINEAR_RTOL * s[0]:
        raise ModelError(f"{name}: the points are collinear (principal extents "
                         f"{s[0]:.3g}, {s[1]:.3g} m); at least three non-collinear points are "
                         f"needed to define a plane")


def estimate_plane(sensor_positions: ArrayLike, distances: ArrayLike,
                   sensor_axis: ArrayLike = (0.0, 0.0, 1.0), *,
                   beam: Beam = "ray") -> tuple[Array, float]:
    """Least-squares plane seen by the distance sensors, in F_p.

    ``beam="ray"`` (laser, the paper's eq. 1 model): sensor i hits the surface at
    ``O_pS_i + s_i n_S``; the plane is the total-least-squares fit (SVD) through those points.

    ``beam="normal"`` (ultrasonic cone reporting the nearest echo): s_i is the perpendicular
    distance from O_pS_i to the plane, ``offset − n·O_pS_i = s_i``. With the sensors in a
    common plane this is linear in the normal's in-plane components and the offset (least
    squares for n > 3, exact for n = 3); the out-of-plane component follows from |n| = 1.

    Non-finite distances (sensors without a reading) are ignored.

    Args:
        sensor_positions: O_pS_i (m), shape (n, 3), in F_p.
        distances: s_i (m), shape (n,).
        sensor_axis: beam direction n_S in F_p (any non-zero vector; normalised).
        beam: sensor model, ``"ray"`` or ``"normal"``.

    Returns:
        ``(normal, offset)``: the plane ``{x : normal·x = offset}`` in F_p, normal a unit
        vector oriented away from the sensors, into the surface (normal·n_S > 0), offset (m).

    Raises:
        ModelError: fewer than 3 finite distances, collinear points, distances no plane can
            produce (beam="normal"), or non-coplanar sensors with beam="normal".
    """
    c = _positions("estimate_plane: sensor_positions", sensor_positions)
    s = np.asarray(distances, dtype=float)
    if s.shape != (c.shape[0],):
        raise ModelError(f"estimate_plane: distances must have shape ({c.shape[0]},) (one per "
                         f"sensor), got {s.shape}")
    n_s = _unit("estimate_plane: sensor_axis", sensor_axis)
    ok = np.isfinite(s)
    if int(ok.sum()) < 3:
        raise ModelError(f"estimate_plane: at least 3 finite distances are needed, got "
                         f"{int(ok.sum())} of {s.size} ({s.tolist()})")
    c, s = c[ok], s[ok]
    if beam == "ray":
        hits = c + s[:, None] * n_s
        ext, vt = _principal_extents(hits)
        if not ext[1] > _COLLINEAR_RTOL * ext[0]:
            raise ModelError(f"estimate_plane: the hit points are collinear (principal extents "
                             f"{ext[0]:.3g}, {ext[1]:.3g} m); no plane is defined")
        normal = vt[2]
        centroid = hits.mean(axis=0)
    elif beam == "normal":
        ext, vt = _principal_extents(c)
        if not ext[1] > _COLLINEAR_RTOL * ext[0]:
            raise ModelError(f"estimate_plane: sensor_positions are collinear (principal "
                             f"extents {ext[0]:.3g}, {ext[1]:.3g} m)")
        if ext[2] > _COLLINEAR_RTOL * ext[0]:
            raise ModelError(f"estimate_plane: beam='normal' needs coplanar sensors; their "
                             f"out-of-plane extent is {ext[2]:.3g} m (pass the normals to the "
                             f"task instead)")
        e1, e2, k = vt
        centroid_c = c.mean(axis=0)
        rho = c - centroid_c
        # offset' − a (e1·ρ_i) − b (e2·ρ_i) = s_i, with n = a e1 + b e2 + γ k.
        design = np.column_stack((np.ones(s.size), -(rho @ e1), -(rho @ e2)))
        sol, *_ = np.linalg.lstsq(design, s, rcond=None)
        d_c, a, b = sol
        in_plane = a * a + b * b
        if in_plane > 1.0:
            raise ModelError(f"estimate_plane: the distance differences {np.ptp(s):.3g} m "
                             f"exceed what any plane can give over the sensor baseline "
                             f"(in-plane normal component {np.sqrt(in_plane):.3g} > 1)")
        gamma = np.sqrt(1.0 - in_plane)
        normal = a * e1 + b * e2 + gamma * k
        if normal @ n_s < 0.0:
            normal = a * e1 + b * e2 - gamma * k
        # offset = n·x for any surface point: sensor centroid plus its mean distance along n.
        return normal, float(normal @ centroid_c + d_c)
    else:
        raise ModelError(f"estimate_plane: beam must be 'ray' or 'normal', got {beam!r}")
    cos_axis = float(normal @ n_s)
    if cos_axis < 0.0:
        normal = -normal
        cos_axis = -cos_axis
    if cos_axis <= 0.0:
        raise ModelError("estimate_plane: the fitted plane contains the beam axis; the "
                         "distances are inconsistent with a surface in front of the sensors")
    return normal, float(normal @ centroid)


def nearest_echo_rays(axes: ArrayLike, normal: ArrayLike, cone: float) -> Array:
    """The ray of a cone along which a plane's nearest echo comes, for each beam axis.

    A cone of half-angle α about the unit axis b meets a plane of unit normal n (into the
    surface, n·b > 0) nearest along n itself when the angle θ between b and n is within α,
    else along the cone's edge ray in n's azimuth, ``cos α b + sin α t``, t the unit part of
    n normal to b (the cone direction closest to n). The sensors' simulation
    (:mod:`cdprfollow.sim.sensors.distance`) clamps its foot rays into the cone the same way.

    Args:
        axes: unit beam axes b, (k, 3) or (3,).
        normal: unit normal n, (3,) common to all, or (k, 3).
        cone: α (rad), in (0, π/2).

    Returns:
        (k, 3) unit rays ((3,) for one axis and one normal).
    """
    b = np.asarray(axes, dtype=float)
    n = np.asarray(normal, dtype=float)
    one = b.ndim == 1 and n.ndim == 1
    b2, n2 = np.atleast_2d(b), np.atleast_2d(n)
    cos_t = np.clip(np.sum(b2 * n2, axis=1), -1.0, 1.0)
    t = n2 - cos_t[:, None] * b2
    norm_t = np.linalg.norm(t, axis=1)
    edge = np.cos(cone) * b2 + np.sin(cone) * t / np.where(norm_t > 0.0, norm_t, 1.0)[:, None]
    inside = (np.arccos(cos_t) <= cone)[:, None]
    rays: Array = np.where(inside, np.broadcast_to(n2, edge.shape), edge)
    return rays[0] if one else rays


def distance_interaction_matrix(sensor_positions: ArrayLike, normals: ArrayLike,
                                distances: ArrayLike | None = None,
                                sensor_axis: ArrayLike = (0.0, 0.0, 1.0),
                                beam: Beam = "ray", cone: float | None = None) -> Array:
    """Interaction matrix of distance sensors facing a locally planar surface, ṡ = L v_p.

    ``beam="ray"``, the sign-corrected eq. (2) (the printed rotation term has the wrong sign,
    docs/design.md §2): with c_i = O_pS_i, n_i the surface normal at the hit point (in F_p, into
    the surface, n_i·n_S > 0), a ray along n_S from c_i to a fixed plane gives

        ṡ_i = −( n_i·v + ((s_i n_S + c_i) × n_i)·ω ) / (n_i·n_S).

    ``beam="normal"``: a sensor reporting the nearest echo measures s_i = offset − n_i·c_i
    along the normal, whose derivative is ṡ_i = −( n_i·v + (c_i × n_i)·ω ): neither the lever
    s_i n_S nor the 1/(n_i·n_S) factor appears. The matrix is the Jacobian of the sensor
    model actually running. At n_i = n_S both reduce to eq. (4).

    ``beam="normal"`` with ``cone`` = α: the nearest echo within a cone of half-angle α, which
    comes along the normal while the plane is tilted against the beam by at most α, else
    along the cone's edge ray e_i (:func:`nearest_echo_rays`). The reading is then a distance
    along the ray e_i, which turns with the platform; by the envelope theorem the reading's
    rate is that of a ray fixed in F_p along e_i, eq. (2) with e_i for n_S:

        ṡ_i = −( n_i·v + ((s_i e_i + c_i) × n_i)·ω ) / (n_i·e_i),

    which is the normal model's row where e_i = n_i. Over a 25° ramp under a level platform
    its rotation term is nearly the opposite of eq. (4)'s (the lever s_i e_i outweighs c_i):
    pitching the platform does not lift the leading beam's reading as eq. (4) assumes.

    Args:
        sensor_positions: c_i (m), shape (n, 3), in F_p.
        normals: n_i in F_p, shape (n, 3) or (3,) for one common normal; normalised here.
        distances: s_i (m), shape (n,); required for ``beam="ray"`` and for a ``cone``.
        sensor_axis: n_S in F_p.
        beam: ``"ray"`` or ``"normal"``.
        cone: α (rad) of ``beam="normal"``'s cone, in (0, π/2), or None (the nearest echo
            always along the normal). Ignored by ``beam="ray"``.

    Returns:
        L, shape (n, 6): rows (∂s_i/∂v, ∂s_i/∂ω), units 1 and m.

    Raises:
        ModelError: inconsistent shapes, a normal with n_i·n_S ≤ 0, missing/non-finite
            distances where they are needed, or a cone outside (0, π/2).
    """
    f = "distance_interaction_matrix"
    c = _positions(f"{f}: sensor_positions", sensor_positions)
    n_s = _unit(f"{f}: sensor_axis", sensor_axis)
    n = np.array(normals, dtype=float)
    if n.shape == (3,):
        n = np.tile(n, (c.shape[0], 1))
    if n.shape != c.shape or not np.all(np.isfinite(n)):
        raise ModelError(f"{f}: normals must be finite with shape (3,) or {c.shape}, got "
                         f"shape {n.shape}")
    norms = np.linalg.norm(n, axis=1)
    if not np.all(norms > 0.0):
        raise ModelError(f"{f}: normals must be non-zero vectors, got {n.tolist()}")
    n = n / norms[:, None]
    cos_axis = n @ n_s
    if not np.all(cos_axis > 0.0):
        i = int(np.argmin(cos_axis))
        raise ModelError(f"{f}: normals[{i}] = {n[i].tolist()} has n·n_S = {cos_axis[i]:.3g}; "
                         f"expected > 0 (normals in F_p, pointing away from the sensors into "
                         f"the surface — flip an outward normal)")
    if beam not in ("ray", "normal"):
        raise ModelError(f"{f}: beam must be 'ray' or 'normal', got {beam!r}")
    if beam == "normal" and cone is None:
        return -np.hstack((n, np.cross(c, n)))
    if beam == "normal" and not (isinstance(cone, (int, float)) and 0.0 < cone < np.pi / 2):
        raise ModelError(f"{f}: cone must be a half-angle in (0, π/2) rad, got {cone!r}")
    if distances is None:
        raise ModelError(f"{f}: beam={beam!r} needs the distances (the lever s_i along the "
                         f"beam)")
    s = np.asarray(distances, dtype=float)
    if s.shape != (c.shape[0],) or not np.all(np.isfinite(s)):
        raise ModelError(f"{f}: distances must be finite with shape ({c.shape[0]},), got "
                         f"{np.asarray(distances).tolist()}")
    axes = np.broadcast_to(n_s, n.shape)
    rays = axes if cone is None or beam == "ray" else nearest_echo_rays(axes, n, float(cone))
    lever = s[:, None] * rays + c
    return -np.hstack((n, np.cross(lever, n))) / np.sum(n * rays, axis=1)[:, None]


def turn_limited(regulated: ArrayLike, tilt: float, lambda1: float, max_rate: float) -> Array:
    """T1's regulated error with its turn slowed to at most ``max_rate``.

    With eq. (4)'s J1 the law makes the readings decay as ``J1 l̇ = −λ1 r`` (eq. 23): their
    mean sets the platform's height rate, their differences its turn, at about λ1 θ for a
    platform tilted by θ against the surface under it. Where λ1 θ exceeds ``max_rate``, the
    differences from the mean are scaled by ``max_rate / (λ1 θ)``: the platform turns at
    ``max_rate`` while its height decays as eq. (23) says, and eq. (23) is back once the tilt is
    below ``max_rate / λ1``.

    Args:
        regulated: r, (n,) (m).
        tilt: θ (rad), ≥ 0: the angle between the plane of the readings and the platform
            (:func:`estimate_plane`'s normal against the beam axis).
        lambda1: λ1 (1/s), > 0.
        max_rate: the largest turn rate (rad/s), > 0; ``inf``: no limit.

    Returns:
        The limited r, (n,); r itself (a copy) where λ1 θ ≤ ``max_rate``.

    Raises:
        ModelError: a negative or non-finite tilt, a gain or rate that is not > 0.
    """
    r = np.array(regulated, dtype=np.float64)
    if not (math.isfinite(tilt) and tilt >= 0.0):
        raise ModelError(f"turn_limited: tilt must be finite and >= 0 (rad), got {tilt!r}")
    lam = _gain("turn_limited", "lambda1", lambda1)
    if not max_rate > 0.0:
        raise ModelError(f"turn_limited: max_rate must be > 0 (rad/s) or inf, got {max_rate!r}")
    rate = lam * tilt
    if not rate > max_rate:
        return r
    mean = float(np.mean(r))
    return mean + (max_rate / rate) * (r - mean)


def _check_a_pinv(func: str, a_pinv: ArrayLike) -> Array:
    a = np.asarray(a_pinv, dtype=float)
    if a.ndim != 2 or a.shape[0] != 6:
        raise ModelError(f"{func}: a_pinv must be A⁺ with shape (6, m) (m cables), got "
                         f"{a.shape}")
    return a


class DistanceTask(_ComputeParts):
    """Main task T1: keep every distance reading at s* (eq. 12); interaction matrix eq. (4).

    Args:
        sensor_positions: O_pS_i (m), shape (n, 3), in F_p; n ≥ 3, not collinear.
        desired_distance: s* (m), > 0 (the paper uses 0.2 m).
        sensor_axis: beam direction n_S in F_p (the paper's (0, 0, 1): z_p, downwards).
        model: ``"constant"`` — eq. (4), the matrix at s = s* with n_T = n_S, the paper's
            choice; ``"full"`` — the sign-corrected eq. (2) at the current distances and
            normals (:func:`distance_interaction_matrix`).
        beam: sensor model the full matrix differentiates: ``"ray"`` (laser, eq. 1) or
            ``"normal"`` (ultrasonic cone reporting the nearest echo, which measures along
            the surface normal).

    The constant model's row i is ``−[n_Sᵀ, (O_pS_i × n_S)ᵀ]``, i.e. ``[0 0 −1 −y_i x_i 0]``
    for n_S = z_p: at n_T = n_S the lever ``s_i n_S`` is parallel to n_T and drops out, and so
    does any offset of the sensor along n_S, so neither s* nor the height of a sensor (its
    z in F_p) enters, and the form holds for sensors off the plane z = 0. Sign: s is measured
    along +z_p (down), so moving the platform along +z_p shortens it: ∂s_i/∂v_z = −1.
    """

    def __init__(self, sensor_positions: ArrayLike, desired_distance: float = 0.2,
                 sensor_axis: ArrayLike = (0.0, 0.0, 1.0), model: Model = "constant",
                 beam: Beam = "ray") -> None:
        c = _positions("DistanceTask: sensor_positions", sensor_positions)
        _check_not_collinear("DistanceTask: sensor_positions", c)
        s_star = float(desired_distance)
        if not (s_star > 0.0 and np.isfinite(s_star)):
            raise ModelError(f"DistanceTask: desired_distance must be finite and > 0 (m), got "
                             f"{desired_distance!r}")
        if model not in ("constant", "full"):
            raise ModelError(f"DistanceTask: model must be 'constant' or 'full', got {model!r}")
        if beam not in ("ray", "normal"):
            raise ModelError(f"DistanceTask: beam must be 'ray' or 'normal', got {beam!r}")
        self._positions = c
        self._positions.setflags(write=False)
        self._axis = _unit("DistanceTask: sensor_axis", sensor_axis)
        self._axis.setflags(write=False)
        self.desired_distance = s_star
        self.model: Model = model
        self.beam: Beam = beam
        self._constant = -np.hstack((np.tile(self._axis, (c.shape[0], 1)),
                                     np.cross(c, self._axis)))
        self._constant.setflags(write=False)

    @property
    def sensor_positions(self) -> Array:
        """O_pS_i (m), shape (n, 3), read-only."""
        return self._positions

    @property
    def sensor_axis(self) -> Array:
        """Unit beam direction n_S in F_p, read-only."""
        return self._axis

    @property
    def n_sensors(self) -> int:
        """Number of distance sensors n (rows of e1 and L1)."""
        return int(self._positions.shape[0])

    def _distances(self, distances: ArrayLike) -> Array:
        s = np.asarray(distances, dtype=float)
        if s.shape != (self.n_sensors,):
            raise ModelError(f"DistanceTask: distances must have shape ({self.n_sensors},), "
                             f"got {s.shape}")
        if not np.all(np.isfinite(s)):
            bad = [i for i, x in enumerate(s.tolist()) if not np.isfinite(x)]
            raise ModelError(f"DistanceTask: distances must be finite, sensors {bad} read "
                             f"{[s[i] for i in bad]} (hold the last reading or wait)")
        return s

    def error(self, distances: ArrayLike) -> Array:
        """e1 = s − s* (m), eq. (12), shape (n,)."""
        return self._distances(distances) - self.desired_distance

    def interaction_matrix(self, distances: ArrayLike | None = None,
                           normals: ArrayLike | None = None) -> Array:
        """ᵖL1 (n × 6) with ṡ = L1 v_p, v_p = (v, ω) in F_p, eq. (3).

        Args:
            distances: current s_i (m). Ignored by the constant model; the full model needs
                them for the ray lever and to estimate the normal.
            normals: surface normals in F_p, (n, 3) or (3,), into the surface. Ignored by the
                constant model; for the full model, when None, one common normal is estimated
                from the distances with :func:`estimate_plane` (same beam model).

        Returns:
            L1, shape (n, 6), a new array.
        """
        if self.model == "constant":
            return self._constant.copy()
        if normals is None:
            if distances is None:
                raise ModelError("DistanceTask: the full model needs distances or normals")
            normals, _ = estimate_plane(self._positions, self._distances(distances), self._axis,
                                        beam=self.beam)
        s = None if distances is None else self._distances(distances)
        return distance_interaction_matrix(self._positions, normals, s, self._axis, self.beam)

    def jacobian(self, a_pinv: ArrayLike, distances: ArrayLike | None = None,
                 normals: ArrayLike | None = None) -> Array:
        """J1 = L1 A⁺ (n × m), eq. (16): ė1 = J1 l̇.

        Args:
            a_pinv: A⁺ (6 × m), the pseudo-inverse of the forward Jacobian of eq. (14).
            distances: see :meth:`interaction_matrix`.
            normals: see :meth:`interaction_matrix`.
        """
        a = _check_a_pinv("DistanceTask.jacobian", a_pinv)
        return self.interaction_matrix(distances, normals) @ a

    def compute(self, estimate: Estimate) -> TaskValue:
        """e1 (eq. 12) and J1 = L1 Â⁺ (eq. 16) at the tick's distances and Â⁺.

        The full model takes its normal from the plane the distances give
        (:func:`estimate_plane`, same beam model); distances no plane can produce (a crease in
        the cone) fall back on the constant eq. (4) for this tick.

        Raises:
            ModelError: a distance reading is not finite.
        """
        s = estimate.distances
        if s.shape != (self.n_sensors,) or not np.isfinite(s).all():
            s = self._distances(s)  # raises the ModelError that says which
        e1 = s - self.desired_distance
        l1: Array = self._constant
        if self.model == "full":
            try:
                l1 = self.interaction_matrix(estimate.distances)
            except ModelError:
                pass
        return TaskValue(e1, l1 @ estimate.a_pinv, e1)


class CentroidDistanceTask(_ComputeParts):
    """T1 with a sensor lost: keep the distance of the usable sensors' centroid at s*.

    One row: the mean of the usable sensors' errors and of their rows of the constant eq. (4)
    (the orientation is then held by task 2). Used by the controller in phase ``"degraded"``.

    Args:
        task: the full-row distance task whose sensors and s* it uses.
    """

    def __init__(self, task: DistanceTask) -> None:
        self.task = task

    def compute(self, estimate: Estimate) -> TaskValue:
        """e = mean of the usable errors (m), J = mean of their constant rows times Â⁺."""
        usable = estimate.usable
        l1 = self.task._constant[usable].mean(axis=0, keepdims=True)
        e1 = np.array([np.mean(self.task.error(estimate.distances)[usable])])
        return TaskValue(e1, l1 @ estimate.a_pinv, e1)


def _pose(func: str, name: str, value: ArrayLike) -> Array:
    return spatial.check_pose(f"{func}: {name}", value)


class PoseTask(_ComputeParts):
    """Secondary task T2: PBVS on the camera's platform pose, eq. (5), (6), (17).

    e2 = (ʷt_p − ʷt_p*, θu) with θu of ᵖ*R_p = (ʷR_p*)ᵀ ʷR_p, and

        ᵖL2 = blockdiag(ʷR_p, L_θu),  L_θu = spatial.l_theta_u(θu),

    for v_p = (v, ω) in F_p. This replaces eq. (7)–(9) with L_ω ≈ I, which is
    blockdiag(ʷR_p, ʷR_p): L_ω ≈ I holds for a rotation error expressed in F_w, not for θu
    of ᵖ*R_p, and with z_p down (ʷR_p ≈ diag(1, −1, −1)) it flips the sign of the yaw
    feedback (docs/design.md §2).

    Args:
        feedforward_gain: λ2 (1/s) of a waypoint-velocity feed-forward in :meth:`compute`:
            on the path, the regulated error is ``e2 − (v*, 0)/λ2`` (v* the waypoint's
            velocity), which removes the v*/λ2 lag of the position; None: no feed-forward.
    """

    def __init__(self, feedforward_gain: float | None = None) -> None:
        if feedforward_gain is not None and not (feedforward_gain > 0.0
                                                 and np.isfinite(feedforward_gain)):
            raise ModelError(f"PoseTask: feedforward_gain must be finite and > 0 (1/s) or "
                             f"None, got {feedforward_gain!r}")
        self.feedforward_gain = feedforward_gain

    def compute(self, estimate: Estimate) -> TaskValue:
        """e2 (eq. 17) and J2 = ᵖL2 Â⁺ (eq. 19) against the tick's waypoint; on the path,
        with the feed-forward in ``regulated``."""
        e2, j2 = self.evaluate(estimate.a_pinv, estimate.pose, estimate.desired_pose,
                               check=False)
        regulated = e2
        if self.feedforward_gain is not None and estimate.phase == "path":
            regulated = e2.copy()
            regulated[:3] -= estimate.waypoint.velocity / self.feedforward_gain
        return TaskValue(e2, j2, regulated)

    def error(self, pose: ArrayLike, desired_pose: ArrayLike) -> Array:
        """e2 = s_v − s_v* (eq. 17), shape (6,): position error (m) then θu (rad).

        Args:
            pose: ʷT_p, the platform pose as the camera estimates it.
            desired_pose: ʷT_p*, the current waypoint.
        """
        t = _pose("PoseTask.error", "pose", pose)
        td = _pose("PoseTask.error", "desired_pose", desired_pose)
        theta_u = spatial.so3_log(td[:3, :3].T @ t[:3, :3])
        return np.concatenate((t[:3, 3] - td[:3, 3], theta_u))

    def interaction_matrix(self, pose: ArrayLike, desired_pose: ArrayLike) -> Array:
        """ᵖL2 = blockdiag(ʷR_p, L_θu) (6 × 6), ė2 = ᵖL2 v_p for a fixed desired pose."""
        t = _pose("PoseTask.interaction_matrix", "pose", pose)
        td = _pose("PoseTask.interaction_matrix", "desired_pose", desired_pose)
        theta_u = spatial.so3_log(td[:3, :3].T @ t[:3, :3])
        out = np.zeros((6, 6))
        out[:3, :3] = t[:3, :3]
        out[3:, 3:] = spatial.l_theta_u(theta_u)
        return out

    def jacobian(self, a_pinv: ArrayLike, pose: ArrayLike, desired_pose: ArrayLike) -> Array:
        """J2 = ᵖL2 A⁺ (6 × m), eq. (19): ė2 = J2 l̇."""
        a = _check_a_pinv("PoseTask.jacobian", a_pinv)
        return self.interaction_matrix(pose, desired_pose) @ a

    def evaluate(self, a_pinv: ArrayLike, pose: ArrayLike, desired_pose: ArrayLike, *,
                 check: bool = True) -> tuple[Array, Array]:
        """``(e2, J2)`` in one pass (one θu): what a control loop needs.

        Equal to ``(error(pose, desired_pose), jacobian(a_pinv, pose, desired_pose))``.
        ``check=False`` skips the input validation, for a caller that builds its poses and
        A⁺ itself (the controller's hot path).
        """
        if check:
            a = _check_a_pinv("PoseTask.evaluate", a_pinv)
            t = _pose("PoseTask.evaluate", "pose", pose)
            td = _pose("PoseTask.evaluate", "desired_pose", desired_pose)
        else:
            a, t, td = np.asarray(a_pinv), np.asarray(pose), np.asarray(desired_pose)
        theta_u = spatial.so3_log(td[:3, :3].T @ t[:3, :3])
        e2 = np.concatenate((t[:3, 3] - td[:3, 3], theta_u))
        j2 = np.empty((6, a.shape[1]))
        j2[:3] = t[:3, :3] @ a[:3]
        j2[3:] = spatial.l_theta_u(theta_u) @ a[3:]
        return e2, j2

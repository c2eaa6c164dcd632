"""Preview from the leading sensor: a local surface model, its interaction matrix and ė1*.

The platform's relative motion is known precisely from the winch encoders (forward kinematics
of the measured lengths, corrected for the cables' stretch under the measured tensions), so
every distance reading places a point of the surface in one encoder-tied frame F_e (≈ F_w):
``q = O_e S_i + s_i b``, with b the beam axis z_p in F_e. What the leading beam has read tells
what the trailing beams will meet; what a beam read a moment ago tells the slope it is on.

The law ``gpm-preview`` (docs/design.md §2) with ``map_interaction = False`` (and wherever the
map's interaction matrix below cannot be used) is eq. (24) with a feed-forward in the main task:
``J1 l̇ = −λ1 e1 + ė1*``, passed to the law as the regulated error ``e1 − ė1*/λ1``. The
constant eq. (4) predicts that a motion of the platform parallel to itself (the part of the
path the secondary task realises in ker J1) leaves the readings unchanged; for the
nearest-echo (normal) beam the true change is −n_i·v∥, n_i the surface normal under the beam,
into the surface. The feed-forward supplies that difference:

    ė1*_i = (n_i − z_p)·v∥ = v_h (g_i − β) / √(1 + g_i²)                          (preview)

in the path's vertical plane: g_i = dh/du the slope of the surface under beam i along the
path's horizontal direction d (u the along-path coordinate), β the slope of the platform's
plane (z_p ∝ (β d, −1), from the encoders' orientation), v_h the planned horizontal speed.
g_i is a weighted linear fit of the map's heights on u around the beam's footprint, one
intercept per sensor that contributed points (their calibration offsets differ; a common
slope). On a plane the platform is parallel to the feed-forward is zero; over a ramp it is
the ramp's rate (tests/control/test_preview.py). Where the surface is tilted against the
platform by more than the ultrasonic cone's half-angle α (``echo_cone``), the nearest echo
comes along the cone's edge ray, at incidence γ = |atan g_i − atan β| − α, and the reading
changes 1/cos γ faster than the normal distance: ė1*_i is divided by cos γ.

The feed-forward above corrects eq. (4) for the path's motion only. With ``map_interaction``
(the default) the law uses instead the interaction matrix of the surface the map gives under
each beam: the normal n_i of the local line (:func:`beam_normals`) and, past the cone's
half-angle, the edge ray e_i of the nearest echo (the rows of
:func:`~cdprfollow.control.tasks.distance_interaction_matrix` with ``cone``). Over a 25° ramp
under a level platform that row's rotation term has the opposite sign of eq. (4)'s: the lever
s_i e_i outweighs the sensor's offset, so pitching the platform onto the ramp does not lift
the leading beam's reading, and a law built on eq. (4) delivers about a third of the rise it
commands. The law itself is kept (eq. 24 on eq. (4)'s J1, its null space and secondary term
unchanged); its regulated error is the one for which the map's J1 decays as eq. (23) says,
``J1 l̇ = −λ1 e1`` (:func:`~cdprfollow.control.laws.regulated_error_for`). That includes the
path's own motion: no separate ė1*. Eq. (24) built on the map's J1 directly stalls on the
ramp instead: its null space then ties the path's progress to a rise of the platform, and
T2's height error brakes the progress (measured: the platform stopped at the crease).

The same law builds Â (eq. 14) at the encoders' pose instead of the camera's
(:func:`encoder_estimate`): with the camera's biased pose the path's lateral motion is not in
the true null space of T1 and leaks into the distances (docs/studies.md, "Following while
moving: routes").

The leading beam has no preview but its own newest readings. With ``adaptive_window`` its
slope is fitted with the short window ``change_window`` only where its newest readings leave
the long window's line by more than their noise (:func:`slope_change`: a slope that jumps at a
crease, not one that drifts on a curve), until the footprint is ``change_hold`` long windows
past the detected change point, that is until the long window has filled on the new slope.

Pure functions (:func:`local_slope`, :func:`slope_change`, :func:`feedforward_rates`) carry
the mathematics (:func:`change_detected` the slope-change test);
:class:`PreviewModel` holds the map and is what the controller calls, once per tick.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cdprfollow.control.estimate import Estimate, build_estimate
from cdprfollow.control.tasks import nearest_echo_rays
from cdprfollow.errors import CdprFollowError, ModelError
from cdprfollow.model.cdpr import Cdpr

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PreviewConfig:
    """Parameters of the local surface model.

    Attributes:
        window: σ (m) of the Gaussian weight along the path in the slope fit.
        reach: points farther than this along the path (m) are not used.
        across: points farther than this across the path (m) are not used.
        capacity: number of surface points kept (the oldest are dropped).
        min_spread: the fit needs its points spread over at least this along the path (m).
        absolute_tilt: the platform's slope β from the forward kinematics' orientation as
            it is (True), or from its increments since the start, the platform being taken
            parallel to the surface it starts on (False).
        encoder_jacobian: Â built at the encoders' pose (:func:`encoder_estimate`).
        degree: 1, a local line (slope); 2, a local parabola (slope and curvature), whose
            slope is taken ``lookahead`` (m) ahead of the footprint.
        lookahead: see ``degree``.
        leading_degree: ``degree`` of the fit under the leading beam (the footprint farthest
            along the path), which no other beam has previewed; None: ``degree``.
        leading_window: ``window`` (m) of the fit under the leading beam; None: ``window``
            (docs/studies.md measures 2.5–5 mm: a lower peak at the crease, a larger tilt
            deviation on a curved surface).
        adaptive_window: fit the leading beam with ``change_window`` only while a change of
            its slope is detected (:func:`slope_change`) and held (``change_hold``); the long
            window (``leading_window``, else ``window``) otherwise. On by default: a lower
            peak at a crease, the same tilt on a curve (docs/studies.md, "Following while
            moving: routes").
        change_window: the short window σ (m) of ``adaptive_window``.
        change_fit: what the leading beam's slope is while a change is held: ``"short"``, a
            line with ``change_window``; ``"hinge"``, a line with the long window that bends
            at the detected change point (its slope after the bend; ``change_window`` until
            two readings lie past the bend).
        change_readings: m, how many of the leading beam's newest readings must leave the
            long window's line (fitted on its older readings) together, on the same side.
        change_sigmas: k, by how many standard deviations of their sum (from
            ``reading_std`` and the fit's own uncertainty): a Gaussian false alarm has a
            probability below 2 Q(k), 6e-5 at k = 4 (docs/studies.md measures 3, 4 and 4.5).
        change_single_sigmas: k1, or None: the newest reading alone also detects a change
            when its residual passes k1 σ (its own noise and the line's), whatever the
            m-reading test says: one reading earlier where the evidence is strong.
        reading_std: σ (m) of one distance reading the detector assumes: the sensors'
            resolution, 0.2 mm (paper §II-A.1); the calibration offset cancels in the fit.
        change_hold: the short window is kept until the footprint is this many long windows
            along the path past the detected change point.
        echo_cone: α (rad), the half-angle of the beams' cone, or None. With α, the
            feed-forward takes the reading for the nearest echo in the cone
            (:func:`feedforward_rates`): along the cone's edge ray where the surface is
            tilted against the platform by more than α (over a 25° ramp it changes 1.07 times
            faster than the normal distance does). 4°: the ultrasonic beam the scenarios
            assume (``sensors.cone_half_angle_deg``); None: the normal distance (γ = 0).
        map_interaction: the main task's rates from the interaction matrix of the surface
            the map gives under each beam (:meth:`PreviewModel.normals`,
            :func:`~cdprfollow.control.tasks.distance_interaction_matrix` with the cone),
            made exact through the law (:func:`~cdprfollow.control.laws.regulated_error_for`)
            instead of eq. (4) plus the feed-forward ė1*. On by default: the leading beam's
            peak at a crease halves (docs/studies.md, "Following while moving: routes").
        map_damping: μ/λ1 of ``map_interaction``'s damped solve
            (:func:`~cdprfollow.control.laws.regulated_error_for`, μ = ``map_damping`` λ1),
            or None: :func:`map_damping_for` the beam model. Where eq. (4) holds, J M's
            singular values are λ1; in directions where the map's J1 needs a motion about
            three or more times larger than eq. (4) says for the same rate (singular values
            ≲ μ), the regulated error stays near eq. (4)'s with the feed-forward. 0: exact.
        echo_points: the trailing beams' slopes from a second map whose points are placed
            on the ray of their nearest echo (:func:`~cdprfollow.control.tasks.nearest_echo_rays`
            under the local line the beam's slope gave at the tick before), each beam's fit
            centred on its own echo point; the leading beam keeps the points along its axis,
            whose heights are its readings' own sequence (what its change detector tests).
            Needs ``echo_cone``. On by default: over the cylinder the mean-of-beams RMS
            deviation falls from 0.5 to 0.2 mm, at a crease the trailing beams meet the ramp
            where it is (docs/studies.md, "Following while moving: routes").
        echo_replace: with ``echo_points``, how many of a beam's previous readings are placed
            again, on the ray of their nearest echo under the beam's newest slope, each time
            it gives a new reading. A reading is placed with the slope of the tick before it,
            which lags a crease by a reading or two: the leading beam's first readings on a
            ramp went on its axis, 13 mm before the ramp, and the trailing beams, which fit on
            those points, met the ramp early (1–2.5 mm too far off the floor on `cogiro`).
            0: each reading placed once.
    """

    window: float = 0.008
    reach: float = 0.03
    across: float = 0.1
    capacity: int = 600
    min_spread: float = 0.004
    absolute_tilt: bool = True
    degree: int = 1
    lookahead: float = 0.0
    encoder_jacobian: bool = True
    leading_degree: int | None = None
    leading_window: float | None = None
    adaptive_window: bool = True
    change_window: float = 0.0025
    change_fit: str = "short"
    change_readings: int = 2
    change_sigmas: float = 4.0
    change_single_sigmas: float | None = None
    reading_std: float = 0.2e-3
    change_hold: float = 2.0
    echo_cone: float | None = math.radians(4.0)
    map_interaction: bool = True
    map_damping: float | None = None
    echo_points: bool = True
    echo_replace: int = 2

    def __post_init__(self) -> None:
        for name in ("window", "reach", "across", "min_spread", "change_window",
                     "change_sigmas", "reading_std", "change_hold"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ModelError(f"PreviewConfig.{name}: expected a finite number > 0, "
                                 f"got {v!r}")
        for name in ("change_single_sigmas", "leading_window"):  # optional
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)
                                      and v > 0.0):
                raise ModelError(f"PreviewConfig.{name}: expected None or a finite number > 0, "
                                 f"got {v!r}")
        md = self.map_damping
        if md is not None and not (isinstance(md, (int, float)) and math.isfinite(md)
                                   and md >= 0.0):
            raise ModelError(f"PreviewConfig.map_damping: expected None or a finite number "
                             f">= 0, got {md!r}")
        ec = self.echo_cone
        if ec is not None and not (isinstance(ec, (int, float)) and 0.0 < ec < math.pi / 2):
            raise ModelError(f"PreviewConfig.echo_cone: expected None or a half-angle in "
                             f"(0, π/2) rad, got {ec!r}")
        if self.leading_degree not in (None, 1, 2):
            raise ModelError(f"PreviewConfig.leading_degree: expected None, 1 or 2, got "
                             f"{self.leading_degree!r}")
        if self.degree not in (1, 2) or not math.isfinite(self.lookahead):
            raise ModelError(f"PreviewConfig.degree: expected 1 or 2 (with a finite "
                             f"lookahead, m), got {self.degree!r}, {self.lookahead!r}")
        if self.change_fit not in ("short", "hinge"):
            raise ModelError(f"PreviewConfig.change_fit: expected 'short' or 'hinge', got "
                             f"{self.change_fit!r}")
        if not (isinstance(self.change_readings, int) and self.change_readings >= 1):
            raise ModelError(f"PreviewConfig.change_readings: expected an integer >= 1, got "
                             f"{self.change_readings!r}")
        if not (isinstance(self.echo_replace, int) and self.echo_replace >= 0):
            raise ModelError(f"PreviewConfig.echo_replace: expected an integer >= 0, got "
                             f"{self.echo_replace!r}")
        if not (isinstance(self.capacity, int) and self.capacity >= 8):
            raise ModelError(f"PreviewConfig.capacity: expected an integer >= 8, got "
                             f"{self.capacity!r}")


MAP_DAMPING = {"normal": 0.35, "ray": 1.0}
"""μ/λ1 of the map's damped solve by beam model (``PreviewConfig.map_damping`` None), chosen
from measurements on the default scene and ``cogiro`` (docs/studies.md, "The readings' rates
through the map's interaction matrix"). Nearest echo in a cone: exact and 0.35 differ little;
0.35 keeps the regulated error from one-tick spikes (−180 mm for a 3.5 mm error, seed 0,
before the echo points) and takes ``cogiro``'s worst reconvergence over seeds 0–9 from 2.2 to
1.9 s. Laser: exact, a cable goes slack after the crease on each of seeds 0–3, at 0.35 on 2 of
6 seeds, at 1.0 on none (lowest 1.9 N over seeds 0–9)."""


def map_damping_for(beam: str, config: PreviewConfig) -> float:
    """``config.map_damping``, or :data:`MAP_DAMPING` of ``beam`` when it is None."""
    return MAP_DAMPING[beam] if config.map_damping is None else float(config.map_damping)


def local_slope(points: Array, sources: Array, center: Array, direction: Array,
                config: PreviewConfig = PreviewConfig(),
                hinge: float | None = None) -> float | None:
    """The surface's slope dh/du at ``center`` along ``direction``, from map points.

    Weighted least squares of ``z = a_j + g u`` (``config.degree`` 2: ``+ c u²``, the
    slope then taken at ``u = config.lookahead``) over the points within ``config.reach``
    along and ``config.across`` across the path, u = (p − center)_xy·d, weights
    exp(−u²/2σ²), σ = ``config.window``; one intercept a_j per source j (a sensor's
    calibration offset shifts all its heights alike), g common. With ``hinge`` (degree 1),
    ``+ Δg max(0, u − hinge)``: a line that bends at u = hinge (a detected slope change),
    whose slope g + Δg after the bend is returned.

    Args:
        points: surface points in F_e (m), (k, 3).
        sources: which sensor gave each point, (k,) integers.
        center: where the slope is wanted (m), (3,) (only x, y are used).
        direction: the path's horizontal unit direction, (2,).
        config: the fit's window.
        hinge: u (m) of the bend, ≤ 0 (behind ``center``); None: no bend.

    Returns:
        g (m/m), or None when the points within reach do not determine it (fewer than
        three, spread over less than ``config.min_spread`` along the path, or a rank-deficient
        fit; with ``hinge``, fewer than two points after the bend).
    """
    if points.shape[0] < 3:
        return None
    rel = points[:, :2] - center[:2]
    u = rel @ direction
    w_across = np.abs(rel @ np.array([-direction[1], direction[0]]))
    sel = (np.abs(u) <= config.reach) & (w_across <= config.across)
    if int(sel.sum()) < 3:
        return None
    u, z, src = u[sel], points[sel, 2], sources[sel]
    if float(np.ptp(u)) < config.min_spread:
        return None
    w = np.exp(-0.5 * (u / config.window) ** 2)
    # one intercept per source: centre the columns and z per source (weighted), then solve
    # the weighted least squares of the common slope (and curvature) terms
    cols = [u] if config.degree == 1 else [u, u * u]
    if hinge is not None and config.degree == 1:
        if int(np.count_nonzero(u > hinge)) < 2:  # one reading past the bend: its noise alone
            return None
        cols.append(np.maximum(u - hinge, 0.0))
    design = np.column_stack(cols)
    zc = z.copy()
    for j in np.unique(src):
        k = src == j
        sw = float(w[k].sum())
        if not sw > 0.0:
            continue
        design[k] -= (w[k] @ design[k]) / sw
        zc[k] -= float(w[k] @ z[k]) / sw
    sq = np.sqrt(w)[:, None]
    coef, _, rank, _ = np.linalg.lstsq(sq * design, sq[:, 0] * zc, rcond=None)
    if rank < design.shape[1]:
        return None
    if config.degree == 1:
        return float(coef[0] + (coef[1] if len(cols) == 2 else 0.0))
    return float(coef[0] + 2.0 * coef[1] * config.lookahead)


def slope_change(u: Array, z: Array, window: float, reading_std: float, readings: int = 2,
                 min_spread: float = 0.004) -> float | None:
    """How far one sensor's newest readings leave the line of its older ones, in σ.

    A weighted line ``z = a + g u`` (weights exp(−u²/2σ²), σ = ``window``) is fitted to all
    but the newest m = ``readings`` points and predicts them, ``ℓ_jᵀ z_old`` at u_j (ℓ_j the
    fit's linear weights). The statistic is the sum of the m residuals r_j divided by its
    standard deviation, ``reading_std · √(m + ‖Σ_j ℓ_j‖²)`` (the readings' own noise plus the
    line's), when all m residuals share a sign, else 0. Beyond ±k: the newest readings have
    left the line together, on one side, by more than k of their σ — a slope that has jumped
    (a crease), not one that drifts (a curve bends the line by a fraction of a reading's noise
    over the fit's window), nor two outliers of opposite signs (a high reading tilts the next
    fit's line up at its front, so that consecutive residuals alternate).

    Args:
        u: along-path coordinates (m), (k,), oldest first; the window is centred at u = 0.
        z: heights (m), (k,), one sensor's (one calibration offset).
        window: σ (m) of the line's weights.
        reading_std: σ (m) of one reading.
        readings: m.
        min_spread: the older points must spread over at least this along the path (m).

    Returns:
        the signed statistic, or None when the older points do not determine a line (fewer
        than three, or spread over less than ``min_spread``).
    """
    u = np.asarray(u, dtype=float)
    z = np.asarray(z, dtype=float)
    m = int(readings)
    if u.shape[0] < m + 3:
        return None
    uo, zo, un, zn = u[:-m], z[:-m], u[-m:], z[-m:]
    if float(np.ptp(uo)) < min_spread:
        return None
    w = np.exp(-0.5 * (uo / window) ** 2)
    x = np.column_stack((np.ones_like(uo), uo))
    normal = x.T @ (w[:, None] * x)
    if np.linalg.matrix_rank(normal) < 2:
        return None
    xn = np.column_stack((np.ones_like(un), un))
    lin = (w[:, None] * x) @ np.linalg.solve(normal, xn.T)      # (k − m, m): ℓ_j columns
    resid = zn - zo @ lin
    if not (np.all(resid > 0.0) or np.all(resid < 0.0)):
        return 0.0
    total = lin.sum(axis=1)
    return float(resid.sum() / (reading_std * np.sqrt(m + total @ total)))


def change_detected(u: Array, z: Array, window: float,
                    config: PreviewConfig = PreviewConfig()) -> int:
    """Whether one sensor's newest readings have left the line of its older ones.

    :func:`slope_change` on the newest m = ``config.change_readings`` readings beyond
    k = ``config.change_sigmas``; else, with ``config.change_single_sigmas`` = k1, on the
    newest reading alone beyond k1 (a kink met well before the next reading: its first
    reading past is already far off the line, one reading sooner than the m-reading test).

    Args:
        u: along-path coordinates (m), (k,), oldest first (see :func:`slope_change`).
        z: heights (m), (k,), one sensor's.
        window: σ (m) of the line's weights.
        config: the test's parameters (``reading_std``, ``min_spread`` too).

    Returns:
        how many of the newest readings left the line (m, or 1 by the single-reading test),
        0 when no change is detected.
    """
    m = config.change_readings
    stat = slope_change(u, z, window, config.reading_std, m, config.min_spread)
    if stat is not None and abs(stat) > config.change_sigmas:
        return m
    k1 = config.change_single_sigmas
    if k1 is None or m == 1:
        return 0
    one = slope_change(u, z, window, config.reading_std, 1, config.min_spread)
    return 1 if one is not None and abs(one) > k1 else 0


def feedforward_rates(slopes: Array, speed: float, platform_slope: float,
                      cone: float | None = None) -> Array:
    """ė1*_i = (n_i − z_p)·v∥ (m/s) for each beam (module docstring).

    In the vertical plane of the path, the surface under beam i has slope g_i, the platform's
    plane slope β (z_p ∝ (β d, −1)); the platform moves parallel to itself (the part of the
    path the secondary task can realise in ker J1) with horizontal progress v_h, so
    ``n_i·v∥ = v_h (g_i − β) / √(1 + g_i²)``: zero on a plane the platform is parallel to,
    ``v_h sin α`` for a level platform over a ramp of angle α.

    Args:
        slopes: g_i (m/m), (n,); NaN: no slope known, that beam gets no feed-forward.
        speed: v_h, the planned horizontal speed along the path's direction (m/s).
        platform_slope: β (m/m).
        cone: α (rad), the beams' cone half-angle, or None. The nearest echo comes along the
            normal while the surface's tilt against the platform, |atan g − atan β|, is
            within α; beyond, along the cone's edge ray at incidence γ = that tilt − α on
            the surface, and the reading, a distance along that ray, changes 1/cos γ faster:
            ``n·v∥ / cos γ`` (γ at most 60°, a factor of 2 at most). None: γ = 0.

    Returns:
        (n,) rates (m/s), 0 where the slope is NaN.
    """
    g = np.asarray(slopes, dtype=float)
    out = speed * (g - platform_slope) / np.sqrt(1.0 + g * g)
    if cone is not None:
        gamma = np.clip(np.abs(np.arctan(g) - math.atan(platform_slope)) - cone, 0.0,
                        math.pi / 3)
        out = out / np.cos(np.nan_to_num(gamma))
    return np.where(np.isfinite(g), out, 0.0)


def _line_normal(slope: float, direction: Array) -> Array:
    """The unit normal, into the surface (downwards), of the line of slope g along the
    horizontal ``direction``: (g d, −1)/√(1 + g²), F_e."""
    return np.array([slope * direction[0], slope * direction[1], -1.0]) / math.sqrt(
        1.0 + slope * slope)


def beam_normals(slopes: Array, direction: Array, rotation: Array) -> Array:
    """n_i in F_p, into the surface, of the local lines of slope g_i along ``direction``.

    In the path's vertical plane the surface of slope g has the normal (g d, −1)/√(1 + g²)
    (into it, downwards); across the path the surface is taken as tilted as the platform is
    (the map measures slopes along the path only), so n_i is z_p turned in that plane from
    the platform's slope β to g_i. A NaN slope gives z_p itself, eq. (4)'s row.

    Args:
        slopes: g_i (m/m), (n,).
        direction: the path's horizontal unit direction in F_e, (2,).
        rotation: ᵉR_p, (3, 3).

    Returns:
        (n, 3) unit normals in F_p.
    """
    zp = rotation[:, 2]
    d3 = np.array([direction[0], direction[1], 0.0])
    across_axis = np.array([-direction[1], direction[0], 0.0])
    across = float(zp @ across_axis)
    in_plane = float(np.linalg.norm(zp - across * across_axis))
    g = np.asarray(slopes, dtype=float)
    known = np.isfinite(g)
    gk = np.where(known, g, 0.0)
    world = (across * across_axis[None, :] + in_plane
             * (gk[:, None] * d3[None, :] - np.array([0.0, 0.0, 1.0])) /
             np.sqrt(1.0 + gk * gk)[:, None])
    out: Array = np.where(known[:, None], world @ rotation, np.array([0.0, 0.0, 1.0]))
    return out


def platform_slope(beam_axis: Array, direction: Array) -> float:
    """β, the slope along ``direction`` of the plane normal to ``beam_axis`` (z_p, pointing
    down): z_p ∝ (β d, −1)."""
    return float(-(beam_axis[:2] @ direction) / beam_axis[2])


class PreviewModel:
    """The map of the surface in F_e and the feed-forward of ė1, one call per tick.

    Args:
        robot: the nominal robot (forward kinematics of the winch lengths).
        sensor_positions: O_pS_i (m), (n, 3), nominal, in F_p; beams along z_p.
        config: the fit's parameters.
    """

    def __init__(self, robot: Cdpr, sensor_positions: Array,
                 config: PreviewConfig = PreviewConfig()) -> None:
        self.robot = robot
        self.sensor_positions = np.asarray(sensor_positions, dtype=float)
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget the map, the encoder pose and the last stamps."""
        n = self.sensor_positions.shape[0]
        self.points = np.zeros((0, 3))
        """Surface points in F_e (m), oldest first."""
        self.sources = np.zeros(0, dtype=int)
        """The sensor (0-based) that gave each point."""
        self.echo_points = np.zeros((0, 3))
        """The same readings placed on their nearest echo's ray (``echo_points``), F_e (m)."""
        self._origins = np.zeros((0, 3))  # each point's sensor origin, beam axis, reading
        self._axes = np.zeros((0, 3))
        self._readings = np.zeros(0)
        self.last_slopes: Array | None = None
        """g_i of the last :meth:`feedforward` (NaN where unknown), None without motion."""
        self._direction = np.zeros(2)
        self.pose: Array | None = None
        """ᵉT_p, the forward kinematics of the winch lengths at the last tick."""
        self._previous: tuple[float, Array] | None = None
        self._stamps = np.full(n, -np.inf)
        self.rates = np.zeros(n)
        """The last feed-forward ė1* (m/s)."""
        self._reference: tuple[float, float] | None = None
        self._change: tuple[int, Array] | None = None
        """(leading beam, x, y in F_e of the detected slope change: midway between the last
        reading on the old slope and the first on the new one)."""
        self.adapting = False
        """Whether the last :meth:`slopes` took the leading beam's slope as changed (fitted
        with ``change_window``, or with the bent line of ``change_fit = "hinge"``)."""

    def encoder_pose(self, lengths: Array, tensions: Array | None, guess: Array) -> Array:
        """ᵉT_p of the winch lengths, stretched by the measured tensions (l = L0 (1 + t/EA))."""
        l0 = np.asarray(lengths, dtype=float)
        if tensions is not None and np.isfinite(tensions).all():
            l0 = l0 * (1.0 + np.maximum(tensions, 0.0) / self.robot.stiffness)
        return self.robot.forward_kinematics(l0, guess, tol=1e-9)

    def observe(self, t: float, distances: Array, usable: Array, stamps: Array | None,
                lengths: Array | None, tensions: Array | None, guess: Array,
                record: bool = True) -> None:
        """Update the encoder pose; with ``record``, add the tick's new readings to the map.

        The controller records on the path only: while the platform turns in place above the
        start (hold), its beams move across the surface with the rotation, not along it.

        A reading is new when its stamp is later than the last one added (every usable
        reading when there are no stamps). Its point uses the encoder pose interpolated to the
        reading's stamp between the last two ticks (translation; the rotation of the tick).
        Its echo point (``echo_points``) uses its beam's slope of the last tick, and the beam's
        last ``echo_replace`` echo points are placed again with it. Without encoder lengths
        nothing is added.
        """
        if lengths is None or not np.isfinite(lengths).all():
            return
        try:
            pose = self.encoder_pose(lengths, tensions,
                                     self.pose if self.pose is not None else guess)
        except CdprFollowError:
            return
        self.pose = pose
        st = np.full(distances.shape, t) if stamps is None else np.asarray(stamps, dtype=float)
        new = usable & np.isfinite(distances) & np.isfinite(st) & (
            (st > self._stamps) if stamps is not None else True)
        prev = self._previous
        self._previous = (t, pose[:3, 3].copy())
        if not record or not new.any():
            return
        idx = np.flatnonzero(new)
        origin = np.repeat(pose[None, :3, 3], idx.size, axis=0)
        if prev is not None and t > prev[0]:
            a = np.clip((st[idx] - prev[0]) / (t - prev[0]), 0.0, 1.0)[:, None]
            origin = prev[1] + a * (pose[:3, 3] - prev[1])
        r = pose[:3, :3]
        o = origin + self.sensor_positions[idx] @ r.T
        q = o + distances[idx, None] * r[:, 2]
        self._replace_echoes(idx)
        self._stamps[idx] = st[idx]
        cap = self.config.capacity
        self.points = np.vstack((self.points, q))[-cap:]
        self.sources = np.concatenate((self.sources, idx))[-cap:]
        echo = o + distances[idx, None] * self._echo_rays(idx, r)
        self.echo_points = np.vstack((self.echo_points, echo))[-cap:]
        self._origins = np.vstack((self._origins, o))[-cap:]
        self._axes = np.vstack((self._axes, np.repeat(r[None, :, 2], idx.size, axis=0)))[-cap:]
        self._readings = np.concatenate((self._readings, distances[idx]))[-cap:]

    def _replace_echoes(self, beams: NDArray[np.intp]) -> None:
        """Place the last ``echo_replace`` readings of each of ``beams`` again on their
        nearest echo's ray under the beam's newest slope (``last_slopes``), each with the beam
        axis it was read along."""
        cone, g, k = self.config.echo_cone, self.last_slopes, self.config.echo_replace
        if cone is None or g is None or not self.config.echo_points or k == 0:
            return
        for i in beams:
            if not np.isfinite(g[i]):
                continue
            normal = _line_normal(float(g[i]), self._direction)
            for j in np.flatnonzero(self.sources == i)[-k:]:
                self.echo_points[j] = self._origins[j] + self._readings[j] * nearest_echo_rays(
                    self._axes[j], normal, cone)

    def slopes(self, distances: Array, direction: Array) -> Array:
        """g_i under each beam's current footprint (NaN where unknown); the leading beam's (its
        footprint farthest along ``direction``) with ``leading_degree`` and
        ``leading_window``: no other beam has read what it meets, its own newest readings
        are all the preview it has; with ``adaptive_window``, with ``change_window`` (or
        ``change_fit``) while its slope is taken as changed (:meth:`_slope_changed`)."""
        assert self.pose is not None
        r, p = self.pose[:3, :3], self.pose[:3, 3]
        feet = p + self.sensor_positions @ r.T + np.nan_to_num(distances)[:, None] * r[:, 2]
        out = np.full(feet.shape[0], np.nan)
        cfg = self.config
        lead = int(np.argmax(feet[:, :2] @ direction))
        lead_cfg = dataclasses.replace(
            cfg, degree=cfg.degree if cfg.leading_degree is None else cfg.leading_degree,
            window=cfg.window if cfg.leading_window is None else cfg.leading_window)
        self.adapting = cfg.adaptive_window and self._slope_changed(lead, feet[lead],
                                                                    direction, lead_cfg.window)
        hinge: float | None = None
        if self.adapting and cfg.change_fit == "hinge" and self._change is not None:
            hinge = float((self._change[1] - feet[lead, :2]) @ direction)
        short_cfg = dataclasses.replace(lead_cfg, window=cfg.change_window)
        for i, f in enumerate(feet):
            fit_cfg = (short_cfg if self.adapting else lead_cfg) if i == lead else cfg
            g = None
            if i == lead and hinge is not None:
                g = local_slope(self.points, self.sources, f, direction, lead_cfg, hinge)
            if g is None:
                g = local_slope(self.points, self.sources, f, direction, fit_cfg)
            if g is not None and i != lead and cfg.echo_points and cfg.echo_cone is not None:
                echo = (p + r @ self.sensor_positions[i] + float(np.nan_to_num(distances[i]))
                        * nearest_echo_rays(r[:, 2], _line_normal(g, direction), cfg.echo_cone))
                on_echo = local_slope(self.echo_points, self.sources, echo, direction, fit_cfg)
                g = g if on_echo is None else on_echo
            if g is not None:
                out[i] = g
        return out

    def _echo_rays(self, beams: NDArray[np.intp], rotation: Array) -> Array:
        """The rays of beams' nearest echoes under the local lines of their last slopes (the
        axis where a slope is unknown, without a cone or without ``echo_points``), F_e."""
        axis = rotation[:, 2]
        rays = np.repeat(axis[None, :], len(beams), axis=0)
        cone, g = self.config.echo_cone, self.last_slopes
        if cone is None or g is None or not self.config.echo_points:
            return rays
        for k, i in enumerate(beams):
            if np.isfinite(g[i]):
                rays[k] = nearest_echo_rays(axis, _line_normal(float(g[i]), self._direction),
                                            cone)
        return rays

    def _slope_changed(self, lead: int, foot: Array, direction: Array, window: float) -> bool:
        """Whether the leading beam's slope has changed: the footprint is less than
        ``change_hold`` long windows past a change detected earlier, or :func:`change_detected`
        on its own readings within ``reach`` of its footprint, against the long ``window``,
        detects one now."""
        cfg = self.config
        if self._change is not None:
            past = float((foot[:2] - self._change[1]) @ direction)
            if self._change[0] == lead and past < cfg.change_hold * window:
                return True
            self._change = None
        k = np.flatnonzero(self.sources == lead)
        u = (self.points[k, :2] - foot[:2]) @ direction
        near = np.flatnonzero(np.abs(u) <= cfg.reach)
        m = change_detected(u[near], self.points[k[near], 2], window, cfg)
        if not m:
            return False
        before, after = self.points[k[near[-m - 1]], :2], self.points[k[near[-m]], :2]
        self._change = (lead, 0.5 * (before + after))
        return True

    def feedforward(self, distances: Array, velocity: Array) -> Array:
        """ė1* (m/s), (n,), for the planned velocity v* (m/s, F_w ≈ F_e).

        The platform's slope β comes from the encoders' rotation since the first tick at
        which every beam had a slope: β = β_e(t) − β_e(t0) + ḡ(t0), ḡ the beams' mean slope
        then — the platform is taken parallel to the surface it starts on (its at-rest floor),
        and only increments of the forward kinematics' orientation are used (its absolute
        orientation carries the model's errors). Zero until then, without an encoder pose or
        without horizontal motion.
        """
        n = self.sensor_positions.shape[0]
        self.rates = np.zeros(n)
        self.last_slopes = None
        speed = float(np.hypot(velocity[0], velocity[1]))
        if self.pose is None or not speed > 1e-6:
            return self.rates
        direction = np.asarray(velocity[:2], dtype=float) / speed
        g = self.slopes(distances, direction)
        self.last_slopes, self._direction = g, direction
        beta_e = platform_slope(self.pose[:3, 2], direction)
        if self.config.absolute_tilt:
            self.rates = feedforward_rates(g, speed, beta_e, self.config.echo_cone)
            return self.rates
        if self._reference is None:
            if not np.isfinite(g).all():
                return self.rates
            self._reference = (beta_e, float(np.mean(g)))
        beta = beta_e - self._reference[0] + self._reference[1]
        self.rates = feedforward_rates(g, speed, beta, self.config.echo_cone)
        return self.rates

    def normals(self) -> Array | None:
        """The surface normals under the beams in F_p (:func:`beam_normals`) from the slopes
        of the last :meth:`feedforward`, z_p where a slope is unknown; None when that call
        computed none (no encoder pose, no horizontal motion)."""
        if self.last_slopes is None or self.pose is None:
            return None
        return beam_normals(self.last_slopes, self._direction, self.pose[:3, :3])


def encoder_estimate(robot: Cdpr, rtol: float, estimate: Estimate,
                     encoder_pose: Array | None) -> Estimate:
    """The tick's estimate with Â, Â⁺ and ker Âᵀ built at the encoders' pose (eq. 14).

    The camera's pose is biased by tens of mm and a few degrees; Â built on it maps the
    secondary task's motion to a platform twist that is not exactly in the true null space of
    T1, and part of the path's motion reaches the distances. The forward kinematics of the
    winch lengths is off by the model's mm-level errors only. The camera's pose stays the
    estimate's ``pose`` (T2's error, eq. 17, is the camera's). None: the estimate unchanged.
    """
    if encoder_pose is None:
        return estimate
    e = build_estimate(robot, rtol, estimate.time, encoder_pose, estimate.distances,
                       estimate.usable, estimate.waypoint, estimate.phase, estimate.tensions,
                       estimate.cable_lengths)
    return dataclasses.replace(e, pose=estimate.pose, desired_pose=estimate.desired_pose)

"""Distance sensors on the platform: ultrasonic (beam cone) or laser (single ray).

The paper's MP carries three SICK UM18 ultrasonic sensors under its bottom face, beams along
z_p (§II-A.1): resolution 0.2 mm, an ADC quantum of σ_q = 0.04 mm, a calibration error of
2 mm, one reading every 80 ms, combined σ_d = 2.01 mm. This module turns a true platform pose
and a (true, unknown) surface into those readings; the controller only ever sees the output
of :meth:`DistanceSensorArray.measure`.

Beam models:

* ``"laser"``: one ray along the sensor axis; the reading is the distance along the axis to
  the first hit (what eq. (1)–(2) of the paper differentiate, with the ``s_i n_S`` lever term).
* ``"ultrasonic"``: the nearest echo within the cone of half-angle α about the axis. It is
  the minimum of the distances along

  (a) the axis and ``cone_rings`` rings of rays (ring k at polar angle kα/K, 6k azimuths:
      1 + 6 + 12 + 18 = 37 rays for K = 3), and
  (b) one ray towards the foot of the perpendicular from the sensor to the surface
      (:meth:`Surface.closest_points`): straight at it when it lies inside the cone, else
      the cone's edge ray in the foot's azimuth (the cone direction closest to it).

  Casting (b) rather than taking the foot's distance makes visibility automatic: an
  obstructed foot yields the nearer obstruction, which is itself an echo in the cone. With (b),
  a cone over a plane tilted by β reads exactly the perpendicular distance when β ≤ α and
  exactly the edge-ray distance ``s⊥ / cos(β − α)`` when β > α, and the reading is a smooth
  function of the pose on each side; the rings catch nearer echoes from other surface pieces
  (the panel entering the cone at the crease, the dip of s1 in the paper's Fig. 6) to the
  sampling's angular resolution. Because the echo comes along the surface normal, the lever
  term ``s_i n_S`` of eq. (2) drops out of this sensor's interaction matrix (docs/design.md §2).

Out of range or no echo gives NaN ("no reading"), never a number.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdprfollow.errors import ModelError
from cdprfollow.sim.rng import require_generator
from cdprfollow.model import spatial
from cdprfollow.sim.surfaces import Surface

Array = NDArray[np.float64]

__all__ = ["DistanceSensorSpec", "DistanceSensorArray"]

_KINDS = ("ultrasonic", "laser")


@dataclass(frozen=True)
class DistanceSensorSpec:
    """Characteristics shared by the sensors of an array (SI units).

    Defaults are the paper's SICK UM18 (§II-A.1) where published; the cone half-angle and the
    range limits are not published and are chosen (plausible for an 18 mm ultrasonic head
    working at 200 mm).

    Attributes:
        kind: ``"ultrasonic"`` (nearest echo in a cone) or ``"laser"`` (single ray).
        cone_half_angle: half-angle α of the ultrasonic beam cone (rad), in (0, π/2). Chosen.
        noise_std: standard deviation of the white reading noise (m); the paper's 0.2 mm
            resolution, treated as a σ.
        quantum: ADC step (m), ≥ 0 (0: no quantisation). ``σ_q · √12`` with the paper's
            σ_q = 0.04 mm, i.e. about 0.139 mm.
        calibration_std: standard deviation of the per-sensor offset, drawn once per array
            (m); the paper's 2 mm calibration error.
        period: time between two readings (s), > 0; 80 ms in the paper.
        latency: delay between the echo and the reading's availability (s), ≥ 0; the
            simulator's loop applies it.
        min_range: shortest reading the sensor reports (m), > 0. Chosen.
        max_range: longest reading the sensor reports (m), > min_range. Chosen.
        cone_rings: number K of rings sampling the cone (ultrasonic), ≥ 1.
    """

    kind: Literal["ultrasonic", "laser"] = "ultrasonic"
    cone_half_angle: float = float(np.deg2rad(4.0))
    noise_std: float = 0.2e-3
    quantum: float = float(0.04e-3 * np.sqrt(12.0))
    calibration_std: float = 2e-3
    period: float = 0.08
    latency: float = 0.0
    min_range: float = 0.03
    max_range: float = 0.40
    cone_rings: int = 3

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ModelError(
                f"DistanceSensorSpec: kind must be one of {_KINDS}, got {self.kind!r}"
            )
        units = {
            "cone_half_angle": "rad",
            "noise_std": "m",
            "quantum": "m",
            "calibration_std": "m",
            "period": "s",
            "latency": "s",
            "min_range": "m",
            "max_range": "m",
        }
        for name, unit in units.items():
            value = getattr(self, name)
            if isinstance(value, bool):
                raise ModelError(
                    f"DistanceSensorSpec: {name} must be a number ({unit}), got {value!r}"
                )
            try:
                v = float(value)
            except (TypeError, ValueError) as exc:
                raise ModelError(
                    f"DistanceSensorSpec: {name} must be a number ({unit}), got {value!r}"
                ) from exc
            if np.isnan(v) or (np.isinf(v) and name != "max_range"):
                raise ModelError(
                    f"DistanceSensorSpec: {name} must be finite ({unit}), got {value!r}"
                )
            object.__setattr__(self, name, v)
        if not 0.0 < self.cone_half_angle < np.pi / 2:
            raise ModelError(
                "DistanceSensorSpec: cone_half_angle must be in (0, π/2) rad, got "
                f"{self.cone_half_angle!r} rad ({np.rad2deg(self.cone_half_angle):.3g}°)"
            )
        for name in ("noise_std", "quantum", "calibration_std", "latency"):
            if getattr(self, name) < 0.0:
                raise ModelError(
                    f"DistanceSensorSpec: {name} must be ≥ 0, got {getattr(self, name)!r}"
                )
        if not self.period > 0.0:
            raise ModelError(f"DistanceSensorSpec: period must be > 0 (s), got {self.period!r}")
        if not 0.0 < self.min_range < self.max_range:
            raise ModelError(
                "DistanceSensorSpec: need 0 < min_range < max_range (m), got "
                f"min_range={self.min_range!r}, max_range={self.max_range!r}"
            )
        rings = self.cone_rings
        if isinstance(rings, bool) or not isinstance(rings, (int, np.integer)) or rings < 1:
            raise ModelError(
                f"DistanceSensorSpec: cone_rings must be an integer ≥ 1, got {rings!r}"
            )
        object.__setattr__(self, "cone_rings", int(rings))

    @property
    def combined_std(self) -> float:
        """Total reading standard deviation (m): ``sqrt(calib² + noise² + quantum²/12)``.

        With the defaults this is the paper's σ_d = 2.01 mm (§II-A.1).
        """
        return float(
            np.sqrt(self.calibration_std**2 + self.noise_std**2 + self.quantum**2 / 12.0)
        )


_RENORMALISE_ABOVE = 1e-12
"""Largest |‖d‖² − 1| of a rotated beam direction used as it is (rounding gives ~1e-16)."""


def _cone_directions(axis: Array, half_angle: float, rings: int) -> Array:
    """Axis plus ``rings`` rings of unit directions (ring k: polar angle kα/K, 6k azimuths)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = helper - (helper @ axis) * axis
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    dirs = [axis]
    for k in range(1, rings + 1):
        polar = half_angle * k / rings
        az = 2.0 * np.pi * np.arange(6 * k) / (6 * k)
        ring = (
            np.cos(polar) * axis
            + np.sin(polar) * (np.cos(az)[:, None] * e1 + np.sin(az)[:, None] * e2)
        )
        dirs.extend(ring)
    out = np.array(dirs)
    return out / np.linalg.norm(out, axis=1, keepdims=True)




class DistanceSensorArray:
    """n ≥ 3 distance sensors fixed under the platform, beams parallel (paper §II-A.1).

    Args:
        positions: sensor origins ``O_pS_i`` in F_p (m), shape (n, 3), or (n, 2) for
            ``(x_i, y_i, 0)``; n ≥ 3 and not collinear seen along the beam axis (three beams
            in one plane cannot sense a tilt about that plane).
        spec: the sensors' characteristics.
        rng: the random generator of this array: it draws the calibration offsets once, here
            (unless given), then the reading noise of every :meth:`measure`.
        axis: beam direction in F_p (any non-zero vector, normalised); z_p by default.
        calibration_offsets: per-sensor offsets (m), shape (n,), instead of drawing them.

    Raises:
        ModelError: on any invalid argument.
    """

    def __init__(
        self,
        positions: ArrayLike,
        spec: DistanceSensorSpec = DistanceSensorSpec(),
        *,
        rng: np.random.Generator,
        axis: ArrayLike = (0.0, 0.0, 1.0),
        calibration_offsets: ArrayLike | None = None,
    ) -> None:
        if not isinstance(spec, DistanceSensorSpec):
            raise ModelError(
                f"DistanceSensorArray: spec must be a DistanceSensorSpec, got {type(spec).__name__}"
            )
        require_generator("DistanceSensorArray", rng)
        try:
            pos = np.array(positions, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ModelError(
                f"DistanceSensorArray: positions must be an (n, 3) array (m), got {positions!r}"
            ) from exc
        if pos.ndim == 2 and pos.shape[1] == 2:
            pos = np.column_stack([pos, np.zeros(pos.shape[0])])
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ModelError(
                f"DistanceSensorArray: positions must have shape (n, 3) or (n, 2), got {pos.shape}"
            )
        if pos.shape[0] < 3:
            raise ModelError(
                "DistanceSensorArray: at least 3 sensors are needed to sense a distance and two "
                f"tilts, got {pos.shape[0]}"
            )
        if not np.all(np.isfinite(pos)):
            raise ModelError("DistanceSensorArray: positions must be finite")
        try:
            ax = np.array(axis, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"DistanceSensorArray: axis must be a 3-vector, got {axis!r}") from exc
        if ax.shape != (3,) or not np.all(np.isfinite(ax)) or np.linalg.norm(ax) == 0.0:
            raise ModelError(f"DistanceSensorArray: axis must be a non-zero 3-vector, got {axis!r}")
        ax = ax / np.linalg.norm(ax)
        # Not collinear as seen along the beams: the projected layout must span a plane.
        centred = pos - pos.mean(axis=0)
        projected = centred - np.outer(centred @ ax, ax)
        sv = np.linalg.svd(projected, compute_uv=False)
        if sv[0] == 0.0 or sv[1] <= 1e-9 * sv[0]:
            raise ModelError(
                "DistanceSensorArray: the sensor positions are collinear (seen along the beam "
                "axis); place at least three of them on a triangle"
            )
        n = int(pos.shape[0])
        if calibration_offsets is None:
            offsets = rng.normal(0.0, spec.calibration_std, n)
        else:
            offsets = np.array(calibration_offsets, dtype=float)
            if offsets.shape != (n,) or not np.all(np.isfinite(offsets)):
                raise ModelError(
                    f"DistanceSensorArray: calibration_offsets must be {n} finite values (m), "
                    f"got shape {offsets.shape}"
                )
        if spec.kind == "laser":
            dirs = ax[None, :].copy()
        else:
            dirs = _cone_directions(ax, spec.cone_half_angle, spec.cone_rings)
        for arr in (pos, ax, offsets, dirs):
            arr.setflags(write=False)
        self._pos = pos
        self._axis = ax
        self._spec = spec
        self._rng = rng
        self._offsets = offsets
        self._dirs = dirs
        self._cos_a = float(np.cos(spec.cone_half_angle))
        self._sin_a = float(np.sin(spec.cone_half_angle))

    # ---- read-only properties ---------------------------------------------------------------

    @property
    def positions(self) -> Array:
        """Sensor origins ``O_pS_i`` in F_p (m), shape (n, 3), read-only."""
        return self._pos

    @property
    def axis(self) -> Array:
        """Unit beam direction in F_p, read-only."""
        return self._axis

    @property
    def spec(self) -> DistanceSensorSpec:
        """The sensors' characteristics."""
        return self._spec

    @property
    def calibration_offsets(self) -> Array:
        """Per-sensor calibration offsets (m), shape (n,), drawn once, read-only."""
        return self._offsets

    @property
    def ray_directions(self) -> Array:
        """The fixed beam rays in F_p, shape (m, 3): the axis, then the cone's rings.

        One ray for a laser, ``1 + 3K(K + 1)`` for an ultrasonic sensor with K rings (the
        per-reading ray towards the perpendicular foot is not included).
        """
        return self._dirs

    def __len__(self) -> int:
        return self._pos.shape[0]

    # ---- beam model -------------------------------------------------------------------------

    def _echo(self, pose: ArrayLike, surface: Surface) -> tuple[Array, Array]:
        """Nearest-echo distances (m, inf when none) and the F_w points they come from."""
        if not isinstance(surface, Surface):
            raise ModelError(f"surface must be a Surface, got {type(surface).__name__}")
        t_wp = spatial.check_pose("pose", pose)
        r, p = t_wp[:3, :3], t_wp[:3, 3]
        origins = self._pos @ r.T + p  # (n, 3)
        dirs = self._dirs @ r.T  # (m, 3)
        # check_pose accepts a rotation within ROTATION_TOL (1e-6) of orthonormal; the ray cast
        # wants unit directions to 1e-9: renormalise the rare rotation that stretches them
        # (an exact rotation leaves them as they are, bit for bit)
        dev = np.vecdot(dirs, dirs) - 1.0
        if not np.abs(dev).max() <= _RENORMALISE_ABOVE:
            dirs = dirs / np.sqrt(dev + 1.0)[:, None]
        n, m = origins.shape[0], dirs.shape[0]
        if self._spec.kind == "laser":
            t = surface.ray_cast(origins, dirs[0])
            u = np.broadcast_to(dirs[0], origins.shape)
        else:
            beam = dirs[0]
            foot_dir = self._foot_rays(origins, beam, surface)
            all_dirs = np.empty((n, m + 1, 3))
            all_dirs[:, :m] = dirs
            all_dirs[:, m] = foot_dir
            t_all = surface.ray_cast(
                np.repeat(origins, m + 1, axis=0), all_dirs.reshape(-1, 3)
            ).reshape(n, m + 1)
            k = np.argmin(t_all, axis=1)
            rows = np.arange(n)
            t = t_all[rows, k]
            u = all_dirs[rows, k]
        with np.errstate(invalid="ignore"):
            points = origins + t[:, None] * u  # nan or inf where there is no echo
        return t, points

    def _foot_rays(self, origins: Array, beam: Array, surface: Surface) -> Array:
        """Unit rays towards the perpendicular feet, clamped into the cone (F_w, (n, 3))."""
        v = surface.closest_points(origins) - origins
        along = v @ beam  # ‖v‖ cos γ
        across = v - along[:, None] * beam  # component of v across the beam, ‖v‖ sin γ
        with np.errstate(invalid="ignore", divide="ignore"):
            inv_len = 1.0 / np.sqrt(np.vecdot(v, v))
            inv_across = 1.0 / np.sqrt(np.vecdot(across, across))
            inside = along * inv_len >= self._cos_a
            # Inside the cone: straight at the foot. Outside: the edge ray in its azimuth.
            scale = np.where(inside, inv_len, self._sin_a * inv_across)
            cos_part = np.where(inside, along * inv_len, self._cos_a)
            out = across * scale[:, None] + cos_part[:, None] * beam
        # Feet that give no direction (none found, on the sensor, straight behind it): use the
        # axis, which is cast anyway.
        bad = ~np.isfinite(out @ beam)
        if bad.any():
            out[bad] = beam
        return out

    def true_distances(self, pose: ArrayLike, surface: Surface) -> Array:
        """Distances the beam model sees, without any error (m), shape (n,).

        No range window is applied (that belongs to :meth:`measure`); NaN where the beam meets
        no surface at all.

        Args:
            pose: true platform pose ``T_wp`` (4×4).
            surface: the true surface.
        """
        t, _ = self._echo(pose, surface)
        return np.where(np.isfinite(t), t, np.nan)

    def echo_points(self, pose: ArrayLike, surface: Surface) -> Array:
        """F_w point (m) each sensor's echo comes from, shape (n, 3); nan rows when none."""
        t, points = self._echo(pose, surface)
        points[~np.isfinite(t)] = np.nan
        return points

    def measure(self, pose: ArrayLike, surface: Surface) -> Array:
        """One noisy reading per sensor (m), shape (n,).

        ``reading = q · round((true + offset + N(0, noise_std²)) / q)`` with q the quantum (no
        rounding when q = 0). NaN ("no reading") where there is no echo or where the reading
        falls outside ``[min_range, max_range]`` — the window is the sensor's own, so it applies
        to what it measures, calibration error included. The n noise values are drawn on every
        call, NaN or not, so the random stream does not depend on the geometry.

        Args:
            pose: true platform pose ``T_wp`` (4×4).
            surface: the true surface.
        """
        return self.reading_from(self.true_distances(pose, surface))

    def reading_from(self, true: ArrayLike) -> Array:
        """The noisy reading (m) of given true distances — :meth:`measure` without the beam
        model, for a caller that also needs the true distances (one beam cast for both).

        Args:
            true: distances the beams see with no error (m), shape (n,); NaN for no echo.
        """
        spec = self._spec
        true = np.asarray(true, dtype=float)
        noise = self._rng.normal(0.0, spec.noise_std, true.shape[0])
        reading = true + self._offsets + noise
        if spec.quantum > 0.0:
            reading = np.round(reading / spec.quantum) * spec.quantum
        with np.errstate(invalid="ignore"):
            ok = (reading >= spec.min_range) & (reading <= spec.max_range)
        return np.where(ok, reading, np.nan)

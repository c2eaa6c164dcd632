"""What bounds the command: saturation of the cable velocities and of their rate of change.

None of the laws bounds its output; these are how a caller does it, and the one implementation
the controller (:meth:`SurfaceFollowingController.update
<cdprfollow.control.controller.SurfaceFollowingController.update>`) and the ROS 2 watchdog
(:class:`cdprfollow.ros2.watchdog.CommandWatchdog`) use. Both bounds scale uniformly: the
direction of the command (or of its change) is kept, hence the direction of the platform twist
and the priority between tasks. :func:`path_scale` is the other way to meet the velocity bound:
slow the path first, the main task's decay kept (``ControllerConfig.saturation = "path"``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdprfollow.control._checks import _gain, _require_finite
from cdprfollow.errors import ModelError

Array = NDArray[np.float64]


def saturate(velocity: ArrayLike, max_abs: float | ArrayLike) -> tuple[Array, float]:
    """Uniform scaling so that every |l̇_i| ≤ max_abs (the direction is preserved).

    None of the laws bounds its output; this is how a caller does it. Uniform
    scaling keeps the ratios between cables, hence the direction of the platform twist and
    the priority between tasks (every task is slowed by the same factor).

    Args:
        velocity: cable velocities (m/s), shape (m,).
        max_abs: bound (m/s), > 0; a scalar or one bound per cable.

    Returns:
        ``(scaled velocity, scale)`` with scale in (0, 1] (1: not saturated), for logging.
    """
    v = np.asarray(velocity, dtype=np.float64)
    if isinstance(max_abs, (float, int)) and not isinstance(max_abs, bool):
        # a scalar bound (the controller's and the watchdog's, every tick): scale = b / peak
        b = float(max_abs)
        if not 0.0 < b < math.inf:
            raise ModelError(f"saturate: max_abs must be finite and > 0, got {max_abs!r}")
        peak = float(np.abs(v).max()) if v.size else 0.0
        if not math.isfinite(peak):
            _require_finite("saturate", "velocity", v)
        if peak <= b:
            return v.copy(), 1.0
        scale = b / peak
        return v * scale, scale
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


def path_scale(still: ArrayLike, moving: ArrayLike, max_abs: float) -> float:
    """The largest s in [0, 1] with every |l̇_i(s)| ≤ max_abs, l̇(s) = still + s (moving − still).

    The command of a prioritised law is affine in the path's progress: ``moving`` is the
    command with the path at its planned speed, ``still`` the one with the path stopped (its
    feed-forward and the secondary task's term zero, the main task's decay unchanged). s is how
    much of the planned speed fits within the bound: 1 when ``moving`` does, 0 when even
    ``still`` does not (the caller then scales ``still`` uniformly, :func:`saturate`).

    Args:
        still: the command with the path stopped (m/s), shape (m,).
        moving: the command with the path at its planned speed (m/s), shape (m,).
        max_abs: bound (m/s), finite and > 0.

    Returns:
        s, in [0, 1].

    Raises:
        ModelError: shapes that differ, a non-finite command or a bound that is not finite
            and > 0.
    """
    a = np.asarray(still, dtype=np.float64)
    b = np.asarray(moving, dtype=np.float64)
    if a.shape != b.shape:
        raise ModelError(f"path_scale: still must have the shape of moving {b.shape}, got "
                         f"{a.shape}")
    bound = _gain("path_scale", "max_abs", max_abs)
    _require_finite("path_scale", "still", a)
    _require_finite("path_scale", "moving", b)
    if not a.size or float(np.abs(b).max()) <= bound:
        return 1.0
    if float(np.abs(a).max()) >= bound:
        return 0.0
    d = b - a
    moves = np.abs(d) > 0.0
    # per cable, the s at which a + s d reaches the bound on the side d points to (> 0, as
    # |a_i| < bound)
    reach = (np.sign(d[moves]) * bound - a[moves]) / d[moves]
    return float(np.clip(reach.min(), 0.0, 1.0))


def limit_step(previous: ArrayLike, target: ArrayLike,
               max_step: float | ArrayLike) -> tuple[Array, float]:
    """Move from ``previous`` towards ``target`` by at most ``max_step`` per component.

    The step ``target − previous`` is scaled uniformly (:func:`saturate`), so its direction is
    kept; a step within the bound returns ``target`` itself (a copy, exactly).

    Args:
        previous: previous command (m/s), shape (m,).
        target: wanted command (m/s), shape (m,).
        max_step: bound on |Δl̇_i| (m/s), > 0; a scalar or one per cable.

    Returns:
        ``(command, scale)``: the limited command (m/s), shape (m,), and the scale applied to
        the step, in (0, 1] (1: not limited).

    Raises:
        ModelError: shapes differ, a non-finite command, or a bound that is not finite and > 0.
    """
    prev = np.asarray(previous, dtype=np.float64)
    v = np.asarray(target, dtype=np.float64)
    if prev.shape != v.shape:
        raise ModelError(f"limit_step: previous must have the shape of target {v.shape}, "
                         f"got {prev.shape}")
    step, scale = saturate(v - prev, max_step)
    if scale == 1.0:
        return v.copy(), 1.0
    return prev + step, scale


def rate_limit(velocity: ArrayLike, previous: ArrayLike, max_accel: float | ArrayLike,
               dt: float) -> Array:
    """Limit the change of the command: every |l̇_i − l̇_i,prev| ≤ max_accel·dt.

    The change is scaled uniformly (its direction is preserved), as in :func:`saturate`;
    :func:`limit_step` with ``max_step = max_accel·dt``, which also returns the scale.

    Args:
        velocity: new command (m/s), shape (m,).
        previous: previous command (m/s), shape (m,).
        max_accel: bound on |d l̇_i / dt| (m/s²), > 0; scalar or one per cable.
        dt: time since the previous command (s), > 0.

    Returns:
        The limited command (m/s), shape (m,): ``velocity`` itself when within the bound.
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
    return limit_step(prev, v, accel * step)[0]

"""Figures of a run: the paper's Fig. 6, 7a, 7b, 8, a side view, tensions and truth."""

from __future__ import annotations

from pathlib import Path
from collections.abc import Callable
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cdprfollow.model import spatial  # noqa: E402
from cdprfollow.files import atomic_path  # noqa: E402
from cdprfollow.study.log import RunLog  # noqa: E402
from cdprfollow.sim.surfaces import Surface  # noqa: E402


def _events(ax: Any, metrics: dict[str, Any], path_start: float) -> None:
    ax.axvline(path_start, color="0.5", ls=":", lw=1)
    ax.text(path_start, 1.0, " path starts", transform=ax.get_xaxis_transform(), fontsize=7,
            va="top", color="0.4")
    tc = metrics.get("crease_time_s", float("nan"))
    if metrics.get("has_crease", True) and np.isfinite(tc):  # only a surface with a crease
        ax.axvline(tc, color="tab:red", ls=":", lw=1)
        ax.text(tc, 0.92, " crease", transform=ax.get_xaxis_transform(), fontsize=7, va="top",
                color="tab:red")


def _finish_time_axes(ax: Any, metrics: dict[str, Any], path_start: float, ylabel: str,
                      title: str, legend_size: int = 8) -> None:
    """Events, labels, title, legend and grid of a time-series figure."""
    _events(ax, metrics, path_start)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=legend_size)
    ax.grid(alpha=0.3)


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    with atomic_path(path) as tmp:  # a reader never sees half a PNG
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return path


def fig6_distance_error(log: RunLog, metrics: dict[str, Any], path_start: float,
                        out: Path) -> Path:
    """Paper Fig. 6: the measured distance error e1 = s − s* of each sensor over time."""
    t = log["t"]
    e1 = log["e1"] * 1e3
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for i in range(e1.shape[1]):
        ax.plot(t, e1[:, i], lw=1.1, label=f"$s_{i + 1} - s^*$")
    ax.axhline(0, color="k", lw=0.6)
    _events(ax, metrics, path_start)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance error $e_1$ (mm)")
    ax.set_title("Fig. 6 — distance error measured by the sensors")
    ax.legend(fontsize=8, loc="upper right")
    lim = np.nanpercentile(np.abs(e1), 99.5) if np.isfinite(e1).any() else np.nan
    if np.isfinite(lim) and lim > 0:  # no reading at all: matplotlib's default limits
        ax.set_ylim(-1.15 * lim, 1.15 * lim)
    ax.grid(alpha=0.3)
    return _save(fig, out)


_XYZ_COLOURS = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green"}


def _plot_xyz(ax: Any, t: np.ndarray, values: Callable[[str], np.ndarray],
              label: Callable[[str], str], **style: Any) -> None:
    """One line per axis x, y, z (blue, orange, green): ``values(k)`` labelled ``label(k)``."""
    for k, colour in _XYZ_COLOURS.items():
        ax.plot(t, values(k), color=colour, label=label(k), **style)


def fig7a_vision_position(log: RunLog, metrics: dict[str, Any], path_start: float,
                          out: Path) -> Path:
    """Paper Fig. 7a: platform position in F_t as the camera sees it."""
    t = log["t"]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    _plot_xyz(ax, t, lambda k: log[f"vis_{k}"] * 1e3, lambda k: f"${{}}^t{k}_p$ (camera)",
              lw=1.1)
    _finish_time_axes(ax, metrics, path_start, "position in $F_t$ (mm)",
                      "Fig. 7a — platform position in the target frame, camera estimate", 8)
    return _save(fig, out)


def fig7b_vision_rotation(log: RunLog, metrics: dict[str, Any], path_start: float,
                          out: Path) -> Path:
    """Paper Fig. 7b: θu of the platform relative to the desired pose, camera estimate."""
    t = log["t"]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    _plot_xyz(ax, t, lambda k: np.degrees(log[f"vis_tu{k}"]), lambda k: f"$\\theta u_{k}$",
              lw=1.1)
    ax.axhline(0, color="k", lw=0.6)
    _finish_time_axes(ax, metrics, path_start, "θu (deg)",
                      "Fig. 7b — platform rotation (axis-angle) in the target frame, camera", 8)
    return _save(fig, out)


def fig8_ground_truth(log: RunLog, metrics: dict[str, Any], path_start: float,
                      out: Path) -> Path:
    """Paper Fig. 8: true platform position in the true F_t (solid) and the camera's (dashed)."""
    t = log["t"]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    _plot_xyz(ax, t, lambda k: log[f"gt_{k}"] * 1e3, lambda k: f"${{}}^t{k}_p$ truth", lw=1.3)
    _plot_xyz(ax, t, lambda k: log[f"vis_{k}"] * 1e3, lambda k: f"${{}}^t{k}_p$ camera",
              lw=0.8, ls="--", alpha=0.7)
    _events(ax, metrics, path_start)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position in $F_t$ (mm)")
    ax.set_title("Fig. 8 — ground truth (solid) against the camera (dashed)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return _save(fig, out)


def side_view(log: RunLog, surface: Surface, sensor_positions: np.ndarray,
              tag_poses: dict[str, np.ndarray], out: Path, platform_size: tuple[float, float]
              = (0.18, 0.15), every: float = 2.0) -> Path:
    """Side view (y_w, z_w) of the path over the surface, with the platform drawn at intervals."""
    data = log.array()
    idx = log.index
    t = data[:, idx["t"]]
    x_mid = float(np.nanmedian(data[:, idx["true_x"]]))
    y = data[:, idx["true_y"]]
    ys = np.linspace(min(np.nanmin(y) - 0.15, 0.0), max(np.nanmax(y) + 0.15, 0.0), 600)
    zs = surface.height(np.full_like(ys, x_mid), ys)
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    ax.fill_between(ys, zs, np.nanmin(zs) - 0.05, color="0.85")
    ax.plot(ys, zs, color="0.3", lw=1.2, label="surface (unknown to the controller)")
    ax.plot(y, data[:, idx["true_z"]], color="tab:blue", lw=1.2, label="platform origin (truth)")
    wp_ok = np.isfinite(data[:, idx["wp_y"]])
    ax.plot(data[wp_ok, idx["wp_y"]], data[wp_ok, idx["wp_z"]], color="tab:orange", lw=0.9,
            ls="--", label="waypoints (camera frame of mind)")
    w, h = platform_size
    corners = np.array([[0, -w / 2, 0], [0, w / 2, 0], [0, w / 2, -h], [0, -w / 2, -h],
                        [0, -w / 2, 0]])
    sampled = np.nonzero(np.isfinite(data[:, idx["strue_1"]]))[0]
    for ti in np.arange(0.0, t[-1] + 1e-9, every) if sampled.size else ():
        k = int(sampled[np.argmin(np.abs(t[sampled] - ti))])
        q = [data[k, idx[f"true_q{c}"]] for c in "wxyz"]
        pose = spatial.make_pose(spatial.rotation_from_quaternion(q),
                                 [data[k, idx[f"true_{c}"]] for c in "xyz"])
        pts = (pose[:3, :3] @ corners.T).T + pose[:3, 3]
        ax.plot(pts[:, 1], pts[:, 2], color="tab:blue", lw=0.7, alpha=0.6)
        for i, s in enumerate(sensor_positions):
            a = pose[:3, :3] @ s + pose[:3, 3]
            d = data[k, idx[f"strue_{i + 1}"]]
            if np.isfinite(d):
                b = a + d * pose[:3, 2]
                ax.plot([a[1], b[1]], [a[2], b[2]], color="tab:green", lw=0.4, alpha=0.5)
    for name, tp in tag_poses.items():
        ax.plot(tp[1, 3], tp[2, 3], marker="s", color="k", ms=5)
        ax.annotate(f"{name} tag", (tp[1, 3], tp[2, 3]), textcoords="offset points",
                    xytext=(0, -12), ha="center", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("$y_w$ (m)")
    ax.set_ylabel("$z_w$ (m)")
    ax.set_title(f"Side view at x = {x_mid:.2f} m (platform every {every:g} s, beams in green)")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    return _save(fig, out)


def tensions(log: RunLog, limits: tuple[float, float, float], metrics: dict[str, Any],
             path_start: float, out: Path) -> Path:
    """Cable tensions over time with the admissible band [t_min + margin, t_max]."""
    t = log["t"]
    tens = log["tension"]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    if np.isfinite(tens).any():
        for i in range(tens.shape[1]):
            ax.plot(t, tens[:, i], lw=1.0, label=f"cable {i + 1}")
    tmin, margin, tmax = limits
    ax.axhspan(tmin, tmin + margin, color="tab:red", alpha=0.15)
    top = float(np.nanmax(tens)) if np.isfinite(tens).any() else tmax
    if top * 1.4 < tmax:  # zoom on the tensions; say where the upper limit is
        ax.set_ylim(tmin - 0.5, top * 1.4)
        ax.text(0.01, 0.97, f"t_max = {tmax:g} N (off the chart)", transform=ax.transAxes,
                fontsize=7, va="top", color="tab:red")
    else:
        ax.axhline(tmax, color="tab:red", lw=0.8)
    _events(ax, metrics, path_start)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tension (N)")
    ax.set_title("Cable tensions (true); red: outside [t_min + margin, t_max]")
    ax.legend(fontsize=7, ncol=4)
    ax.grid(alpha=0.3)
    return _save(fig, out)


def swing(log: RunLog, metrics: dict[str, Any], path_start: float, out: Path) -> Path:
    """Dynamic plants: the platform's swing away from its quasi-static pose, and its speed."""
    t = log["t"]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 4.6), sharex=True)
    ax1.plot(t, log["swing"] * 1e3, lw=0.9, label="position (mm)")
    ax1.plot(t, np.degrees(log["swing_rot"]) * 10.0, lw=0.9, label="orientation (° × 10)")
    ax1.set_ylabel("swing")
    ax1.set_title("Swing: dynamic pose against the quasi-static pose of the same lengths")
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    ax2.plot(t, log["speed"] * 1e3, lw=0.9, color="tab:green")
    ax2.set_ylabel("speed (mm/s)")
    ax2.set_xlabel("time (s)")
    ax2.grid(alpha=0.3)
    for ax in (ax1, ax2):
        _events(ax, metrics, path_start)
    return _save(fig, out)


def truth(log: RunLog, metrics: dict[str, Any], path_start: float, out: Path) -> Path:
    """True distance error (mean over beams) and tilt against the surface, over time."""
    ok = np.isfinite(log["dist_err"])
    t = log["t"][ok]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 4.6), sharex=True)
    a1.plot(t, log["dist_err"][ok] * 1e3, color="tab:blue", lw=1.1)
    floor = metrics.get("distance_floor_mm", np.nan)
    a1.axhspan(-floor - 1, floor + 1, color="tab:green", alpha=0.15,
               label="sensing floor ± 1 mm")
    a1.set_ylabel("true distance error (mm)")
    lim = max(5.0, float(np.nanpercentile(np.abs(log["dist_err"][ok] * 1e3), 99)))
    a1.set_ylim(-lim, lim)
    a1.legend(fontsize=7)
    a1.grid(alpha=0.3)
    _events(a1, metrics, path_start)
    a2.plot(t, np.degrees(log["tilt"][ok]), color="tab:purple", lw=1.1)
    a2.axhline(metrics.get("orientation_floor_deg", np.nan), color="tab:green", lw=0.8, ls="--",
               label="orientation floor")
    a2.set_ylabel("tilt vs surface (deg)")
    a2.set_xlabel("time (s)")
    a2.legend(fontsize=7)
    a2.grid(alpha=0.3)
    _events(a2, metrics, path_start)
    a1.set_title("Ground truth: distance and parallelism to the true surface")
    return _save(fig, out)


_PHASE_NAMES = ("waiting", "hold", "path", "arrived", "fault", "degraded")
_PHASE_COLOURS = {"waiting": "0.75", "hold": "tab:blue", "path": "tab:green",
                  "arrived": "tab:cyan", "fault": "tab:red", "degraded": "tab:orange"}


def safety(log: RunLog, events: list[Any], max_camera_age: float, metrics: dict[str, Any],
           path_start: float, out: Path) -> Path:
    """What the controller did about its inputs: phases, sensors in use, camera age, events.

    Args:
        log: the run's log (``phase``, ``sensors_used``, ``cam_age``, ``dist_err``).
        events: the controller's fault events (:class:`cdprfollow.control.monitoring.FaultEvent`).
        max_camera_age: the bound on the camera's age (s).
        metrics: the run's metrics (crease time).
        path_start: when the path starts (s).
        out: PNG path.
    """
    t = log["t"]
    phase = log["phase"]
    fig, (a0, a1, a2) = plt.subplots(3, 1, figsize=(7, 5.6), sharex=True,
                                     gridspec_kw={"height_ratios": [1.2, 1.0, 1.2]})
    # phases as coloured spans; degraded and fault stand out
    for code, name in enumerate(_PHASE_NAMES):
        on = phase == code
        if on.any():
            a0.fill_between(t, 0, 1, where=on, step="post",
                            alpha=0.7 if name in ("fault", "degraded") else 0.25,
                            color=_PHASE_COLOURS[name], label=name, lw=0)
    a0.set_yticks([])
    a0.set_ylim(0, 1)
    a0.legend(fontsize=7, ncol=6, loc="upper center", bbox_to_anchor=(0.5, -0.02))
    a0.set_title(f"Safety: phases, sensors in use, camera age; {len(events)} fault event(s)")
    by_time: dict[float, list[str]] = {}
    for e in events:  # one label per instant: "excluded, degraded"
        kinds = by_time.setdefault(round(e.time, 3), [])
        if e.kind not in kinds:
            kinds.append(e.kind)
    for when, kinds in by_time.items():
        a0.axvline(when, color="k", lw=0.6)
        a0.text(when, 0.97, " " + ", ".join(kinds), rotation=90, fontsize=6, va="top")
    # sensors in use: one row per sensor
    used = log["sensors_used"]
    n = int(np.nanmax(np.log2(np.where(used > 0, used, 1)))) + 1 if np.isfinite(used).any() \
        else 0
    n = max(n, log.n_sensors)
    for i in range(n):
        bit = np.where(np.isfinite(used), (used.astype(np.int64, copy=False) >> i) & 1, 0)
        a1.fill_between(t, i + 0.1, i + 0.9, where=bit > 0, step="post", color="tab:green",
                        alpha=0.7, lw=0)
        a1.fill_between(t, i + 0.1, i + 0.9, where=bit == 0, step="post", color="tab:red",
                        alpha=0.25, lw=0)
    a1.set_yticks(np.arange(n) + 0.5, [f"s{i + 1}" for i in range(n)])
    a1.set_ylim(0, n)
    a1.set_ylabel("in use")
    age = log["cam_age"]
    age_ms = np.where(np.isfinite(age), age, np.nan) * 1e3
    bound = max_camera_age * 1e3
    a2.plot(t, age_ms, lw=1.0, label="platform tag's age")
    a2.axhline(bound, color="tab:red", lw=0.8, ls="--", label=f"bound {bound:.0f} ms")
    top = float(np.nanmax(age_ms)) if np.isfinite(age_ms).any() else bound
    a2.set_ylim(0.0, max(1.3 * bound, min(top * 1.1, 6.0 * bound)))
    a2.set_ylabel("camera age (ms)")
    a2.set_xlabel("time (s)")
    a2.legend(fontsize=7)
    a2.grid(alpha=0.3)
    for ax in (a1, a2):
        _events(ax, metrics, path_start)
    return _save(fig, out)

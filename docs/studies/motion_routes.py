"""Following while moving: floor-relative deviations of a run, per law, scene and camera.

A compact, local measure of what docs/studies.md "Following while moving: routes" reports
(the official motion metrics of ``metrics.json`` are defined in ``study/metrics.py``). From a
run's log (``study/log.py`` columns) and the drawn calibration offsets of its sensors:

* beam i's deviation from its floor: ``strue_i + offset_i − s*`` (m) — what the reading
  would be without noise, minus s*; zero when the platform holds the beam at its at-rest value;
* the mean of the beams' deviations (the mean-of-beams distance against its floor);
* while moving: the ticks of phase ``path``; RMS and max of the mean's deviation, max of the
  leading beam's (sensor 1, which leads along +y_w on the built-in scenes);
* reconvergence: from the first tick, once a sensor is within ``crease_reach`` of a crease,
  at which the mean's deviation exceeds 1 mm to the end of the last such tick (0: never);
* tilt deviation from its floor: the angle between z_p and the normal of the plane the
  noiseless readings give (``tasks.estimate_plane``, beam ``normal``) — zero when the
  platform is where its sensors put it at rest; RMS while moving, off the creases (no
  sensor within 0.1 m of a crease, the layout's diameter plus the cones).

Usage (from the repository root)::

    PYTHONPATH=src python docs/studies/motion_routes.py \\
        --scenes acrobot,cogiro,examples/surfaces/floor_and_panel.toml,examples/surfaces/cylinder.toml \\
        --laws gpm,gpm-full,gpm-preview --cameras statistical,rendered --seeds 0-4

prints one row per scene, camera and law: the median and the worst over the seeds.
``--set KEY=VALUE`` applies a scenario override to every run; ``--preview FIELD=VALUE``
changes a :class:`~cdprfollow.control.preview.PreviewConfig` field of the preview laws in this
process (``--preview adaptive_window=true``); ``--event-step H`` runs the loop event-driven
(``Rates.event_step`` = H s, a command on each fresh distance reading, as the ROS 2 controller
node runs it; there is no scenario field for it, the script replaces the built experiment's
rates); ``--csv FILE`` writes the per-run rows. The
column ``metric_tilt_deg`` is ``metrics.json``'s ``motion.tilt.off_creases.rms_deg`` (the tilt
against the true normal under the platform's origin, ``study/metrics.py``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import sys
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from cdprfollow.control import controller, preview
from cdprfollow.control.tasks import estimate_plane
from cdprfollow.errors import ModelError
from cdprfollow.sim.record import PHASES
from cdprfollow.study import experiment
from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.scenario.loading import load_scenario

TARGETS = {"mean_rms_mm": 0.7, "mean_max_mm": 2.5, "lead_max_mm": 6.0, "reconv_s": 2.0,
           "tilt_rms_deg": 0.5}
"""The issue's targets (upper bounds) for each column."""

OFF_CREASE = 0.10
"""A tick is off the creases when no sensor is within this (m, along y_w) of one."""


def _sensor_y(log: Any, positions: np.ndarray) -> np.ndarray:
    """y_w of each sensor at every tick (true pose), (T, n)."""
    w, x, y, z = (log[f"true_q{k}"] for k in "wxyz")
    row = np.column_stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)])
    return log["true_y"][:, None] + row @ positions.T


def motion_deviations(log: Any, offsets: np.ndarray, positions: np.ndarray,
                      desired_distance: float, creases: Sequence[float],
                      crease_reach: float = 0.03, band: float = 1e-3) -> dict[str, float]:
    """The floor-relative deviations of one run (see the module docstring).

    Args:
        log: the run's :class:`~cdprfollow.study.log.RunLog` (or anything indexable by column).
        offsets: the sensors' calibration offsets (m), (n,).
        positions: the sensors' nominal positions in F_p (m), (n, 3) (the layout the
            controller knows; the tilt's plane).
        desired_distance: s* (m).
        creases: y_w (m) of the creases the path crosses.
        crease_reach: a crease is looked for once a sensor is this close (m).
        band: the reconvergence band (m).

    Returns:
        ``mean_rms_mm``, ``mean_max_mm``, ``lead_max_mm``, ``reconv_s``, ``tilt_rms_deg``,
        ``tilt_max_deg`` (off the creases, while moving).
    """
    n = positions.shape[0]
    t = log["t"]
    strue = np.column_stack([log[f"strue_{i + 1}"] for i in range(n)])
    dev = strue + offsets - desired_distance                       # (T, n), NaN off sensor ticks
    sampled = np.isfinite(dev).all(axis=1)
    moving = (log["phase"] == PHASES["path"]) & sampled
    mean = dev.mean(axis=1)
    out: dict[str, float] = {}
    mv = mean[moving]
    out["mean_rms_mm"] = float(np.sqrt(np.mean(mv ** 2)) * 1e3) if mv.size else np.nan
    out["mean_max_mm"] = float(np.max(np.abs(mv)) * 1e3) if mv.size else np.nan
    out["lead_max_mm"] = float(np.max(np.abs(dev[moving, 0])) * 1e3) if mv.size else np.nan
    ys = _sensor_y(log, positions)
    if creases:
        near = np.zeros(t.shape, dtype=bool)
        for c in creases:
            near |= np.any(np.abs(ys - c) <= crease_reach, axis=1)
        start = int(np.argmax(near)) if near.any() else len(t)
        off = np.zeros(t.shape, dtype=bool)
        off[start:] = sampled[start:] & (np.abs(mean[start:]) > band)
        if off.any():
            first, last = int(np.argmax(off)), int(np.nonzero(off)[0][-1])
            out["reconv_s"] = float(t[min(last + 1, len(t) - 1)] - t[first])
        else:
            out["reconv_s"] = 0.0
    else:
        out["reconv_s"] = np.nan
    clear = moving.copy()
    for c in creases:
        clear &= ~np.any(np.abs(ys - c) <= OFF_CREASE, axis=1)
    tilts = []
    for k in np.flatnonzero(clear):
        try:
            normal, _ = estimate_plane(positions, strue[k] + offsets, beam="normal")
        except ModelError:
            continue
        tilts.append(np.arccos(np.clip(normal[2], -1.0, 1.0)))
    ta = np.degrees(np.array(tilts))
    out["tilt_rms_deg"] = float(np.sqrt(np.mean(ta ** 2))) if ta.size else np.nan
    out["tilt_max_deg"] = float(np.max(ta)) if ta.size else np.nan
    return out


def measure(scene: str, law: str, camera: str, seed: int,
            overrides: Sequence[str] = ()) -> dict[str, Any]:
    """Run one scenario with ``task.law`` and ``camera.model`` set; its deviations and the
    official crease metrics of ``metrics.json``."""
    s = load_scenario(scene, [f"task.law={law}", f"camera.model={camera}", *overrides],
                      seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = run_experiment(s, None, make_figures=False)
    world, ms = r.experiment.world, r.experiment.metric_settings
    dev = motion_deviations(r.log, world.sensors.calibration_offsets,
                            np.asarray(ms.sensor_positions, dtype=float),  # nominal layout
                            ms.desired_distance, ms.creases, ms.crease_reach)
    row: dict[str, Any] = {"scene": scene, "law": law, "camera": camera, "seed": seed, **dev}
    row["max_transient_mm"] = r.metrics.get("max_transient_mm")
    row["metric_reconv_s"] = r.metrics.get("reconvergence_time_s")
    row["final_mm"] = r.metrics.get("final_distance_error_mm")
    tilt = ((r.metrics.get("motion") or {}).get("tilt") or {}).get("off_creases") or {}
    row["metric_tilt_deg"] = tilt.get("rms_deg")
    row["tension_min_n"] = r.metrics.get("tension_min_n")
    row["completed"] = r.metrics.get("completed")
    return row


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


COLUMNS = ("mean_rms_mm", "mean_max_mm", "lead_max_mm", "reconv_s", "tilt_rms_deg",
           "metric_reconv_s", "metric_tilt_deg", "tension_min_n")


def set_preview_defaults(fields: Sequence[str]) -> preview.PreviewConfig:
    """Make ``PreviewConfig`` with ``fields`` (``NAME=VALUE``, VALUE JSON or a bare string) the preview model's default in
    this process (the controller builds :class:`~cdprfollow.control.preview.PreviewModel`
    with its default config); returns that config."""
    kw = {}
    for f in fields:
        name, _, value = f.partition("=")
        try:
            kw[name.strip()] = json.loads(value)
        except json.JSONDecodeError:  # a bare string: change_fit=hinge
            kw[name.strip()] = value
    cfg = dataclasses.replace(preview.PreviewConfig(), **kw)
    preview.PreviewModel.__init__.__defaults__ = (cfg,)
    controller.PreviewConfig = lambda: cfg  # type: ignore[assignment,misc]  # the controller's base
    return cfg


def set_event_step(step: float) -> None:
    """Run every experiment of this process event-driven: the built experiment's
    ``Rates.event_step`` set to ``step`` (s; it must divide ``control.period``)."""
    build = experiment.build_experiment

    def build_events(s: Any) -> Any:
        exp = build(s)
        return dataclasses.replace(exp, rates=dataclasses.replace(exp.rates, event_step=step))

    experiment.build_experiment = build_events  # type: ignore[assignment]


def _cell(values: list[float], column: str) -> str:
    v = np.array([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if not v.size:
        return "—"
    worst = v.min() if column == "tension_min_n" else v.max()
    mark = ""
    if column in TARGETS:
        mark = " ✓" if worst <= TARGETS[column] else " ✗"
    return f"{np.median(v):.2f} ({worst:.2f}){mark}"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="acrobot")
    ap.add_argument("--laws", default="gpm")
    ap.add_argument("--cameras", default="statistical")
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--preview", action="append", default=[], dest="preview")
    ap.add_argument("--event-step", type=float, default=0.0)
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    if args.event_step > 0.0:
        set_event_step(args.event_step)
        print(f"event-driven loop: event_step = {args.event_step:g} s", flush=True)
    if args.preview:
        print(f"preview: {set_preview_defaults(args.preview)}", flush=True)
    rows = []
    for scene in args.scenes.split(","):
        for camera in args.cameras.split(","):
            for law in args.laws.split(","):
                group = [measure(scene, law, camera, seed, args.overrides)
                         for seed in _seeds(args.seeds)]
                rows.extend(group)
                cells = " | ".join(_cell([g[c] for g in group], c) for c in COLUMNS)
                print(f"| {scene.split('/')[-1]} | {camera} | {law} | {cells} |", flush=True)
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    print("| scene | camera | law | " + " | ".join(COLUMNS) + " |  (median (worst) over seeds)")
    sys.exit(main())

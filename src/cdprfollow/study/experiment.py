"""Run a built experiment and write its outputs (log, metrics, figures, report, run.mcap).

The world and the controller are built by :mod:`cdprfollow.study.build`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
from threadpoolctl import threadpool_limits

from cdprfollow.study import figures

from cdprfollow.control.controller import ControlOutput, SurfaceFollowingController
from cdprfollow.errors import OutputError, RunInterrupted, ScenarioError
from cdprfollow.sim.faults import SENSOR_FAULTS
from cdprfollow.study.build import Experiment, build_experiment
from cdprfollow.files import write_json_atomic, write_text_atomic
from cdprfollow.study.files import events_csv
from cdprfollow.study.log import RunLog
from cdprfollow.study.mapping import PLY_NAME, run_map, write_map
from cdprfollow.study.metrics import compute_metrics, coverage_metrics
from cdprfollow.study.build import coverage_settings
from cdprfollow.sim.plants import Plant
from cdprfollow.study.report import all_passed, check_reasons, outcome_checks, write_report
from cdprfollow.study.scenario import Scenario
from cdprfollow.study import budget, rundir
from cdprfollow.study.signals import deferred, interruptible
from cdprfollow.sim.world import Rates, World
from cdprfollow.sim.world import simulate as simulate_loop

if TYPE_CHECKING:
    from cdprfollow.viz.foxglove_log import StaticScene
    from cdprfollow.viz.live import LiveView

REAL_TIME_TARGETS = {"kinematic": 50.0, "elastic": 50.0, "mujoco": 20.0}
"""Real-time factor each plant aims at (reported, not an outcome check; ``make bench``
measures speed): the MuJoCo plant runs its physics at ≥ 1 kHz, i.e. 100 dynamic steps per
0.1 s control tick."""

RENDERED_CAMERA_TARGET = 1.0
"""Real-time factor a run with ``camera.model = "rendered"`` must reach: rendering and
detecting every 30 fps frame must keep up with the camera (real time), not 50×."""


def real_time_target(s: Scenario) -> float:
    """The real-time factor this scenario aims at (information in ``metrics.json``)."""
    if s.camera.model == "rendered":
        return RENDERED_CAMERA_TARGET
    return REAL_TIME_TARGETS[s.plant.model]


@dataclass
class RunResult:
    """What a run produced."""

    experiment: Experiment
    log: RunLog
    metrics: dict[str, Any]
    out_dir: Path | None
    surface_map: Any = None
    """The surface the run measured (:class:`cdprfollow.control.surface_map.MapPoints`)."""


def simulate(world: World, controller: SurfaceFollowingController, duration: float,
             rates: Rates = Rates(), log: RunLog | None = None,
             on_tick: Callable[[float, ControlOutput], None] | None = None) -> RunLog:
    """Run the closed loop (:func:`cdprfollow.sim.world.simulate`) into a run log.

    Args:
        world: the truth.
        controller: the controller under test (receives measurements only).
        duration: simulated time (s).
        rates: periods and latencies.
        log: where to record every tick (None: a new in-memory log of ``world``,
            :meth:`RunLog.for_world`).
        on_tick: optional callback after each control tick.

    Returns:
        The log.
    """
    log = log if log is not None else RunLog.for_world(world)
    simulate_loop(world, controller, duration, rates, log, on_tick=on_tick)
    return log


def check_out_dir(out_dir: Path, force: bool) -> None:
    """Refuse, before anything runs, an ``out_dir`` that holds a run (without ``force``),
    is busy or cannot be written; nothing is removed here (that happens under the lock)."""
    with rundir.locked(Path(out_dir)) as out:
        if rundir.holds_run(out) and not force:
            raise OutputError(f"--out {out}: already holds a run; choose another directory "
                              f"or pass --force to overwrite it")


def prepare_out_dir(out_dir: Path, force: bool) -> None:
    """Make ``out_dir`` ready for a run: refuse one that holds a run unless ``force``, which
    clears the old run first (:func:`cdprfollow.study.rundir.clear_run`). Call it while
    holding the directory's lock."""
    if rundir.holds_run(out_dir) and not force:
        raise OutputError(f"--out {out_dir}: already holds a run; choose another directory "
                          f"or pass --force to overwrite it")
    if force:
        rundir.clear_run(out_dir)


def run_experiment(s: Scenario, out_dir: Path | None = None, *, force: bool = False,
                   make_figures: bool = True, live: Any = None,
                   allow_large: bool = False,
                   on_start: Callable[[], None] | None = None) -> RunResult:
    """Run a scenario; with ``out_dir``, write log, metrics, figures and report there.

    With ``out_dir``, the run holds the directory's lock from start to end (a second run into
    it stops at once), clears a previous run before writing (``force``), writes temporaries
    into its staging folder, and — if SIGINT or SIGTERM arrives at any moment, in the loop
    or while the outputs are written — leaves a ``metrics.json`` that says it was
    interrupted and in which phase (docs/faults.md).

    Args:
        s: the scenario.
        out_dir: output directory (None: in memory only).
        force: overwrite a directory that already holds a run.
        make_figures: draw the figures and the report (needs ``out_dir``).
        live: a :class:`cdprfollow.viz.live.LiveView` that serves the run on a local Foxglove
            WebSocket while it runs (its pacing is left out of the wall time).
        allow_large: lift the run limits of :mod:`cdprfollow.study.budget`.
        on_start: called once the run is built and checked, just before it starts (a
            progress line: a refused scenario then prints nothing but its error).

    Returns:
        The run's log and metrics; with ``out_dir``, ``run.mcap`` too when the Foxglove SDK
        is installed (:mod:`cdprfollow.viz.foxglove_log`).

    Raises:
        ScenarioError: the run exceeds the limits (before anything is written).
        OutputError: ``out_dir`` is busy, holds a run (without ``force``) or is unusable.
        RunInterrupted: SIGINT/SIGTERM; what was written so far is kept.
    """
    exp = build_experiment(s)
    budget.check(s, allow_large=allow_large, n_cables=exp.world.plant.robot.n_cables)
    if on_start is not None:
        on_start()
    if out_dir is None:
        with interruptible():
            return _run(exp, None, make_figures, live)
    with rundir.locked(Path(out_dir)) as out, rundir.staging(out):
        prepare_out_dir(out, force)
        with interruptible():
            return _run(exp, out, make_figures, live)


def _run(exp: Experiment, out_dir: Path | None, make_figures: bool, live: Any) -> RunResult:
    """The loop, then the outputs; on SIGINT/SIGTERM an "interrupted" metrics.json."""
    s, w = exp.scenario, exp.world
    log = RunLog.for_world(w, (out_dir / "log.csv") if out_dir is not None else None,
                           desired_distance=s.task.desired_distance)
    phase = "loop"
    try:
        start = time.perf_counter()
        from cdprfollow.viz.foxglove_log import CameraFrames, chain

        frames = CameraFrames(w.camera) if out_dir is not None and CameraFrames.wanted(
            w.camera) else None  # the rendered camera's frames, for run.mcap
        counts = _CommandCounter(chain(bind_live(live, exp) if live is not None else None,
                                       frames))
        # The loop works on tiny matrices: BLAS threads only add synchronisation overhead.
        with threadpool_limits(limits=1, user_api="blas"):
            try:
                simulate(w, exp.controller, s.simulation.duration, exp.rates, log,
                         on_tick=counts)
            finally:
                log.close()
        # the simulation's own time: the live view's pacing and the writing of log.csv are
        # left out, as the figures, run.mcap and the report are
        wall = (time.perf_counter() - start - (live.idle_s if live is not None else 0.0)
                - log.write_time)
        phase = "metrics"
        smap, map_metrics = run_map(exp, log)
        metrics = run_metrics(exp, log, s.simulation.duration, {
            "surface_map": map_metrics,
            "wall_time_s": wall, "real_time_factor": s.simulation.duration / wall,
            "log_write_time_s": log.write_time,
            "real_time_factor_target": real_time_target(s),
            **safety_metrics(exp.controller, counts)})
        if out_dir is not None:
            for phase in _write_outputs(exp, log, metrics, out_dir, make_figures, smap,
                                        frames.images if frames is not None else ()):
                pass
    except RunInterrupted as exc:
        if out_dir is not None:
            with deferred():
                _write_interrupted(out_dir, s, log, exp.controller, exc, phase)
        raise
    except OSError as exc:  # a full disk (ENOSPC) or an output that cannot be written
        error = exc if isinstance(exc, OutputError) else OutputError(
            f"{out_dir}: cannot write the run's outputs ({exc.strerror or exc}) while "
            f"writing {phase}")
        if out_dir is not None:
            with deferred():
                _write_failed(out_dir, s, log, exp.controller, str(error), phase)
        raise error from None
    return RunResult(exp, log, metrics, out_dir, smap)


def _write_failed(out_dir: Path, s: Scenario, log: RunLog,
                  controller: SurfaceFollowingController, message: str, phase: str) -> None:
    """What a run that could not write its outputs leaves, if the disk still takes it: a
    ``metrics.json`` marked failed (``passed`` false, ``failed``: the error, ``phase``)."""
    try:
        log.close()
    except OSError:
        pass
    t = log["t"]
    metrics = {"scenario": s.name, "seed": s.simulation.seed, "interrupted": False,
               "failed": message, "phase": phase, "passed": False, "ticks": int(t.size),
               "simulated_time_s": float(t[-1]) if t.size else 0.0,
               "fault_events": len(controller.events)}
    try:
        write_json_atomic(out_dir / "metrics.json", metrics)
    except OSError:
        pass  # nothing more can be written: the one-line error says why


def _write_outputs(exp: Experiment, log: RunLog, metrics: dict[str, Any], out_dir: Path,
                   make_figures: bool, smap: Any = None, images: Any = ()) -> Iterator[str]:
    """Write a finished run's files, yielding the name of each phase as it starts."""
    s = exp.scenario
    yield "events"
    write_json_atomic(out_dir / "scenario.json", s.to_dict())
    write_text_atomic(out_dir / "events.csv", events_csv(exp.controller.events))
    if smap is not None:
        yield "surface_map"
        write_map(out_dir / PLY_NAME, smap)
    yield "mcap"
    from cdprfollow.viz.foxglove_log import run_mcap

    extra = {"images": images} if len(images) else {}  # the rendered camera's frames
    mcap_line = run_mcap(experiment_scene(exp), log.as_columns(), out_dir,
                         run_metadata(s), **extra)  # run.mcap, or why it is not there
    if make_figures:
        yield "figures"
        draw_figures(exp, log, metrics, out_dir)
        yield "report"
        write_report(out_dir, s.name, metrics, s.task.settling_time,
                     notes=report_notes(s, metrics) + coverage_notes(s, metrics) + [mcap_line])
    yield "metrics.json"
    # last: a metrics.json marks a complete run (prepare_out_dir looks for it)
    write_json_atomic(out_dir / "metrics.json", metrics)


def experiment_scene(exp: Experiment, path: np.ndarray | None = None) -> StaticScene:
    """The static scene of a built experiment for the Foxglove views: true robot, true
    (analytic) surface, true tags, the camera."""
    from cdprfollow.viz.foxglove_log import static_scene

    s, w = exp.scenario, exp.world
    spec = getattr(w.camera, "spec", None)
    return static_scene(
        w.plant.robot, w.surface, w.sensors.positions, tag_poses=w.tag_poses,
        tag_sizes={"start": s.tags.start.size, "target": s.tags.target.size,
                   "mp": s.tags.mp_size},
        mp_tag_mounting=w.mp_tag_mounting,
        camera_pose=getattr(spec, "pose", None), path=path)


def run_metadata(s: Scenario) -> dict[str, str]:
    """The ``"run"`` metadata of ``run.mcap``: scenario, seed, duration."""
    return {"scenario": s.name, "seed": str(s.simulation.seed),
            "duration_s": f"{s.simulation.duration:g}"}


def bind_live(live: LiveView, exp: Experiment) -> Callable[[float, ControlOutput], None]:
    """Feed the live view from a built experiment: its scene, the truth of each tick, the
    planned path; return the loop's per-tick callback."""
    from cdprfollow.viz.foxglove_log import Tick

    controller, world = exp.controller, exp.world
    desired = exp.scenario.task.desired_distance
    path: list[Any] = [None, None]  # the trajectory, its drawn path

    def planned_path() -> np.ndarray | None:
        traj = controller.trajectory
        if traj is not None and traj is not path[0]:
            path[:] = [traj, np.array([traj.start_position, traj.goal_position])]
        return path[1]

    def tick(t: float, out: ControlOutput) -> Tick:
        plant = world.plant
        pose = plant.pose
        true_d = world.sensors.true_distances(pose, world.beam_surface)
        wp = out.waypoint.position if out.waypoint is not None else None
        return Tick(t=t, phase=out.phase, pose=pose, estimate=out.platform_pose,
                    tensions=np.asarray(plant.tensions, dtype=float),
                    distances=np.asarray(out.e1, dtype=float) + desired, true_distances=true_d,
                    e1=out.e1, e2=out.e2, cable_velocity=out.cable_velocity,
                    saturation=out.saturation, waypoint=wp,
                    dist_err=float(np.mean(true_d) - desired))

    return live.bind(experiment_scene(exp), tick, planned_path)


def run_metrics(exp: Experiment, log: RunLog, simulated_time: float,
                extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every metric of a finished run and its outcome checks (``metrics.json``).

    Args:
        exp: the experiment that ran.
        log: its log.
        simulated_time: how long it ran (s).
        extra: more metrics to include before the checks are evaluated (wall time, …).
    """
    s, w = exp.scenario, exp.world
    metrics = compute_metrics(log, w.sensors, w.beam_surface, exp.metric_settings)
    metrics.update({
        "scenario": s.name, "seed": s.simulation.seed, "simulated_time_s": simulated_time,
        "lambda1": s.lambda1, "designed_settling_time_s": s.task.settling_time,
        "tension_band_n": [s.robot.tension_min + s.robot.tension_margin, s.robot.tension_max],
        "calibration_offsets_mm": [float(v) * 1e3 for v in w.sensors.calibration_offsets],
    })
    metrics.update(extra or {})
    metrics["accuracy_ratio_gated"] = is_default_run(s)
    metrics.update(dynamics_metrics(log, w.plant, s.trajectory.start_time))
    metrics.update(coverage_metrics(log, coverage_settings(s), metrics.get("distance_floor_mm")))
    checks = outcome_checks(metrics, s.task.settling_time)
    metrics["checks"] = {c.name: c.passed for c in checks}
    metrics["passed"] = all_passed(checks)
    metrics["check_reasons"] = check_reasons(checks)
    return metrics


def is_default_run(s: Scenario) -> bool:
    """Whether ``s`` is the paper's default run: the built-in ``acrobot``, unchanged."""
    from cdprfollow.study.scenario import load_scenario

    return s.to_dict() == load_scenario("acrobot").to_dict()


class _CommandCounter:
    """``on_tick`` callback counting saturated and rate-limited commands (then chaining)."""

    def __init__(self, chained: Any = None) -> None:
        self.ticks = self.saturated = self.rate_limited = self.path_slowed = 0
        self.chained = chained

    def __call__(self, t: float, out: Any) -> None:
        self.ticks += 1
        self.saturated += out.saturation < 1.0
        self.rate_limited += out.rate_limited
        self.path_slowed += out.path_scale < 1.0
        if self.chained is not None:
            self.chained(t, out)


def safety_metrics(controller: SurfaceFollowingController,
                   counts: _CommandCounter | None = None) -> dict[str, Any]:
    """The run's fault events by kind, the pre-flight result, saturation counts."""
    kinds: dict[str, int] = {}
    for e in controller.events:
        kinds[e.kind] = kinds.get(e.kind, 0) + 1
    pre = controller.preflight_result
    out: dict[str, Any] = {
        "interrupted": False,
        "fault_events": len(controller.events),
        "fault_event_kinds": kinds,
        "first_fault_event": (controller.events[0].message if controller.events else None),
        "path_refused": controller.refused,
        "preflight": pre.message if pre is not None else None,
        "preflight_feasible": pre.feasible if pre is not None else None,
        "preflight_worst_margin_n": pre.worst_margin if pre is not None else None,
    }
    if counts is not None and counts.ticks:
        out["saturated_ticks"] = counts.saturated
        out["rate_limited_ticks"] = counts.rate_limited
        out["path_slowed_ticks"] = counts.path_slowed
    out["path_delay_s"] = controller.path_delay
    return out


def _write_interrupted(out_dir: Path, s: Scenario, log: RunLog,
                       controller: SurfaceFollowingController, exc: RunInterrupted,
                       phase: str = "loop") -> None:
    """What an interrupted run leaves: its events and a metrics.json that says so.

    ``phase`` is where the signal arrived: ``loop``, ``metrics``, ``events``,
    ``surface_map``, ``mcap``, ``figures``, ``report`` or ``metrics.json``.
    """
    log.close()
    t = log["t"]
    metrics = {"scenario": s.name, "seed": s.simulation.seed, "interrupted": True,
               "signal": exc.signal_name, "phase": phase, "passed": False,
               "ticks": int(t.size),
               "simulated_time_s": float(t[-1]) if t.size else 0.0,
               "fault_events": len(controller.events)}
    write_text_atomic(out_dir / "events.csv", events_csv(controller.events))
    write_json_atomic(out_dir / "metrics.json", metrics)


def dynamics_metrics(log: RunLog, plant: Plant, path_start_time: float) -> dict[str, Any]:
    """Swing and physics rate of a dynamic plant (none for the quasi-static plants).

    ``swing_max_mm`` / ``swing_rms_mm``: largest and RMS distance between the dynamic pose and
    the quasi-static pose of the same unstretched lengths once the path has started (the
    log's ``swing`` column); ``swing_rot_max_deg`` likewise for the orientation;
    ``speed_max_mm_s``: the platform's peak speed; ``physics_rate_hz``: physics steps per
    simulated second.
    """
    if "swing" not in log.columns:
        return {}
    t = log["t"]
    on_path = t >= path_start_time
    swing, swing_rot = log["swing"][on_path], log["swing_rot"][on_path]
    out: dict[str, Any] = {
        "swing_max_mm": float(np.nanmax(swing)) * 1e3 if swing.size else float("nan"),
        "swing_rms_mm": float(np.sqrt(np.nanmean(swing ** 2))) * 1e3 if swing.size
        else float("nan"),
        "swing_rot_max_deg": math.degrees(float(np.nanmax(swing_rot))) if swing.size
        else float("nan"),
        "speed_max_mm_s": float(np.nanmax(log["speed"])) * 1e3,
    }
    rate = getattr(plant, "physics_rate", None)
    if rate is not None:
        out["physics_rate_hz"] = float(rate)
    return out


def report_notes(s: Scenario, metrics: dict[str, Any] | None = None) -> list[str]:
    """Notes printed in the report about how this simulation relates to the paper."""
    m = metrics or {}
    dynamic = []
    if s.plant.model == "mujoco":
        dynamic = [
            f"MuJoCo plant: physics at {m.get('physics_rate_hz', float('nan')):.0f} Hz, "
            f"control at {1.0 / s.control.period:.0f} Hz; platform mass {s.robot.mass:g} kg with "
            "the inertia of its 0.18 × 0.18 × 0.15 m box; elastic cables that only pull "
            f"(EA/L0, damping τ = {s.plant.damping_time * 1e3:g} ms); winches with a "
            f"{s.plant.winch_time_constant * 1e3:g} ms velocity lag. Real-time factor "
            f"{m.get('real_time_factor', float('nan')):.0f}× (target "
            f"{REAL_TIME_TARGETS['mujoco']:g}×).",
            f"Swing on the path (dynamic pose against the quasi-static pose of the same "
            f"unstretched lengths): max {m.get('swing_max_mm', float('nan')):.3f} mm, RMS "
            f"{m.get('swing_rms_mm', float('nan')):.3f} mm, max "
            f"{m.get('swing_rot_max_deg', float('nan')):.3f}°. "
            + ("The distance beams hit the MuJoCo geometry (MuJoCo's ray casts) behind the "
               "same beam model (docs/plants.md)." if s.plant.sensor_geometry == "mujoco" else
               "The distance beams hit the same analytic surface as with the other plants "
               "(docs/plants.md)."),
        ]
    return dynamic + [
        f"λ1 = ln(1/{s.task.settling_band:g})/{s.task.settling_time:g} s = {s.lambda1:.3f} 1/s "
        f"(the paper gives the settling time, not the gain); r_λ = {s.task.gain_ratio:g}.",
        f"Plant: {s.plant.model}; the true robot differs from the controller's model "
        f"(exit points σ {s.robot.errors.exit_point_std * 1e3:g} mm, anchors σ "
        f"{s.robot.errors.anchor_std * 1e3:g} mm, EA σ {s.robot.errors.stiffness_rel_std:.0%}).",
        ("Camera: rendered 640 × 480 frames of the tags, OpenCV's AprilTag detector, IPPE poses "
         "with the drawn calibration errors, and the reference-tag chain into F_w "
         "(cdprfollow.sim.sensors.rendered)." if s.camera.model == "rendered" else
         "Camera: statistical model with per-run biases that do not cancel between the "
         "platform tag and the target tag (docs/design.md §5)."),
        "Distance errors are against ground truth (true beams on the true surface); the "
        "floors are what the drawn calibration offsets alone impose.",
    ] + safety_notes(s, m)


def safety_notes(s: Scenario, m: dict[str, Any]) -> list[str]:
    """Report lines on the pre-flight check, the fault events and the saturation counts."""
    notes = []
    if m.get("preflight") is not None:
        verdict = "accepted" if m.get("preflight_feasible") else "REFUSED"
        notes.append(f"Pre-flight {verdict}: {m['preflight']}.")
    if s.faults:
        def what(f: Any) -> str:
            if f.kind in ("push", "stop"):
                return "platform" if f.kind == "push" else "stop input"
            return f"sensor {f.sensor}" if f.kind in SENSOR_FAULTS else f"tag {f.tag}"

        injected = "; ".join(f"{f.kind} ({what(f)}) from {f.start:g} s for {f.duration:g} s"
                             for f in s.faults)
        notes.append(f"Injected faults: {injected}.")
    n = m.get("fault_events", 0)
    if n:
        kinds = ", ".join(f"{k} ×{v}" for k, v in m.get("fault_event_kinds", {}).items())
        notes.append(f"Fault events: {n} ({kinds}); first: {m.get('first_fault_event')}. "
                     "Every event is in events.csv (docs/faults.md).")
    else:
        notes.append("Fault events: none (events.csv is empty).")
    if "saturated_ticks" in m:
        notes.append(f"Commands scaled by the velocity limit on {m['saturated_ticks']} ticks and "
                     f"by the acceleration limit on {m['rate_limited_ticks']} ticks.")
    if m.get("path_slowed_ticks"):
        notes.append(f"The path slowed within the velocity limit (`control.saturation`) on "
                     f"{m['path_slowed_ticks']} ticks: it ran {m['path_delay_s']:.2f} s behind "
                     f"its planned profile at the end.")
    return notes


def draw_figures(exp: Experiment, log: RunLog, metrics: dict[str, Any], out_dir: Path) -> None:
    """Draw every figure of a run into ``out_dir``."""
    s = exp.scenario
    ts = s.trajectory.start_time
    figures.fig6_distance_error(log, metrics, ts, out_dir / "fig6_distance_error.png")
    figures.fig7a_vision_position(log, metrics, ts, out_dir / "fig7a_vision_position.png")
    figures.fig7b_vision_rotation(log, metrics, ts, out_dir / "fig7b_vision_rotation.png")
    figures.fig8_ground_truth(log, metrics, ts, out_dir / "fig8_ground_truth.png")
    box = exp.world.plant.robot.platform_size  # (x, y, z) m; the side view draws y and z
    figures.side_view(log, exp.world.surface, exp.world.sensors.positions,
                      exp.world.tag_poses, out_dir / "side_view.png",
                      platform_size=(box[1], box[2]) if box is not None else (0.18, 0.15))
    figures.truth(log, metrics, ts, out_dir / "truth.png")
    figures.pose_error(log, metrics, ts, out_dir / "pose_error.png")
    figures.trajectory_3d(log, exp.world.surface, exp.world.tag_poses,
                          out_dir / "trajectory_3d.png",
                          platform_size=(box[0], box[1], box[2]) if box is not None
                          else (0.18, 0.18, 0.15))
    figures.tensions(log, (s.robot.tension_min, s.robot.tension_margin, s.robot.tension_max),
                     metrics, ts, out_dir / "tensions.png")
    camera = exp.world.camera
    if hasattr(camera, "draw_detections") and getattr(camera, "last_frame", None) is not None:
        import cv2

        cv2.imwrite(str(out_dir / "camera_frame.png"), camera.draw_detections())
    if "swing" in log.columns:
        figures.swing(log, metrics, ts, out_dir / "swing.png")
    figures.safety(log, exp.controller.events, exp.controller.config.monitor.max_camera_age,
                   metrics, ts, out_dir / "safety.png")
    if s.trajectory.path != "line":  # an inspection path: its coverage on the true surface
        from cdprfollow.study.coverage_figure import coverage_figure

        traj = exp.controller.trajectory
        coverage_figure(log, exp.world.surface, coverage_settings(s), metrics,
                        out_dir / "coverage.png", getattr(traj, "vertices", None))


def coverage_notes(s: Scenario, m: dict[str, Any]) -> list[str]:
    """The report's line on the area followed (an inspection path: with its figure)."""
    area, frac = m.get("coverage_area_m2"), m.get("coverage_fraction")
    if area is None:
        return []
    line = (f"Coverage: {area * 1e4:.0f} cm² followed within "
            f"±{m.get('coverage_tolerance_mm', float('nan')):.2f} mm of s* (true distances, "
            f"a {m.get('coverage_footprint_mm', float('nan')):.0f} mm footprint)")
    if frac is not None and math.isfinite(frac):
        line += f", {100 * frac:.1f} % of the raster's rectangle"
    return [line + (" (coverage.png)." if s.trajectory.path != "line" else ".")]

"""Build a run from a scenario, run it, and write its outputs.

Truth and belief are built apart (docs/design.md §4): the *world* gets the true robot (nominal
geometry plus drawn errors), the true surface, the sensors with their drawn offsets and the
camera with its drawn biases; the *controller* gets the nominal robot, the nominal sensor
layout and the nominal tag mounting, and nothing else.

Random draws come from independent streams of one seed (``numpy.random.SeedSequence``), so
changing, say, the camera model does not change the drawn robot errors.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from cdprfollow.study import figures

from cdprfollow.model import robots

from cdprfollow.model import spatial
from cdprfollow.model.cdpr import Cdpr
from cdprfollow.control.controller import ControllerConfig, SurfaceFollowingController
from cdprfollow.errors import RunInterrupted, ScenarioError
from cdprfollow.sim.faults import SENSOR_FAULTS, FaultInjector, FaultSpec
from cdprfollow.sim.perturb import perturbed_robot
from cdprfollow.study.files import events_csv, write_json_atomic, write_text_atomic
from cdprfollow.study.log import RunLog
from cdprfollow.study.metrics import MetricSettings, compute_metrics
from cdprfollow.control.monitoring import MonitorConfig
from cdprfollow.sim.plants import ElasticPlant, KinematicPlant, Plant
from cdprfollow.study.report import outcome_checks, write_report
from cdprfollow.study.scenario import Scenario
from cdprfollow.sim.sensors.camera import CameraSpec, StatisticalCamera, TagSpec, look_at
from cdprfollow.sim.sensors.distance import DistanceSensorArray, DistanceSensorSpec
from cdprfollow.study.signals import interruptible
from cdprfollow.sim.world import Camera, Rates, World, simulate
from cdprfollow.sim.surfaces import Plane, Surface, fuselage_scene

LEVEL = np.diag([1.0, -1.0, -1.0])
"""ʷR_p of a level platform (z_p down, docs/design.md §1)."""

REAL_TIME_TARGETS = {"kinematic": 50.0, "elastic": 50.0, "mujoco": 20.0}
"""Real-time factor each plant must reach (the outcome check "speed"): the MuJoCo plant runs
its physics at ≥ 1 kHz, i.e. 100 dynamic steps per 0.1 s control tick."""

RENDERED_CAMERA_TARGET = 1.0
"""Real-time factor a run with ``camera.model = "rendered"`` must reach: rendering and
detecting every 30 fps frame must keep up with the camera (real time), not 50×."""


def real_time_target(s: Scenario) -> float:
    """The real-time factor the run's "speed" check asks of this scenario."""
    if s.camera.model == "rendered":
        return RENDERED_CAMERA_TARGET
    return REAL_TIME_TARGETS[s.plant.model]


_STREAMS = ("robot", "lengths", "sensors", "camera", "tension_noise")


def _rng_streams(seed: int) -> dict[str, np.random.Generator]:
    children = np.random.SeedSequence(seed).spawn(len(_STREAMS))
    return {name: np.random.default_rng(c) for name, c in zip(_STREAMS, children)}


def nominal_robot(s: Scenario) -> Cdpr:
    """The controller's model of the robot (as designed)."""
    base = robots.build_robot(s.robot.preset, mass=s.robot.mass, stiffness=s.robot.stiffness)
    return dataclasses.replace(base, center_of_mass=np.asarray(s.robot.center_of_mass),
                               tension_min=s.robot.tension_min, tension_max=s.robot.tension_max)


def build_surface(s: Scenario) -> Surface:
    """The true surface of the scenario."""
    if s.surface.kind == "plane":
        return Plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0))
    return fuselage_scene(crease_y=s.surface.crease_y, radius=s.surface.radius,
                          crease_slope_deg=s.surface.crease_slope_deg)


def tag_pose_on_surface(surface: Surface, xy: list[float], yaw_deg: float = 0.0) -> np.ndarray:
    """ʷT_tag of a tag stuck on the surface at (x, y): z_tag along the outward normal, x_tag
    along x_w projected on the tangent plane, then turned by ``yaw_deg`` about the normal."""
    x, y = float(xy[0]), float(xy[1])
    z = float(surface.height(np.array([x]), np.array([y]))[0])
    p = np.array([x, y, z])
    n = surface.normal(p[None, :])[0]
    ex = np.array([1.0, 0.0, 0.0]) - n[0] * n
    ex /= np.linalg.norm(ex)
    r = np.column_stack([ex, np.cross(n, ex), n])
    r = spatial.rotation_about(n, math.radians(yaw_deg)) @ r
    return spatial.make_pose(r, p)


def initial_pose(s: Scenario) -> np.ndarray:
    """The platform's initial pose: position, then roll/pitch/yaw (about x_w, y_w, z_w)
    applied to the level orientation."""
    roll, pitch, yaw = np.radians(s.initial.rpy_deg)
    r = (spatial.rotation_about([0, 0, 1], yaw) @ spatial.rotation_about([0, 1, 0], pitch)
         @ spatial.rotation_about([1, 0, 0], roll) @ LEVEL)
    return spatial.make_pose(r, s.initial.position)


def mp_tag_mounting(s: Scenario) -> np.ndarray:
    """Nominal ᵖT_tag of the platform tag: on the face that looks at the camera (+y_p),
    z_tag = +y_p, x_tag = x_p, y_tag = z_tag × x_tag = −z_p."""
    r = np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    return spatial.make_pose(r, s.tags.mp_position)


def controller_config(s: Scenario) -> ControllerConfig:
    """The controller's configuration from the scenario."""
    return ControllerConfig(
        desired_distance=s.task.desired_distance, lambda1=s.lambda1,
        gain_ratio=s.task.gain_ratio, law=s.task.law, interaction=s.task.interaction,
        beam="normal" if s.sensors.kind == "ultrasonic" else "ray",
        feedforward=s.task.feedforward, rtol=s.task.rtol,
        max_cable_velocity=s.control.max_cable_velocity,
        max_cable_acceleration=s.control.max_cable_acceleration, period=s.control.period,
        v_max=s.trajectory.v_max, a_max=s.trajectory.a_max,
        waypoint_period=s.trajectory.waypoint_period, path_start_time=s.trajectory.start_time,
        tension_task=s.control.tension.enabled, tension_gain=s.control.tension.gain,
        monitor=MonitorConfig(
            min_range=s.sensors.min_range, max_range=s.sensors.max_range,
            max_rate=s.safety.max_rate, jump_tolerance=s.safety.jump_tolerance,
            max_relative_jump=s.safety.max_relative_jump,
            stuck_time=s.safety.stuck_time, max_relative_tilt_deg=s.safety.max_relative_tilt_deg,
            max_distance_age=s.safety.max_distance_age, max_camera_age=s.safety.max_camera_age),
        preflight=s.safety.preflight,
        preflight_position_margin=s.safety.preflight_position_margin,
        preflight_spacing=s.safety.preflight_spacing, tension_margin=s.robot.tension_margin,
        slack_tension=s.safety.slack_tension, start_tolerance=s.safety.start_tolerance,
        start_timeout=s.safety.start_timeout)


def fault_injector(s: Scenario) -> FaultInjector | None:
    """The scenario's injected faults (``[[faults]]``), or None when there are none."""
    if not s.faults:
        return None
    return FaultInjector([FaultSpec(kind=f.kind, start=f.start, duration=f.duration,
                                    sensor=f.sensor, tag=f.tag, value=f.value)
                          for f in s.faults], len(s.sensors.positions))


def build_camera(s: Scenario, spec: CameraSpec, surface: Surface,
                 rng: np.random.Generator, robot: Cdpr | None = None) -> Camera:
    """The camera of ``camera.model``: the statistical model, or rendered frames with a real
    AprilTag detector (:mod:`cdprfollow.sim.sensors.rendered`, needs OpenCV). Both draw the
    scenario's calibration errors (``camera.focal_std`` … ``camera.mount_rotation_std_deg``,
    times ``camera.error_scale``); the rendered frames show the platform's body, the box of
    ``robot.platform_size`` (``robot``: the true robot, default the scenario's nominal one;
    no body when its size is unknown)."""
    tags = [TagSpec("start", s.tags.start.size), TagSpec("target", s.tags.target.size),
            TagSpec("mp", s.tags.mp_size, on_platform=True)]
    c, k = s.camera, s.camera.error_scale
    spec = dataclasses.replace(  # the calibration errors both models draw, from the scenario
        spec, focal_std=c.focal_std * k, principal_point_std=c.principal_point_std * k,
        distortion_std=c.distortion_std * k, size_std=c.print_size_std * k,
        mount_position_std=c.mount_position_std * k,
        mount_rotation_std=math.radians(c.mount_rotation_std_deg) * k)
    if s.camera.model == "rendered":
        try:
            from cdprfollow.sim.sensors.rendered import RenderedCamera, RenderSpec
        except ImportError as exc:  # pragma: no cover - depends on the installation
            raise ScenarioError("camera.model: 'rendered' needs OpenCV; install it with "
                                "pip install 'cdpr-follow[camera]'") from exc
        reference = tag_pose_on_surface(surface, s.tags.reference.xy, s.tags.reference.yaw_deg)
        render = RenderSpec(noise_std=c.pixel_noise * k, blur_sigma=c.blur,
                            reference_position_std=c.reference_position_std * k,
                            reference_rotation_std=math.radians(c.reference_rotation_std_deg)
                            * k)
        size = (robot if robot is not None else nominal_robot(s)).platform_size
        return RenderedCamera(spec, tags, rng, reference, s.tags.reference.size, render,
                              platform_size=size,
                              platform_mounting=None if size is None else mp_tag_mounting(s))
    return StatisticalCamera(spec, tags, rng)


def build_plant(s: Scenario, true_robot: Cdpr, surface: Surface,
                rng: np.random.Generator) -> Plant:
    """The simulated robot of ``plant.model``, at the scenario's initial pose.

    The elastic plants (``elastic``, ``mujoco``) start from the tension distribution of largest
    margin at the initial pose (a pretensioned robot), plus the drawn winch-homing errors; the
    MuJoCo plant starts at rest at the quasi-static equilibrium of those lengths.
    """
    t0 = initial_pose(s)
    if s.plant.model == "kinematic":
        return KinematicPlant(true_robot, t0)
    tensions0 = true_robot.tension_feasibility(t0).tensions
    offsets = rng.normal(0.0, s.robot.errors.length_offset_std, true_robot.n_cables)
    if s.plant.model == "mujoco":
        from cdprfollow.sim.plants.mujoco import MujocoPlant  # optional dependency: import lazily

        return MujocoPlant(true_robot, t0, tensions0, length_offsets=offsets,
                           physics_dt=s.plant.physics_period, damping_time=s.plant.damping_time,
                           tension_limit=s.plant.tension_limit, surface=surface,
                           winch_time_constant=s.plant.winch_time_constant)
    return ElasticPlant(true_robot, t0, tensions0, length_offsets=offsets)


@dataclass
class Experiment:
    """Everything a run needs, built from one scenario."""

    scenario: Scenario
    world: World
    controller: SurfaceFollowingController
    rates: Rates
    metric_settings: MetricSettings


def build_experiment(s: Scenario) -> Experiment:
    """Build the world (truth) and the controller (belief) of a scenario."""
    rng = _rng_streams(s.simulation.seed)
    nominal = nominal_robot(s)
    err = s.robot.errors
    true_robot = perturbed_robot(nominal, rng["robot"], err.exit_point_std, err.anchor_std,
                                 err.stiffness_rel_std)
    surface = build_surface(s)
    plant = build_plant(s, true_robot, surface, rng["lengths"])
    if s.plant.sensor_geometry == "mujoco":
        if s.plant.model != "mujoco":
            raise ScenarioError("plant.sensor_geometry: `mujoco` needs plant.model = mujoco, "
                                f"got plant.model = {s.plant.model}")
        from cdprfollow.sim.plants.mujoco import MujocoGeometry

        surface = MujocoGeometry(plant, surface)  # the beams (and their ground truth) hit it
    sc = s.sensors
    spec = DistanceSensorSpec(kind=sc.kind, cone_half_angle=math.radians(sc.cone_half_angle_deg),
                              noise_std=sc.noise_std, quantum=sc.quantum,
                              calibration_std=sc.calibration_std, period=sc.period,
                              latency=sc.latency, min_range=sc.min_range, max_range=sc.max_range)
    positions = np.asarray(sc.positions, dtype=float)
    sensors = DistanceSensorArray(positions, spec, rng=rng["sensors"])
    tags = {"start": tag_pose_on_surface(surface, s.tags.start.xy, s.tags.start.yaw_deg),
            "target": tag_pose_on_surface(surface, s.tags.target.xy, s.tags.target.yaw_deg)}
    cam_spec = CameraSpec(pose=look_at(s.camera.position, s.camera.look_at),
                          period=s.camera.period, latency=s.camera.latency)
    cam_spec = cam_spec.scaled(bias=s.camera.error_scale, noise=s.camera.error_scale)
    camera = build_camera(s, cam_spec, surface, rng["camera"], true_robot)
    mounting = mp_tag_mounting(s)
    world = World(plant=plant, surface=surface, sensors=sensors, camera=camera, tag_poses=tags,
                  mp_tag_mounting=mounting,
                  tension_noise_std=(s.control.tension.noise_std
                                     if s.plant.model != "kinematic" else None),
                  rng=rng["tension_noise"], faults=fault_injector(s))
    controller = SurfaceFollowingController(nominal, positions, mounting, controller_config(s))
    rates = Rates(control_period=s.control.period, sensor_period=sc.period,
                  sensor_latency=sc.latency, camera_period=s.camera.period,
                  camera_latency=s.camera.latency)
    settings = MetricSettings(desired_distance=s.task.desired_distance,
                              settling_band=s.task.settling_band,
                              path_start_time=s.trajectory.start_time)
    return Experiment(s, world, controller, rates, settings)


@dataclass
class RunResult:
    """What a run produced."""

    experiment: Experiment
    log: RunLog
    metrics: dict[str, Any]
    out_dir: Path | None


def prepare_out_dir(out_dir: Path, force: bool) -> None:
    """Create ``out_dir``; refuse one that already holds a run unless ``force``."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ScenarioError(f"--out {out_dir}: exists and is not a directory")
    if (out_dir / "metrics.json").exists() and not force:
        raise ScenarioError(f"--out {out_dir}: already holds a run; choose another directory "
                            f"or pass --force to overwrite it")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ScenarioError(f"--out {out_dir}: not writable ({exc.strerror})") from None


def run_experiment(s: Scenario, out_dir: Path | None = None, *, force: bool = False,
                   make_figures: bool = True, live: Any = None) -> RunResult:
    """Run a scenario; with ``out_dir``, write log, metrics, figures and report there.

    Args:
        s: the scenario.
        out_dir: output directory (None: in memory only).
        force: overwrite a directory that already holds a run.
        make_figures: draw the figures and the report (needs ``out_dir``).
        live: a :class:`cdprfollow.viz.live.LiveView` that serves the run on a local Foxglove
            WebSocket while it runs (its pacing is left out of the wall time).

    Returns:
        The run's log and metrics; with ``out_dir``, ``run.mcap`` too when the Foxglove SDK
        is installed (:mod:`cdprfollow.viz.foxglove_log`).
    """
    if out_dir is not None:
        out_dir = Path(out_dir)
        prepare_out_dir(out_dir, force)
    exp = build_experiment(s)
    w = exp.world
    log = RunLog(w.sensors.positions.shape[0], w.plant.robot.n_cables,
                 path=(out_dir / "log.csv") if out_dir is not None else None,
                 desired_distance=s.task.desired_distance,
                 extra_columns=w.plant.diagnostic_names)
    start = time.perf_counter()
    counts = _CommandCounter(live.bind(exp) if live is not None else None)
    # The loop works on tiny matrices: BLAS threads only add synchronisation overhead.
    with threadpool_limits(limits=1, user_api="blas"), interruptible():
        try:
            simulate(w, exp.controller, s.simulation.duration, exp.rates, log, on_tick=counts)
        except RunInterrupted as exc:
            log.close()
            if out_dir is not None:
                _write_interrupted(out_dir, s, log, exp.controller, exc)
            raise
        finally:
            log.close()
    # the simulation's own time: the live view's pacing and the writing of log.csv are left
    # out, as the figures, run.mcap and the report are
    wall = (time.perf_counter() - start - (live.idle_s if live is not None else 0.0)
            - log.write_time)
    metrics = run_metrics(exp, log, s.simulation.duration, {
        "wall_time_s": wall, "real_time_factor": s.simulation.duration / wall,
        "log_write_time_s": log.write_time,
        "real_time_factor_target": real_time_target(s),
        **safety_metrics(exp.controller, counts)})
    if out_dir is not None:
        write_json_atomic(out_dir / "scenario.json", s.to_dict())
        write_text_atomic(out_dir / "events.csv", events_csv(exp.controller.events))
        from cdprfollow.viz.foxglove_log import run_mcap

        mcap_line = run_mcap(exp, log, out_dir)  # run.mcap, or why it is not there
        if make_figures:
            draw_figures(exp, log, metrics, out_dir)
            write_report(out_dir, s.name, metrics, s.task.settling_time,
                         notes=report_notes(s, metrics) + [mcap_line])
        # last: a metrics.json marks a complete run (prepare_out_dir looks for it)
        write_json_atomic(out_dir / "metrics.json", metrics)
    return RunResult(exp, log, metrics, out_dir)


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
    metrics = compute_metrics(log, w.sensors, w.surface, exp.metric_settings)
    metrics.update({
        "scenario": s.name, "seed": s.simulation.seed, "simulated_time_s": simulated_time,
        "lambda1": s.lambda1, "designed_settling_time_s": s.task.settling_time,
        "tension_band_n": [s.robot.tension_min + s.robot.tension_margin, s.robot.tension_max],
        "calibration_offsets_mm": [float(v) * 1e3 for v in w.sensors.calibration_offsets],
    })
    metrics.update(extra or {})
    metrics["accuracy_ratio_gated"] = is_default_run(s)
    metrics.update(dynamics_metrics(log, w.plant, s.trajectory.start_time))
    metrics["checks"] = {c.name: c.passed for c in outcome_checks(metrics, s.task.settling_time)}
    return metrics


def is_default_run(s: Scenario) -> bool:
    """Whether ``s`` is the paper's default run: the built-in ``acrobot``, unchanged."""
    from cdprfollow.study.scenario import load_scenario

    return s.to_dict() == load_scenario("acrobot").to_dict()


class _CommandCounter:
    """``on_tick`` callback counting saturated and rate-limited commands (then chaining)."""

    def __init__(self, chained: Any = None) -> None:
        self.ticks = self.saturated = self.rate_limited = 0
        self.chained = chained

    def __call__(self, t: float, out: Any) -> None:
        self.ticks += 1
        self.saturated += out.saturation < 1.0
        self.rate_limited += out.rate_limited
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
        "preflight": pre.message if pre is not None else None,
        "preflight_feasible": pre.feasible if pre is not None else None,
        "preflight_worst_margin_n": pre.worst_margin if pre is not None else None,
    }
    if counts is not None and counts.ticks:
        out["saturated_ticks"] = counts.saturated
        out["rate_limited_ticks"] = counts.rate_limited
    return out


def _write_interrupted(out_dir: Path, s: Scenario, log: RunLog,
                       controller: SurfaceFollowingController, exc: RunInterrupted) -> None:
    """What an interrupted run leaves: its events and a metrics.json that says so."""
    t = log["t"]
    metrics = {"scenario": s.name, "seed": s.simulation.seed, "interrupted": True,
               "signal": exc.signal_name, "ticks": int(t.size),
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
    return notes


def draw_figures(exp: Experiment, log: RunLog, metrics: dict[str, Any], out_dir: Path) -> None:
    """Draw every figure of a run into ``out_dir``."""
    s = exp.scenario
    ts = s.trajectory.start_time
    figures.fig6_distance_error(log, metrics, ts, out_dir / "fig6_distance_error.png")
    figures.fig7a_vision_position(log, metrics, ts, out_dir / "fig7a_vision_position.png")
    figures.fig7b_vision_rotation(log, metrics, ts, out_dir / "fig7b_vision_rotation.png")
    figures.fig8_ground_truth(log, metrics, ts, out_dir / "fig8_ground_truth.png")
    figures.side_view(log, exp.world.surface, exp.world.sensors.positions,
                      exp.world.tag_poses, out_dir / "side_view.png")
    figures.truth(log, metrics, ts, out_dir / "truth.png")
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

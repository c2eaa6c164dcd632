"""The surface-following controller: measurements in, cable velocities out.

This is the part a user drops into their own loop. It knows the *nominal* robot model and
receives only measurement values (distances, camera tag poses, optionally winch tensions) —
never the plant's state (docs/design.md §4). As in the paper, the cable directions in A and ʷR_p
in L2 come from the camera's pose estimate of the platform.

Per tick (:meth:`SurfaceFollowingController.update`): ingest (the monitor, the held tag
poses) → plan (hold, path, pause) → phase → command:

1. ʷT̂_p from the platform tag: ʷT̂_tag · (ᵖT_tag)⁻¹ with the nominal mounting;
2. one :class:`~cdprfollow.control.estimate.Estimate`: Â = A(ʷT̂_p) (eq. 14), its truncated
   pseudo-inverse and ker(Âᵀ) from one SVD, the distances, the waypoint;
3. the tasks compute their errors and Jacobians from it (:mod:`cdprfollow.control.tasks`): the
   main task (eq. 12, 16) e1 = s − s*, J1 = L1 Â⁺ (constant eq. 4, or the full sign-corrected
   form with normals estimated from the distances); the secondary task (eq. 17, 19)
   e2 = s_v − s_v*(t) against the current waypoint, J2 = ᵖL2 Â⁺ with
   ᵖL2 = blockdiag(ʷR̂_p, L_θu), with the waypoint's velocity as a feed-forward;
4. the fusion law of ``ControllerConfig.law`` from the registry
   (:data:`cdprfollow.control.fusion.LAWS`): eq. (23)/(24), the classic gradient projection or
   a baseline; with measured tensions, a third-priority task regulating the internal tensions
   in ker Âᵀ (:class:`~cdprfollow.control.tension.TensionTask`);
5. saturation of the cable velocities and of their rate of change
   (:mod:`cdprfollow.control.limits`).

Around the law, the controller watches its inputs (:mod:`cdprfollow.control.monitoring`): distance
readings are accepted or rejected (no echo, spike, stuck, inconsistent) and a sensor is used
only while its last accepted reading is fresh; the platform-tag estimate is held for at most
``monitor.max_camera_age``. With one sensor lost the path pauses, the distance is kept on the
remaining sensors and the orientation is held (phase ``"degraded"``); with fewer than two
sensors, a stale camera, a refused pre-flight or a numerical failure the command is braked to
zero within the acceleration limit (phase ``"fault"``); so is an input that never arrives (a
tag off-camera, a sensor that never answers: ``ControllerConfig.max_wait``). A path interrupted this way is planned
again from where the platform is when the inputs come back. Every such decision is a
:class:`~cdprfollow.control.monitoring.FaultEvent` (``ControlOutput.events``, :attr:`events`).
See docs/faults.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Literal, Mapping

import numpy as np

from cdprfollow.control import baselines
from cdprfollow.control import laws as control
from cdprfollow.control.camera_gate import CameraGate, CameraGateConfig
from cdprfollow.control.estimate import Estimate, build_estimate
from cdprfollow.control.fusion import LAW_NAMES, FusionLaw, LawContext, get_law
from cdprfollow.control.guard import GuardConfig, StandoffGuard
from cdprfollow.control.homing import HomingConfig, TensionHoming
from cdprfollow.control.limits import limit_step, path_scale, saturate
from cdprfollow.control.monitoring import DistanceMonitor, FaultEvent, HeldInput, MonitorConfig
from cdprfollow.control.preflight import (PreflightResult, check_line, check_orientations,
                                          check_path, combine)
from cdprfollow.control.preview import (PreviewConfig, PreviewModel, encoder_estimate,
                                       map_damping_for)
from cdprfollow.control.tasks import (CentroidDistanceTask, DistanceTask, PoseTask, TaskValue,
                                     distance_interaction_matrix, estimate_plane, turn_limited)
from cdprfollow.control.tension import TensionTask
from cdprfollow.control.trajectory import (PathSpec, PathTrajectory, StraightLineTrajectory,
                                           Waypoint, target_pose_from_tag)
from cdprfollow.errors import CdprFollowError, ModelError, require_finite_fields
from cdprfollow.model import spatial
from cdprfollow.model.cdpr import Cdpr

Phase = Literal["waiting", "hold", "path", "arrived", "degraded", "fault"]

LAWS = LAW_NAMES
"""The names of the fusion laws :class:`ControllerConfig` accepts (``ControllerConfig.law``):
those of the registry :data:`cdprfollow.control.fusion.LAWS`."""


TENSION_GAIN = {False: 2.0, True: 5.0}
"""λ3 (1/s) when ``ControllerConfig.tension_gain`` is None, by whether the law has a preview.
2/s is the value the paper's reproduction was measured with. A preview law turns the platform
onto a crease within about a second instead of about three; the commands' incompatibility with
the true geometry then changes the internal tensions faster than a 2/s decay follows (default
scene, `gpm-preview`, seeds 0–19: lowest true tension 1.15 N at 2/s, 2.10 N at 5/s, the motion
metrics within 0.02 mm; docs/faults.md, "How fast the tension task must be")."""


@dataclass(frozen=True)
class ControllerConfig:
    """Gains, limits and planning parameters of :class:`SurfaceFollowingController`.

    Attributes:
        desired_distance: s* (m), eq. (12).
        lambda1: λ1 (1/s), gain of the main task, eq. (23).
        gain_ratio: r_λ = λ2/λ1, eq. (23).
        law: ``"gpm"`` (eq. 24), ``"gpm-classic"`` (gradient projection baseline),
            ``"pbvs"`` (the camera alone), ``"ivw"`` (feature-level inverse-variance
            weighting, eq. 10–11), ``"gpm-full"`` (eq. 24 with the full distance
            interaction matrix of the running beam model, whatever ``interaction`` says) or
            ``"gpm-preview"`` (eq. 24 with the preview feed-forward of ė1 and Â at the
            encoders' pose, :mod:`cdprfollow.control.preview`);
            the registry is :data:`cdprfollow.control.fusion.LAWS`, the baselines are in
            :mod:`cdprfollow.control.baselines`.
        interaction: ``"constant"`` (eq. 4) or ``"full"`` (normals estimated online).
        beam: sensor beam model the full interaction matrix differentiates: ``"ray"``
            (laser) or ``"normal"`` (ultrasonic cone, nearest echo).
        feedforward: add the waypoint velocity to task 2 (removes the v/λ2 lag).
        rtol: relative singular-value threshold of every pseudo-inverse.
        max_cable_velocity: bound on |l̇_i| (m/s), met as ``saturation`` says.
        saturation: how a command beyond ``max_cable_velocity`` is brought within it on the
            path. ``"uniform"``: scaled as a whole (every task slowed by the same factor, the
            direction of the twist kept; :func:`~cdprfollow.control.limits.saturate`).
            ``"path"``: the path's progress slowed first — the secondary task's term and the
            preview's feed-forward scaled by the largest s ∈ [0, 1] that fits
            (:func:`~cdprfollow.control.limits.path_scale`), the trajectory's clock advanced
            by s·dt, T1's decay (eq. 23) kept — and scaled as a whole only where T1 alone
            exceeds the bound. ``"auto"``: ``"path"`` for a preview law, whose command at a
            crease is mostly the turn that the path's own speed asks for, ``"uniform"``
            otherwise (the paper's laws, hence the reproduction, unchanged).
        max_cable_acceleration: limit on |Δl̇_i|/dt (m/s²), uniform scaling.
        start_turn_rate: the largest rate (rad/s) at which T1 turns the platform while it holds
            above the start (phase ``hold``; :func:`~cdprfollow.control.tasks.turn_limited`):
            eq. (23) turns a platform tilted by θ against the surface at λ1 θ, 22°/s at 20°, and
            the self-stress the turn's incompatibility with the true geometry puts in the
            cables comes faster than the tension task follows (a true tension fell from 4.6 to
            1.1 N within two ticks on the cylinder's flank). ``inf``: eq. (23) unchanged.
        period: control period (s), used by the acceleration limit (an event-driven caller's
            updates closer together than this limit by the actual time between them).
        v_max: cruise speed of the path (m/s).
        a_max: acceleration of the path (m/s²).
        waypoint_period: waypoint spacing in time (s).
        path_start_time: when the path starts (s); before it the platform holds above the
            start tag.
        tension_task: regulate the internal tensions from measured tensions (3rd priority).
        tension_gain: λ3 (1/s); None: :data:`TENSION_GAIN` of the law (2/s, 5/s with a preview
            law).
        tension_update_period: how often (s) the tension task's cable model (forward
            kinematics of the winch lengths) is refreshed.
        tension_target_period: how often (s) the target tension distribution (an LP) is
            recomputed.
        tension_watch: while a measured tension is below ``tension_min + tension_margin +
            tension_watch`` (N), the tension task refreshes its model and target at every tick
            (:class:`~cdprfollow.control.tension.TensionTask`).
        arrival_tolerance: distance (m) of the camera-estimated position to the goal below
            which the controller reports "arrived" once the path has ended.
        monitor: thresholds of the input checks and of the input ages.
        camera_gate: outlier rejection of the tag poses
            (:mod:`cdprfollow.control.camera_gate`); None: off.
        homing: the start-up pretension from measured tensions
            (:mod:`cdprfollow.control.homing`).
        preflight: check the planned line for tension feasibility before moving
            (:mod:`cdprfollow.control.preflight`); an infeasible line is refused (phase ``"fault"``).
        preflight_position_margin: the line is also checked displaced by ± this (m) along
            each axis: the camera's position error.
        preflight_spacing: largest distance between checked waypoints (m).
        preflight_rotation_margin_deg: the line is also checked at the start tag's and the
            target's orientations, each tilted by ± this (°) about x_p and y_p
            (:func:`~cdprfollow.control.preflight.check_orientations`).
        tension_margin: required margin to the tension limits in the pre-flight check (N).
        slack_tension: a measured tension below this (N) is a slack cable; the path pauses.
        start_tolerance: the path starts only when every distance error is within this (m):
            the platform has settled at s* (the start is consistent with the measurements).
        start_timeout: how long (s) after ``path_start_time`` an inconsistent start is
            waited for before the path is refused.
        max_wait: how long (s) after the first tick every input may take to arrive once: the
            platform tag, a valid reading of every distance sensor, the start and the target
            tags. Whatever has not arrived by then is a ``never_seen`` fault event and the path
            is refused (phase ``"fault"``): a tag off-camera or a sensor that never answers must
            not leave the robot holding silently for the whole run.
        ivw_distance_std: σ_d (m) of one distance reading, for the ``ivw`` weights (eq. 10).
        distance_std: σ (m) of one distance reading as the controller assumes it (the
            sensors' specification), for the slope-change detector of ``gpm-preview``
            (:func:`cdprfollow.control.preview.slope_change`): its thresholds are in these σ.
        echo_cone: half-angle α (rad) of the ultrasonic beams' cone (``beam="normal"``), for
            ``gpm-preview``'s rate of the nearest echo (``PreviewConfig.echo_cone``); ignored
            with ``beam="ray"`` (a laser's single ray).
        ivw_camera_position_std: σ_v (m) of the camera's position, for the ``ivw`` weights.
        ivw_camera_rotation_std: σ_rot (rad) of each camera tilt, for the ``ivw`` weights.
        path: the inspection path (:class:`~cdprfollow.control.trajectory.PathSpec`): the
            paper's line to the target (default), a polyline or a raster.
        guard: the stand-off guard's thresholds (:mod:`cdprfollow.control.guard`).
    """

    desired_distance: float = 0.2
    lambda1: float = float(np.log(50.0) / 3.4)
    gain_ratio: float = 1.0
    law: str = "gpm"
    interaction: Literal["constant", "full"] = "constant"
    beam: Literal["ray", "normal"] = "normal"
    feedforward: bool = True
    rtol: float = control.DEFAULT_RTOL
    max_cable_velocity: float = 0.1
    saturation: Literal["auto", "uniform", "path"] = "auto"
    max_cable_acceleration: float = 0.5
    start_turn_rate: float = 0.15
    period: float = 0.1
    v_max: float = 0.04
    a_max: float = 0.04
    waypoint_period: float = 0.1
    path_start_time: float = 8.0
    tension_task: bool = True
    tension_gain: float | None = None
    tension_update_period: float = 0.5
    tension_target_period: float = 2.0
    tension_watch: float = 1.5
    arrival_tolerance: float = 0.01
    monitor: MonitorConfig = field(default_factory=MonitorConfig)
    homing: HomingConfig = field(default_factory=HomingConfig)
    camera_gate: CameraGateConfig | None = field(default_factory=CameraGateConfig)
    preflight: bool = True
    preflight_position_margin: float = 0.05
    preflight_spacing: float = 0.1
    preflight_rotation_margin_deg: float = 5.0
    tension_margin: float = 2.0
    slack_tension: float = 0.5
    start_tolerance: float = 0.02
    start_timeout: float = 10.0
    max_wait: float = 10.0
    ivw_distance_std: float = baselines.SIGMA_DISTANCE
    ivw_camera_position_std: float = baselines.SIGMA_CAMERA_POSITION
    ivw_camera_rotation_std: float = baselines.SIGMA_CAMERA_ROTATION
    path: PathSpec = field(default_factory=PathSpec)
    guard: GuardConfig = field(default_factory=GuardConfig)
    distance_std: float = 0.2e-3
    echo_cone: float = math.radians(4.0)

    def __post_init__(self) -> None:
        require_finite_fields(self, (
            "desired_distance", "lambda1", "gain_ratio", "rtol", "max_cable_velocity",
            "max_cable_acceleration", "period", "v_max", "a_max", "waypoint_period",
            "preflight_spacing", "start_tolerance", "start_timeout",
            "max_wait", "ivw_distance_std", "ivw_camera_position_std", "ivw_camera_rotation_std",
            "distance_std", "echo_cone"), positive=True)
        if not (isinstance(self.start_turn_rate, (int, float)) and self.start_turn_rate > 0.0):
            raise ModelError(f"ControllerConfig.start_turn_rate: expected a rate > 0 (rad/s) or "
                             f"inf, got {self.start_turn_rate!r}")
        require_finite_fields(self, ("preflight_position_margin", "tension_margin",
                                     "slack_tension", "tension_watch",
                                     "preflight_rotation_margin_deg"), positive=False)
        get_law(self.law)
        if self.tension_gain is not None:
            require_finite_fields(self, ("tension_gain",), positive=True)
        if self.saturation not in ("auto", "uniform", "path"):
            raise ModelError(f"ControllerConfig.saturation: expected 'auto', 'uniform' or "
                             f"'path', got {self.saturation!r}")


@dataclass(frozen=True)
class Measurements:
    """What the controller receives at one tick (the latest value of each input).

    Attributes:
        time: controller clock (s).
        distances: latest distance readings (m), shape (n,); NaN where a sensor has no reading.
        tags: latest camera estimates ʷT̂_tag of the tags in view, by name (``"mp"``,
            ``"start"``, ``"target"``); a tag not in view is absent.
        tensions: measured cable tensions (N), shape (m,), or None without tension sensing.
        cable_lengths: winch encoder readings (unstretched cable lengths, m), shape (m,), or
            None; used only by the tension task's cable model.
        distance_stamps: when each distance was measured (s, controller clock), shape (n,);
            None: now. A stamp not newer than the previous one means "no new sample"; the
            stuck-sensor check needs stamps.
        tag_stamps: when each tag pose was measured (s), by name; a tag missing here: now.
    """

    time: float
    distances: np.ndarray
    tags: Mapping[str, np.ndarray] = field(default_factory=dict)
    tensions: np.ndarray | None = None
    cable_lengths: np.ndarray | None = None
    distance_stamps: np.ndarray | None = None
    tag_stamps: Mapping[str, float] | None = None


@dataclass(frozen=True)
class ControlOutput:
    """One tick's command and the quantities behind it (for logs and figures).

    Attributes:
        cable_velocity: the command l̇ (m/s), shape (m,); always finite.
        phase: ``waiting``, ``hold``, ``path``, ``arrived``, ``degraded`` or ``fault``.
        e1: distance errors (m), NaN for a sensor not in use.
        e2: pose error (m, rad).
        waypoint: the current waypoint, if any.
        platform_pose: ʷT̂_p from the camera, if any.
        saturation: uniform scale applied by the velocity saturation (1: none).
        path_scale: the share of the path's planned speed kept by ``saturation = "path"``
            this tick (1: the planned speed).
        e3: internal-tension error (N), when the tension task runs.
        rate_limited: the acceleration limit scaled this command.
        sensors_in_use: mask of the distance sensors the law used.
        camera_age: age of the platform-tag estimate (s).
        events: the fault events of this tick.
        held: the guard holds the platform and the command has reached zero: the winches'
            holding brakes are engaged (:mod:`cdprfollow.control.guard`).
    """

    cable_velocity: np.ndarray
    phase: Phase
    e1: np.ndarray
    e2: np.ndarray
    waypoint: Waypoint | None
    platform_pose: np.ndarray | None
    saturation: float
    e3: np.ndarray | None = None
    rate_limited: bool = False
    sensors_in_use: np.ndarray | None = None
    camera_age: float = math.inf
    events: tuple[FaultEvent, ...] = ()
    held: bool = False
    path_scale: float = 1.0


def _cables(mask: np.ndarray) -> str:
    """1-based cable indices of a mask, as ``"2, 7"``."""
    return ", ".join(str(i + 1) for i in np.flatnonzero(mask))


class SurfaceFollowingController:
    """The paper's controller (Fig. 3): GPM fusion of distance sensors and a camera.

    Args:
        robot: the nominal robot model (geometry as designed, not as built).
        sensor_positions: O_pS_i (m), shape (n, 3), in F_p.
        mp_tag_mounting: nominal ᵖT_tag of the platform tag (4×4).
        config: gains and limits.
        distance_offsets: calibrated sensor offsets (m), (n,), subtracted from every reading
            (docs/calibration.md); None: the readings as they come.
        tag_correction: Ŷ⁻¹ (4×4), applied on the left of every camera tag pose (the camera's
            world calibrated against F_w); None: the poses as they come.
    """

    def __init__(self, robot: Cdpr, sensor_positions: np.ndarray, mp_tag_mounting: np.ndarray,
                 config: ControllerConfig | None = None, *,
                 distance_offsets: np.ndarray | None = None,
                 tag_correction: np.ndarray | None = None) -> None:
        self.robot = robot
        # a calibration (cdprfollow.control.calibration): offsets subtracted from the readings,
        # a correction applied on the left of every camera tag pose; None: as measured
        self._distance_offsets = (None if distance_offsets is None
                                  else np.array(distance_offsets, dtype=float))
        self._tag_correction = (None if tag_correction is None
                                else np.array(tag_correction, dtype=float))
        self.sensor_positions = np.array(sensor_positions, dtype=float)
        self.tension_task: TensionTask | None = None
        """T3, the internal tensions (3rd priority), or None."""
        self.config = config if config is not None else ControllerConfig()
        self._tag_mounting_inv = spatial.se3_inv(np.asarray(mp_tag_mounting, dtype=float))
        self.reset()

    @property
    def config(self) -> ControllerConfig:
        """Gains and limits; setting it rebuilds the law and the tasks (their state is kept)."""
        return self._config

    @config.setter
    def config(self, cfg: ControllerConfig) -> None:
        self._config = cfg
        self.law = get_law(cfg.law)
        """The fusion law of ``config.law`` (:data:`cdprfollow.control.fusion.LAWS`)."""
        self._degraded_law = get_law("gpm")  # with a sensor lost: the centroid under eq. (24)
        lambda2 = cfg.lambda1 * cfg.gain_ratio
        self.distance_task = DistanceTask(self.sensor_positions, cfg.desired_distance,
                                          model=self.law.interaction or cfg.interaction,
                                          beam=cfg.beam)
        """T1, eq. (12), (16); its model is ``"full"`` for a law that forces it."""
        self.centroid_task = CentroidDistanceTask(self.distance_task)
        """T1 with a sensor lost (phase ``"degraded"``)."""
        self.pose_task = PoseTask(feedforward_gain=lambda2 if cfg.feedforward else None)
        """T2, eq. (17), (19), with the waypoint-velocity feed-forward."""
        keep = getattr(self, "preview", None)
        preview_cfg = replace(keep.config if keep is not None else PreviewConfig(),
                              reading_std=cfg.distance_std,
                              echo_cone=cfg.echo_cone if cfg.beam == "normal" else None)
        if keep is not None:
            keep.config = preview_cfg
        self.preview: PreviewModel | None = (
            (keep or PreviewModel(self.robot, self.sensor_positions, preview_cfg))
            if self.law.preview else None)
        """The surface map and the feed-forward of ė1 of a preview law, or None."""
        watch = self.robot.tension_min + cfg.tension_margin + cfg.tension_watch
        if not cfg.tension_task:
            self.tension_task = None
        elif self.tension_task is None:
            self.tension_task = TensionTask(self.robot, cfg.rtol, cfg.tension_update_period,
                                            cfg.tension_target_period, watch)
        else:  # keep the model and the target
            self.tension_task.configure(cfg.rtol, cfg.tension_update_period,
                                        cfg.tension_target_period, watch)
        # ivw: constant weights from the nominal layout and the configured sensor variances
        weights = baselines.ivw_weights(
            baselines.distance_feature_variances(self.sensor_positions, cfg.ivw_distance_std),
            baselines.camera_feature_variances(cfg.ivw_camera_position_std,
                                               cfg.ivw_camera_rotation_std))
        self._law_context = LawContext(cfg.lambda1, cfg.gain_ratio, lambda2, cfg.rtol,
                                       self.sensor_positions, weights)
        if hasattr(self, "guard"):
            self.guard.config = cfg.guard

    def reset(self) -> None:
        """Forget every held measurement, the plan, the events and the previous command."""
        m = self.robot.exit_points.shape[0]
        self._previous = np.zeros(m)
        self.monitor = DistanceMonitor(self.sensor_positions, self.config.monitor)
        self._tags: dict[str, HeldInput] = {}
        if self.tension_task is not None:
            self.tension_task.reset()
        if self.preview is not None:
            self.preview.reset()
        self._hold_pose: np.ndarray | None = None
        self._goal_pose: np.ndarray | None = None
        self._degraded_pose: np.ndarray | None = None
        self._last_pose: np.ndarray | None = None
        self._interrupted = False
        self._refused: str | None = None
        self._first_time: float | None = None
        self._last_time: float | None = None  # time of the previous update (actual dt)
        self._dt = self.config.period
        self._awaited = True  # some input has not arrived once yet (see _check_arrivals)
        self._sensors_seen = np.zeros(self.sensor_positions.shape[0], dtype=bool)
        self._conditions: set[str] = set()
        self._tick_events: list[FaultEvent] = []
        self.events: list[FaultEvent] = []
        """Every fault event since the last reset, in order."""
        self.preflight_result: PreflightResult | None = None
        """The last pre-flight check of a planned line, if any."""
        self.trajectory: StraightLineTrajectory | PathTrajectory | None = None
        self._remaining: np.ndarray | None = None  # vertices left when a path is interrupted
        self._path_delay = 0.0  # how far the trajectory's clock is behind t (s)
        self._path_scale = 1.0
        self.guard = StandoffGuard(self.sensor_positions, self.config.guard, self.config.beam)
        """The stand-off guard and the external stop (:mod:`cdprfollow.control.guard`)."""
        self.camera_gate = (CameraGate(self.config.camera_gate)
                            if self.config.camera_gate is not None else None)
        """Outlier rejection of the tag poses (:mod:`cdprfollow.control.camera_gate`)."""
        self.homing = TensionHoming(self.config.homing if self.config.tension_task
                                    else HomingConfig(enabled=False), self.robot,
                                    self.config.rtol)
        """The start-up pretension step (:mod:`cdprfollow.control.homing`)."""

    def request_stop(self, reason: str = "external stop") -> None:
        """Brake the command to zero at the next tick and hold until :meth:`reset_stop`
        (an operator's stop, a ROS 2 topic or service)."""
        self.guard.request_stop(reason)

    def reset_stop(self) -> None:
        """Release a stop of the guard at the next tick; the path is planned again from where
        the platform is."""
        self.guard.reset()

    @property
    def refused(self) -> str | None:
        """Why the path was refused (pre-flight, an inconsistent start, an input that never
        arrived), in one line; None while it is not."""
        return self._refused

    # -- events --------------------------------------------------------------------------------

    def _event(self, t: float, source: str, kind: str, message: str) -> None:
        event = FaultEvent(t, source, kind, message)
        self._tick_events.append(event)
        self.events.append(event)

    def _condition(self, t: float, key: str, active: bool, source: str, kind: str,
                   message: str | Callable[[], str], cleared_kind: str | None = None,
                   cleared_message: str = "") -> None:
        """Edge-triggered event: one when ``key`` becomes active, one when it clears.

        ``message`` may be a callable, formatted only when the event fires (this runs at
        every tick).
        """
        if active and key not in self._conditions:
            self._conditions.add(key)
            self._event(t, source, kind, message() if callable(message) else message)
        elif not active and key in self._conditions:
            self._conditions.discard(key)
            if cleared_kind is not None:
                self._event(t, source, cleared_kind, cleared_message)

    # -- measurements --------------------------------------------------------------------------

    def platform_pose_from_tag(self, tag_pose: np.ndarray) -> np.ndarray:
        """ʷT̂_p from the platform tag's estimate, through the nominal mounting."""
        return np.asarray(tag_pose, dtype=float) @ self._tag_mounting_inv

    def _ingest(self, t: float, meas: Measurements) -> tuple[np.ndarray, np.ndarray]:
        """Pass the distances through the monitor and hold the tag poses with their stamps."""
        n = self.sensor_positions.shape[0]
        d = np.asarray(meas.distances, dtype=float)
        if d.shape != (n,):
            raise ModelError(f"Measurements.distances: expected shape {(n,)}, got {d.shape}")
        if self._distance_offsets is not None:
            d = d - self._distance_offsets
        if meas.distance_stamps is None:
            stamps = np.full(n, t)
            check_stuck = False
        else:
            stamps = np.asarray(meas.distance_stamps, dtype=float)
            if stamps.shape != (n,):
                raise ModelError(f"Measurements.distance_stamps: expected shape {(n,)}, "
                                 f"got {stamps.shape}")
            stamps = np.where(np.isfinite(stamps) & (stamps <= t + 1e-9), stamps, -np.inf)
            check_stuck = True
        values, usable, events = self.monitor.update(t, d, stamps, check_stuck=check_stuck)
        self._tick_events.extend(events)
        self.events.extend(events)
        tag_stamps = meas.tag_stamps or {}
        max_age = self.config.monitor.max_camera_age
        for name, pose in meas.tags.items():
            pose = np.asarray(pose, dtype=float)
            stamp = float(tag_stamps.get(name, t))
            if pose.shape != (4, 4) or not np.isfinite(pose).all() or not math.isfinite(stamp):
                self._condition(t, f"bad {name}", True, f"camera {name}", "bad_input",
                                f"camera {name}: a pose with NaN/inf or of the wrong shape "
                                f"was ignored")
                continue
            self._conditions.discard(f"bad {name}")
            if self._tag_correction is not None:
                pose = self._tag_correction @ pose
            held = self._tags.setdefault(name, HeldInput())
            age = t - stamp
            late = age > max_age
            # formatted inside _condition, within this iteration: name and age are this tag's
            self._condition(t, f"late {name}", late, f"camera {name}", "late",
                            lambda: f"camera {name}: a frame {age:.2f} s old arrived (more "
                                    f"than {max_age:g} s); ignored")
            outlier = (not late and self.camera_gate is not None
                       and not self.camera_gate.accept(name, pose, stamp))
            self._condition(t, f"outlier {name}", outlier, f"camera {name}", "outlier",
                            lambda: f"camera {name}: a pose far from the held one was "
                                    f"rejected (outlier)")
            if not late and not outlier:
                held.offer(pose, stamp)
        return values, usable

    def _held_tags(self) -> dict[str, np.ndarray]:
        return {name: h.value for name, h in self._tags.items() if h.value is not None}

    # -- planning ------------------------------------------------------------------------------

    def _plan(self, t: float, platform_pose: np.ndarray, tags: Mapping[str, np.ndarray],
              e1: np.ndarray) -> None:
        """Hold above the start tag, then plan the path once the target tag has been seen.

        The hold position is s* above the start tag (the platform's own position when the
        start tag is not in view); its orientation is the target's once the target has been
        seen, the start tag's before. The path starts at ``path_start_time`` or at the first
        sight of the target after it, from the platform's measured position, once the start
        is consistent with the measurements (every distance error within ``start_tolerance``:
        the platform has settled at s*; not checked for a law that ignores the distances,
        ``pbvs``)
        and the pre-flight check accepts the line. A path interrupted by a fault is planned
        again from where the platform is.
        """
        cfg = self.config
        if self._goal_pose is None and "target" in tags:
            self._goal_pose = target_pose_from_tag(tags["target"], cfg.desired_distance)
            if self._hold_pose is not None:  # turn towards the target's yaw while holding
                self._hold_pose = spatial.make_pose(self._goal_pose[:3, :3],
                                                    self._hold_pose[:3, 3])
        if self._hold_pose is None:
            start_tag = tags.get("start")
            if start_tag is not None:
                above = target_pose_from_tag(start_tag, cfg.desired_distance)
            elif self._goal_pose is not None:
                above = spatial.make_pose(self._goal_pose[:3, :3], platform_pose[:3, 3])
            else:
                return
            rotation = self._goal_pose[:3, :3] if self._goal_pose is not None else above[:3, :3]
            self._hold_pose = spatial.make_pose(rotation, above[:3, 3])
        if (self.trajectory is not None or self._goal_pose is None
                or t < cfg.path_start_time or "start" not in tags
                or any(name not in tags for name in cfg.path.tag_names)):
            return
        position = platform_pose[:3, 3]
        # a law that does not regulate the distance (pbvs) does not wait for s*
        if not self._interrupted and self.law.uses_distances and not self._settled(t, e1):
            return
        vertices = self._path_vertices(position, tags)
        if cfg.preflight:
            self.preflight_result = check_line(
                self.robot, position, self._goal_pose[:3, 3], self._goal_pose[:3, :3],
                tension_margin=cfg.tension_margin,
                position_margin=cfg.preflight_position_margin,
                spacing=cfg.preflight_spacing) if vertices is None else check_path(
                self.robot, vertices, self._goal_pose[:3, :3], tension_margin=cfg.tension_margin,
                position_margin=cfg.preflight_position_margin, spacing=cfg.preflight_spacing)
            self.preflight_result = combine(self.preflight_result, check_orientations(
                self.robot, position, self._goal_pose[:3, 3],
                (target_pose_from_tag(tags["start"], cfg.desired_distance)[:3, :3],
                 self._goal_pose[:3, :3]), tension_margin=cfg.tension_margin,
                rotation_margin=math.radians(cfg.preflight_rotation_margin_deg),
                spacing=cfg.preflight_spacing))
            if not self.preflight_result.feasible:
                self._refuse(t, f"pre-flight refused the path: {self.preflight_result.message}")
                return
        if self._interrupted:
            self._event(t, "path", "resumed", f"path: resumed, planned again from "
                        f"({position[0]:.3f}, {position[1]:.3f}, {position[2]:.3f}) m")
            self._interrupted = False
        self._path_delay = 0.0
        if vertices is not None:
            self.trajectory = PathTrajectory(vertices, self._goal_pose[:3, :3], cfg.v_max,
                                             cfg.a_max, start_time=t,
                                             waypoint_period=cfg.waypoint_period)
            return
        self.trajectory = StraightLineTrajectory(
            position, self._goal_pose[:3, 3], self._goal_pose[:3, :3],
            cfg.v_max, cfg.a_max, start_time=t, waypoint_period=cfg.waypoint_period)

    def _path_vertices(self, position: np.ndarray,
                       tags: Mapping[str, np.ndarray]) -> np.ndarray | None:
        """The vertices of a polyline or raster path from ``position`` (those left after an
        interruption), or None for the paper's line; a polyline's named tags give s* above
        them as measured."""
        if self.config.path.kind == "line":
            return None
        assert self._goal_pose is not None
        if self._remaining is not None and self._interrupted:
            rest = self._remaining
            return np.vstack([position[None, :], rest]) if rest.size else np.vstack(
                [position, position])
        s_star = self.config.desired_distance
        above = {name: target_pose_from_tag(tags[name], s_star)[:3, 3]
                 for name in self.config.path.tag_names}
        return self.config.path.vertices(position, self._goal_pose[:3, 3], above)

    def _guard_stopped(self, t: float, distances: np.ndarray, usable: np.ndarray) -> bool:
        """Run the guard on the accepted readings; whether the platform is held."""
        for event in self.guard.check(t, distances, usable):
            self._tick_events.append(event)
            self.events.append(event)
        return self.guard.stopped is not None

    def _settled(self, t: float, e1: np.ndarray) -> bool:
        """Whether the start is consistent (every distance error within ``start_tolerance``);
        the path is refused once ``start_timeout`` has passed without."""
        cfg = self.config
        worst = float(np.nanmax(np.abs(e1)))
        consistent = worst <= cfg.start_tolerance
        self._condition(t, "start", not consistent, "path", "start_delayed",
                        lambda: f"path: start delayed, the platform is not settled at s* "
                                f"(distance error {1e3 * worst:.1f} mm; tolerance "
                                f"{1e3 * cfg.start_tolerance:.0f} mm)")
        if not consistent and t - cfg.path_start_time > cfg.start_timeout:
            self._refuse(t, f"path: the start is not consistent with the measurements "
                            f"after {cfg.start_timeout:g} s (distance error "
                            f"{1e3 * worst:.1f} mm)")
        return consistent

    def _refuse(self, t: float, message: str, source: str = "preflight",
                kind: str = "preflight") -> None:
        self._refused = message
        self._event(t, source, kind, message)

    def _check_arrivals(self, t: float, usable: np.ndarray) -> None:
        """Refuse the path when an input has not arrived once within ``max_wait`` of the
        first tick: the platform tag, a valid reading of each distance sensor, the start and
        the target tags. One ``never_seen`` event per missing input; cheap once all arrived."""
        if self._first_time is None:
            self._first_time = t
        self._sensors_seen |= usable
        held = self._held_tags()
        missing = [(f"camera {name}", f"camera: {what} tag never seen")
                   for name, what in (("mp", "platform"), ("start", "start"),
                                      ("target", "target"),
                                      *((n, f"polyline's {n!r}") for n in
                                        self.config.path.tag_names)) if name not in held]
        missing += [(f"sensor {i + 1}", f"sensor {i + 1}: no valid reading")
                    for i in np.flatnonzero(~self._sensors_seen)]
        if not missing:
            self._awaited = False
            return
        wait = self.config.max_wait
        if self._refused is not None or t - self._first_time < wait:
            return
        self._awaited = False
        for source, what in missing:
            self._event(t, source, "never_seen", f"{what} in {wait:g} s; path refused")
        self._refused = "; ".join(f"{what} in {wait:g} s" for _, what in missing)

    def _interrupt(self, t: float) -> None:
        """Stop following the path and hold the last pose estimate; the path is planned again
        from where the platform is when the inputs come back."""
        if self.trajectory is not None:
            if isinstance(self.trajectory, PathTrajectory):
                self._remaining = self.trajectory.remaining_vertices(t - self._path_delay)
            self.trajectory = None
            self._interrupted = True
            self._degraded_pose = self._last_pose

    def _waypoint(self, t: float) -> tuple[Waypoint, Phase]:
        if self.trajectory is not None:
            clock = t - self._path_delay  # the trajectory's clock (``saturation = "path"``)
            wp = self.trajectory.waypoint(clock)
            return wp, ("path" if clock < self.trajectory.end_time else "arrived")
        hold = self._degraded_pose if self._interrupted else self._hold_pose
        assert hold is not None
        wp = Waypoint(time=t, position=hold[:3, 3].copy(), rotation=hold[:3, :3].copy(),
                      velocity=np.zeros(3))
        return wp, "hold"

    # -- the law -------------------------------------------------------------------------------

    def update(self, measurements: Measurements) -> ControlOutput:
        """Compute the cable velocities (m/s) for one control tick.

        Until the first readings of every distance sensor and a platform pose have arrived,
        the command is zero (phase ``"waiting"``). Inputs are checked first (see the module
        docstring); NaN or inf never reaches the cable command: a failure of the law, a stale
        camera or too few sensors bring the command to zero within the acceleration limit
        (phase ``"fault"``).

        Raises:
            ModelError: ``distances`` or ``distance_stamps`` of the wrong shape (a wiring
                error, not a fault of the robot).
        """
        self._tick_events = []
        m = self.robot.exit_points.shape[0]
        n = self.sensor_positions.shape[0]
        t = float(measurements.time)
        self._dt = self._elapsed(t)
        if not math.isfinite(t):
            self._event(t, "law", "bad_input", f"Measurements.time is {t!r}; command braked")
            return self._finish(np.zeros(m), "fault", np.full(n, np.nan), np.full(6, np.nan),
                                None, None)
        values, usable = self._ingest(t, measurements)
        try:
            out = self._update(t, values, usable, measurements)
            self._conditions.discard("law")
            return out
        except CdprFollowError as exc:
            # A numerical failure (a singular model, a solver that did not converge) must not
            # stop the loop with a jump of the command: brake, within the acceleration limit.
            self._condition(t, "law", True, "law", "law_failure",
                            f"law: {exc}; command braked to zero")
            self._interrupt(t)
            return self._finish(np.zeros(m), "fault", np.full(n, np.nan), np.full(6, np.nan),
                                None, None, usable=usable)

    def _elapsed(self, t: float) -> float:
        """The actual dt (s) of this update, used by the acceleration limit.

        The time since the previous update, at most the period (a late tick allows no larger
        step than a nominal one), zero for a repeated time; the period on the first update and
        when the time since the previous one is within 1e-9 of it (k·period minus
        (k − 1)·period in floating point), so that a fixed-period loop limits exactly as
        ``max_cable_acceleration · period``.
        """
        period = self.config.period
        last, self._last_time = self._last_time, t
        if last is None or not math.isfinite(t) or not math.isfinite(last):
            return period
        elapsed = t - last
        if elapsed >= period * (1.0 - 1e-9):
            return period
        return max(elapsed, 0.0)

    def _update(self, t: float, distances: np.ndarray, usable: np.ndarray,
                measurements: Measurements) -> ControlOutput:
        """Phase (inputs checked, path planned or paused), then the command of the tick."""
        m, n = self.robot.exit_points.shape[0], self.sensor_positions.shape[0]
        nan_e1, nan_e2 = np.full(n, np.nan), np.full(6, np.nan)
        if self._awaited:
            self._check_arrivals(t, usable)
        mp = self._tags.get("mp")
        started = self._hold_pose is not None
        if mp is None or mp.value is None or (not started and not usable.all()):
            phase: Phase = "fault" if self._refused is not None else "waiting"
            return self._finish(np.zeros(m), phase, nan_e1, nan_e2, None, None,
                                usable=usable)
        camera_age = mp.age(t)
        pose = self.platform_pose_from_tag(mp.value)
        self._last_pose = pose

        def stop(phase: Phase, e1: np.ndarray) -> ControlOutput:
            return self._finish(np.zeros(m), phase, e1, nan_e2, None, pose, usable=usable,
                                camera_age=camera_age)

        if not self._camera_fresh(t, camera_age) or not self._enough_sensors(t, started, usable):
            self._interrupt(t)
            return stop("fault", nan_e1)
        e1_all = np.where(usable, self.distance_task.error(distances), np.nan)
        if self.homing.pending and self._refused is None:  # start-up pretension, at rest
            still = Waypoint(t, pose[:3, 3].copy(), pose[:3, :3].copy(), np.zeros(3))
            u_home = self.homing.update(
                build_estimate(self.robot, self.config.rtol, t, pose, distances, usable, still,
                               "hold", measurements.tensions, measurements.cable_lengths),
                self._event)
            if u_home is not None:
                out = self._finish(u_home, "hold", e1_all, nan_e2, None, pose, usable=usable,
                                   camera_age=camera_age)
                self.homing.record_command(out.cable_velocity, self.config.period)
                return out
        if self._guard_stopped(t, distances, usable):
            self._interrupt(t)
            return stop("fault", e1_all)
        degraded = self._degraded(t, started, usable, measurements.tensions)
        if self._refused is None:
            if degraded:
                self._interrupt(t)  # hold where the platform is; planned again once restored
            else:
                self._plan(t, pose, self._held_tags(), e1_all)
        if self._refused is not None:
            return stop("fault", e1_all)
        if self._hold_pose is None:
            return stop("waiting", e1_all)
        waypoint, planned = self._waypoint(t)
        phase = "degraded" if degraded else planned
        est = build_estimate(self.robot, self.config.rtol, t, pose, distances, usable, waypoint,
                             phase, measurements.tensions, measurements.cable_lengths)
        self._condition(t, "singular", est.rank < 6, "law", "singular",
                        lambda: f"law: the forward Jacobian has rank {est.rank} < 6 "
                                f"(σ_min/σ_max = "
                                f"{est.singular_values[-1] / est.singular_values[0]:.1e}); "
                                f"truncated", "restored",
                        "law: the forward Jacobian has full rank again")
        if self.preview is not None:
            self.preview.observe(t, distances, usable, measurements.distance_stamps,
                                 measurements.cable_lengths, measurements.tensions, pose,
                                 record=phase == "path")
        u, e2, e3 = self._command(est)
        return self._finish(u, phase, e1_all, e2, waypoint, pose, e3, usable=usable,
                            camera_age=camera_age, path_scale=self._path_scale)

    def _camera_fresh(self, t: float, camera_age: float) -> bool:
        """Whether the platform-tag estimate is fresh enough (an event when that changes)."""
        max_age = self.config.monitor.max_camera_age
        stale = camera_age > max_age
        self._condition(t, "camera", stale, "camera mp", "stale",
                        lambda: f"camera: platform tag not seen for {camera_age:.2f} s (more "
                                f"than {max_age:g} s); path stopped, command braked",
                        "fresh", "camera: platform tag seen again")
        return not stale

    def _enough_sensors(self, t: float, started: bool, usable: np.ndarray) -> bool:
        """Whether at least two distance sensors are usable once started."""
        n_usable = int(usable.sum())
        too_few = started and n_usable < 2
        self._condition(t, "sensors", too_few, "law", "stopped",
                        lambda: f"law: {n_usable} distance sensor(s) usable, at least 2 "
                                f"needed; command braked to zero", "resumed",
                        "law: distance sensors back")
        return not too_few

    def _degraded(self, t: float, started: bool, usable: np.ndarray,
                  tensions: np.ndarray | None) -> bool:
        """Whether the path pauses: a sensor lost, a slack or an over-tensioned cable."""
        cfg = self.config
        m, n = self.robot.exit_points.shape[0], usable.shape[0]
        n_usable = int(usable.sum())
        slack = over = False
        tv = None if tensions is None else np.asarray(tensions, dtype=float)
        if tv is not None and tv.shape == (m,) and np.isfinite(tv).all():
            t_max = self.robot.tension_max
            slack, over = bool((tv < cfg.slack_tension).any()), bool((tv > t_max).any())
            self._condition(t, "slack", slack, "tension", "slack",
                            lambda: f"tension: cable(s) {_cables(tv < cfg.slack_tension)} "
                                    f"below {cfg.slack_tension:g} N (slack); path paused",
                            "tension_ok", "tension: no cable slack")
            self._condition(t, "over", over, "tension", "over_tension",
                            lambda: f"tension: cable(s) {_cables(tv > t_max)} above "
                                    f"{t_max:g} N; path paused",
                            "tension_ok", "tension: tensions below the limit")
        degraded = started and (n_usable < n or slack or over)
        self._condition(t, "degraded", degraded and n_usable < n, "law", "degraded",
                        lambda: f"law: {n_usable} of {n} distance sensors usable; path paused, "
                                f"distance kept on them, orientation held", "restored",
                        "law: every distance sensor in use")
        return degraded

    def _command(self, est: Estimate) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(l̇, e2, e3)``: the fusion law on T1 and T2, then T3 in ker(Âᵀ).

        With a sensor lost, T1 is the centroid's distance and the law the paper's. The tension
        level is ``q̇3 = q̇2 + (J3 P12)⁺ (ė3* − J3 q̇2)``; the null space of [J1; J2] = L Â⁺ is
        exactly ker(Âᵀ) = span(N̂) (L = [L1; L2] has full column rank), so P12 = N̂ N̂ᵀ and
        (J3 N̂ N̂ᵀ)⁺ = N̂ (J3 N̂)⁺: a 2×2 problem, equal to :func:`~cdprfollow.control.laws.
        stack_of_tasks` (tested).
        """
        lost = not est.usable.all()
        law = self._degraded_law if lost else self.law
        if self.preview is not None and self.preview.config.encoder_jacobian:
            est = encoder_estimate(self.robot, self.config.rtol, est, self.preview.pose)
        primary = (self.centroid_task if lost else self.distance_task).compute(est)
        if est.phase == "hold" and not lost and math.isfinite(self.config.start_turn_rate):
            primary = self._turn_limited(est, primary)
        secondary = self.pose_task.compute(est)
        tension = self.tension_task.compute(est) if self.tension_task is not None else None
        tension = None if lost else tension  # computed every tick (its refresh clock)
        ff = None  # ė1* (m/s), computed once: the map's state advances with it
        if (self.preview is not None and not lost and est.phase == "path"
                and est.waypoint is not None):
            ff = self.preview.feedforward(est.distances, est.waypoint.velocity)

        def command(progress: float) -> np.ndarray:
            """l̇ with the path's progress scaled by ``progress`` (T2's term, ė1*)."""
            t2 = secondary if progress == 1.0 else TaskValue(
                secondary.error, secondary.jacobian, progress * secondary.regulated)
            t1 = primary if ff is None else self._preview_primary(est, primary, t2, law,
                                                                  progress * ff)
            u = law.velocity(self._law_context, est, t1, t2)
            if tension is None:
                return u
            return control.kernel_task_velocity(u, est.kernel, tension.jacobian,
                                                -self.tension_gain * tension.error,
                                                rtol=self.config.rtol)

        u = command(1.0)
        self._path_scale = 1.0
        vmax = self.config.max_cable_velocity
        if est.phase == "path" and self._slows_path(law) and float(np.abs(u).max()) > vmax:
            still = command(0.0)
            self._path_scale = path_scale(still, u, vmax)
            u = still + self._path_scale * (u - still)  # affine in the progress
            self._path_delay += (1.0 - self._path_scale) * self._dt
        return u, secondary.error, None if tension is None else tension.error

    def _turn_limited(self, est: Estimate, primary: TaskValue) -> TaskValue:
        """T1 with its turn limited to ``start_turn_rate``; unchanged where the readings give
        no plane."""
        try:
            normal, _ = estimate_plane(self.sensor_positions, est.distances,
                                       self.distance_task.sensor_axis, beam=self.config.beam)
        except ModelError:
            return primary
        tilt = float(np.arccos(np.clip(abs(normal @ self.distance_task.sensor_axis), 0.0, 1.0)))
        regulated = turn_limited(primary.regulated, tilt, self.config.lambda1,
                                 self.config.start_turn_rate)
        return TaskValue(primary.error, primary.jacobian, regulated)

    def _slows_path(self, law: FusionLaw) -> bool:
        """Whether ``saturation`` slows the path first for this law (``"auto"``: a preview
        law)."""
        mode = self.config.saturation
        return mode == "path" or (mode == "auto" and law.preview)

    @property
    def tension_gain(self) -> float:
        """λ3 (1/s): ``ControllerConfig.tension_gain``, or :data:`TENSION_GAIN` of the law."""
        gain = self.config.tension_gain
        return TENSION_GAIN[self.law.preview] if gain is None else float(gain)

    @property
    def path_delay(self) -> float:
        """How far (s) the current trajectory's clock is behind the controller's: the time the
        path has lost to ``saturation = "path"`` since it was planned (0 with uniform
        saturation)."""
        return self._path_delay

    def _preview_primary(self, est: Estimate, primary: TaskValue, secondary: TaskValue,
                         law: FusionLaw, ff: np.ndarray) -> TaskValue:
        """T1 of a preview law: its regulated error for the rates of the surface read so far.

        With ``map_interaction``, J1 is the interaction matrix of the surface the map gives
        under each beam (its normals, the cone's nearest echo) times Â⁺, and the regulated
        error the one for which the law gives ``J1 l̇ = −λ1 e1`` on it
        (:func:`~cdprfollow.control.laws.regulated_error_for`), damped by μ = ``map_damping``
        λ1 (by beam model) towards eq. (4) with the feed-forward; otherwise, or where that
        matrix cannot be used, ``J1 l̇ = −λ1 e1 + ė1*`` with eq. (4) and the feed-forward
        ``ff`` = ė1* (m/s; :meth:`PreviewModel.feedforward`, scaled with the path's progress).
        """
        assert self.preview is not None
        lam = self.config.lambda1
        normals = self.preview.normals() if self.preview.config.map_interaction else None
        if normals is not None:
            try:
                l1 = distance_interaction_matrix(self.sensor_positions, normals, est.distances,
                                                 self.distance_task.sensor_axis,
                                                 self.config.beam, self.preview.config.echo_cone)
                regulated = control.regulated_error_for(
                    lambda r: law.velocity(self._law_context, est,
                                           TaskValue(primary.error, primary.jacobian, r),
                                           secondary),
                    l1 @ est.a_pinv, primary.error, lam,
                    damping=map_damping_for(self.config.beam, self.preview.config) * lam,
                    prior=primary.regulated - ff / lam)
                return TaskValue(primary.error, primary.jacobian, regulated)
            except ModelError:
                pass
        return TaskValue(primary.error, primary.jacobian, primary.regulated - ff / lam)

    def _finish(self, u: np.ndarray, phase: Phase, e1: np.ndarray, e2: np.ndarray,
                waypoint: Waypoint | None, pose: np.ndarray | None,
                e3: np.ndarray | None = None, *, usable: np.ndarray | None = None,
                camera_age: float = math.inf, path_scale: float = 1.0) -> ControlOutput:
        """Saturate, rate-limit and package the command (NaN/inf never leave here)."""
        cfg = self.config
        if not np.isfinite(u).all():
            u = np.zeros_like(u)
        u, scale = saturate(u, cfg.max_cable_velocity)
        if self._dt > 0.0:
            u, step_scale = limit_step(self._previous, u, cfg.max_cable_acceleration * self._dt)
        else:  # no time since the previous update: the command cannot change
            u, step_scale = self._previous.copy(), 0.0
        self._previous = u
        held = self.guard.stopped is not None and not u.any()
        return ControlOutput(u, phase, e1, e2, waypoint, pose, scale, e3, step_scale < 1.0,
                             usable, camera_age, tuple(self._tick_events), held, path_scale)

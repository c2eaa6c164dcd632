"""Build a run from a scenario: the world (truth) and the controller (belief).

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
from dataclasses import dataclass
from typing import Any

import numpy as np

from cdprfollow.model import robots

from cdprfollow.model import spatial
from cdprfollow.model.cdpr import Cdpr
from cdprfollow.control.calibration import Calibration, load_calibration
from cdprfollow.control.controller import ControllerConfig, SurfaceFollowingController
from cdprfollow.control.guard import GuardConfig
from cdprfollow.control.homing import HomingConfig
from cdprfollow.control.trajectory import PathSpec
from cdprfollow.errors import CdprFollowError, ScenarioError
from cdprfollow.sim.faults import FaultInjector, FaultSpec
from cdprfollow.sim.perturb import perturbed_robot
from cdprfollow.study.metrics import (CoverageSettings, MetricSettings, crossed_creases,
                                      footprint_radius)
from cdprfollow.control.monitoring import MonitorConfig
from cdprfollow.sim.plants import ElasticPlant, KinematicPlant, Plant
from cdprfollow.study.scenario import Scenario
from cdprfollow.sim.sensors.camera import (CameraSpec, FrameErrors, StatisticalCamera, TagSpec,
                                           UnreliableCamera, look_at)
from cdprfollow.sim.sensors.distance import DistanceSensorArray, DistanceSensorSpec
from cdprfollow.sim.world import Camera, Rates, World
from cdprfollow.sim.surfaces import (Composite, CylinderPatch, Plane, Surface, fuselage_scene,
                                     load_height_map, load_mesh)

LEVEL = np.diag([1.0, -1.0, -1.0])
"""ʷR_p of a level platform (z_p down, docs/design.md §1)."""


_STREAMS = ("robot", "lengths", "sensors", "camera", "tension_noise", "camera_frames")


def _rng_streams(seed: int) -> dict[str, np.random.Generator]:
    children = np.random.SeedSequence(seed).spawn(len(_STREAMS))
    return {name: np.random.default_rng(c) for name, c in zip(_STREAMS, children)}


def nominal_robot(s: Scenario) -> Cdpr:
    """The controller's model of the robot (as designed): the preset of ``robot.preset``, or
    the scenario's own geometry when ``robot.exit_points`` is given (docs/robots.md), with
    the scenario's mass, centre of mass, stiffness, tension limits and platform box."""
    r = s.robot
    size = None if not r.platform_size else (r.platform_size[0], r.platform_size[1],
                                             r.platform_size[2])
    if r.custom:
        return robots.custom_robot(
            np.asarray(r.exit_points, dtype=float), np.asarray(r.anchors, dtype=float),
            mass=r.mass, center_of_mass=np.asarray(r.center_of_mass, dtype=float),
            stiffness=np.asarray(r.stiffness, dtype=float), tension_min=r.tension_min,
            tension_max=r.tension_max, platform_size=size,
            anchor_frame_offset=np.asarray(r.anchor_frame_offset, dtype=float),
            anchor_frame_axes=np.asarray(r.anchor_frame_axes, dtype=float))
    if isinstance(r.stiffness, list):  # one EA per cable: the preset's geometry, then these
        base = robots.build_robot(r.preset, mass=r.mass, stiffness=r.stiffness[0])
        base = dataclasses.replace(base, stiffness=np.asarray(r.stiffness, dtype=float))
    else:
        base = robots.build_robot(r.preset, mass=r.mass, stiffness=r.stiffness)
    if size is not None:
        base = dataclasses.replace(base, platform_size=size)
    return dataclasses.replace(base, center_of_mass=np.asarray(r.center_of_mass),
                               tension_min=r.tension_min, tension_max=r.tension_max)


def build_surface(s: Scenario) -> Surface:
    """The true surface of the scenario (``[surface]``, docs/scenario.md).

    Raises:
        ScenarioError: a surface file that is missing or unreadable, a height map with NaN or
            a non-monotone axis, or a value the surface refuses, naming the field.
    """
    sf = s.surface
    if sf.kind == "composite":
        return Composite(tuple(_one_surface(m, f"surface.members[{i}]")
                               for i, m in enumerate(sf.members)))
    return _one_surface(sf, "surface")


def _one_surface(sf: Any, where: str) -> Surface:
    """One surface of ``[surface]`` or of a composite's member (``where`` names it)."""
    if sf.kind == "fuselage":
        return fuselage_scene(crease_y=sf.crease_y, radius=sf.radius,
                              crease_slope_deg=sf.crease_slope_deg)
    try:
        if sf.kind == "plane":
            return Plane(point=sf.point, normal=sf.normal)
        if sf.kind == "cylinder":
            return CylinderPatch(axis_point=sf.axis_point, axis_direction=sf.axis_direction,
                                 radius=sf.radius, convex=sf.convex)
        if sf.kind == "height_map":
            return load_height_map(sf.file, scale=sf.scale, offset=sf.offset)
        return load_mesh(sf.file, scale=sf.scale, offset=sf.offset)
    except CdprFollowError as exc:
        lead = f"{where}.file" if sf.kind in ("height_map", "mesh") else where
        raise ScenarioError(f"{lead}: {_short(' '.join(str(exc).split()))}") from None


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


SETTLING_FLOOR_SIGMAS = 4.0
"""The settling band is never narrower than this many σ of one reading: the largest of three
beams' noise leaves ±4σ on about 2 of 10 000 ticks, ±2σ (2 % of a 20 mm initial error) on
one tick in eight."""


def controller_config(s: Scenario) -> ControllerConfig:
    """The controller's configuration from the scenario."""
    return ControllerConfig(
        desired_distance=s.task.desired_distance, lambda1=s.lambda1,
        gain_ratio=s.task.gain_ratio, law=s.task.law, interaction=s.task.interaction,
        beam="normal" if s.sensors.kind == "ultrasonic" else "ray",
        feedforward=s.task.feedforward, rtol=s.task.rtol,
        max_cable_velocity=s.control.max_cable_velocity, saturation=s.control.saturation,
        max_cable_acceleration=s.control.max_cable_acceleration, period=s.control.period,
        start_turn_rate=s.control.start_turn_rate,
        v_max=s.trajectory.v_max, a_max=s.trajectory.a_max,
        waypoint_period=s.trajectory.waypoint_period, path_start_time=s.trajectory.start_time,
        tension_task=s.control.tension.enabled,
        tension_gain=None if s.control.tension.gain == "auto" else s.control.tension.gain,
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
        start_timeout=s.safety.start_timeout, max_wait=s.safety.max_wait,
        ivw_camera_rotation_std=ivw_camera_rotation_std(),
        distance_std=s.sensors.noise_std,
        echo_cone=math.radians(s.sensors.cone_half_angle_deg),
        path=path_spec(s),
        guard=GuardConfig(min_standoff=s.safety.min_standoff,
                          max_tilt_deg=s.safety.max_tilt_deg),
        homing=HomingConfig(enabled=s.control.homing.enabled, gain=s.control.homing.gain,
                            low=s.robot.tension_min + s.robot.tension_margin
                            + ControllerConfig.tension_watch))


def coverage_settings(s: Scenario) -> CoverageSettings:
    """How the run's coverage is measured (:func:`cdprfollow.study.metrics.coverage_metrics`):
    the disc inside the sensors' polygon, the raster's rectangle if any."""
    return CoverageSettings(
        desired_distance=s.task.desired_distance,
        footprint_radius=footprint_radius(np.asarray(s.sensors.positions, dtype=float)),
        path_start_time=s.trajectory.start_time,
        rectangle=tuple(s.trajectory.rectangle) if s.trajectory.path == "raster" else ())


def path_spec(s: Scenario) -> PathSpec:
    """The inspection path of ``trajectory.path`` (docs/scenario.md, Inspection paths)."""
    tr = s.trajectory
    return PathSpec(kind=tr.path, points=tuple(p if isinstance(p, str)
                                               else (float(p[0]), float(p[1]))
                                               for p in tr.points),
                    rectangle=tuple(float(v) for v in tr.rectangle), spacing=tr.spacing,
                    axis=tr.raster_axis)


def ivw_camera_rotation_std() -> float:
    """σ_rot (rad) the ``ivw`` baseline weights each camera tilt with (eq. 10): the camera
    model's documented defaults (:class:`CameraSpec`), constants rather than a run's drawn
    errors — two tags' normal errors, the platform tag's mounting, one frame's noise per tag."""
    c = CameraSpec  # the class attributes: the fields' defaults
    return math.sqrt(2.0 * c.normal_std ** 2 + c.mount_rotation_std ** 2
                     + 2.0 * c.noise_rotation_std ** 2)


def fault_injector(s: Scenario) -> FaultInjector | None:
    """The scenario's injected faults (``[[faults]]``), or None when there are none."""
    if not s.faults:
        return None
    return FaultInjector([FaultSpec(kind=f.kind, start=f.start, duration=f.duration,
                                    sensor=f.sensor, tag=f.tag, value=f.value)
                          for f in s.faults], len(s.sensors.positions))


def camera_intrinsics(s: Scenario) -> dict[str, Any]:
    """The camera's resolution and intrinsics from ``camera.*``: ``width``, ``height``, ``fx``,
    ``fy``, ``cx``, ``cy`` (px), the fields of :class:`CameraSpec` they set.

    ``camera.focal_length`` (one value or [f_x, f_y]) or ``camera.fov_deg`` (horizontal,
    ``f = (W/2) / tan(fov/2)``, square pixels), not both; neither: 566 px (the default lens).
    ``camera.principal_point`` defaults to the image centre ``((W − 1)/2, (H − 1)/2)``.

    Raises:
        ScenarioError: on inconsistent input, naming the field.
    """
    c = s.camera
    if len(c.resolution) != 2:
        raise ScenarioError(f"camera.resolution: expected [width, height] in px, got "
                            f"{c.resolution}")
    width, height = c.resolution
    if c.focal_length and c.fov_deg > 0.0:
        raise ScenarioError("camera.focal_length, camera.fov_deg: give the intrinsics or a "
                            "field of view, not both")
    if c.focal_length:
        if len(c.focal_length) not in (1, 2):
            raise ScenarioError(f"camera.focal_length: expected [f] or [f_x, f_y] in px, got "
                                f"{c.focal_length}")
        fx, fy = c.focal_length[0], c.focal_length[-1]
    elif c.fov_deg > 0.0:
        fx = fy = 0.5 * width / math.tan(math.radians(0.5 * c.fov_deg))
    else:
        fx = fy = CameraSpec.fx
    if c.principal_point:
        if len(c.principal_point) != 2:
            raise ScenarioError(f"camera.principal_point: expected [c_x, c_y] in px, got "
                                f"{c.principal_point}")
        cx, cy = c.principal_point
        if not (0.0 <= cx <= width - 1 and 0.0 <= cy <= height - 1):
            raise ScenarioError(f"camera.principal_point: ({cx:g}, {cy:g}) px is outside the "
                                f"{width}×{height} image")
    else:
        cx, cy = 0.5 * (width - 1), 0.5 * (height - 1)
    if len(c.distortion) > 5:
        raise ScenarioError(f"camera.distortion: expected at most 5 coefficients (k1, k2, p1, "
                            f"p2, k3), got {len(c.distortion)}")
    if len(c.up) != 3:
        raise ScenarioError(f"camera.up: expected a 3-vector, got {c.up}")
    return {"width": width, "height": height, "fx": float(fx), "fy": float(fy),
            "cx": float(cx), "cy": float(cy)}


def camera_spec(s: Scenario) -> CameraSpec:
    """The camera's geometry, intrinsics and error magnitudes from ``camera.*`` (before the
    calibration errors :func:`build_camera` sets)."""
    spec = CameraSpec(pose=look_at(s.camera.position, s.camera.look_at, s.camera.up),
                      period=s.camera.period, latency=s.camera.latency,
                      **camera_intrinsics(s))
    return spec.scaled(bias=s.camera.error_scale, noise=s.camera.error_scale)


def check_camera_view(s: Scenario, spec: CameraSpec, tags: dict[str, np.ndarray],
                      mp_pose: np.ndarray, reference: np.ndarray | None = None,
                      surface: Surface | None = None) -> None:
    """Refuse, before the run, a tag the camera cannot see at the start: its centre, projected
    with the nominal intrinsics, behind the camera or outside the image; for a tag on the
    surface (start, target, reference), also a tag that faces away from the camera or that
    the surface hides (the line of sight meets the surface before the tag).

    Args:
        s: the scenario (for the field names).
        spec: the camera.
        tags: true ʷT_tag of the start and target tags (and of ``tags.waypoints``).
        mp_pose: ʷT_tag of the platform tag at the initial pose.
        reference: ʷT_ref of the reference tag (the rendered camera's), or None.

    Raises:
        ScenarioError: naming the tag's field.
    """
    cw = spatial.se3_inv(spec.pose)
    where = {"start": ("tags.start.xy", tags["start"]), "target": ("tags.target.xy",
                                                                    tags["target"]),
             "mp": ("tags.mp_position, initial.position", mp_pose)}
    if reference is not None:
        where["reference"] = ("tags.reference.xy", reference)
    for i, extra in enumerate(s.tags.waypoints):
        if extra.name in tags:
            where[extra.name] = (f"tags.waypoints[{i}].xy", tags[extra.name])
    for name, (key, pose) in where.items():
        p = cw[:3, :3] @ pose[:3, 3] + cw[:3, 3]
        w = pose[:3, 3]
        shown = f"the {name} tag at ({w[0]:.3g}, {w[1]:.3g}, {w[2]:.3g}) m"
        if not p[2] > spec.min_depth:
            raise ScenarioError(f"{key}: {shown} is behind the camera (camera.position, "
                                f"camera.look_at)")
        u = spec.fx * p[0] / p[2] + spec.cx
        v = spec.fy * p[1] / p[2] + spec.cy
        if not (0.0 <= u <= spec.width - 1 and 0.0 <= v <= spec.height - 1):
            raise ScenarioError(f"{key}: {shown} is outside the camera's image (at ({u:.0f}, "
                                f"{v:.0f}) px of {spec.width}×{spec.height}; move the tag or "
                                f"camera.position, camera.look_at)")
        if name != "mp" and surface is not None:
            _check_line_of_sight(key, shown, spec.pose[:3, 3], pose, surface)


def _check_line_of_sight(key: str, shown: str, eye: np.ndarray, pose: np.ndarray,
                         surface: Surface) -> None:
    """A tag on the surface must face the camera and the surface must not hide it."""
    to_eye = eye - pose[:3, 3]
    dist = float(np.linalg.norm(to_eye))
    if float(pose[:3, 2] @ to_eye) <= 0.0:
        raise ScenarioError(f"{key}: {shown} faces away from the camera (its side of the "
                            f"surface is not in view); move the tag or camera.position")
    # cast from the camera towards the tag: a hit well before the tag means the surface hides it
    hit = float(surface.ray_cast(eye[None, :], (-to_eye / dist)[None, :])[0])
    if hit < dist - 1e-3:
        raise ScenarioError(f"{key}: {shown} is hidden from the camera by the surface (the "
                            f"line of sight meets it {dist - hit:.3f} m before the tag); move "
                            f"the tag or camera.position")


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
    tags += [TagSpec(w.name, w.size) for w in s.tags.waypoints]  # a polyline's tags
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
                            true_distortion=tuple(c.distortion), family=c.tag_family,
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
    feasibility = true_robot.tension_feasibility(t0)
    if not feasibility.feasible:
        p = t0[:3, 3]
        raise ScenarioError(
            f"initial.position, initial.rpy_deg: the robot cannot hold the platform at the "
            f"initial pose ({p[0]:g}, {p[1]:g}, {p[2]:g}) m with tensions within "
            f"[{true_robot.tension_min:g}, {true_robot.tension_max:g}] N (best margin "
            f"{feasibility.margin:.3g} N): move it inside the workspace, or lower "
            f"robot.errors.* if the drawn robot is far from the nominal one")
    tensions0 = feasibility.tensions
    offsets = rng.normal(0.0, s.robot.errors.length_offset_std, true_robot.n_cables)
    if s.plant.model == "mujoco":
        from cdprfollow.sim.plants.mujoco import MujocoPlant  # optional dependency: import lazily

        return MujocoPlant(true_robot, t0, tensions0, length_offsets=offsets,
                           physics_dt=s.plant.physics_period, damping_time=s.plant.damping_time,
                           tension_limit=s.plant.tension_limit, surface=surface,
                           winch_time_constant=s.plant.winch_time_constant)
    return ElasticPlant(true_robot, t0, tensions0, length_offsets=offsets)


REALISTIC: dict[str, tuple[float, float]] = {
    "sensors.echo_fade_start_deg": (90.0, 22.0),
    "sensors.echo_max_incidence_deg": (90.0, 40.0),
    "sensors.dropout_probability": (0.0, 0.01),
    "sensors.crosstalk_probability": (0.0, 0.02),
    "sensors.mount_position_std": (0.0, 0.5e-3),
    "sensors.mount_axis_std_deg": (0.0, 1.0),
    "camera.miss_probability": (0.0, 0.02),
    "camera.outlier_probability": (0.0, 0.005),
}
"""The sensor-realism fields: (off value, realistic value) each; ``simulation.
realistic_sensors`` gives every field still at its off value the realistic one (docs/faults.md,
"Sensor realism", says where each value comes from)."""


def realism(s: Scenario) -> dict[str, float]:
    """The effective value of each :data:`REALISTIC` field of the scenario."""
    out = {}
    for key, (off, on) in REALISTIC.items():
        section, name = key.split(".")
        value = float(getattr(getattr(s, section), name))
        out[key] = on if (s.simulation.realistic_sensors and value == off) else value
    return out


def _inside_footprint(robot: Cdpr, xy: np.ndarray) -> bool:
    """Whether (x, y) lies inside the convex hull of the exit points' (x, y) (m)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(robot.exit_points[:, :2])
    return bool(np.all(hull.equations[:, :2] @ xy + hull.equations[:, 2] <= 1e-12))


def _footprint_text(robot: Cdpr) -> str:
    lo, hi = robot.exit_points[:, :2].min(axis=0), robot.exit_points[:, :2].max(axis=0)
    return f"x {lo[0]:g}–{hi[0]:g} m, y {lo[1]:g}–{hi[1]:g} m"


def check_workspace(s: Scenario, robot: Cdpr, surface: Surface,
                    tags: dict[str, np.ndarray]) -> None:
    """Refuse, before the run, tags and an initial position the robot cannot reach.

    ``tags.start.xy``, ``tags.target.xy`` (and each ``tags.waypoints`` tag in ``tags``) must
    lie inside the footprint of the exit points (the convex hull of their x, y), and the
    platform pose s* above each tag
    (:func:`~cdprfollow.control.trajectory.target_pose_from_tag`) must have a balancing
    tension distribution within [``robot.tension_min``, ``robot.tension_max``] on the
    nominal robot (:meth:`Cdpr.tension_feasibility`; the run's pre-flight then asks for the
    margin ``robot.tension_margin``). ``initial.position`` must lie inside the frame: above
    the footprint, below the exit points and above the surface.

    Raises:
        ScenarioError: naming the field (``tags.start.xy``, ``tags.target.xy``,
            ``initial.position``).
    """
    from cdprfollow.control.trajectory import target_pose_from_tag

    named = [(name, f"tags.{name}.xy", getattr(s.tags, name).xy) for name in ("start", "target")]
    named += [(w.name, f"tags.waypoints[{i}].xy", w.xy) for i, w in enumerate(s.tags.waypoints)
              if w.name in tags]
    for name, key, tag_xy in named:
        xy = np.asarray(tag_xy, dtype=float)
        shown = f"({xy[0]:g}, {xy[1]:g}) m"
        if not _inside_footprint(robot, xy):
            raise ScenarioError(f"{key}: {shown} is outside the robot's workspace (the exit "
                                f"points' footprint: {_footprint_text(robot)})")
        pose = target_pose_from_tag(tags[name], s.task.desired_distance)
        if not np.isfinite(pose).all():
            raise ScenarioError(f"{key}: {shown} is not on the surface `{s.surface.kind}`")
        feas = robot.tension_feasibility(pose)
        if not feas.feasible:
            p = pose[:3, 3]
            raise ScenarioError(
                f"{key}: the platform pose s* above {shown}, at ({p[0]:.3f}, {p[1]:.3f}, "
                f"{p[2]:.3f}) m, has no tension distribution within "
                f"[{robot.tension_min:g}, {robot.tension_max:g}] N (best margin "
                f"{feas.margin:.3g} N): outside the robot's workspace")
    p = np.asarray(s.initial.position, dtype=float)
    shown = f"({p[0]:g}, {p[1]:g}, {p[2]:g}) m"
    top = float(robot.exit_points[:, 2].max())  # pulleys may stand below (crossed)
    floor = float(surface.height(p[:1], p[1:2])[0])
    if not _inside_footprint(robot, p[:2]):
        raise ScenarioError(f"initial.position: {shown} is outside the robot's frame (the exit "
                            f"points' footprint: {_footprint_text(robot)})")
    if not p[2] < top:
        raise ScenarioError(f"initial.position: {shown} is outside the robot's frame (above "
                            f"the highest exit point, z = {top:g} m)")
    if not p[2] > floor:
        raise ScenarioError(f"initial.position: {shown} is below the surface (z = {floor:.3f} m "
                            f"there)")
    check_path_workspace(s, robot)


def check_path_workspace(s: Scenario, robot: Cdpr) -> None:
    """Refuse, before the run, a polyline vertex or a raster corner outside the footprint of
    the exit points (the tension pre-flight of each segment runs in the controller).

    Raises:
        ScenarioError: naming ``trajectory.points`` or ``trajectory.rectangle``.
    """
    tr = s.trajectory
    if tr.path == "polyline":
        named = {w.name: w.xy for w in s.tags.waypoints}
        for i, p in enumerate(tr.points):
            xy = named[p] if isinstance(p, str) else p
            if not _inside_footprint(robot, np.asarray(xy, dtype=float)):
                raise ScenarioError(f"trajectory.points[{i}]: ({xy[0]:g}, {xy[1]:g}) m is "
                                    f"outside the robot's workspace (the exit points' "
                                    f"footprint: {_footprint_text(robot)})")
    elif tr.path == "raster":
        x0, y0, x1, y1 = tr.rectangle
        for corner in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
            if not _inside_footprint(robot, np.asarray(corner, dtype=float)):
                raise ScenarioError(f"trajectory.rectangle: the corner ({corner[0]:g}, "
                                    f"{corner[1]:g}) m is outside the robot's workspace (the exit points' "
                                    f"footprint: {_footprint_text(robot)})")


def _section(prefix: str, names: str) -> tuple[str, ...]:
    return tuple(f"{prefix}.{n}" for n in names.split())


BUILD_STEPS: dict[str, tuple[str, ...]] = {
    "robot": _section("robot", "preset exit_points anchors anchor_frame_offset "
                               "anchor_frame_axes platform_size mass stiffness center_of_mass "
                               "tension_min tension_max"),
    "true robot": _section("robot.errors", "exit_point_std anchor_std stiffness_rel_std"),
    "plant": (("robot.errors.length_offset_std", "initial.position", "initial.rpy_deg")
              + _section("plant", "model physics_period damping_time winch_time_constant "
                                  "tension_limit sensor_geometry")),
    "sensors": _section("sensors", "positions kind cone_half_angle_deg noise_std quantum "
                                   "calibration_std period latency min_range max_range"),
    "camera": (_section("camera", "resolution focal_length principal_point fov_deg "
                                  "distortion tag_family up position look_at period latency error_scale pixel_noise "
                                  "focal_std principal_point_std distortion_std print_size_std "
                                  "mount_position_std mount_rotation_std_deg "
                                  "reference_position_std reference_rotation_std_deg blur")
               + ("tags.mp_position", "tags.mp_size", "tags.start.size", "tags.target.size",
                  "tags.reference.xy", "tags.reference.size")),
    "world": ("control.tension.noise_std", "faults"),
    "controller": (_section("task", "desired_distance gain_ratio law interaction rtol "
                                    "settling_time settling_band")
                   + _section("control", "period max_cable_velocity saturation "
                                         "max_cable_acceleration start_turn_rate tension.gain")
                   + _section("trajectory", "v_max a_max waypoint_period start_time path "
                                            "points rectangle spacing raster_axis")
                   + _section("safety", "max_rate jump_tolerance max_relative_jump stuck_time "
                                        "max_relative_tilt_deg max_distance_age max_camera_age "
                                        "preflight_spacing preflight_position_margin "
                                        "slack_tension start_tolerance start_timeout max_wait "
                                        "min_standoff max_tilt_deg")),
}
"""Which scenario fields each step of :func:`build_experiment` reads, the likeliest culprit
first: a model error raised while building is reported under the fields of its step that it
names, else under the first (:func:`_field_error`)."""


def _short(message: str) -> str:
    """A model error's text without its ``Function:`` prefix and with long arrays elided."""
    import re

    head, sep, rest = message.partition(": ")
    if sep and re.fullmatch(r"[A-Za-z_][\w.]*", head):
        message = rest
    return re.sub(r"\[[^\[\]]{60,}\]", "[…]", message)


def _field_error(step: str, exc: CdprFollowError) -> ScenarioError:
    """A builder's model error restated under the scenario fields of ``step``: the fields
    whose name the message mentions (before its ``got …``), else the step's first."""
    text = " ".join(str(exc).split())
    fields = BUILD_STEPS[step]
    said = text.split(" got ")[0]
    named = [f for f in fields if f.rsplit(".", 1)[-1].removesuffix("_deg") in said]
    lead = ", ".join(named or fields[:1])
    return ScenarioError(f"{lead}: {_short(text)}")


@dataclass
class Experiment:
    """Everything a run needs, built from one scenario."""

    scenario: Scenario
    world: World
    controller: SurfaceFollowingController
    rates: Rates
    metric_settings: MetricSettings


def build_experiment(s: Scenario) -> Experiment:
    """Build the world (truth) and the controller (belief) of a scenario.

    Raises:
        ScenarioError: a tag or the initial position the robot cannot reach
            (:func:`check_workspace`), or a value a model refuses — restated under the
            scenario fields its build step reads (:data:`BUILD_STEPS`), on one line.
    """
    try:
        with np.errstate(all="ignore"):  # a bad value is the error below, not a numpy warning
            return _build_experiment(s)
    except ScenarioError:
        raise
    except CdprFollowError as exc:  # a model's own error: name the scenario field instead
        raise _field_error(getattr(exc, "build_step", "robot"), exc) from None


class _Step:
    """Tag an error raised inside ``with _Step(name)`` with the build step's name."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: Any, exc: Any, tb: Any) -> None:
        if isinstance(exc, CdprFollowError) and not hasattr(exc, "build_step"):
            setattr(exc, "build_step", self.name)  # noqa: B010 - an attribute of this module


def _build_experiment(s: Scenario) -> Experiment:
    rng = _rng_streams(s.simulation.seed)
    with _Step("robot"):
        nominal = nominal_robot(s)
    surface = build_surface(s)
    tags = {"start": tag_pose_on_surface(surface, s.tags.start.xy, s.tags.start.yaw_deg),
            "target": tag_pose_on_surface(surface, s.tags.target.xy, s.tags.target.yaw_deg)}
    tags.update({w.name: tag_pose_on_surface(surface, w.xy, w.yaw_deg)  # a polyline's tags
                 for w in s.tags.waypoints})
    check_workspace(s, nominal, surface, tags)
    err = s.robot.errors
    with _Step("true robot"):
        true_robot = perturbed_robot(nominal, rng["robot"], err.exit_point_std, err.anchor_std,
                                     err.stiffness_rel_std)
    with _Step("plant"):
        plant = build_plant(s, true_robot, surface, rng["lengths"])
    beam_geometry = None
    if s.plant.sensor_geometry == "mujoco":
        if s.plant.model != "mujoco":
            raise ScenarioError("plant.sensor_geometry: `mujoco` needs plant.model = mujoco, "
                                f"got plant.model = {s.plant.model}")
        from cdprfollow.sim.plants.mujoco import MujocoGeometry, MujocoPlant

        assert isinstance(plant, MujocoPlant), "plant.model = mujoco builds a MujocoPlant"
        beam_geometry = MujocoGeometry(plant, surface)  # the beams (and their truth) hit it
    sc = s.sensors
    real = realism(s)
    with _Step("sensors"):
        spec = DistanceSensorSpec(
            kind=sc.kind, cone_half_angle=math.radians(sc.cone_half_angle_deg),
            noise_std=sc.noise_std, quantum=sc.quantum, calibration_std=sc.calibration_std,
            period=sc.period, latency=sc.latency, min_range=sc.min_range, max_range=sc.max_range,
            echo_fade_start=math.radians(real["sensors.echo_fade_start_deg"]),
            echo_max_incidence=math.radians(max(real["sensors.echo_max_incidence_deg"],
                                                real["sensors.echo_fade_start_deg"])),
            dropout_probability=real["sensors.dropout_probability"],
            crosstalk_probability=real["sensors.crosstalk_probability"],
            mount_position_std=real["sensors.mount_position_std"],
            mount_axis_std=math.radians(real["sensors.mount_axis_std_deg"]))
        positions = np.asarray(sc.positions, dtype=float)
        sensors = DistanceSensorArray(positions, spec, rng=rng["sensors"])
    with _Step("camera"):
        cam_spec = camera_spec(s)
        mounting = mp_tag_mounting(s)
        reference = (tag_pose_on_surface(surface, s.tags.reference.xy,
                                         s.tags.reference.yaw_deg)
                     if s.camera.model == "rendered" else None)
        check_camera_view(s, cam_spec, tags, initial_pose(s) @ mounting, reference, surface)
        camera = build_camera(s, cam_spec, surface, rng["camera"], true_robot)
        frame_errors = FrameErrors(
            miss_probability=real["camera.miss_probability"],
            outlier_probability=real["camera.outlier_probability"],
            outlier_rotation=math.radians(s.camera.outlier_rotation_deg),
            outlier_position=s.camera.outlier_position)
        if frame_errors.active:
            camera = UnreliableCamera(camera, frame_errors, rng["camera_frames"])
    with _Step("world"):
        world = World(plant=plant, surface=surface, sensors=sensors, camera=camera,
                      tag_poses=tags, mp_tag_mounting=mounting,
                      tension_noise_std=(s.control.tension.noise_std
                                         if s.plant.model != "kinematic" else None),
                      rng=rng["tension_noise"], faults=fault_injector(s),
                      beam_geometry=beam_geometry)
    calibration = run_calibration_file(s)
    with _Step("controller"):
        controller = SurfaceFollowingController(
            nominal, positions, mounting if calibration is None or calibration.tag_mounting
            is None else calibration.tag_mounting, controller_config(s),
            distance_offsets=None if calibration is None else calibration.distance_offsets,
            tag_correction=None if calibration is None else calibration.tag_correction)
    rates = Rates(control_period=s.control.period, sensor_period=sc.period,
                  sensor_latency=sc.latency, camera_period=s.camera.period,
                  camera_latency=s.camera.latency)
    settings = MetricSettings(desired_distance=s.task.desired_distance,
                              settling_band=s.task.settling_band,
                              settling_floor=SETTLING_FLOOR_SIGMAS * math.hypot(
                                  s.sensors.noise_std, s.sensors.quantum / math.sqrt(12.0)),
                              path_start_time=s.trajectory.start_time,
                              creases=crossed_creases(s, surface),
                              sensor_positions=tuple(tuple(map(float, p)) for p in positions),
                              distance_correction=() if calibration is None
                              or calibration.distance_offsets is None
                              else tuple(map(float, calibration.distance_offsets)))
    return Experiment(s, world, controller, rates, settings)


def run_calibration_file(s: Scenario) -> Calibration | None:
    """The calibration file of ``calibration.file`` (docs/calibration.md), or None without.

    Raises:
        ScenarioError: an unreadable or malformed file, or one for another number of sensors,
            naming ``calibration.file``.
    """
    if not s.calibration.file:
        return None
    try:
        return load_calibration(s.calibration.file, n_sensors=len(s.sensors.positions))
    except CdprFollowError as exc:
        raise ScenarioError(f"calibration.file: {' '.join(str(exc).split())}") from None

"""The scenario schema: one dataclass per TOML section, every field documented.

Each field carries its unit, a one-line description and its provenance (``paper``,
``derived`` or ``chosen``) in its metadata (:func:`_f`); validation (:mod:`.validation`) reads
the ranges from it and the reference (:mod:`.reference`) the rest.
"""

from __future__ import annotations

import copy
import math
import types
import typing
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from cdprfollow.control.fusion import LAW_NAMES

Provenance = Literal["paper", "derived", "chosen"]


def _f(default: Any, unit: str, doc: str, provenance: Provenance, *, minimum: float | None = None,
       exclusive_minimum: bool = False, maximum: float | None = None,
       allow_inf: bool = False) -> Any:
    """A documented scenario field (``allow_inf``: ``inf`` is a valid value)."""
    meta = {"unit": unit, "doc": doc, "provenance": provenance, "minimum": minimum,
            "exclusive_minimum": exclusive_minimum, "maximum": maximum, "allow_inf": allow_inf}
    if isinstance(default, list):
        return field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


@dataclass
class RobotErrors:
    """How the true robot (the plant) differs from the controller's nominal model."""

    exit_point_std: float = _f(2e-3, "m", "std of the error on each exit point coordinate",
                               "chosen", minimum=0.0)
    anchor_std: float = _f(1e-3, "m", "std of the error on each anchor coordinate", "chosen",
                           minimum=0.0)
    length_offset_std: float = _f(0.0, "m",
                                  "std of each winch's homing error: the true unstretched "
                                  "length is the encoder's plus it, unknown to the controller "
                                  "(1 mm is ≈ 20 N of self-stress at EA/L ≈ 20 kN/m); the "
                                  "start-up homing (control.homing) pretensions it away",
                                  "chosen", minimum=0.0)
    stiffness_rel_std: float = _f(0.1, "1", "relative std of each cable's stiffness EA",
                                  "chosen", minimum=0.0, maximum=0.9)


@dataclass
class RobotConfig:
    """The CDPR: a preset's geometry or your own (docs/robots.md), mass properties, cables."""

    preset: str = _f("acrobot", "-", "robot geometry, a preset of cdprfollow.model.robots "
                     "(built in: 'acrobot', docs/design.md §3: ACROBOT exit points, anchors on "
                     "the paper's 0.18×0.18×0.15 m platform; 'cogiro', CoGiRo from CASPR's "
                     "model library, docs/robots.md; `cdpr-follow robots` lists them); "
                     "empty when `exit_points` is given (giving both is refused)", "derived")
    exit_points: list[list[float]] = _f([], "m", "your own robot (docs/robots.md): the cables' "
                                        "exit points a_i in F_w, one [x, y, z] per cable (≥ 6; "
                                        "two cables may share one); empty: the preset's",
                                        "chosen")
    anchors: list[list[float]] = _f([], "m", "your own robot: the cables' anchors b_i on the "
                                    "platform, one per exit point, in F_p or in the frame of "
                                    "`anchor_frame_offset`/`anchor_frame_axes`", "chosen")
    anchor_frame_offset: list[float] = _f([0.0, 0.0, 0.0], "m", "origin of the anchors' frame "
                                          "in F_p (a centre-origin table of a platform of "
                                          "height h: [0, 0, -h/2])", "chosen")
    anchor_frame_axes: list[list[float]] = _f(
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "1", "rows: the x, y, z axes of "
        "the anchors' frame in F_p (orthonormal, right-handed); a z-up table: "
        "[[1,0,0],[0,-1,0],[0,0,-1]]", "chosen")
    platform_size: list[float] = _f([], "m", "platform box along x_p, y_p, z_p (F_p: origin "
                                    "at the bottom-face centre, z_p down), the body the "
                                    "camera sees; needed with `exit_points`; empty: the "
                                    "preset's", "chosen")
    mass: float = _f(5.0, "kg", "platform mass (not published: a few kg for an aluminium "
                     "platform with three sensors, a tag and wiring; a suspended robot's tensions "
                     "scale with it)", "chosen",
                     minimum=0.0, exclusive_minimum=True)
    center_of_mass: list[float] = _f([0.0, 0.0, -0.075], "m",
                                     "centre of mass in F_p (mid-height of the platform)",
                                     "chosen")
    stiffness: float | list[float] = _f(20000.0, "N", "axial stiffness EA of each cable (EA/L "
                                        "of 15–25 kN/m over the workspace), or one per cable",
                                        "chosen", minimum=0.0, exclusive_minimum=True)
    tension_min: float = _f(0.0, "N", "lowest admissible cable tension", "paper", minimum=0.0)
    tension_max: float = _f(80.0, "N", "highest admissible cable tension", "paper",
                            minimum=0.0, exclusive_minimum=True)
    tension_margin: float = _f(2.0, "N", "tensions must stay in [tension_min + margin, "
                               "tension_max] (taut cables)", "chosen", minimum=0.0)
    errors: RobotErrors = field(default_factory=RobotErrors)

    @property
    def custom(self) -> bool:
        """Whether the geometry is the scenario's own (``exit_points`` given)."""
        return bool(self.exit_points)


@dataclass
class PlantConfig:
    """The simulated robot."""

    model: Literal["elastic", "kinematic", "mujoco"] = _f(
        "elastic", "-", "`elastic`: quasi-static, unstretched lengths integrate the command and "
        "the pose is the elastic equilibrium under gravity; `kinematic`: the platform moves by "
        "exactly A⁺ l̇ with the true A at the true pose; `mujoco`: dynamics on the MuJoCo "
        "physics engine (platform mass and box inertia, elastic cables that only pull, swing; "
        "needs the `mujoco` extra)", "chosen")
    physics_period: float = _f(1e-3, "s", "`mujoco`: longest physics step; the step used is "
                               "the largest one that divides the control period into whole "
                               "steps (0.1 s → 100 steps of 1 ms; 1/30 s → 34 of 0.98 ms)",
                               "chosen",
                               minimum=0.0,
                               exclusive_minimum=True, maximum=0.01)
    damping_time: float = _f(2e-3, "s", "`mujoco`: τ of the cables' Kelvin–Voigt damping, "
                             "t = (EA/L0)·max(0, l − L0 + τ l̇): damping ratio τω/2, ≈ 5 % on "
                             "the slowest platform modes (8–12 Hz), ≈ 20 % on the fastest "
                             "(33 Hz)", "chosen", minimum=0.0)
    winch_time_constant: float = _f(0.05, "s", "`mujoco`: the winches' velocity follows the "
                                    "command with this first-order lag (a servo drive's velocity "
                                    "loop). 0: the velocity jumps at every command, which "
                                    "excites the platform's 8–33 Hz modes (7× the swing)",
                                    "chosen",
                                    minimum=0.0)
    sensor_geometry: Literal["analytic", "mujoco"] = _f(
        "analytic", "-", "`mujoco`: what the distance beams hit. `analytic`: the scenario's "
        "surface, shared by every plant; `mujoco`: the MuJoCo model's geometry generated from "
        "it, through MuJoCo's ray casts (same cone, noise, rate)", "chosen")
    tension_limit: float = _f(400.0, "N", "`mujoco`: largest pull of a winch (its torque "
                              "limit); well above robot.tension_max so that the admissible "
                              "range is checked on the log, not enforced by a clip", "chosen",
                              minimum=0.0, exclusive_minimum=True)


@dataclass
class SurfaceMember:
    """One member of a ``composite`` surface (``[[surface.members]]``): the fields of
    ``[surface]`` but ``members``."""

    kind: Literal["fuselage", "plane", "cylinder", "height_map", "mesh", "composite"] = _f(
        "fuselage", "-", "`fuselage`: floor z = 0 meeting a convex cylindrical panel (axis "
        "along x_w) in a crease (crease_y, radius, crease_slope_deg); `plane`: the plane "
        "through `point` with `normal`; `cylinder`: the upper (convex) or lower (concave) half "
        "of the cylinder of `axis_point`, `axis_direction`, `radius`; `height_map`: a grid "
        "read from `file` (CSV, NPZ or NPY, docs/scenario.md); `mesh`: a triangle mesh read "
        "from `file` (STL, OBJ or PLY; needs the `mesh` extra); `composite` (`[surface]` "
        "only): the upper envelope of `members`, with creases where they meet", "chosen")
    crease_y: float = _f(0.55, "m", "`fuselage`: y_w of the floor–panel crease", "chosen")
    radius: float = _f(0.9, "m", "`fuselage`: panel radius (\"a small curvature\"); "
                       "`cylinder`: its radius", "chosen", minimum=0.0, exclusive_minimum=True)
    crease_slope_deg: float = _f(25.0, "deg", "`fuselage`: panel slope at the crease (\"steep "
                                 "change of curvature\")", "chosen", minimum=0.0,
                                 exclusive_minimum=True, maximum=80.0)
    point: list[float] = _f([0.0, 0.0, 0.0], "m", "`plane`: a point of the plane, F_w",
                            "chosen")
    normal: list[float] = _f([0.0, 0.0, 1.0], "1", "`plane`: its normal, F_w (any length, "
                             "not zero nor horizontal; turned to point up)", "chosen")
    axis_point: list[float] = _f([0.0, 0.75, -0.8], "m", "`cylinder`: a point of its axis, F_w",
                                 "chosen")
    axis_direction: list[float] = _f([1.0, 0.0, 0.0], "1", "`cylinder`: direction of its axis, "
                                     "F_w (horizontal, any length)", "chosen")
    convex: bool = _f(True, "-", "`cylinder`: true: the upper half (a hump); false: the lower "
                      "half (a trough)", "chosen")
    file: str = _f("", "-", "`height_map`, `mesh`: the file to read; a relative path is "
                   "relative to the scenario file's folder", "chosen")
    scale: float = _f(1.0, "1", "`height_map`, `mesh`: factor from the file's units to metres "
                      "(0.001 for millimetres)", "chosen", minimum=0.0, exclusive_minimum=True)
    offset: list[float] = _f([0.0, 0.0, 0.0], "m", "`height_map`, `mesh`: translation added to "
                             "the file's points after `scale`, F_w", "chosen")


@dataclass
class SurfaceConfig(SurfaceMember):
    """The unknown surface (the controller never sees it)."""

    members: list[SurfaceMember] = _f([], "-", "`composite`: the member surfaces, "
                                      "`[[surface.members]]` tables with the fields above",
                                      "chosen")


@dataclass
class SensorsConfig:
    """The distance sensors on the platform (SICK UM18 in the paper)."""

    kind: Literal["ultrasonic", "laser"] = _f("ultrasonic", "-", "beam model: nearest echo in "
                                              "a cone, or a single ray", "paper")
    positions: list[list[float]] = _f(
        [[0.0, -0.07, 0.0], [0.0606, 0.035, 0.0], [-0.0606, 0.035, 0.0]], "m",
        "sensor positions O_pS_i in F_p (≥ 3, not collinear); s1 leads when moving along +y_w",
        "chosen")
    cone_half_angle_deg: float = _f(4.0, "deg", "ultrasonic beam half-angle", "chosen",
                                    minimum=0.0, exclusive_minimum=True, maximum=45.0)
    noise_std: float = _f(0.2e-3, "m", "reading noise (the 0.2 mm resolution)", "paper",
                          minimum=0.0)
    quantum: float = _f(0.04e-3 * math.sqrt(12.0), "m", "ADC step (σ_q = 0.04 mm ⇒ step "
                        "σ_q·√12)", "derived", minimum=0.0)
    calibration_std: float = _f(2e-3, "m", "per-sensor calibration offset, drawn once per run",
                                "paper", minimum=0.0)
    period: float = _f(0.08, "s", "one reading every 80 ms", "paper", minimum=0.0,
                       exclusive_minimum=True)
    latency: float = _f(0.0, "s", "delay from reading to controller", "chosen", minimum=0.0)
    min_range: float = _f(0.03, "m", "closest readable distance", "chosen", minimum=0.0)
    max_range: float = _f(0.40, "m", "farthest readable distance", "chosen", minimum=0.0,
                          exclusive_minimum=True)
    # realism (docs/faults.md, "Sensor realism"): off by default; simulation.realistic_sensors
    # turns every one still at its off value on at the value in brackets
    echo_fade_start_deg: float = _f(90.0, "deg", "incidence of the nearest echo above which "
                                    "it weakens: detected with a probability falling "
                                    "linearly to 0 at echo_max_incidence_deg; 90: off "
                                    "[realistic: 22, the paper's Fig. 6: s1 reads across the "
                                    "25° crease with the platform level, i.e. at 21°]", "chosen", minimum=0.0,
                                    exclusive_minimum=True, maximum=90.0)
    echo_max_incidence_deg: float = _f(90.0, "deg", "incidence above which a ray returns no "
                                       "echo (a smooth panel reflects the pulse away); "
                                       "90: off [realistic: 40]", "chosen", minimum=0.0,
                                       exclusive_minimum=True, maximum=90.0)
    dropout_probability: float = _f(0.0, "1", "probability that a reading is lost (no echo "
                                    "processed in the cycle) [realistic: 0.01]", "chosen",
                                    minimum=0.0, maximum=0.99)
    crosstalk_probability: float = _f(0.0, "1", "probability that a sensor fired together "
                                      "with the others takes a neighbour's echo when it "
                                      "arrives first (sensors not wired in the "
                                      "synchronisation or multiplex mode their data sheets "
                                      "offer) [realistic: 0.02]", "chosen", minimum=0.0,
                                      maximum=0.99)
    mount_position_std: float = _f(0.0, "m", "std of each coordinate of a sensor's mounting "
                                   "position error; the controller knows the nominal "
                                   "positions [realistic: 0.5 mm, a machined bracket]",
                                   "chosen", minimum=0.0)
    mount_axis_std_deg: float = _f(0.0, "deg", "std of each tilt of a sensor's axis (an M18 "
                                   "barrel clamped in its bore) [realistic: 1]", "chosen",
                                   minimum=0.0, maximum=10.0)


@dataclass
class TagConfig:
    """An AprilTag lying on the surface."""

    xy: list[float] = _f([0.6, 0.35], "m", "position (x_w, y_w); z and orientation follow "
                         "from the surface", "chosen")
    size: float = _f(0.08, "m", "printed tag size", "paper", minimum=0.0, exclusive_minimum=True)
    yaw_deg: float = _f(0.0, "deg", "rotation of the tag about its normal", "chosen")


@dataclass
class WaypointTagConfig:
    """A tag on the surface that a polyline may pass over (``trajectory.points`` names it)."""

    name: str = _f("", "-", "the tag's name in `trajectory.points` (letters, digits, `_`, `-`; "
                   "not `mp`, `start`, `target` nor `reference`)", "chosen")
    xy: list[float] = _f([], "m", "position (x_w, y_w); z and orientation follow from the "
                         "surface", "chosen")
    size: float = _f(0.08, "m", "printed tag size", "chosen", minimum=0.0,
                     exclusive_minimum=True)
    yaw_deg: float = _f(0.0, "deg", "rotation of the tag about its normal", "chosen")


@dataclass
class TagsConfig:
    """Start and target tags (on the surface), the reference tag (on the floor: its pose in
    F_w, measured offline, gives the camera's pose to the rendered camera) and the platform's
    tag."""

    start: TagConfig = field(default_factory=lambda: TagConfig(xy=[0.6, 0.35]))
    target: TagConfig = field(default_factory=lambda: TagConfig(xy=[0.6, 0.72]))
    reference: TagConfig = field(default_factory=lambda: TagConfig(xy=[0.3, 0.1]))
    mp_size: float = _f(0.064, "m", "size of the tag on the platform", "paper", minimum=0.0,
                        exclusive_minimum=True)
    mp_position: list[float] = _f([0.0, 0.09, -0.075], "m", "nominal position of the platform "
                                  "tag in F_p (centre of the face that looks at the camera)",
                                  "chosen")
    waypoints: list[WaypointTagConfig] = _f([], "-", "more tags on the surface, "
                                            "`[[tags.waypoints]]` tables, that the camera sees "
                                            "like the start and target tags; a polyline's "
                                            "`trajectory.points` may name them (format 2)",
                                            "chosen")


@dataclass
class CameraConfig:
    """The external camera (IDS uEye 3240CP in the paper)."""

    model: Literal["statistical", "rendered"] = _f(
        "statistical", "-", "`statistical`: per-run biases and per-frame noise drawn from a "
        "model; `rendered`: 640×480 frames of the real 36h11 bitmaps, OpenCV's AprilTag "
        "detector, IPPE poses with drawn calibration errors, through the reference tag",
        "chosen")
    resolution: list[int] = _f([640, 480], "px", "image width and height (the uEye at "
                               "640×480, 2×2 binning)", "paper", minimum=1)
    focal_length: list[float] = _f([], "px", "intrinsics: focal lengths [f_x, f_y] (one value: "
                                   "both); empty: from `fov_deg`, or 566 px (a 6 mm lens on "
                                   "10.6 µm binned pixels) when neither is given", "derived",
                                   minimum=0.0, exclusive_minimum=True)
    principal_point: list[float] = _f([], "px", "intrinsics: principal point [c_x, c_y] "
                                      "inside the image; empty: the image centre "
                                      "((W − 1)/2, (H − 1)/2)", "chosen")
    fov_deg: float = _f(0.0, "deg", "horizontal field of view, instead of `focal_length` "
                        "(f = W/2 / tan(fov/2), square pixels); 0: not given", "chosen",
                        minimum=0.0, maximum=179.0)
    distortion: list[float] = _f([-0.1], "1", "the lens' true distortion, OpenCV's (k1, k2, "
                                 "p1, p2, k3), up to 5 values (missing ones 0): the rendered "
                                 "frames are distorted by it and the calibration recovers it "
                                 "but for `distortion_std`; the statistical model assumes it "
                                 "corrected and applies only that residual", "chosen")
    tag_family: Literal["36h11", "36h10", "25h9", "16h5"] = _f(
        "36h11", "-", "AprilTag family of every tag (`rendered`: the bitmaps drawn and the "
        "dictionary detected; the paper's 36h11)", "paper")
    pixel_noise: float = _f(2.0, "gray levels", "sensor noise of the rendered frames (0–255 "
                            "scale)", "chosen", minimum=0.0)
    position: list[float] = _f([-0.3, -0.6, 0.85], "m", "optical centre in F_w (in front of "
                               "the cell and 0.9 m to the side of the path, so that the "
                               "platform's body never hides the target tag behind it; tags "
                               "1.2–1.8 m away)", "chosen")
    look_at: list[float] = _f([0.5, 0.45, 0.2], "m", "point on the optical axis", "chosen")
    up: list[float] = _f([0.0, 0.0, 1.0], "1", "world direction that appears upwards in the "
                         "image (any length, not along the optical axis)", "chosen")
    period: float = _f(1.0 / 30.0, "s", "one frame every 1/30 s", "paper", minimum=0.0,
                       exclusive_minimum=True)
    latency: float = _f(0.0, "s", "delay from frame to controller", "chosen", minimum=0.0)
    error_scale: float = _f(1.0, "1", "multiplies every error std of the camera model (0: a "
                            "perfect camera)", "chosen", minimum=0.0)
    focal_std: float = _f(0.01, "1", "calibration: relative std of the focal-length error, both "
                          "models (a checkerboard calibration of a 640×480 camera leaves "
                          "0.3–1 %)", "chosen", minimum=0.0)
    principal_point_std: float = _f(4.0, "px", "calibration: std of the principal-point error "
                                    "per axis, both models (a few px)", "chosen", minimum=0.0)
    distortion_std: float = _f(0.02, "1", "calibration: std of the radial-distortion residual "
                               "k1 (normalised image units), both models", "chosen",
                               minimum=0.0)
    print_size_std: float = _f(0.01, "1", "relative std of each tag's printed-size error "
                               "(printer scaling), both models", "chosen", minimum=0.0)
    mount_position_std: float = _f(0.003, "m", "std of the platform tag's mounting position "
                                   "error per axis (glued against the face's edges), both "
                                   "models", "chosen", minimum=0.0)
    mount_rotation_std_deg: float = _f(1.0, "deg", "std of the platform tag's mounting "
                                       "rotation error per axis, both models", "chosen",
                                       minimum=0.0)
    reference_position_std: float = _f(0.005, "m", "`rendered`: std of the reference tag's "
                                       "offline position in F_w per axis (laid by hand, "
                                       "measured with a tape); the statistical model draws "
                                       "the camera pose's error instead", "chosen",
                                       minimum=0.0)
    reference_rotation_std_deg: float = _f(1.0, "deg", "`rendered`: std of the reference "
                                           "tag's offline rotation in F_w per axis", "chosen",
                                           minimum=0.0)
    blur: float = _f(0.7, "px", "`rendered`: lens blur of the frames, Gaussian σ (a 6 mm lens "
                     "slightly out of focus over the 1.2–1.8 m the tags span)", "chosen",
                     minimum=0.0)
    # realism (docs/faults.md, "Sensor realism"), off by default
    miss_probability: float = _f(0.0, "1", "probability that a tag in view is not detected "
                                 "in a frame (small tags at 1.5 m, motion blur) [realistic: "
                                 "0.02]", "chosen", minimum=0.0, maximum=0.99)
    outlier_probability: float = _f(0.0, "1", "probability that a detected tag's pose is an "
                                    "outlier (the planar-pose ambiguity of a small tag, "
                                    "Schweighofer & Pinz 2006) [realistic: 0.005]", "chosen",
                                    minimum=0.0, maximum=0.99)
    outlier_rotation_deg: float = _f(20.0, "deg", "rotation error of an outlier pose, about "
                                     "an axis in the tag's plane (the ambiguity's second "
                                     "minimum)", "chosen", minimum=0.0, maximum=180.0)
    outlier_position: float = _f(0.05, "m", "position error of an outlier along the line of "
                                 "sight", "chosen", minimum=0.0)


@dataclass
class TaskConfig:
    """The two tasks and the fusion law (paper §II-B, eq. 12–24)."""

    desired_distance: float = _f(0.2, "m", "s*, the distance to keep", "paper", minimum=0.0,
                                 exclusive_minimum=True)
    settling_time: float = _f(3.4, "s", "designed settling time of the main task into the "
                              "settling band: λ1 = ln(1/band)/settling_time", "paper",
                              minimum=0.0, exclusive_minimum=True)
    settling_band: float = _f(0.02, "1", "settling band, a fraction of the initial error (2 % "
                              "of ≈ 55 mm ≈ 1.1 mm, five times the reading noise); the metric "
                              "never takes it narrower than 4σ of a reading", "chosen",
                              minimum=0.0, exclusive_minimum=True, maximum=0.5)
    gain_ratio: float = _f(1.0, "1", "r_λ = λ2/λ1 (eq. 23); at most 100 (a pose task 100× "
                           "faster than the distance task would no longer be secondary)",
                           "chosen", minimum=0.0, exclusive_minimum=True, maximum=100.0)
    interaction: Literal["constant", "full"] = _f(
        "constant", "-", "distance interaction matrix: the paper's constant eq. (4), or the full "
        "sign-corrected form with normals estimated online", "paper")
    # A Literal of the law registry's names (built at import time): mypy cannot evaluate it.
    law: Literal[LAW_NAMES] = _f(  # type: ignore[valid-type]
        "gpm", "-", "fusion law: `gpm` eq. (24); baselines (cdprfollow.control.baselines): "
        "`gpm-classic` classic gradient projection, `pbvs` the camera alone, `ivw` feature-level "
        "inverse-variance weighting of z, roll, pitch (eq. 10–11), `gpm-full` eq. (24) with the "
        "full distance interaction matrix of the running beam model", "paper")
    feedforward: bool = _f(True, "-", "add the waypoint velocity ṡ_v* to task 2 (removes the "
                           "v/λ2 lag)", "chosen")
    rtol: float = _f(1e-6, "1", "relative singular-value threshold of the pseudo-inverses "
                     "(ViSP's)", "chosen", minimum=0.0, exclusive_minimum=True, maximum=0.1)


@dataclass
class TrajectoryConfig:
    """The straight-line path from the start to the target (paper §III-A)."""

    v_max: float = _f(0.04, "m/s", "cruise speed of the trapezoidal profile", "chosen",
                      minimum=0.0, exclusive_minimum=True)
    a_max: float = _f(0.04, "m/s²", "acceleration of the trapezoidal profile", "chosen",
                      minimum=0.0, exclusive_minimum=True)
    waypoint_period: float = _f(0.1, "s", "one waypoint every 0.1 s", "paper", minimum=0.0,
                                exclusive_minimum=True)
    start_time: float = _f(8.0, "s", "the platform settles on the first plane before the path "
                           "starts (the paper measures settling between 2 and 8 s)", "derived",
                           minimum=0.0)
    path: Literal["line", "polyline", "raster"] = _f(
        "line", "-", "`line`: the paper's straight line to s* above the target tag; "
        "`polyline`: through `points`, then to the target tag; `raster`: a boustrophedon over "
        "`rectangle`, lines every ≤ `spacing` along `raster_axis`, ending at its last corner "
        "(docs/scenario.md, Inspection paths); each segment has its own trapezoidal profile "
        "and pre-flight", "chosen")
    points: list[list[float] | str] = _f([], "m", "`polyline`: the vertices visited in order "
                                         "between the start and the target tag: [x_w, y_w], "
                                         "or the `name` of a `tags.waypoints` tag (s* above "
                                         "it as the camera measures it)", "chosen")
    rectangle: list[float] = _f([], "m", "`raster`: the area [x_min, y_min, x_max, y_max] in "
                                "F_w (entered at the corner nearest to the start)", "chosen")
    spacing: float = _f(0.05, "m", "`raster`: largest distance between two lines (the sensors "
                        "span 0.1 m across; 0.05 m overlaps their swaths)", "chosen",
                        minimum=0.0, exclusive_minimum=True)
    raster_axis: Literal["x", "y"] = _f("x", "-", "`raster`: the lines run along x_w (stepping "
                                        "in y_w) or along y_w", "chosen")


@dataclass
class TensionTaskConfig:
    """Third-priority task regulating internal cable tensions from measured tensions."""

    enabled: bool = _f(True, "-", "regulate the self-stress (ker Aᵀ) towards the tension "
                       "distribution of largest margin, from measured tensions", "chosen")
    gain: float | Literal["auto"] = _f(
        "auto", "1/s", "λ3, decay rate of the internal-tension error; `auto`: 2/s with the "
        "paper's laws (the value its reproduction was measured with), 5/s with `gpm-preview`, "
        "whose turn onto a crease moves the load between the cables within a second (docs/"
        "faults.md, \"How fast the tension task must be\")", "chosen", minimum=0.0,
        exclusive_minimum=True)
    noise_std: float = _f(0.2, "N", "noise of the winch tension measurement", "chosen",
                          minimum=0.0)


@dataclass
class ControlConfig:
    """The control loop."""

    period: float = _f(0.1, "s", "control period: one velocity command per \"timestep "
                       "(0.1 s)\", at which the paper places its waypoints; the latest "
                       "distance reading and camera frame are used at each tick (1/30 s, the "
                       "camera's rate, gives nearly the same metrics)", "derived",
                       minimum=0.0, exclusive_minimum=True)
    max_cable_velocity: float = _f(0.10, "m/s", "saturation of each cable velocity (as "
                                   "`saturation` says)", "chosen", minimum=0.0,
                                   exclusive_minimum=True)
    saturation: Literal["auto", "uniform", "path"] = _f(
        "auto", "-", "a command beyond `max_cable_velocity` on the path: `uniform` scales it "
        "as a whole (every task slowed alike); `path` slows the path's progress first (its "
        "clock, the secondary task and the preview's feed-forward), the distance task's decay "
        "kept; `auto`: `path` with `gpm-preview`, `uniform` otherwise", "chosen")
    max_cable_acceleration: float = _f(0.5, "m/s²", "limit on the change of the command "
                                       "(uniform scaling)", "chosen", minimum=0.0,
                                       exclusive_minimum=True)
    start_turn_rate: float = _f(
        0.15, "rad/s", "the largest rate at which the distance task turns the platform while it "
        "holds above the start; eq. (23) turns a platform tilted by θ at λ1 θ (22°/s at 20°), "
        "and the self-stress that fast a turn puts in the cables comes faster than the tension "
        "task follows (docs/faults.md, \"How fast the tension task must be\"); inf: no limit",
        "chosen", minimum=0.0, exclusive_minimum=True, allow_inf=True)
    tension: TensionTaskConfig = field(default_factory=TensionTaskConfig)
    homing: HomingSection = field(default_factory=lambda: HomingSection())


@dataclass
class HomingSection:
    """Start-up pretension from measured tensions (control/homing.py, docs/faults.md)."""

    enabled: bool = _f(True, "-", "before moving, pretension the cables from the measured "
                       "tensions when they are off the statics model (winch homing errors); "
                       "skipped when they are within the band", "chosen")
    gain: float = _f(3.0, "1/s", "decay rate of the self-stress error while homing", "chosen",
                     minimum=0.0, exclusive_minimum=True)


@dataclass
class SafetyConfig:
    """Input checks, bounded ages and pre-flight of the controller (docs/faults.md)."""

    max_camera_age: float = _f(0.5, "s", "the platform-tag estimate is held at most this long; "
                               "after it the path stops and the command is braked to zero",
                               "chosen", minimum=0.0, exclusive_minimum=True)
    max_distance_age: float = _f(0.3, "s", "a distance sensor with no accepted reading for this "
                                 "long is excluded (≈ 4 readings at 80 ms)", "chosen",
                                 minimum=0.0, exclusive_minimum=True)
    max_rate: float = _f(0.25, "m/s", "largest plausible rate of change of a reading (the "
                         "platform moves at ≤ 0.1 m/s); faster is a spike", "chosen",
                         minimum=0.0, exclusive_minimum=True)
    max_relative_jump: float = _f(0.01, "m", "largest difference between one sensor's change "
                                  "and the median change of the sensors (rotation and creases "
                                  "give < 2 mm per sample); larger is a spike", "chosen",
                                  minimum=0.0, exclusive_minimum=True)
    jump_tolerance: float = _f(0.005, "m", "allowance added to max_rate·Δt for noise",
                               "chosen", minimum=0.0, exclusive_minimum=True)
    stuck_time: float = _f(1.2, "s", "a reading that repeats exactly for this long is stuck "
                           "(0: no check)", "chosen", minimum=0.0)
    max_relative_tilt_deg: float = _f(45.0, "deg", "largest tilt of the echoes' plane "
                                      "relative to the platform before the outlying sensor is "
                                      "excluded (creases of 25° stay below)", "chosen",
                                      minimum=0.0, exclusive_minimum=True, maximum=89.0)
    preflight: bool = _f(True, "-", "check the planned line for tension feasibility before "
                         "moving; refuse an infeasible one", "chosen")
    preflight_position_margin: float = _f(0.05, "m", "the line is also checked displaced by ± "
                                          "this along each axis (the camera's error)", "chosen",
                                          minimum=0.0)
    preflight_spacing: float = _f(0.1, "m", "largest distance between checked waypoints",
                                  "chosen", minimum=0.0, exclusive_minimum=True)
    slack_tension: float = _f(0.5, "N", "a measured tension below this is a slack cable: the "
                              "path pauses", "chosen", minimum=0.0)
    start_tolerance: float = _f(0.02, "m", "the path starts once every distance error is "
                                "within this (settled at s*; not checked for `pbvs`)", "chosen",
                                minimum=0.0, exclusive_minimum=True)
    start_timeout: float = _f(10.0, "s", "an inconsistent start is waited for this long after "
                              "trajectory.start_time, then the path is refused", "chosen",
                              minimum=0.0, exclusive_minimum=True)
    max_wait: float = _f(10.0, "s", "every input must arrive once within this of the first "
                         "tick (platform, start and target tags, each distance sensor; the "
                         "default run has them all at its first frames, < 0.1 s); what has not "
                         "is a `never_seen` fault event and the path is refused", "chosen",
                         minimum=0.0, exclusive_minimum=True)
    min_standoff: float = _f(0.0, "m", "stand-off guard: an accepted reading below this brakes "
                             "the command within the acceleration limit and holds until a "
                             "reset (docs/faults.md); 0: off; else between sensors.min_range "
                             "and task.desired_distance", "chosen", minimum=0.0)
    max_tilt_deg: float = _f(0.0, "deg", "stand-off guard: the readings' plane tilted from the "
                             "platform by more than this brakes and holds; 0: off", "chosen",
                             minimum=0.0, maximum=89.0)


@dataclass
class FaultConfig:
    """A fault injected into the simulated inputs (``[[faults]]`` tables; docs/faults.md)."""

    kind: Literal["no_echo", "stuck", "spike", "camera_loss", "camera_delay", "drift", "push",
                  "stop"] = _f(
        "no_echo", "-", "`no_echo`: the sensor gives no reading; `stuck`: its reading "
        "freezes; `spike`: `value` m added; `camera_loss`: the tag `tag` is not reported; "
        "`camera_delay`: frames arrive `value` s late; `drift`: the reading drifts by `value` "
        "m/s; `push`: the platform is driven towards the surface at `value` m/s; `stop`: the "
        "external stop input, pressed at `start`, reset after a finite `duration`", "chosen")
    start: float = _f(0.0, "s", "when the fault starts", "chosen", minimum=0.0)
    duration: float = _f(math.inf, "s", "how long it lasts (inf: to the end; a spike of 0 "
                         "hits one sample)", "chosen", minimum=0.0, allow_inf=True)
    sensor: int = _f(1, "-", "1-based index of the distance sensor (sensor faults)", "chosen",
                     minimum=1)
    tag: Literal["mp", "start", "target"] = _f("mp", "-", "the tag lost (`camera_loss`)",
                                               "chosen")
    value: float = _f(0.0, "m or s", "spike height (m), frame delay (s), drift rate or push "
                      "speed (m/s)", "chosen")


@dataclass
class InitialConfig:
    """Where the platform starts: not parallel and not at s*, so the settling shows."""

    position: list[float] = _f([0.6, 0.37, 0.25], "m", "platform origin (bottom-face centre) "
                               "in F_w", "chosen")
    rpy_deg: list[float] = _f([4.0, -3.0, 8.0], "deg", "roll, pitch, yaw about x_w, y_w, z_w "
                              "from the level orientation ʷR_p = diag(1, −1, −1)", "chosen")


@dataclass
class SimulationConfig:
    """The run."""

    duration: float = _f(26.0, "s", "simulated time", "derived", minimum=0.0,
                         exclusive_minimum=True)
    seed: int = _f(0, "-", "seed of every random draw of the run", "chosen", minimum=0)
    realistic_sensors: bool = _f(False, "-", "turn the sensor realism on (docs/faults.md): "
                                 "every sensors.* and camera.* realism field still at its off "
                                 "value takes its realistic value", "chosen")


@dataclass
class CalibrationConfig:
    """Calibration of the sensors, the platform tag and the camera (docs/calibration.md)."""

    file: str = _f("", "-", "calibration file written by `cdpr-follow calibrate` (JSON, "
                   "docs/calibration.md): the controller subtracts its sensor offsets from the "
                   "readings, uses its platform-tag mounting and corrects the camera's world; "
                   "a relative path is relative to the scenario file's folder; empty: none",
                   "chosen")


@dataclass
class Scenario:
    """A whole experiment."""

    name: str = _f("custom", "-", "scenario name", "chosen")
    description: str = _f("", "-", "one line shown by `cdpr-follow scenarios`", "chosen")
    robot: RobotConfig = field(default_factory=RobotConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    surface: SurfaceConfig = field(default_factory=SurfaceConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    tags: TagsConfig = field(default_factory=TagsConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    initial: InitialConfig = field(default_factory=InitialConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    faults: list[FaultConfig] = _f([], "-", "faults injected into the simulated inputs, in "
                                   "`[[faults]]` tables (fields below)", "chosen")
    format: int = _f(1, "-", "version of the scenario format the file is written in (missing: "
                     "1); a file from a newer version is refused (docs/scenario.md, Format "
                     "changelog)", "chosen", minimum=1)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)

    @property
    def lambda1(self) -> float:
        """λ1 (1/s) derived from the designed settling time: exp(−λ1 τ) = band."""
        return math.log(1.0 / self.task.settling_band) / self.task.settling_time

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (TOML-compatible) of every field."""
        return asdict(self)


def _type_name(tp: Any) -> str:
    """How messages and the reference name a field type ("a number", "one of …")."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is list:
        (arg,) = typing.get_args(tp)
        return f"a list of {_type_name(arg)}"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(
        tp, getattr(tp, "__name__", str(tp)))

"""Scenario files: TOML → validated, typed configuration.

A scenario is a TOML file whose sections mirror the dataclasses below. Every field carries
its unit, a one-line description and its *provenance* (``paper``: published in the paper;
``derived``: computed from published values; ``chosen``: not published, chosen by us — the
reason is in the description). ``docs/scenario.md`` is generated from this metadata
(``cdpr-follow scenarios --doc``), so the documentation cannot drift from the code.

Values are SI (m, s, N, kg) except angles, which are degrees in files and carry ``_deg`` in
their names. Overrides use dotted paths: ``task.gain_ratio=0.5``.

Validation happens before anything runs: unknown keys, wrong types, non-finite numbers and
out-of-range values raise :class:`~cdprfollow.errors.ScenarioError` naming the field path,
what was expected and what was given.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from cdprfollow.control.fusion import LAW_NAMES
from cdprfollow.errors import ModelError, ScenarioError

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
                                  "std of the error on each cable's initial unstretched length "
                                  "(winch homing). 0: the run starts after a tension-based "
                                  "pretension, which absorbs it; 1 mm is ≈ 20 N of self-stress "
                                  "at EA/L ≈ 20 kN/m", "chosen", minimum=0.0)
    stiffness_rel_std: float = _f(0.1, "1", "relative std of each cable's stiffness EA",
                                  "chosen", minimum=0.0, maximum=0.9)


@dataclass
class RobotConfig:
    """The CDPR: geometry from a preset, mass properties, cables."""

    preset: str = _f("acrobot", "-", "robot geometry, a preset of cdprfollow.model.robots "
                     "(built in: 'acrobot', docs/design.md §3: ACROBOT exit points, anchors on "
                     "the paper's 0.18×0.18×0.15 m platform)", "derived")
    mass: float = _f(5.0, "kg", "platform mass (not published: a few kg for an aluminium "
                     "platform with three sensors, a tag and wiring; a suspended robot's tensions "
                     "scale with it)", "chosen",
                     minimum=0.0, exclusive_minimum=True)
    center_of_mass: list[float] = _f([0.0, 0.0, -0.075], "m",
                                     "centre of mass in F_p (mid-height of the platform)",
                                     "chosen")
    stiffness: float = _f(20000.0, "N", "axial stiffness EA of each cable (EA/L of 15–25 kN/m "
                          "over the workspace)", "chosen", minimum=0.0, exclusive_minimum=True)
    tension_min: float = _f(0.0, "N", "lowest admissible cable tension", "paper", minimum=0.0)
    tension_max: float = _f(80.0, "N", "highest admissible cable tension", "paper",
                            minimum=0.0, exclusive_minimum=True)
    tension_margin: float = _f(2.0, "N", "tensions must stay in [tension_min + margin, "
                               "tension_max] (taut cables)", "chosen", minimum=0.0)
    errors: RobotErrors = field(default_factory=RobotErrors)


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
class SurfaceConfig:
    """The unknown surface (the controller never sees it)."""

    kind: Literal["fuselage", "plane"] = _f(
        "fuselage", "-", "`fuselage`: floor z = 0 meeting a convex cylindrical panel (axis "
        "along x_w) in a crease; `plane`: the floor alone", "chosen")
    crease_y: float = _f(0.55, "m", "y_w of the floor–panel crease", "chosen")
    radius: float = _f(0.9, "m", "panel radius (\"a small curvature\")", "chosen", minimum=0.0,
                       exclusive_minimum=True)
    crease_slope_deg: float = _f(25.0, "deg", "panel slope at the crease (\"steep change of "
                                 "curvature\")", "chosen", minimum=0.0, exclusive_minimum=True,
                                 maximum=80.0)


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


@dataclass
class TagConfig:
    """An AprilTag lying on the surface."""

    xy: list[float] = _f([0.6, 0.35], "m", "position (x_w, y_w); z and orientation follow "
                         "from the surface", "chosen")
    size: float = _f(0.08, "m", "printed tag size", "paper", minimum=0.0, exclusive_minimum=True)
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


@dataclass
class CameraConfig:
    """The external camera (IDS uEye 3240CP in the paper)."""

    model: Literal["statistical", "rendered"] = _f(
        "statistical", "-", "`statistical`: per-run biases and per-frame noise drawn from a "
        "model; `rendered`: 640×480 frames of the real 36h11 bitmaps, OpenCV's AprilTag "
        "detector, IPPE poses with drawn calibration errors, through the reference tag",
        "chosen")
    pixel_noise: float = _f(2.0, "gray levels", "sensor noise of the rendered frames (0–255 "
                            "scale)", "chosen", minimum=0.0)
    position: list[float] = _f([-0.3, -0.6, 0.85], "m", "optical centre in F_w (in front of "
                               "the cell and 0.9 m to the side of the path, so that the "
                               "platform's body never hides the target tag behind it; tags "
                               "1.2–1.8 m away)", "chosen")
    look_at: list[float] = _f([0.5, 0.45, 0.2], "m", "point on the optical axis", "chosen")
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


@dataclass
class TaskConfig:
    """The two tasks and the fusion law (paper §II-B, eq. 12–24)."""

    desired_distance: float = _f(0.2, "m", "s*, the distance to keep", "paper", minimum=0.0,
                                 exclusive_minimum=True)
    settling_time: float = _f(3.4, "s", "designed settling time of the main task into the "
                              "settling band: λ1 = ln(1/band)/settling_time", "paper",
                              minimum=0.0, exclusive_minimum=True)
    settling_band: float = _f(0.02, "1", "settling band, a fraction of the initial error (2 % "
                              "of ≈ 55 mm ≈ 1.1 mm, five times the reading noise)", "chosen",
                              minimum=0.0, exclusive_minimum=True, maximum=0.5)
    gain_ratio: float = _f(1.0, "1", "r_λ = λ2/λ1 (eq. 23)", "chosen", minimum=0.0,
                           exclusive_minimum=True)
    interaction: Literal["constant", "full"] = _f(
        "constant", "-", "distance interaction matrix: the paper's constant eq. (4), or the full "
        "sign-corrected form with normals estimated online", "paper")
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


@dataclass
class TensionTaskConfig:
    """Third-priority task regulating internal cable tensions from measured tensions."""

    enabled: bool = _f(True, "-", "regulate the self-stress (ker Aᵀ) towards the tension "
                       "distribution of largest margin, from measured tensions", "chosen")
    gain: float = _f(2.0, "1/s", "λ3, decay rate of the internal-tension error", "chosen",
                     minimum=0.0, exclusive_minimum=True)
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
    max_cable_velocity: float = _f(0.10, "m/s", "saturation of each cable velocity (uniform "
                                   "scaling)", "chosen", minimum=0.0, exclusive_minimum=True)
    max_cable_acceleration: float = _f(0.5, "m/s²", "limit on the change of the command "
                                       "(uniform scaling)", "chosen", minimum=0.0,
                                       exclusive_minimum=True)
    tension: TensionTaskConfig = field(default_factory=TensionTaskConfig)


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


@dataclass
class FaultConfig:
    """A fault injected into the simulated inputs (``[[faults]]`` tables; docs/faults.md)."""

    kind: Literal["no_echo", "stuck", "spike", "camera_loss", "camera_delay"] = _f(
        "no_echo", "-", "`no_echo`: the sensor gives no reading; `stuck`: its reading "
        "freezes; `spike`: `value` m added; `camera_loss`: the tag `tag` is not reported; "
        "`camera_delay`: frames arrive `value` s late", "chosen")
    start: float = _f(0.0, "s", "when the fault starts", "chosen", minimum=0.0)
    duration: float = _f(math.inf, "s", "how long it lasts (inf: to the end; a spike of 0 "
                         "hits one sample)", "chosen", minimum=0.0, allow_inf=True)
    sensor: int = _f(1, "-", "1-based index of the distance sensor (sensor faults)", "chosen",
                     minimum=1)
    tag: Literal["mp", "start", "target"] = _f("mp", "-", "the tag lost (`camera_loss`)",
                                               "chosen")
    value: float = _f(0.0, "m or s", "spike height (m) or frame delay (s)", "chosen")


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

    @property
    def lambda1(self) -> float:
        """λ1 (1/s) derived from the designed settling time: exp(−λ1 τ) = band."""
        return math.log(1.0 / self.task.settling_band) / self.task.settling_time

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (TOML-compatible) of every field."""
        return dataclasses.asdict(self)


# --------------------------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------------------------


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is list:
        (arg,) = typing.get_args(tp)
        return f"a list of {_type_name(arg)}"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(
        tp, getattr(tp, "__name__", str(tp)))


def _convert(value: Any, tp: Any, path: str, meta: dict[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ScenarioError(f"{path}: expected {_type_name(tp)}, got {_describe(value)}")
        return value
    if origin is list:
        (arg,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ScenarioError(f"{path}: expected {_type_name(tp)}, got {_describe(value)}")
        return [_convert(v, arg, f"{path}[{i}]", meta) for i, v in enumerate(value)]
    if tp is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{path}: expected true or false, got {_describe(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{path}: expected an integer, got {_describe(value)}")
        _check_range(float(value), path, meta)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{path}: expected a number, got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value) and not (meta.get("allow_inf") and value == math.inf):
            raise ScenarioError(f"{path}: expected a finite number, got {value}")
        _check_range(value, path, meta)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{path}: expected a string, got {_describe(value)}")
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ScenarioError(f"{path}: expected a table (section), got {_describe(value)}")
        return _build(tp, value, path)
    raise ScenarioError(f"{path}: unsupported field type {tp!r}")  # pragma: no cover


MAX_LENGTH_M = 1e4
"""Largest magnitude (m) of any length or position field: no cable robot spans 10 km, and
a finite absurd value (1e300 m) would overflow the geometry instead of being refused."""


def _check_range(value: float, path: str, meta: dict[str, Any]) -> None:
    lo, hi = meta.get("minimum"), meta.get("maximum")
    if meta.get("unit") == "m" and abs(value) > MAX_LENGTH_M:
        raise ScenarioError(f"{path}: expected a length within ±{MAX_LENGTH_M:g} m, "
                            f"got {value:g} m")
    unit = meta.get("unit", "")
    unit = "" if unit in ("-", "1", "") else f" {unit}"
    if lo is not None:
        if meta.get("exclusive_minimum") and not value > lo:
            raise ScenarioError(f"{path}: expected a value > {lo:g}{unit}, got {value:g}")
        if not meta.get("exclusive_minimum") and value < lo:
            raise ScenarioError(f"{path}: expected a value ≥ {lo:g}{unit}, got {value:g}")
    if hi is not None and value > hi:
        raise ScenarioError(f"{path}: expected a value ≤ {hi:g}{unit}, got {value:g}")


def _build(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            shown = key if key and key.isprintable() and not any(c.isspace() for c in key) \
                else repr(key)
            path = f"{prefix}.{shown}" if prefix else shown
            known = ", ".join(sorted(fields))
            raise ScenarioError(f"{path}: unknown key (known keys here: {known})")
    instance = cls()
    for name, f in fields.items():
        if name in data:
            path = f"{prefix}.{name}" if prefix else name
            setattr(instance, name, _convert(data[name], hints[name], path, dict(f.metadata)))
    return instance


def _merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in update.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _validate_semantics(s: Scenario) -> None:
    """Checks that span several fields."""
    def vec(path: str, v: list[float], n: int = 3) -> None:
        if len(v) != n:
            raise ScenarioError(f"{path}: expected {n} numbers, got {len(v)}")

    from cdprfollow.model import robots  # numpy and the model: imported when validating

    try:
        robots.get_preset(s.robot.preset)
    except ModelError:
        known = ", ".join(repr(n) for n in robots.preset_names())
        raise ScenarioError(f"robot.preset: expected one of {known} (the registered robot "
                            f"presets), got {_describe(s.robot.preset)}") from None
    vec("robot.center_of_mass", s.robot.center_of_mass)
    vec("initial.position", s.initial.position)
    vec("initial.rpy_deg", s.initial.rpy_deg)
    vec("camera.position", s.camera.position)
    vec("camera.look_at", s.camera.look_at)
    vec("tags.mp_position", s.tags.mp_position)
    vec("tags.start.xy", s.tags.start.xy, 2)
    vec("tags.target.xy", s.tags.target.xy, 2)
    vec("tags.reference.xy", s.tags.reference.xy, 2)
    if s.robot.tension_min + s.robot.tension_margin >= s.robot.tension_max:
        raise ScenarioError(
            f"robot.tension_max: expected more than tension_min + tension_margin = "
            f"{s.robot.tension_min + s.robot.tension_margin:g} N, got {s.robot.tension_max:g} N")
    pos = s.sensors.positions
    if len(pos) < 3:
        raise ScenarioError(f"sensors.positions: expected at least 3 sensors, got {len(pos)}")
    for i, p in enumerate(pos):
        vec(f"sensors.positions[{i}]", p)
    import numpy as np

    pts = np.asarray(pos, dtype=float)
    centred = pts[:, :2] - pts[:, :2].mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[-1] < 1e-6 * max(sv[0], 1e-12) or sv[0] < 1e-9:
        raise ScenarioError("sensors.positions: the sensors are collinear (or coincide); at "
                            "least three must span a plane to observe roll and pitch")
    if s.sensors.min_range >= s.sensors.max_range:
        raise ScenarioError(f"sensors.max_range: expected more than sensors.min_range = "
                            f"{s.sensors.min_range:g} m, got {s.sensors.max_range:g} m")
    if not s.sensors.min_range < s.task.desired_distance < s.sensors.max_range:
        raise ScenarioError(
            f"task.desired_distance: expected inside the sensors' range "
            f"({s.sensors.min_range:g}, {s.sensors.max_range:g}) m, got {s.task.desired_distance:g} m")
    if np.linalg.norm(np.subtract(s.camera.look_at, s.camera.position)) < 1e-6:
        raise ScenarioError("camera.look_at: must differ from camera.position")
    for i, fault in enumerate(s.faults):
        if fault.kind in ("no_echo", "stuck", "spike") and fault.sensor > len(pos):
            raise ScenarioError(f"faults[{i}].sensor: expected 1…{len(pos)} (the number of "
                                f"sensors), got {fault.sensor}")
        if fault.kind == "camera_delay" and not fault.value > 0.0:
            raise ScenarioError(f"faults[{i}].value: a camera_delay needs a delay > 0 s, "
                                f"got {fault.value:g}")
        if fault.kind == "spike" and fault.value == 0.0:
            raise ScenarioError(f"faults[{i}].value: a spike needs a height ≠ 0 m, got 0")
        if fault.start >= s.simulation.duration:
            raise ScenarioError(f"faults[{i}].start: expected less than simulation.duration = "
                                f"{s.simulation.duration:g} s (the fault would never happen), "
                                f"got {fault.start:g} s")
    if s.trajectory.start_time >= s.simulation.duration:
        raise ScenarioError(f"trajectory.start_time: expected less than simulation.duration = "
                            f"{s.simulation.duration:g} s, got {s.trajectory.start_time:g} s")


def parse_value(text: str) -> Any:
    """Parse the VALUE of a ``--set KEY=VALUE`` override as TOML (bare words are strings).

    Raises:
        ScenarioError: a value nested deeper than any scenario field.
    """
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise ScenarioError(f"--set {text[:40]}…: nested too deeply (no scenario field is "
                            f"nested more than {MAX_DEPTH} levels)") from None
    _check_depth([value], "--set value")
    return value


def apply_override(data: dict[str, Any], assignment: str) -> dict[str, Any]:
    """Apply one ``KEY=VALUE`` override (dotted KEY) to a nested dict, returning a new dict."""
    if "=" not in assignment:
        raise ScenarioError(f"--set {assignment!r}: expected KEY=VALUE, e.g. task.gain_ratio=0.5")
    key, text = assignment.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ScenarioError(f"--set {assignment!r}: the key must be a dotted path like "
                            f"task.gain_ratio")
    out = copy.deepcopy(data)
    node = out
    for p in parts[:-1]:
        child = node.setdefault(p, {})
        if not isinstance(child, dict):
            raise ScenarioError(f"--set {key}: {p} is a value, not a section")
        node = child
    node[parts[-1]] = parse_value(text.strip())
    return out


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Validate a nested dict (as read from TOML) into a :class:`Scenario`."""
    scenario = _build(Scenario, data)
    _validate_semantics(scenario)
    return scenario


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    folder = resources.files("cdprfollow.study") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


MAX_DEPTH = 8
"""Deepest nesting of tables and arrays a scenario may have (the deepest field has 4)."""


def _check_depth(value: Any, label: str) -> None:
    """Refuse a structure nested deeper than :data:`MAX_DEPTH` (walked without recursion)."""
    stack = [(value, 1)]
    while stack:
        node, depth = stack.pop()
        children = node.values() if isinstance(node, dict) else node \
            if isinstance(node, list) else ()
        for child in children:
            if isinstance(child, (dict, list)):
                if depth + 1 > MAX_DEPTH:
                    raise ScenarioError(f"{label}: nested more than {MAX_DEPTH} levels deep; "
                                        f"no scenario field is")
                stack.append((child, depth + 1))


def _parse_toml(text: str, label: str) -> dict[str, Any]:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{label}: malformed TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{label}: nested too deeply to read (no scenario field is "
                            f"nested more than {MAX_DEPTH} levels)") from None
    _check_depth(data, label)
    return data


def _read_toml(path: Path | Any, label: str) -> dict[str, Any]:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{label}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{label}: is a directory, not a TOML file") from None
    except OSError as exc:
        raise ScenarioError(f"{label}: cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{label}: not UTF-8 text (byte {exc.start}: "
                            f"{raw[exc.start:exc.start + 1]!r}); TOML files are UTF-8") from None
    return _parse_toml(text, label)


def load_scenario(name_or_path: str | Path = "acrobot", overrides: typing.Sequence[str] = (),
                  seed: int | None = None) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path, then apply overrides.

    Args:
        name_or_path: a built-in name (see :func:`builtin_names`) or a path to a TOML file.
        overrides: ``KEY=VALUE`` strings applied in order (dotted keys).
        seed: if given, replaces ``simulation.seed``.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: unknown name, missing file, malformed TOML, or invalid fields.
    """
    text = str(name_or_path)
    if text in builtin_names():
        res = resources.files("cdprfollow.study") / "scenarios" / f"{text}.toml"
        data = _read_toml(res, f"built-in scenario {text}")
    elif text.endswith(".toml") or Path(text).exists():
        data = _read_toml(Path(text), text)
    else:
        raise ScenarioError(f"scenario {text!r}: not a built-in name ({', '.join(builtin_names())}) "
                            f"nor an existing .toml file")
    for ov in overrides:
        data = apply_override(data, ov)
    if seed is not None:
        data = apply_override(data, f"simulation.seed={int(seed)}")
    return scenario_from_dict(data)


# --------------------------------------------------------------------------------------------
# Documentation
# --------------------------------------------------------------------------------------------


def _rows(cls: type, prefix: str, instance: Any) -> list[tuple[str, str, str, str, str]]:
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        path = f"{prefix}{f.name}"
        value = getattr(instance, f.name)
        if dataclasses.is_dataclass(hints[f.name]):
            rows.extend(_rows(hints[f.name], path + ".", value))
            continue
        meta = f.metadata
        item = typing.get_args(hints[f.name])
        if typing.get_origin(hints[f.name]) is list and item and dataclasses.is_dataclass(item[0]):
            rows.append((path, str(value), "-", meta.get("provenance", ""), meta.get("doc", "")))
            rows.extend(_rows(item[0], path + "[].", item[0]()))
            continue
        if isinstance(value, float):
            shown = f"{value:.6g}"
        elif isinstance(value, bool):
            shown = str(value).lower()
        else:
            shown = str(value)
        rows.append((path, shown, meta.get("unit", "-"), meta.get("provenance", ""),
                     meta.get("doc", "") + (f" ({_type_name(hints[f.name])})"
                                            if typing.get_origin(hints[f.name]) is Literal else "")))
    return rows


def scenario_reference(scenario: Scenario | None = None) -> str:
    """Markdown reference of every field: default, unit, provenance, meaning."""
    s = scenario if scenario is not None else load_scenario("acrobot")
    lines = [
        "| field | default (acrobot) | unit | provenance | meaning |",
        "|---|---|---|---|---|",
    ]
    for path, value, unit, prov, doc in _rows(Scenario, "", s):
        if path in ("name", "description"):
            continue
        lines.append(f"| `{path}` | `{value}` | {unit} | {prov} | {doc} |")
    return "\n".join(lines)


"""Validation of a scenario read from TOML: types, ranges, nesting depth, and the checks that
span several fields. Every refusal is a :class:`~cdprfollow.errors.ScenarioError` naming the
field path, what was expected and what was given."""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from typing import Any, Literal

from cdprfollow.errors import ModelError, ScenarioError
from cdprfollow.study.scenario.schema import Scenario, _type_name

MAX_DEPTH = 8
"""Deepest nesting of tables and arrays a scenario may have (the deepest field has 4)."""

FORMAT_VERSION = 2
"""The scenario format this version reads and writes; every older one is read too (a file
without ``format`` is version 1). docs/scenario.md, "Format changelog"."""

MAX_LENGTH_M = 1e4
"""Largest magnitude (m) of any length or position field: no cable robot spans 10 km, and
a finite absurd value (1e300 m) would overflow the geometry instead of being refused."""


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _convert(value: Any, tp: Any, path: str, meta: dict[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):  # a number or a list: chosen by the value
        arms = typing.get_args(tp)
        lists = [a for a in arms if typing.get_origin(a) is list]
        others = [a for a in arms if typing.get_origin(a) is not list]
        candidates = lists if isinstance(value, list) and lists else (others or lists)
        for arm in candidates:  # a number or a name ("auto"): each arm in order
            try:
                return _convert(value, arm, path, meta)
            except ScenarioError:
                if isinstance(value, list) or (arm in (int, float) and not isinstance(value, bool)
                                               and isinstance(value, (int, float))):
                    raise  # the right kind of value, out of range: say so
        raise ScenarioError(f"{path}: expected {_type_name(tp)}, got {_describe(value)}")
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
        if abs(value) <= 2 ** 53:
            _check_range(float(value), path, meta)
        else:  # beyond a float's exact range (a long seed): compare as integers
            lo, hi = meta.get("minimum"), meta.get("maximum")
            if (lo is not None and value < lo) or (hi is not None and value > hi):
                raise ScenarioError(f"{path}: expected a value in [{lo}, {hi}], got an "
                                    f"integer of {len(str(abs(value)))} digits")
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
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):  # a section's class
        if not isinstance(value, dict):
            raise ScenarioError(f"{path}: expected a table (section), got {_describe(value)}")
        return _build(tp, value, path)
    raise ScenarioError(f"{path}: unsupported field type {tp!r}")  # pragma: no cover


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


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    """``typing.get_type_hints(cls)``, resolved once per schema class."""
    return typing.get_type_hints(cls)


def _build(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    hints = _type_hints(cls)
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


def _validate_semantics(s: Scenario) -> None:
    """Checks that span several fields."""
    def vec(path: str, v: list[float], n: int = 3) -> None:
        if len(v) != n:
            raise ScenarioError(f"{path}: expected {n} numbers, got {len(v)}")

    vec("robot.center_of_mass", s.robot.center_of_mass)
    vec("initial.position", s.initial.position)
    vec("initial.rpy_deg", s.initial.rpy_deg)
    _validate_robot(s)
    vec("camera.position", s.camera.position)
    vec("camera.look_at", s.camera.look_at)
    vec("tags.mp_position", s.tags.mp_position)
    vec("tags.start.xy", s.tags.start.xy, 2)
    vec("tags.target.xy", s.tags.target.xy, 2)
    vec("tags.reference.xy", s.tags.reference.xy, 2)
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
    _validate_surface(s)
    if s.trajectory.start_time >= s.simulation.duration:
        raise ScenarioError(f"trajectory.start_time: expected less than simulation.duration = "
                            f"{s.simulation.duration:g} s, got {s.trajectory.start_time:g} s")
    _validate_path_and_guard(s)


def _validate_path_and_guard(s: Scenario) -> None:
    """The inspection path's fields, the guard's thresholds and the loop faults (format 2)."""
    tr = s.trajectory
    names = _validate_waypoint_tags(s)
    for i, p in enumerate(tr.points):
        if isinstance(p, str):
            if p not in names:
                known = ", ".join(names) if names else "none"
                raise ScenarioError(f"trajectory.points[{i}]: expected [x, y] (m) or the name "
                                    f"of a tags.waypoints tag (defined: {known}), got "
                                    f"{_describe(p)}")
            continue
        if len(p) != 2:
            raise ScenarioError(f"trajectory.points[{i}]: expected [x, y] (m), got {len(p)} "
                                f"numbers")
    if tr.path == "polyline" and not tr.points:
        raise ScenarioError("trajectory.points: trajectory.path = polyline needs at least one "
                            "vertex [x, y]")
    if tr.path == "raster":
        r = tr.rectangle
        if len(r) != 4:
            raise ScenarioError(f"trajectory.rectangle: trajectory.path = raster needs "
                                f"[x_min, y_min, x_max, y_max] (m), got {len(r)} numbers")
        if not (r[2] > r[0] and r[3] > r[1]):
            raise ScenarioError(f"trajectory.rectangle: expected x_max > x_min and y_max > "
                                f"y_min, got {_describe(r)}")
    lo, hi = s.sensors.min_range, s.task.desired_distance
    if s.safety.min_standoff > 0.0 and not lo < s.safety.min_standoff < hi:
        raise ScenarioError(f"safety.min_standoff: expected 0 (off) or between sensors.min_range "
                            f"= {lo:g} m and task.desired_distance = {hi:g} m, got "
                            f"{s.safety.min_standoff:g} m")
    for i, fault in enumerate(s.faults):
        if fault.kind == "push" and not fault.value > 0.0:
            raise ScenarioError(f"faults[{i}].value: a push needs a speed > 0 m/s towards the "
                                f"surface, got {fault.value:g}")
        if fault.kind == "drift" and fault.value == 0.0:
            raise ScenarioError(f"faults[{i}].value: a drift needs a rate ≠ 0 m/s, got 0")
        if fault.kind == "drift" and fault.sensor > len(s.sensors.positions):
            raise ScenarioError(f"faults[{i}].sensor: expected 1…{len(s.sensors.positions)} "
                                f"(the number of sensors), got {fault.sensor}")


_RESERVED_TAGS = ("mp", "start", "target", "reference")


def _validate_waypoint_tags(s: Scenario) -> list[str]:
    """``tags.waypoints``: each with a name of its own and a position; their names."""
    import re

    names: list[str] = []
    for i, tag in enumerate(s.tags.waypoints):
        where = f"tags.waypoints[{i}]"
        if not re.fullmatch(r"[A-Za-z0-9_-]+", tag.name):
            raise ScenarioError(f"{where}.name: expected a name of letters, digits, _ or -, "
                                f"got {_describe(tag.name)}")
        if tag.name in _RESERVED_TAGS or tag.name in names:
            taken = "a built-in tag's" if tag.name in _RESERVED_TAGS else "an earlier tag's"
            raise ScenarioError(f"{where}.name: {tag.name!r} is {taken} name; give each tag "
                                f"its own")
        if len(tag.xy) != 2:
            raise ScenarioError(f"{where}.xy: expected 2 numbers (x_w, y_w in m), got "
                                f"{len(tag.xy)}")
        names.append(tag.name)
    return names


def _validate_surface(s: Scenario) -> None:
    """The surface's own checks, and each composite member's (the files are read when the
    run is built)."""
    sf = s.surface
    if sf.kind == "composite":
        if len(sf.members) < 2:
            raise ScenarioError(f"surface.members: a composite needs at least 2 members, got "
                                f"{len(sf.members)}")
        for i, member in enumerate(sf.members):
            if member.kind == "composite":
                raise ScenarioError(f"surface.members[{i}].kind: a member cannot itself be a "
                                    f"composite (list its members in surface.members)")
            _validate_one_surface(member, f"surface.members[{i}]")
    elif sf.members:
        raise ScenarioError(f"surface.members: only for surface.kind = composite, got "
                            f"kind {sf.kind}")
    else:
        _validate_one_surface(sf, "surface")


def _validate_one_surface(sf: Any, where: str) -> None:
    import numpy as np

    for name in ("point", "normal", "axis_point", "axis_direction", "offset"):
        if len(getattr(sf, name)) != 3:
            raise ScenarioError(f"{where}.{name}: expected 3 numbers, got "
                                f"{len(getattr(sf, name))}")
    if sf.kind == "plane":
        n = np.asarray(sf.normal, dtype=float)
        norm = float(np.linalg.norm(n))
        if norm == 0.0:
            raise ScenarioError(f"{where}.normal: must not be the zero vector")
        if abs(n[2]) < 1e-6 * norm:
            raise ScenarioError(f"{where}.normal: must not be horizontal (a vertical plane is "
                                f"not a surface below the robot), got {_describe(sf.normal)}")
    if sf.kind == "cylinder":
        a = np.asarray(sf.axis_direction, dtype=float)
        norm = float(np.linalg.norm(a))
        if norm == 0.0:
            raise ScenarioError(f"{where}.axis_direction: must not be the zero vector")
        if abs(a[2]) > 1e-9 * norm:
            raise ScenarioError(f"{where}.axis_direction: must be horizontal (z = 0), got "
                                f"{_describe(sf.axis_direction)}")
    if sf.kind in ("height_map", "mesh") and not sf.file:
        raise ScenarioError(f"{where}.file: {where}.kind = {sf.kind} needs a file to read")


def _validate_robot(s: Scenario) -> None:
    """The robot's own checks: a known preset, or a whole geometry of your own
    (docs/robots.md) whose counts match, with ≥ 6 cables, distinct anchors, a platform
    smaller than the frame and a full-rank A at the initial pose."""
    import numpy as np

    from cdprfollow.model import robots, spatial  # numpy and the model: imported when validating

    r = s.robot
    if not r.custom:
        if r.anchors:
            raise ScenarioError("robot.anchors: given without robot.exit_points; give both "
                                "(your own robot) or neither (robot.preset)")
        try:
            robots.get_preset(r.preset)
        except ModelError:
            known = ", ".join(repr(n) for n in robots.preset_names())
            raise ScenarioError(f"robot.preset: expected one of {known} (the registered robot "
                                f"presets), got {_describe(r.preset)}") from None
        m = robots.build_robot(r.preset, mass=r.mass, stiffness=20000.0).n_cables
        exit_points = None
    else:
        m = len(r.exit_points)
        for i, p in enumerate(r.exit_points):
            if len(p) != 3:
                raise ScenarioError(f"robot.exit_points[{i}]: expected 3 numbers, got {len(p)}")
        if m < 6:
            raise ScenarioError(f"robot.exit_points: a 6-DoF platform needs at least 6 cables, "
                                f"got {m}")
        if len(r.anchors) != m:
            raise ScenarioError(f"robot.anchors: expected one anchor per exit point ({m}), "
                                f"got {len(r.anchors)}")
        for i, p in enumerate(r.anchors):
            if len(p) != 3:
                raise ScenarioError(f"robot.anchors[{i}]: expected 3 numbers, got {len(p)}")
        if not r.platform_size:
            raise ScenarioError("robot.platform_size: expected 3 lengths (m) with "
                                "robot.exit_points (the platform box), got none")
        exit_points = np.asarray(r.exit_points, dtype=float)
    if r.platform_size:
        vec3 = r.platform_size
        if len(vec3) != 3 or min(vec3) <= 0.0:
            raise ScenarioError(f"robot.platform_size: expected 3 lengths > 0 (m), "
                                f"got {_describe(vec3)}")
    if len(r.anchor_frame_offset) != 3:
        raise ScenarioError(f"robot.anchor_frame_offset: expected 3 numbers, "
                            f"got {len(r.anchor_frame_offset)}")
    axes = r.anchor_frame_axes
    if len(axes) != 3 or any(len(row) != 3 for row in axes):
        raise ScenarioError("robot.anchor_frame_axes: expected 3 rows of 3 numbers (the "
                            "frame's x, y, z axes in F_p)")
    try:
        robots.check_frame_axes(np.asarray(axes, dtype=float))
    except ModelError as exc:
        raise ScenarioError(f"robot.anchor_frame_axes: {str(exc).removeprefix('frame axes: ')}"
                            ) from None
    default_frame = (r.anchor_frame_offset == [0.0, 0.0, 0.0]
                     and np.array_equal(axes, np.eye(3)))
    if not r.custom and not default_frame:
        raise ScenarioError("robot.anchor_frame_offset, robot.anchor_frame_axes: they place "
                            "robot.anchors, which a preset does not take; remove them")
    if isinstance(r.stiffness, list) and len(r.stiffness) != m:
        raise ScenarioError(f"robot.stiffness: expected one number or one per cable ({m}), "
                            f"got {len(r.stiffness)}")
    if r.tension_min + r.tension_margin >= r.tension_max:
        raise ScenarioError(
            f"robot.tension_max: expected more than tension_min + tension_margin = "
            f"{r.tension_min + r.tension_margin:g} N, got {r.tension_max:g} N")
    if exit_points is None:
        return
    anchors = robots.to_platform_frame(np.asarray(r.anchors, dtype=float),
                                       np.asarray(r.anchor_frame_offset, dtype=float),
                                       np.asarray(axes, dtype=float))
    diff = anchors[:, None, :] - anchors[None, :, :]
    dist = np.linalg.norm(diff, axis=2) + np.diag(np.full(m, np.inf))
    if dist.min() < 1e-6:
        i, j = sorted(int(k) for k in np.unravel_index(int(np.argmin(dist)), dist.shape))
        raise ScenarioError(f"robot.anchors: cables {i + 1} and {j + 1} share the anchor "
                            f"{r.anchors[i]} (closer than 1 µm); give each cable its own point")
    extent = exit_points.max(axis=0) - exit_points.min(axis=0)
    size = r.platform_size
    if size[0] >= extent[0] or size[1] >= extent[1]:
        raise ScenarioError(f"robot.platform_size: the platform ({size[0]:g} × {size[1]:g} m) "
                            f"is not smaller than the frame (exit points span "
                            f"{extent[0]:.3g} × {extent[1]:.3g} m)")
    roll, pitch, yaw = np.radians(s.initial.rpy_deg)
    rot = (spatial.rotation_about([0, 0, 1], yaw) @ spatial.rotation_about([0, 1, 0], pitch)
           @ spatial.rotation_about([1, 0, 0], roll) @ np.diag([1.0, -1.0, -1.0]))
    pose = spatial.make_pose(rot, s.initial.position)
    try:
        robot = robots.custom_robot(
            exit_points, np.asarray(r.anchors, dtype=float), mass=r.mass,
            center_of_mass=np.asarray(r.center_of_mass, dtype=float),
            stiffness=np.asarray(r.stiffness, dtype=float),
            tension_min=r.tension_min, tension_max=r.tension_max,
            platform_size=(size[0], size[1], size[2]),
            anchor_frame_offset=np.asarray(r.anchor_frame_offset, dtype=float),
            anchor_frame_axes=np.asarray(axes, dtype=float))
        sv = np.linalg.svd(robot.jacobian(pose), compute_uv=False)
    except ModelError as exc:
        raise ScenarioError(f"robot.exit_points, robot.anchors: {exc}") from None
    if sv[-1] < 1e-9 * max(sv[0], 1e-12):
        raise ScenarioError(f"robot.exit_points, robot.anchors: A is degenerate at the initial "
                            f"pose (rank {int(np.sum(sv > 1e-9 * sv[0]))} < 6): the cables "
                            f"cannot move the platform in every direction")


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Validate a nested dict (as read from TOML) into a :class:`Scenario`."""
    check_format(data.get("format", 1))
    robot = data.get("robot")
    if isinstance(robot, dict) and robot.get("preset") and robot.get("exit_points"):
        raise ScenarioError("robot.preset: give either a preset or your own robot "
                            "(robot.exit_points, robot.anchors, …), not both")
    scenario = _build(Scenario, data)
    if scenario.robot.custom:
        scenario.robot.preset = ""  # no preset: the scenario's own geometry (saved as such)
    _validate_semantics(scenario)
    return scenario


def check_format(version: Any) -> int:
    """The file's ``format`` (missing: 1), refused when it is not one this version reads.

    Checked before any other field, so that a file from a newer version is refused for what it
    is, not for the first field this version does not know.
    """
    if isinstance(version, bool) or not isinstance(version, int):
        raise ScenarioError(f"format: expected an integer (the scenario format version, "
                            f"1…{FORMAT_VERSION}), got {_describe(version)}")
    if version > FORMAT_VERSION:
        raise ScenarioError(f"format: this file is scenario format {version}, written for a "
                            f"newer cdpr-follow; this version reads formats 1…{FORMAT_VERSION}"
                            f" (upgrade cdpr-follow, or see docs/scenario.md, Format changelog)")
    if version < 1:
        raise ScenarioError(f"format: expected a version ≥ 1, got {version}")
    return version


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

"""Validation of a scenario read from TOML: types, ranges, nesting depth, and the checks that
span several fields. Every refusal is a :class:`~cdprfollow.errors.ScenarioError` naming the
field path, what was expected and what was given."""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any, Literal

from cdprfollow.errors import ModelError, ScenarioError
from cdprfollow.study.scenario.schema import Scenario, _type_name

MAX_DEPTH = 8
"""Deepest nesting of tables and arrays a scenario may have (the deepest field has 4)."""

MAX_LENGTH_M = 1e4
"""Largest magnitude (m) of any length or position field: no cable robot spans 10 km, and
a finite absurd value (1e300 m) would overflow the geometry instead of being refused."""


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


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
    _validate_surface(s)
    if s.trajectory.start_time >= s.simulation.duration:
        raise ScenarioError(f"trajectory.start_time: expected less than simulation.duration = "
                            f"{s.simulation.duration:g} s, got {s.trajectory.start_time:g} s")


def _validate_surface(s: Scenario) -> None:
    """The surface's own checks (the files are read when the run is built)."""
    import numpy as np

    sf = s.surface
    for name in ("point", "normal", "axis_point", "axis_direction", "offset"):
        if len(getattr(sf, name)) != 3:
            raise ScenarioError(f"surface.{name}: expected 3 numbers, got "
                                f"{len(getattr(sf, name))}")
    if sf.kind == "plane":
        n = np.asarray(sf.normal, dtype=float)
        norm = float(np.linalg.norm(n))
        if norm == 0.0:
            raise ScenarioError("surface.normal: must not be the zero vector")
        if abs(n[2]) < 1e-6 * norm:
            raise ScenarioError(f"surface.normal: must not be horizontal (a vertical plane is "
                                f"not a surface below the robot), got {_describe(sf.normal)}")
    if sf.kind == "cylinder":
        a = np.asarray(sf.axis_direction, dtype=float)
        norm = float(np.linalg.norm(a))
        if norm == 0.0:
            raise ScenarioError("surface.axis_direction: must not be the zero vector")
        if abs(a[2]) > 1e-9 * norm:
            raise ScenarioError(f"surface.axis_direction: must be horizontal (z = 0), got "
                                f"{_describe(sf.axis_direction)}")
    if sf.kind in ("height_map", "mesh") and not sf.file:
        raise ScenarioError(f"surface.file: surface.kind = {sf.kind} needs a file to read")


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Validate a nested dict (as read from TOML) into a :class:`Scenario`."""
    scenario = _build(Scenario, data)
    _validate_semantics(scenario)
    return scenario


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

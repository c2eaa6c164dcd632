"""A value a model refuses is reported under the scenario field responsible, on one line,
with no numpy warning before it; found by fuzzing numeric overrides of the schema."""

from __future__ import annotations

import dataclasses
import re
import typing
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cdprfollow.errors import CdprFollowError, ScenarioError
from cdprfollow.study.build import build_experiment
from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.scenario import Scenario, load_scenario

SHORT = ["simulation.duration=1.0", "trajectory.start_time=0.5"]
FIELD = re.compile(r"^(faults|[a-z_]+(\.[a-z_]+)+)(\[\d+\])?[,:]")


def _numeric_fields(cls: type = Scenario, prefix: str = "") -> list[tuple[str, object]]:
    out = []
    hints = typing.get_type_hints(cls)
    inst = cls()
    for f in dataclasses.fields(cls):
        tp, path = hints[f.name], prefix + f.name
        if dataclasses.is_dataclass(tp):
            out += _numeric_fields(tp, path + ".")
        elif tp in (int, float) or (typing.get_origin(tp) is list
                                     and typing.get_args(tp)[0] is float):
            out.append((path, getattr(inst, f.name)))
    return out


FIELDS = [(p, d) for p, d in _numeric_fields()
          if p not in ("simulation.seed", "simulation.duration", "trajectory.start_time")
          and d != []]  # an empty list (robot.platform_size: the preset's) has nothing to scale

CASES = [  # found by the fuzzing below: each named an internal function before
    ("sensors.min_range=0.0", "sensors.min_range"),
    ("robot.errors.length_offset_std=3.0", "robot.errors.length_offset_std"),
    ("robot.errors.length_offset_std=0.3", "robot.errors.length_offset_std"),
    ("robot.errors.exit_point_std=2.0", "initial.position, initial.rpy_deg"),
    ("initial.rpy_deg=[4.0, -3.0, 8000.0]", "initial.position, initial.rpy_deg"),
    ("initial.position=[0.06, 0.37, 0.25]", "initial.position"),
]


def _run(overrides: list[str]) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            s = load_scenario("acrobot", overrides + SHORT)
        except ScenarioError:
            return
        run_experiment(s, None)


@pytest.mark.parametrize("override, field", CASES)
def test_model_errors_name_the_scenario_field(override: str, field: str) -> None:
    with pytest.raises(CdprFollowError) as info:
        _run([override])
    msg = str(info.value)
    assert msg.startswith(field), msg
    assert "\n" not in msg and not re.search(r"\b[A-Z]\w+\.\w+:", msg)  # no Cdpr.foo:


def _value(default: object, factor: float, index: int) -> str:
    if isinstance(default, list):
        v = [float(x) for x in default] or [0.1]  # an empty default: one value
        v[index % len(v)] = (v[index % len(v)] or 0.1) * factor
        return str(v)
    if isinstance(default, bool):
        return str(default).lower()
    if isinstance(default, int):
        return str(int((default or 1) * factor))
    return repr(float((default or 0.1) * factor))


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(FIELDS), st.sampled_from([0.0, -1.0, 1e-3, 0.1, 3.0, 30.0, 1e3]),
       st.integers(0, 2))
def test_fuzzed_numeric_overrides_fail_on_one_named_line(field, factor, index) -> None:
    path, default = field
    try:
        _run([f"{path}={_value(default, factor, index)}"])
    except CdprFollowError as exc:
        msg = str(exc)
        assert FIELD.match(msg) and "\n" not in msg, msg


def test_a_rotation_within_check_pose_tolerance_is_measured(default_scenario) -> None:
    """A pose accepted by check_pose (RᵀR within 1e-6 of I) used to fail the ray cast's unit
    test (1e-9) with ``ray_cast: … norm 1.00000005``."""
    exp = build_experiment(default_scenario)
    pose = exp.world.plant.pose.copy()
    d0 = exp.world.sensors.true_distances(pose, exp.world.surface)
    pose[:3, :3] *= 1 + 5e-8
    d = exp.world.sensors.true_distances(pose, exp.world.surface)
    np.testing.assert_allclose(d, d0, atol=1e-9)

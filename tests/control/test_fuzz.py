"""Fuzzing: random and adversarial input to the scenario validator, the law and the controller.

Properties:

* the validator raises nothing but :class:`ScenarioError`, whatever it is fed;
* the law returns a finite command or raises :class:`ModelError` (documented: non-finite
  input, or a command that would overflow) — never NaN, never another exception;
* the controller returns a finite command within the velocity and acceleration limits for any
  measurement it is given (NaN, inf, huge, stale, out of order).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cdprfollow.control.laws import gpm_velocity
from cdprfollow.control.controller import Measurements, SurfaceFollowingController
from cdprfollow.errors import ModelError, ScenarioError
from cdprfollow.study.build import mp_tag_mounting, nominal_robot
from cdprfollow.study.scenario import Scenario, load_scenario, scenario_from_dict

FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])

# every dotted field path of the schema, so the fuzzer hits real keys as well as wrong ones
_DEFAULT = Scenario().to_dict()


def _paths(d: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in d.items():
        out += _paths(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
    return out


PATHS = _paths(_DEFAULT)

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.sampled_from(["ultrasonic", "laser", "gpm", "mujoco", "inf", "nan", ""]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=5), inner, max_size=3)),
    max_leaves=8)


def _set(data: dict, path: str, value) -> dict:
    node = data
    parts = path.split(".")
    for p in parts[:-1]:
        child = node.get(p)
        if not isinstance(child, dict):
            child = node[p] = {}
        node = child
    node[parts[-1]] = value
    return data


@FUZZ
@given(st.lists(st.tuples(st.one_of(st.sampled_from(PATHS), st.text(max_size=12)), values),
                max_size=4))
def test_validator_raises_only_scenario_errors(assignments) -> None:
    data: dict = {}
    for path, value in assignments:
        if not path or any(not p for p in path.split(".")):
            continue
        data = _set(data, path, value)
    try:
        scenario_from_dict(data)
    except ScenarioError as exc:
        assert "\n" not in str(exc)  # one line for the user


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(PATHS), st.text(max_size=20)), max_size=3))
def test_overrides_raise_only_scenario_errors(assignments) -> None:
    try:
        load_scenario("acrobot", [f"{path}={text}" for path, text in assignments])
    except ScenarioError:
        pass


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)
big = st.floats(min_value=-1e12, max_value=1e12, allow_nan=False)


@FUZZ
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.0, 1e-300, 1e-12, 1.0, 1e6, 1e150]),
       st.sampled_from([0.0, 1e-9, 1.0, 1e9]), st.booleans(),
       st.lists(st.tuples(st.integers(0, 17), finite_or_not), max_size=3),
       st.floats(1e-6, 1e3), st.floats(1e-6, 1e3))
def test_law_output_is_finite_or_a_documented_error(seed, scale, e_scale, deficient, poison,
                                                    lam, ratio) -> None:
    rng = np.random.default_rng(seed)
    j1 = rng.normal(size=(3, 8)) * scale
    j2 = rng.normal(size=(6, 8)) * scale
    if deficient:
        j1[2] = j1[1]
        j2[3:] = 0.0
    e1 = rng.normal(size=3) * e_scale
    e2 = rng.normal(size=6) * e_scale
    for index, value in poison:
        (j1.ravel() if index < 9 else e2)[index % 6] = value
    try:
        u = gpm_velocity(j1, e1, j2, e2, lam, ratio)
    except ModelError as exc:
        # documented: non-finite input, or a command that would overflow (J ≈ 1e-300)
        finite = all(np.isfinite(x).all() for x in (j1, e1, j2, e2))
        assert not finite or "overflowed" in str(exc)
        return
    assert np.isfinite(u).all()


@pytest.fixture(scope="module")
def parts():
    s = load_scenario("acrobot")
    from cdprfollow.study.build import build_experiment

    w = build_experiment(s).world
    tags = {"mp": w.plant.pose @ w.mp_tag_mounting, **w.tag_poses}
    return s, tags


poses = st.one_of(st.none(), st.just("true"), st.just("nan"), st.just("huge"),
                  st.just("singular"), st.just("shape"))


def _pose(kind, true_pose, rng):
    if kind == "true":
        return true_pose
    if kind == "nan":
        p = true_pose.copy()
        p[rng.integers(0, 3), rng.integers(0, 4)] = np.nan
        return p
    if kind == "huge":
        p = true_pose.copy()
        p[:3, 3] = 1e200
        return p
    if kind == "singular":
        p = true_pose.copy()
        p[:3, :3] = 0.0
        return p
    return np.zeros((3, 3))  # wrong shape


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.lists(st.tuples(st.lists(finite_or_not | big, min_size=3, max_size=3),
                          poses, poses, st.floats(-1.0, 1.0),
                          st.one_of(st.none(), st.lists(finite_or_not, min_size=8, max_size=8))),
                min_size=1, max_size=25),
       st.integers(0, 1000))
def test_controller_command_is_always_finite_and_bounded(parts, ticks, seed) -> None:
    s, tags = parts
    rng = np.random.default_rng(seed)
    ctrl = SurfaceFollowingController(nominal_robot(s), np.array(s.sensors.positions),
                                      mp_tag_mounting(s))
    cfg = ctrl.config
    previous = np.zeros(8)
    t = 0.0
    for distances, mp, target, jitter, tensions in ticks:
        t += 0.1
        given_tags = {}
        for name, kind in (("mp", mp), ("target", target)):
            if kind is not None:
                given_tags[name] = _pose(kind, tags[name], rng)
        given_tags["start"] = tags["start"]
        meas = Measurements(time=t, distances=np.array(distances), tags=given_tags,
                            tensions=None if tensions is None else np.array(tensions),
                            distance_stamps=np.full(3, t + jitter),
                            tag_stamps=dict.fromkeys(given_tags, t + jitter))
        out = ctrl.update(meas)
        u = out.cable_velocity
        assert u.shape == (8,) and np.isfinite(u).all()
        assert np.abs(u).max() <= cfg.max_cable_velocity + 1e-12
        assert np.abs(u - previous).max() <= cfg.max_cable_acceleration * cfg.period + 1e-12
        previous = u
    assert math.isfinite(out.saturation)

"""Scenario files: TOML → validated, typed configuration.

A scenario is a TOML file whose sections mirror the dataclasses of :mod:`.schema`. Every field
carries its unit, a one-line description and its *provenance* (``paper``: published in the paper;
``derived``: computed from published values; ``chosen``: not published, chosen by us — the
reason is in the description). ``docs/scenario.md`` is generated from this metadata
(``cdpr-follow scenarios --doc``), so the documentation cannot drift from the code.

Values are SI (m, s, N, kg) except angles, which are degrees in files and carry ``_deg`` in
their names. Overrides use dotted paths: ``task.gain_ratio=0.5``.

Validation happens before anything runs: unknown keys, wrong types, non-finite numbers and
out-of-range values raise :class:`~cdprfollow.errors.ScenarioError` naming the field path,
what was expected and what was given (:mod:`.validation`). :mod:`.loading` reads built-in
names, files and overrides; :mod:`.reference` writes the field reference.
"""

from cdprfollow.study.scenario.loading import (
    apply_override,
    builtin_names,
    load_scenario,
    parse_value,
)
from cdprfollow.study.scenario.reference import scenario_reference
from cdprfollow.study.scenario.schema import (
    CameraConfig,
    ControlConfig,
    FaultConfig,
    InitialConfig,
    PlantConfig,
    Provenance,
    RobotConfig,
    RobotErrors,
    SafetyConfig,
    Scenario,
    SensorsConfig,
    SimulationConfig,
    SurfaceConfig,
    TagConfig,
    TagsConfig,
    TaskConfig,
    TensionTaskConfig,
    TrajectoryConfig,
)
from cdprfollow.study.scenario.validation import MAX_DEPTH, MAX_LENGTH_M, scenario_from_dict

__all__ = [
    "MAX_DEPTH",
    "MAX_LENGTH_M",
    "CameraConfig",
    "ControlConfig",
    "FaultConfig",
    "InitialConfig",
    "PlantConfig",
    "Provenance",
    "RobotConfig",
    "RobotErrors",
    "SafetyConfig",
    "Scenario",
    "SensorsConfig",
    "SimulationConfig",
    "SurfaceConfig",
    "TagConfig",
    "TagsConfig",
    "TaskConfig",
    "TensionTaskConfig",
    "TrajectoryConfig",
    "apply_override",
    "builtin_names",
    "load_scenario",
    "parse_value",
    "scenario_from_dict",
    "scenario_reference",
]

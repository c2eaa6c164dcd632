"""cdpr-follow: constant distance and orientation following of an unknown surface with a
cable-driven parallel robot (Rousseau, Pedemonte, Caro, Chaumette, ICRA 2023).

The public API is what ``__all__`` lists (docs/api.md gives one line for each). Names are
imported lazily, on first use, so ``import cdprfollow`` itself loads nothing heavy::

    from cdprfollow import SurfaceFollowingController, ControllerConfig, Measurements
    from cdprfollow import load_scenario, run_experiment, run_replay
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    # the controller, in your own loop
    "SurfaceFollowingController": "control.controller",
    "ControllerConfig": "control.controller",
    "Measurements": "control.controller",
    "ControlOutput": "control.controller",
    # faults and safe behaviour
    "FaultEvent": "control.monitoring",
    "MonitorConfig": "control.monitoring",
    "check_line": "control.preflight",
    "FaultSpec": "sim.faults",
    # the control law on your own matrices
    "gpm_velocity": "control",
    "classic_gpm_velocity": "control",
    "saturate": "control",
    "path_scale": "control",
    # robots and surfaces
    "Cdpr": "model.cdpr",
    "acrobot": "model.robots",
    "Surface": "sim.surfaces",
    "Plane": "sim.surfaces",
    "CylinderPatch": "sim.surfaces",
    "Composite": "sim.surfaces",
    "HeightMap": "sim.surfaces",
    "MeshSurface": "sim.surfaces",
    # scenarios, runs, the simulator
    "Scenario": "study.scenario",
    "load_scenario": "study.scenario",
    "scenario_from_dict": "study.scenario",
    "run_experiment": "study.experiment",
    "build_experiment": "study.build",
    "RunResult": "study.experiment",
    "simulate": "study.experiment",
    "World": "sim.world",
    "Rates": "sim.world",
    "RunLog": "study.log",
    "read_csv_log": "study.log",
    # studies
    "run_sweep": "study.sweep",
    "parse_grid": "study.sweep",
    "load_results": "study.sweep",
    "run_compare": "study.compare",
    # replay and the robotics tools
    "run_replay": "study.replay",
    "ReplayResult": "study.replay",
    "write_run_mcap": "viz.foxglove_log",
    "LiveView": "viz.live",
    # errors
    "CdprFollowError": "errors",
    "ScenarioError": "errors",
    "ModelError": "errors",
    "ConvergenceError": "errors",
    "InfeasibleError": "errors",
    "RunInterrupted": "errors",
    "OutputError": "errors",
    # inspection paths, the stand-off guard, random scenes
    "PathSpec": "control.trajectory",
    "PathTrajectory": "control.trajectory",
    "check_path": "control.preflight",
    "GuardConfig": "control.guard",
    "StandoffGuard": "control.guard",
    "random_scene": "study.random_scene",
    # calibration (docs/calibration.md)
    "fit_sensor_offsets": "control.calibration",
    "fit_hand_eye": "control.calibration",
    "load_calibration": "control.calibration",
    "CalibrationBackend": "study.calibrate",
    "SimulationBackend": "study.calibrate",
    # start-up homing, the camera's outlier gate, the measured surface map
    "HomingConfig": "control.homing",
    "CameraGateConfig": "control.camera_gate",
    "SurfaceMap": "control.surface_map",
    "SurfaceMapConfig": "control.surface_map",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    """Import a public name from its module on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'cdprfollow' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"cdprfollow.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # for type checkers and IDEs: the same names, imported eagerly
    from cdprfollow.model.cdpr import Cdpr
    from cdprfollow.study.compare import run_compare
    from cdprfollow.control import classic_gpm_velocity, gpm_velocity, path_scale, saturate
    from cdprfollow.control.controller import (ControllerConfig, ControlOutput, Measurements,
                                       SurfaceFollowingController)
    from cdprfollow.errors import (CdprFollowError, ConvergenceError, InfeasibleError,
                                   ModelError, OutputError, RunInterrupted, ScenarioError)
    from cdprfollow.study.build import build_experiment
    from cdprfollow.study.experiment import RunResult, run_experiment, simulate
    from cdprfollow.sim.faults import FaultSpec
    from cdprfollow.viz.foxglove_log import write_run_mcap
    from cdprfollow.viz.live import LiveView
    from cdprfollow.study.log import RunLog, read_csv_log
    from cdprfollow.control.monitoring import FaultEvent, MonitorConfig
    from cdprfollow.control.preflight import check_line
    from cdprfollow.study.replay import ReplayResult, run_replay
    from cdprfollow.model.robots import acrobot
    from cdprfollow.study.scenario import Scenario, load_scenario, scenario_from_dict
    from cdprfollow.sim.world import Rates, World
    from cdprfollow.sim.surfaces import (Composite, CylinderPatch, HeightMap, MeshSurface,
                                         Plane, Surface)
    from cdprfollow.study.sweep import load_results, parse_grid, run_sweep
    from cdprfollow.control.trajectory import PathSpec, PathTrajectory
    from cdprfollow.control.preflight import check_path
    from cdprfollow.control.guard import GuardConfig, StandoffGuard
    from cdprfollow.study.random_scene import random_scene
    from cdprfollow.control.calibration import fit_hand_eye, fit_sensor_offsets, load_calibration
    from cdprfollow.study.calibrate import CalibrationBackend, SimulationBackend
    from cdprfollow.control.homing import HomingConfig
    from cdprfollow.control.camera_gate import CameraGateConfig
    from cdprfollow.control.surface_map import SurfaceMap, SurfaceMapConfig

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
    "SurfaceFollowingController": "controller",
    "ControllerConfig": "controller",
    "Measurements": "controller",
    "ControlOutput": "controller",
    # faults and safe behaviour
    "FaultEvent": "monitoring",
    "MonitorConfig": "monitoring",
    "check_line": "preflight",
    "FaultSpec": "faults",
    # the control law on your own matrices
    "gpm_velocity": "control",
    "classic_gpm_velocity": "control",
    "saturate": "control",
    # robots and surfaces
    "Cdpr": "cdpr",
    "acrobot": "robots",
    "Surface": "surfaces",
    "Plane": "surfaces",
    "CylinderPatch": "surfaces",
    "Composite": "surfaces",
    "HeightMap": "surfaces",
    # scenarios, runs, the simulator
    "Scenario": "scenario",
    "load_scenario": "scenario",
    "scenario_from_dict": "scenario",
    "run_experiment": "experiment",
    "build_experiment": "experiment",
    "RunResult": "experiment",
    "simulate": "simulation",
    "World": "simulation",
    "Rates": "simulation",
    "RunLog": "log",
    "read_csv_log": "log",
    # studies
    "run_sweep": "sweep",
    "parse_grid": "sweep",
    "load_results": "sweep",
    "run_compare": "compare",
    # replay and the robotics tools
    "run_replay": "replay",
    "ReplayResult": "replay",
    "write_run_mcap": "foxglove_log",
    "LiveView": "live",
    # errors
    "CdprFollowError": "errors",
    "ScenarioError": "errors",
    "ModelError": "errors",
    "ConvergenceError": "errors",
    "InfeasibleError": "errors",
    "RunInterrupted": "errors",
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
    from cdprfollow.cdpr import Cdpr
    from cdprfollow.compare import run_compare
    from cdprfollow.control import classic_gpm_velocity, gpm_velocity, saturate
    from cdprfollow.controller import (ControllerConfig, ControlOutput, Measurements,
                                       SurfaceFollowingController)
    from cdprfollow.errors import (CdprFollowError, ConvergenceError, InfeasibleError,
                                   ModelError, RunInterrupted, ScenarioError)
    from cdprfollow.experiment import RunResult, build_experiment, run_experiment
    from cdprfollow.faults import FaultSpec
    from cdprfollow.foxglove_log import write_run_mcap
    from cdprfollow.live import LiveView
    from cdprfollow.log import RunLog, read_csv_log
    from cdprfollow.monitoring import FaultEvent, MonitorConfig
    from cdprfollow.preflight import check_line
    from cdprfollow.replay import ReplayResult, run_replay
    from cdprfollow.robots import acrobot
    from cdprfollow.scenario import Scenario, load_scenario, scenario_from_dict
    from cdprfollow.simulation import Rates, World, simulate
    from cdprfollow.surfaces import Composite, CylinderPatch, HeightMap, Plane, Surface
    from cdprfollow.sweep import load_results, parse_grid, run_sweep

"""Fixtures shared by the whole suite.

The tests are grouped like the package (``tests/model``, ``tests/control``, ``tests/sim``,
``tests/study``, ``tests/viz``, ``tests/ros2``); ``tests/control`` builds controllers from
``model.robots.acrobot()`` and synthetic measurements, never the simulator.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
"""The repository's root (``docs/``, ``examples/``, ``src/``)."""

SHORT_RUN = ("simulation.duration=6", "trajectory.start_time=4")
"""Overrides of a short run of the default scenario: settling, then 2 s of path."""


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository's root."""
    return ROOT


@pytest.fixture
def default_scenario():
    """The paper's experiment, the built-in ``acrobot`` scenario (a fresh copy per test:
    scenarios are mutable dataclasses)."""
    from cdprfollow.study.scenario import load_scenario

    return load_scenario("acrobot")


@pytest.fixture(scope="session")
def short_run() -> tuple[str, ...]:
    """Overrides of a short run (:data:`SHORT_RUN`)."""
    return SHORT_RUN

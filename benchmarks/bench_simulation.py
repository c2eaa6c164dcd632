"""Real-time factor of the paper's experiment (target: ≥ 50× faster than real time).

Reported as the runner's ratio: the reference is the simulated time itself, so
``ratio = simulated time / wall time`` is the real-time factor.
"""

from __future__ import annotations

import statistics
import time

from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.scenario import load_scenario

TARGET_REAL_TIME_FACTOR = 50.0


def _wall(overrides: list[str]) -> tuple[float, float]:
    s = load_scenario("acrobot", overrides)
    start = time.perf_counter()
    run_experiment(s)
    return time.perf_counter() - start, s.simulation.duration


def run() -> list[dict]:
    """One row per plant: median over 5 runs of the wall time of the default experiment."""
    rows = []
    for plant in ("elastic", "kinematic"):
        walls = []
        for _ in range(5):
            wall, sim = _wall([f"plant.model={plant}"])
            walls.append(wall)
        wall = statistics.median(walls)
        rtf = sim / wall
        rows.append({
            "name": f"acrobot run, {plant} plant (ratio = real-time factor)",
            "median_us": wall * 1e6, "ref_median_us": sim * 1e6, "ratio": rtf,
            "target": f"≥ {TARGET_REAL_TIME_FACTOR:g}× real time",
            "pass": rtf >= TARGET_REAL_TIME_FACTOR,
        })
    return rows

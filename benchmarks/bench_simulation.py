"""Real-time factor of the paper's experiment (target: ≥ 50× faster than real time)."""

from __future__ import annotations

import time

from cdprfollow.experiment import run_experiment
from cdprfollow.scenario import load_scenario

TARGET_REAL_TIME_FACTOR = 50.0


def _run(overrides: list[str]) -> float:
    s = load_scenario("acrobot", overrides)
    start = time.perf_counter()
    run_experiment(s)
    return s.simulation.duration / (time.perf_counter() - start)


def run() -> list[dict]:
    """One row per plant: the real-time factor (simulated s per wall s), best of 3 runs."""
    rows = []
    for plant in ("elastic", "kinematic"):
        rtf = max(_run([f"plant.model={plant}"]) for _ in range(3))
        rows.append({
            "name": f"acrobot run, {plant} plant (real-time factor)",
            "value": rtf, "unit": "× real time", "target": f"≥ {TARGET_REAL_TIME_FACTOR:g}",
            "passed": rtf >= TARGET_REAL_TIME_FACTOR,
        })
    return rows

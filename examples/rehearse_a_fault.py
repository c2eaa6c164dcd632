"""Rehearse a fault before it happens on the robot: lose a distance sensor, then the camera.

The faults are injected into the simulated inputs; the controller is not told. It notices,
degrades or brakes, and logs every decision as an event (docs/faults.md):

    python examples/rehearse_a_fault.py
"""

from __future__ import annotations

import numpy as np

from cdprfollow.study.build import build_experiment
from cdprfollow.study.log import PHASES
from cdprfollow.study.scenario import load_scenario
from cdprfollow.study.experiment import simulate

# The paper's experiment, with sensor 2 giving no echo for 3 s while the platform crosses the
# crease, and the camera losing the platform's tag for 2 s later on. The same tables can go in
# a scenario file as [[faults]] sections.
scenario = load_scenario("acrobot", [
    'faults=[{kind="no_echo", sensor=2, start=12, duration=3},'
    ' {kind="camera_loss", tag="mp", start=18, duration=2}]',
])
exp = build_experiment(scenario)
log = simulate(exp.world, exp.controller, scenario.simulation.duration, exp.rates)

print("events:")
for event in exp.controller.events:
    print(f"  {event.time:5.1f} s  {event.source:10s} {event.kind:10s} {event.message}")

phase = log["phase"]
dt = scenario.control.period
degraded = phase == PHASES["degraded"]
braked = phase == PHASES["fault"]
err = np.abs(log["dist_err"][degraded | braked])
print(f"degraded for {degraded.sum() * dt:.1f} s, braked for {braked.sum() * dt:.1f} s; "
      f"worst true distance error meanwhile {np.nanmax(err) * 1e3:.1f} mm")
final = [k for k, v in PHASES.items() if v == phase[-1]][0]
print(f"final phase: {final}, final true distance error "
      f"{np.nanmean(log['dist_err'][-30:]) * 1e3:+.2f} mm")

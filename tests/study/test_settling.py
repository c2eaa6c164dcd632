"""The settling time on the first plane is the loop's, not the readings' noise
(``settling_time_s``, study/metrics.py)."""

from __future__ import annotations

import math

import pytest

from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.scenario import load_scenario


@pytest.mark.parametrize("seed", [0, 1])
def test_a_small_initial_error_settles_in_the_designed_time(seed: int) -> None:
    """The tilted plane starts 21 mm off: 2 % of it is 0.4 mm, two σ of a reading, which the
    noise alone leaves on one tick in eight; the band's 4σ floor keeps the settling time the
    loop's (designed 3.4 s: e1 decays as exp(−λ1 t))."""
    s = load_scenario("examples/surfaces/tilted_plane.toml", seed=seed)
    m = run_experiment(s, None, make_figures=False).metrics
    sigma = math.hypot(s.sensors.noise_std, s.sensors.quantum / math.sqrt(12.0)) * 1e3
    assert m["settling_floor_mm"] == pytest.approx(4.0 * sigma)
    assert m["settling_band_mm"] == pytest.approx(m["settling_floor_mm"])
    # the report's settling check (2.5 s ≤ τ ≤ 4.5 s around the designed 3.4 s); without
    # the floor the noise keeps the band left until 7.3 s
    assert 2.5 <= m["settling_time_s"] <= 4.5

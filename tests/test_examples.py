"""The examples run as they are, and the README's snippet computes what it claims."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_controller_in_your_loop_example_settles(capsys) -> None:
    runpy.run_path(str(EXAMPLES / "controller_in_your_loop.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "after 6 s: phase" in out
    e1 = float(out.split("max |e1| = ")[1].split(" mm")[0])
    assert e1 < 5.0  # 6 s ≈ 7 time constants of the 55 mm initial error, plus the path lag


def test_readme_snippet() -> None:
    from cdprfollow.control import gpm_velocity

    j1 = np.random.default_rng(0).normal(size=(3, 8))
    j2 = np.random.default_rng(1).normal(size=(6, 8))
    e1 = np.array([0.01, -0.02, 0.0])
    l_dot = gpm_velocity(j1, e1=e1, J2=j2, e2=np.zeros(6), lambda1=0.88, gain_ratio=1.0)
    np.testing.assert_allclose(j1 @ l_dot, -0.88 * e1, atol=1e-12)

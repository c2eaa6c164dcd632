"""The examples run as they are, and the README's snippet computes what it claims."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_controller_in_your_loop_example_settles(capsys) -> None:
    runpy.run_path(str(EXAMPLES / "controller_in_your_loop.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "after 5 s: phase path" in out
    e1 = float(out.split("max |e1| = ")[1].split(" mm")[0])
    # 5 s ≈ 6 time constants of the 55 mm initial error (0.1 mm left), plus the lag of the
    # path's start and the camera's bias leaking into the distance task (1–5 mm, docs)
    assert e1 < 5.0


def test_readme_snippet() -> None:
    from cdprfollow.control.laws import gpm_velocity

    j1 = np.random.default_rng(0).normal(size=(3, 8))
    j2 = np.random.default_rng(1).normal(size=(6, 8))
    e1 = np.array([0.01, -0.02, 0.0])
    l_dot = gpm_velocity(j1, e1=e1, J2=j2, e2=np.zeros(6), lambda1=0.88, gain_ratio=1.0)
    np.testing.assert_allclose(j1 @ l_dot, -0.88 * e1, atol=1e-12)


def _run_example(name: str, capsys, argv: list[str] | None = None) -> str:
    import sys

    old = sys.argv
    sys.argv = [name] + (argv or [])
    try:
        runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    finally:
        sys.argv = old
    return capsys.readouterr().out


def test_custom_robot_geometry_example(capsys) -> None:
    out = _run_example("custom_robot_geometry.py", capsys)
    margins = [float(line.split(": ")[1].split(" N")[0]) for line in out.splitlines()
               if line.startswith("tension margin")]
    assert len(margins) == 2 and min(margins) > 1.0  # the new frame holds both poses
    final = float(out.split("true distance error ")[1].split(" mm")[0])
    assert abs(final) < 3.0  # on the plane with the calibration offsets of seed 0
    low = float(out.split("tensions ")[1].split(" …")[0])
    assert low > 0.0


def test_surface_from_height_map_example(capsys) -> None:
    out = _run_example("surface_from_height_map.py", capsys)
    lo = float(out.split("within ")[1].split(" …")[0])
    hi = float(out.split("… ")[1].split(" mm")[0])
    assert -10.0 < lo <= hi < 10.0  # the 6 cm bump is followed to within a centimetre
    final = float(out.split("at the end ")[1].split(" mm")[0])
    assert abs(final) < 4.0


def test_sweep_from_python_example(capsys, tmp_path) -> None:
    out = _run_example("sweep_from_python.py", capsys, [str(tmp_path / "sw")])
    assert "4 runs in" in out
    assert (tmp_path / "sw" / "results.csv").exists()
    settle = [float(line.split("median settling ")[1].split(" s")[0])
              for line in out.splitlines() if line.startswith("r_λ")]
    assert len(settle) == 2 and all(2.0 < s < 6.0 for s in settle)


def test_public_api_imports() -> None:
    import importlib
    import subprocess
    import sys

    import cdprfollow

    for name in cdprfollow.__all__:
        assert getattr(cdprfollow, name) is not None, name
    assert set(cdprfollow.__all__) <= set(dir(cdprfollow))
    # the names are lazy: importing the package alone loads neither numpy nor the simulator
    code = ("import sys, cdprfollow; "
            "print(any(m in sys.modules for m in ('numpy', 'cdprfollow.control.controller')))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert res.stdout.strip() == "False"
    assert importlib.import_module("cdprfollow").__version__


def test_api_doc_lists_every_public_name() -> None:
    import cdprfollow

    doc = (EXAMPLES.parent / "docs" / "api.md").read_text(encoding="utf-8")
    missing = [n for n in cdprfollow.__all__ if f"`{n}`" not in doc]
    assert not missing, f"docs/api.md does not list {missing}"


def test_rehearse_a_fault_example(capsys) -> None:
    out = _run_example("rehearse_a_fault.py", capsys)
    kinds = [line[22:32].strip() for line in out.splitlines() if line.startswith("  ")]
    assert kinds[:3] == ["no_echo", "excluded", "degraded"]
    assert "stale" in kinds and kinds.count("resumed") == 2
    worst = float(out.split("meanwhile ")[1].split(" mm")[0])
    assert worst < 6.0  # distance kept on two sensors, then braked: a few millimetres
    assert "final phase: arrived" in out

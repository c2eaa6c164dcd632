"""The per-seed table of docs/experiment.md, "While moving": the motion metrics of a few runs.

Runs a scenario on the given seeds (``metrics.json``'s ``motion``, study/metrics.py) and
prints one markdown row per seed, true / measured where both exist:

    python docs/studies/motion_seeds_table.py [--scene acrobot] [--seeds 0-3] [--set K=V ...]

Columns: mean-of-beams RMS and max, the worst beam's max, the mean's time above 1 mm / 3 mm,
the approach's RMS (true), the first crease's RMS / max (true / measured max), the tilt
deviation off the creases RMS / max (true only) and the map's shape RMS.
"""

from __future__ import annotations

import argparse
import warnings
from typing import Any

from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.scenario import load_scenario

HEADER = ("seed", "mean RMS", "mean max", "worst beam max", "mean > 1 mm / > 3 mm",
          "approach RMS", "crease RMS / max", "tilt off creases RMS / max", "map shape RMS")


def _seeds(spec: str) -> list[int]:
    first, _, last = spec.partition("-")
    return list(range(int(first), int(last or first) + 1))


def _get(d: dict[str, Any], *keys: str) -> float:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return float("nan")
        d = d[k]
    return float(d)  # type: ignore[arg-type]


def row(scene: str, seed: int, overrides: list[str]) -> tuple[str, ...]:
    """One table row: the motion metrics of ``scene`` on ``seed``."""
    s = load_scenario(scene, overrides, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = run_experiment(s, None, make_figures=False).metrics
    mo = m["motion"]
    true, meas = mo["true"], mo["measured"]

    def pair(*keys: str) -> str:
        return f"{_get(true, *keys):.2f} / {_get(meas, *keys):.2f}"

    crease = "—"
    if "crease_1" in true["mean"]["segments"]:
        crease = (f"{_get(true, 'mean', 'segments', 'crease_1', 'rms_mm'):.2f} / "
                  f"{_get(true, 'mean', 'segments', 'crease_1', 'max_mm'):.2f} mm")
    approach = _get(true, "mean", "segments", "approach", "rms_mm")
    return (str(seed), pair("mean", "rms_mm") + " mm", pair("mean", "max_mm") + " mm",
            f"{_get(true, 'max_beam_mm'):.1f} / {_get(meas, 'max_beam_mm'):.1f} mm",
            f"{_get(true, 'mean', 'time_above_1mm_s'):.1f} / "
            f"{_get(true, 'mean', 'time_above_3mm_s'):.1f} s",
            f"{approach:.2f} mm", crease,
            f"{_get(mo, 'tilt', 'off_creases', 'rms_deg'):.2f} / "
            f"{_get(mo, 'tilt', 'off_creases', 'max_deg'):.2f}°",
            f"{_get(m, 'surface_map', 'shape_rms_mm'):.2f} mm")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="acrobot")
    parser.add_argument("--seeds", default="0-3", help="FIRST-LAST (default 0-3)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    print("| " + " | ".join(HEADER) + " |")
    print("|" + "---|" * len(HEADER))
    for seed in _seeds(args.seeds):
        print("| " + " | ".join(row(args.scene, seed, args.set)) + " |")


if __name__ == "__main__":
    main()

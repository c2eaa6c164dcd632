"""The "Done when" table of docs/studies.md, "Following while moving": compares → markdown.

Reads the ``comparison.csv`` of each ``cdpr-follow compare`` directory given (the commands are
in docs/studies.md, above the table) and prints one row per directory and law: the median
and the worst over the seeds of the motion metrics of ``metrics.json`` (study/metrics.py,
``motion``), each marked ✓ when its worst seed meets the issue's target, ✗ otherwise:

* ``motion.true.mean.rms_mm`` ≤ 0.7 mm and ``motion.true.mean.max_mm`` ≤ 2.5 mm (the
  mean-of-beams deviation from its floor while the path runs);
* ``motion.true.beam_1.max_mm`` ≤ 6 mm (sensor 1 leads along the path on the built-in scenes);
* ``reconvergence_time_s`` ≤ 2 s (only with a crease: "—" otherwise);
* ``motion.tilt.off_creases.rms_deg`` ≤ 0.5° (against the plane of the noiseless readings);
* ``tension_min_n``, the lowest true cable tension of the run (information: worst = lowest).

Usage (from the repository root)::

    python docs/studies/motion_compare_table.py "default, statistical=cmp/default-statistical" \\
        "cylinder, rendered=cmp/cylinder-rendered" ...

Each argument is ``LABEL=DIR``. Runs that did not complete are counted and shown.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

COLUMNS: tuple[tuple[str, float | None, bool], ...] = (
    # (comparison.csv column, target upper bound or None, larger is worse)
    ("motion.true.mean.rms_mm", 0.7, True),
    ("motion.true.mean.max_mm", 2.5, True),
    ("motion.true.beam_1.max_mm", 6.0, True),
    ("reconvergence_time_s", 2.0, True),
    ("motion.tilt.off_creases.rms_deg", 0.5, True),
    ("tension_min_n", None, False),
)
HEADER = ("scene, camera", "law", "seeds", "mean RMS (mm)", "mean max (mm)",
          "leading max (mm)", "reconv. (s)", "tilt RMS off creases (°)", "lowest tension (N)")


def _float(cell: str | None) -> float:
    try:
        return float(cell) if cell not in (None, "") else math.nan
    except ValueError:
        return math.nan


def _median(values: list[float]) -> float:
    v = sorted(values)
    n = len(v)
    return math.nan if not n else (v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2]))


def cell(values: list[float], target: float | None, worse_up: bool) -> str:
    """``median (worst)`` of the finite values, with ✓/✗ against ``target`` (worst seed)."""
    finite = [x for x in values if math.isfinite(x)]
    if not finite:
        return "—"
    worst = max(finite) if worse_up else min(finite)
    text = f"{_median(finite):.2f} ({worst:.2f})"
    if target is not None:
        text += " ✓" if worst <= target else " ✗"
    return text


def rows_of(label: str, directory: Path) -> list[tuple[str, ...]]:
    """One table row per law of the compare in ``directory``."""
    path = directory / "comparison.csv"
    if not path.is_file():
        raise SystemExit(f"{path}: not found (run the compare first)")
    with path.open(newline="") as f:
        runs = list(csv.DictReader(f))
    laws: dict[str, list[dict[str, str]]] = {}
    for r in runs:
        laws.setdefault(r["task.law"], []).append(r)
    out = []
    for law, group in laws.items():
        done = [r for r in group if r.get("status") == "ok"]
        seeds = f"{len(done)}" if len(done) == len(group) else f"{len(done)} of {len(group)}"
        cells = [cell([_float(r.get(col)) for r in done], target, up)
                 for col, target, up in COLUMNS]
        out.append((label, f"`{law}`", seeds, *cells))
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("compares", nargs="+", metavar="LABEL=DIR")
    args = parser.parse_args(argv)
    print("| " + " | ".join(HEADER) + " |")
    print("|" + "---|" * len(HEADER))
    for spec in args.compares:
        label, sep, directory = spec.partition("=")
        if not sep:
            raise SystemExit(f"{spec!r}: expected LABEL=DIR")
        for row in rows_of(label, Path(directory)):
            print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()

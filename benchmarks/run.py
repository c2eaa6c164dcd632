"""Run every benchmark module and print one table (entry point of ``make bench``).

Each ``benchmarks/bench_*.py`` module defines ``run() -> list[dict]``; a row has

* ``name`` (str): what was timed;
* ``median_us`` (float): median time (µs) of the measured operation;
* ``ref_median_us`` (float | None): median of the reference measured in the same run, if any;
* ``ratio`` (float | None): reference / measured (> 1: faster than the reference);
* ``target`` (str): the goal, in words (may be empty);
* ``pass`` (bool | None): whether the target is met (None: informational row).

Speed is reported as ratios against references timed in the same process, never as
absolute timings in tests. Usage::

    python benchmarks/run.py [NAME ...] [--strict]

NAME filters modules by substring (``control`` runs ``bench_control.py``). The exit status
is 0 unless ``--strict`` is given and a row fails or a module raises.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import traceback
from pathlib import Path
from types import ModuleType

HERE = Path(__file__).resolve().parent


def discover(names: list[str]) -> list[Path]:
    """The benchmark modules, sorted, filtered by substrings of their names."""
    paths = sorted(HERE.glob("bench_*.py"))
    if names:
        paths = [p for p in paths if any(n in p.stem for n in names)]
    return paths


def load(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(path.stem, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def _fmt(value: object, spec: str) -> str:
    return "—" if value is None else format(value, spec)


def format_table(rows: list[dict]) -> str:
    """A fixed-width table of benchmark rows (missing fields shown as —)."""
    header = ("benchmark", "median µs", "ref µs", "ratio", "target", "pass")
    cells = []
    for row in rows:
        verdict = row.get("pass")
        cells.append((
            str(row.get("name", "?")),
            _fmt(row.get("median_us"), ".2f"),
            _fmt(row.get("ref_median_us"), ".2f"),
            "—" if row.get("ratio") is None else f"{row['ratio']:.1f}×",
            str(row.get("target") or ""),
            "—" if verdict is None else ("yes" if verdict else "NO"),
        ))
    widths = [max(len(h), *(len(c[i]) for c in cells)) if cells else len(h)
              for i, h in enumerate(header)]
    align = ["<", ">", ">", ">", "<", "<"]
    lines = ["  ".join(f"{h:{a}{w}}" for h, a, w in zip(header, align, widths))]
    lines.append("  ".join("-" * w for w in widths))
    for c in cells:
        lines.append("  ".join(f"{x:{a}{w}}" for x, a, w in zip(c, align, widths)))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="run only modules whose name contains these")
    parser.add_argument("--strict", action="store_true",
                        help="exit with status 1 if a target is missed or a module fails")
    args = parser.parse_args(argv)
    rows: list[dict] = []
    failed = False
    for path in discover(args.names):
        print(f"running {path.name} ...", flush=True)
        try:
            module_rows = list(load(path).run())
        except Exception:                                         # report and go on
            traceback.print_exc()
            rows.append({"name": f"{path.stem}: raised", "pass": False})
            failed = True
            continue
        rows.extend(module_rows)
    if not rows:
        print("no benchmark found")
        return 1 if args.strict else 0
    print()
    print(format_table(rows))
    failed = failed or any(r.get("pass") is False for r in rows)
    return 1 if (args.strict and failed) else 0


if __name__ == "__main__":
    sys.exit(main())

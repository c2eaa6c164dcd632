"""Command-line interface ``cdpr-follow``.

``cdpr-follow run [SCENARIO] --out DIR`` runs the paper's experiment (or any scenario) and
writes its log, metrics, figures and report; ``cdpr-follow scenarios`` lists the built-in
scenarios (``--doc`` prints the reference of every scenario field).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from cdprfollow import __version__
from cdprfollow.errors import CdprFollowError

EXIT_USAGE = 2


def _cmd_run(args: argparse.Namespace) -> int:
    from cdprfollow.experiment import prepare_out_dir, run_experiment
    from cdprfollow.report import outcome_checks
    from cdprfollow.scenario import load_scenario

    scenario = load_scenario(args.scenario, args.set or (), seed=args.seed)
    out = Path(args.out)
    prepare_out_dir(out, args.force)  # before anything runs
    print(f"running {scenario.name} (seed {scenario.simulation.seed}, "
          f"{scenario.simulation.duration:g} s simulated) ...", flush=True)
    result = run_experiment(scenario, out, force=True, make_figures=not args.no_figures)
    m = result.metrics
    print(f"done in {m['wall_time_s']:.2f} s ({m['real_time_factor']:.0f}× real time)")
    print(f"  settling time        {m['settling_time_s']:.2f} s   (paper 3.4 s)")
    print(f"  final distance error {m['final_distance_error_mm']:+.2f} mm "
          f"(floor {m['distance_floor_mm']:.2f} mm; paper 3 mm)")
    print(f"  final orientation    {m['final_orientation_error_deg']:.2f}° "
          f"(floor {m['orientation_floor_deg']:.2f}°)")
    print(f"  vision error         {m['vision_position_error_mm']:.1f} mm (paper 50 mm), "
          f"accuracy ratio {m['accuracy_ratio']:.1f} (paper > 15)")
    print(f"  reconvergence        {m['reconvergence_time_s']:.2f} s after the crease, "
          f"max transient {m['max_transient_mm']:.1f} mm")
    if math.isfinite(m["tension_min_n"]):
        print(f"  tensions             {m['tension_min_n']:.1f} … {m['tension_max_n']:.1f} N")
    else:
        print("  tensions             not modelled by this plant")
    failed = [c for c in outcome_checks(m, scenario.task.settling_time) if not c.passed]
    if failed:
        print("  checks failed: " + ", ".join(c.name for c in failed))
    else:
        print("  all outcome checks pass")
    if not args.no_figures:
        print(f"report: {out / 'report.html'}  (also {out / 'report.md'})")
    else:
        print(f"metrics: {out / 'metrics.json'}")
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from cdprfollow.scenario import builtin_names, load_scenario, scenario_reference

    if args.doc:
        print(scenario_reference())
        return 0
    for name in builtin_names():
        s = load_scenario(name)
        print(f"{name:12s} {s.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    parser = argparse.ArgumentParser(
        prog="cdpr-follow",
        description="Constant distance and orientation following of an unknown surface with a "
                    "cable-driven parallel robot (Rousseau et al., ICRA 2023): simulate, run and "
                    "study the GPM controller.")
    parser.add_argument("--version", action="version", version=f"cdpr-follow {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser("run", help="run a scenario and write its log, metrics, figures, report",
                         description="Run a scenario (default: the paper's experiment) and write "
                                     "log.csv, metrics.json, figures (PNG) and report.html/.md.")
    run.add_argument("scenario", nargs="?", default="acrobot",
                     help="built-in scenario name or path to a TOML file (default: acrobot)")
    run.add_argument("--out", required=True, metavar="DIR", help="output directory")
    run.add_argument("--seed", type=int, default=None, help="override simulation.seed")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario field by its dotted path, e.g. "
                          "--set task.gain_ratio=0.5 (repeatable)")
    run.add_argument("--force", action="store_true",
                     help="overwrite an output directory that already holds a run")
    run.add_argument("--no-figures", action="store_true",
                     help="skip the figures and the report (log and metrics only)")
    run.set_defaults(func=_cmd_run)

    sc = sub.add_parser("scenarios", help="list the built-in scenarios",
                        description="List the built-in scenarios.")
    sc.add_argument("--doc", action="store_true",
                    help="print the reference of every scenario field (Markdown)")
    sc.set_defaults(func=_cmd_scenarios)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``cdpr-follow`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args))
    except CdprFollowError as exc:
        print(f"cdpr-follow: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("cdpr-follow: interrupted (the log written so far is kept)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""Command-line interface ``cdpr-follow``.

``cdpr-follow run [SCENARIO] --out DIR`` runs the paper's experiment (or any scenario) and
writes its log, metrics, figures and report; ``cdpr-follow scenarios`` lists the built-in
scenarios (``--doc`` prints the reference of every scenario field);
``cdpr-follow replay LOG --out DIR`` feeds a log's measurements through a controller
(:mod:`cdprfollow.study.replay`); ``cdpr-follow compare`` runs several fusion laws on the same seeds
(:mod:`cdprfollow.study.compare`); ``cdpr-follow sweep`` runs a Monte Carlo grid, locally or on a
Dask cluster, resumable (:mod:`cdprfollow.study.sweep`).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import sys
from typing import Any
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from cdprfollow import __version__
from cdprfollow.errors import CdprFollowError, RunInterrupted

EXIT_CHECK_FAILED = 1
"""``run --check``: the run finished and wrote everything, but an outcome check failed."""
EXIT_USAGE = 2

log = logging.getLogger("cdprfollow.cli")
"""Progress and notes (stderr); the results a command prints go to stdout."""

LEVELS = {"quiet": logging.WARNING, None: logging.INFO, "verbose": logging.DEBUG}
"""Level of the ``cdprfollow`` loggers for ``-q``, the default and ``-v``."""


@contextmanager
def logging_to_stderr(verbosity: str | None) -> Iterator[None]:
    """Send the ``cdprfollow`` loggers to stderr, plain ``%(message)s``, at the level of
    ``-q`` / ``-v`` (:data:`LEVELS`), for the time of one command; then restore them."""
    logger = logging.getLogger("cdprfollow")
    handler = logging.StreamHandler(sys.stderr)  # the stderr of this call (tests capture it)
    handler.setFormatter(logging.Formatter("%(message)s"))
    saved = logger.level, logger.propagate
    logger.addHandler(handler)
    logger.setLevel(LEVELS[verbosity])
    logger.propagate = False  # an application's root handlers would print every line twice
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(saved[0])
        logger.propagate = saved[1]


def _out_dir(text: str) -> Path:
    """``--out DIR``: a non-empty path (an empty one would write into the current directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a directory, got an empty path")
    return Path(text)


def _cmd_run(args: argparse.Namespace) -> int:
    from cdprfollow.study import budget
    from cdprfollow.study.experiment import check_out_dir, run_experiment
    from cdprfollow.study.report import outcome_checks
    from cdprfollow.study.scenario import load_scenario

    scenario = load_scenario(args.scenario, args.set or (), seed=args.seed)
    out = Path(args.out)
    b = budget.check(scenario, allow_large=args.allow_large)  # before anything runs
    log.debug(f"scenario {args.scenario} → {scenario.name}, overrides {args.set or []}; "
              f"{b.control_ticks} control ticks, ~{b.log_bytes / 1e6:.2g} MB of log")
    check_out_dir(out, args.force)
    log.debug(f"output directory {out.resolve()}")
    video = None
    if getattr(args, "video", None) is not None:
        from cdprfollow.viz.video import check_path, select_gl

        video = check_path(out / args.video)  # an absolute FILE stays as given
        log.info(f"video: rendering with MUJOCO_GL={select_gl()}")  # before mujoco is imported
    live = None
    if getattr(args, "live", False):
        from cdprfollow.viz.live import LiveView

        live = LiveView(port=args.live_port, speed=args.live_speed)
        log.info(f"live: Foxglove WebSocket on {live.start()} (Foxglove: Open connection → "
                 f"Foxglove WebSocket), {args.live_speed:g}× real time")
    def announce() -> None:
        log.info(f"running {scenario.name} (seed {scenario.simulation.seed}, "
                 f"{scenario.simulation.duration:g} s simulated) ...")

    try:
        result = run_experiment(scenario, out, force=args.force,
                                make_figures=not args.no_figures, live=live,
                                allow_large=args.allow_large, on_start=announce)
    finally:
        if live is not None:
            live.close()
    m = result.metrics
    print(f"done in {m['wall_time_s']:.2f} s ({m['real_time_factor']:.0f}× real time; "
          f"information, not a check)")
    print(f"  settling time        {m['settling_time_s']:.2f} s   (paper 3.4 s)")
    print(f"  final distance error {m['final_distance_error_mm']:+.2f} mm "
          f"(floor {m['distance_floor_mm']:.2f} mm; paper 3 mm)")
    print(f"  final orientation    {m['final_orientation_error_deg']:.2f}° "
          f"(floor {m['orientation_floor_deg']:.2f}°)")
    print(f"  vision error         {m['vision_position_error_mm']:.1f} mm (paper 50 mm), "
          f"accuracy ratio {m['accuracy_ratio']:.1f} (paper > 15)")
    if m.get("has_crease", True):  # a surface whose planned path crosses a crease
        print(f"  reconvergence        {m['reconvergence_time_s']:.2f} s after the crease, "
              f"max transient {m['max_transient_mm']:.1f} mm")
    if math.isfinite(m["tension_min_n"]):
        print(f"  tensions             {m['tension_min_n']:.1f} … {m['tension_max_n']:.1f} N")
    else:
        print("  tensions             not modelled by this plant")
    if "swing_max_mm" in m:
        print(f"  swing                {m['swing_max_mm']:.3f} mm max, {m['swing_rms_mm']:.3f} mm "
              f"RMS on the path (physics at {m['physics_rate_hz']:.0f} Hz)")
    if m["fault_events"]:
        kinds = ", ".join(f"{k} ×{v}" for k, v in m["fault_event_kinds"].items())
        print(f"  fault events         {m['fault_events']} ({kinds}), see {out / 'events.csv'}")
        print(f"    first: {m['first_fault_event']}")
    else:
        print("  fault events         none")
    if m["preflight_feasible"] is False:
        print(f"  pre-flight refused the path: {m['preflight']}")
    failed = [c for c in outcome_checks(m, scenario.task.settling_time) if not c.passed]
    if failed:
        print("  checks failed: " + ", ".join(c.name for c in failed))
    else:
        print("  all outcome checks pass")
    for name, why in (m.get("unavailable") or {}).items():
        print(f"  not computed: {name}: {why}")
    if not args.no_figures:
        print(f"report: {out / 'report.html'}  (also {out / 'report.md'})")
    else:
        print(f"metrics: {out / 'metrics.json'}")
    from cdprfollow.viz.foxglove_log import mcap_note

    log.info(mcap_note(out))
    if video is not None:
        from cdprfollow.viz.video import render_run

        print(f"video: {render_run(result, video)}")
    if args.check and not m["passed"]:
        print(f"cdpr-follow: outcome checks failed ({', '.join(c.name for c in failed)}); "
              f"exit status {EXIT_CHECK_FAILED} (--check)", file=sys.stderr)
        return EXIT_CHECK_FAILED
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from cdprfollow.study.replay import parse_pose, run_replay

    tags = {}
    if args.start_tag is not None:
        tags["start"] = parse_pose(args.start_tag, "--start-tag")
    if args.target_tag is not None:
        tags["target"] = parse_pose(args.target_tag, "--target-tag")
    out = Path(args.out)
    res = run_replay(args.log, out, scenario=args.scenario, overrides=args.set or (),
                     hold=args.hold, period=args.period, tag_poses=tags, force=args.force,
                     allow_large=args.allow_large,
                     make_figures=not args.no_figures)
    sm = res.summary
    print(f"replayed {sm['ticks']} ticks ({sm['duration_s']:.1f} s) of {sm['log']} through "
          f"the {sm['law']} controller (λ1 = {sm['lambda1']:.3f} 1/s, r_λ = "
          f"{sm['gain_ratio']:g}{'; ' + ' '.join(sm['overrides']) if sm['overrides'] else ''})")
    if sm["recorded_commands"] and sm["max_abs_difference_m_s"] is not None:
        print(f"  against the recorded commands: max |Δl̇| "
              f"{sm['max_abs_difference_m_s'] * 1e3:.3g} mm/s, RMS "
              f"{sm['rms_difference_m_s'] * 1e3:.3g} mm/s")
    if sm.get("events"):
        print("  fault events: " + ", ".join(f"{k} {v}" for k, v in sm["event_kinds"].items())
              + f" ({out / 'events.csv'})")
    for note in sm["notes"]:
        log.warning(f"  note: {note}")
    print(f"commands: {out / 'commands.csv'}"
          + (f"  report: {out / 'replay.html'}" if not args.no_figures else ""))
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from cdprfollow.study.scenario import builtin_names, load_scenario, scenario_reference

    if args.doc:
        print(scenario_reference())
        return 0
    for name in builtin_names():
        s = load_scenario(name)
        print(f"{name:12s} {s.description}")
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:
    from cdprfollow.model import robots

    for name in robots.preset_names():
        preset = robots.get_preset(name)
        print(f"{name:12s} {robots.describe(preset.build())}")
        print(f"{'':12s} source: {preset.source}")
    print("Your own robot: give robot.exit_points, robot.anchors, robot.platform_size … in a "
          "scenario (docs/robots.md).")
    return 0


def _cmd_camera_accuracy(args: argparse.Namespace) -> int:
    from cdprfollow.errors import ScenarioError
    from cdprfollow.study import rundir
    from cdprfollow.study.build import build_experiment
    from cdprfollow.study.camera_accuracy import check_grid, measure, write
    from cdprfollow.study.scenario import load_scenario

    scenario = load_scenario(args.scenario, args.set or ())
    spec = build_experiment(scenario).world.camera.spec  # the scenario's camera (intrinsics)
    try:
        distances = [float(v) for v in args.distances.split(",")]
        angles = [float(v) for v in args.angles.split(",")]
    except ValueError:
        raise ScenarioError("--distances and --angles take comma-separated numbers, e.g. "
                            "--distances 1.0,1.25,1.5") from None
    from cdprfollow.sim.sensors.camera import look_at

    spec = type(spec)(**{**spec.__dict__, "pose": look_at([0.0, 0.0, 0.0], [0.0, 1.0, 0.0])})
    models = args.models.split(",")
    for model in models:  # every model's grid, then the output directory, before measuring
        check_grid(model, distances, angles, args.seeds, args.frames)
    rundir.ensure_dir(Path(args.out))
    rows = []
    for model in models:
        log.debug(f"measuring the {model} camera: {len(distances)} distances × "
                  f"{len(angles)} angles × {args.seeds} seeds × {args.frames} frames")
        rows += measure(model, distances, angles, seeds=args.seeds, frames=args.frames,
                        spec=spec)
    csv_path, png = write(rows, Path(args.out))
    print(f"{'model':12s} {'dist m':>6s} {'angle':>5s}   RMS offset x, y, z (mm)   rotation (deg)")
    for r in rows:
        print(f"{r.model:12s} {r.distance:6.2f} {r.angle_deg:5.0f}   "
              f"{r.spread[0] * 1e3:6.1f} {r.spread[1] * 1e3:6.1f} {r.spread[2] * 1e3:6.1f}"
              f"          {r.rotation_spread_deg:5.1f}")
    print(f"table: {csv_path}\nfigure: {png}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from cdprfollow.control.fusion import LAW_NAMES
    from cdprfollow.study.compare import parse_laws, run_compare
    from cdprfollow.study.sweep import seeds_from

    laws = parse_laws(args.laws) if args.laws is not None else list(LAW_NAMES)
    seeds = seeds_from(args.seeds, args.first_seed)
    out = Path(args.out)
    res = run_compare(args.scenario, laws, seeds, out, overrides=args.set or (),
                      workers=args.workers, scheduler=args.scheduler,
                      figure=not args.no_figures,
                      announce=f"comparing {', '.join(laws)} on {args.scenario}, seeds "
                               f"{seeds[0]}–{seeds[-1]} ...")
    sw = res.sweep
    print(f"{sw.ran} runs in {sw.wall_time_s:.1f} s ({sw.skipped} already done"
          + (f", {sw.failed} failed" if sw.failed else "") + ")")
    print(res.markdown)
    print(f"results: {res.csv_path}  summary: {res.summary_path}"
          + (f"  figures: {res.figure_path}, {res.band_figure_path}" if not args.no_figures
             else ""))
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from cdprfollow.study.sweep import check_size, parse_grid, run_sweep, seeds_from

    grid = parse_grid(args.grid or [])
    seeds = seeds_from(args.seeds, args.first_seed)
    n = check_size(grid, len(seeds))
    where = f"scheduler {args.scheduler}" if args.scheduler else \
        f"{args.workers or 'all'} local worker(s)"
    announce = (f"sweep of {args.scenario}: {n} runs "
                f"({' × '.join(str(len(v)) for v in grid.values())}"
                f"{' × ' if grid else ''}{len(seeds)} seeds) on {where} ...")
    sw = run_sweep(args.scenario, grid, seeds, Path(args.out), overrides=args.set or (),
                   workers=args.workers, scheduler=args.scheduler,
                   retry_failed=args.retry_failed, announce=announce)
    print(f"{sw.ran} runs in {sw.wall_time_s:.1f} s ({sw.skipped} already done"
          + (f", {sw.failed} failed" if sw.failed else "") + f"); results: {sw.path}")
    from cdprfollow.study.compare import SUMMARY_METRICS
    from cdprfollow.study.sweep import write_sweep_summary

    md, pngs = write_sweep_summary(sw, args.scenario, grid, seeds, SUMMARY_METRICS,
                                   args.set or ())
    print(f"summary: {md}" + "".join(f"  figure: {p}" for p in pngs))
    return 0


def _cmd_study(args: argparse.Namespace) -> int:
    from cdprfollow.study.studies import STUDY_NAMES, publish, run_study
    from cdprfollow.study.studies.base import commit

    names = list(STUDY_NAMES) if args.name == "all" else [args.name]
    measured_on = commit()  # before --publish changes the docs (and so the tree)
    for name in names:
        if len(names) > 1:
            log.info(f"study {name} ...")
        res = run_study(name, Path(args.out), seeds=args.seeds, quick=args.quick,
                        workers=args.workers, measured_on=measured_on)
        print(f"study {name}: {res.runs} runs; tables: {res.directory / 'tables.md'}; "
              f"data: {res.data_path}"
              + (f"; figures: {', '.join(str(f) for f in res.figures)}" if res.figures else ""))
        if args.publish is not None:
            missing = publish(res, Path(args.publish))
            print(f"  published into {args.publish}"
                  + (f" (no marker for {', '.join(missing)})" if missing else ""))
    return 0


def _cmd_ros2(args: argparse.Namespace) -> int:
    from cdprfollow.ros2.cli import main as ros2_main  # never imports rclpy before it is needed

    return ros2_main(args.ros2_args)


def _add_parallel_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=int, default=5, metavar="N",
                   help="number of seeds per point (default: 5)")
    p.add_argument("--first-seed", type=int, default=0, metavar="S",
                   help="first seed (default: 0): seeds S … S+N−1")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario field for every run (repeatable)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--workers", type=int, default=None, metavar="W",
                       help="local worker processes (default: all cores; 1: no pool)")
    group.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on an existing Dask distributed cluster, e.g. "
                            "tcp://127.0.0.1:8786 (needs the 'sweep' extra)")


_QUIET, _VERBOSE = ("-q", "--quiet"), ("-v", "--verbose")


def _add_verbosity(p: argparse.ArgumentParser, default: object) -> None:
    """``-q`` / ``-v`` on the main parser (``default`` None) and on every command (``default``
    SUPPRESS, so that ``cdpr-follow -q run`` and ``cdpr-follow run -q`` both work)."""
    group = p.add_mutually_exclusive_group()
    group.add_argument(*_QUIET, dest="verbosity", action="store_const", const="quiet",
                       default=default,
                       help="print only the results, warnings and errors (no progress, no "
                            "notes)")
    group.add_argument(*_VERBOSE, dest="verbosity", action="store_const", const="verbose",
                       default=default,
                       help="also print debug lines (scenario, run budget, directories)")


def _add_run_parser(sub: Any) -> None:
    """The ``run`` subcommand."""
    run = sub.add_parser("run", help="run a scenario and write its log, metrics, figures, report",
                         description="Run a scenario (default: the paper's experiment) and write "
                                     "log.csv, events.csv (the controller's fault events), "
                                     "metrics.json, scenario.json (the scenario as run), "
                                     "surface_points.ply (the surface the sensors measured), "
                                     "figures (PNG), report.html/.md and, with the foxglove "
                                     "extra, run.mcap and foxglove_layout.json. Faults to rehearse go in "
                                     "the scenario, e.g. --set 'faults=[{kind=\"no_echo\","
                                     "sensor=2,start=12,duration=3}]' (docs/faults.md). "
                                     "Exit status: 0 when the run finished (whatever its "
                                     "outcome checks, unless --check), 1 with --check when an "
                                     "outcome check failed, 2 for a bad scenario or option, "
                                     "128 + N when stopped by signal N.")
    run.add_argument("scenario", nargs="?", default="acrobot",
                     help="built-in scenario name or path to a TOML file (default: acrobot)")
    run.add_argument("--out", required=True, type=_out_dir, metavar="DIR",
                     help="output directory")
    run.add_argument("--seed", type=int, default=None, help="override simulation.seed")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario field by its dotted path, e.g. "
                          "--set task.gain_ratio=0.5 (repeatable)")
    run.add_argument("--force", action="store_true",
                     help="overwrite an output directory that already holds a run")
    run.add_argument("--allow-large", action="store_true",
                     help="lift the run limits (control ticks, samples, pre-flight waypoints, "
                          "log size; docs/scenario.md) for a run that really needs more")
    run.add_argument("--no-figures", action="store_true",
                     help="skip the figures and the report (the log, metrics, events, surface points "
                          "and run.mcap are still written)")
    run.add_argument("--check", action="store_true",
                     help="exit with status 1 when an outcome check fails (after writing "
                          "every file; metrics.json's \"passed\" says the same), so that "
                          "scripts can gate on the run; the wall time is not a check")
    run.add_argument("--video", nargs="?", const="run.gif", default=None, metavar="FILE",
                     help="render the run with MuJoCo's offscreen renderer (EGL or OSMesa "
                          "without a screen) to FILE in the output directory, .gif or .mp4 "
                          "(default run.gif); needs the mujoco extra")
    run.add_argument("--live", action="store_true",
                     help="serve the run on a local Foxglove WebSocket (127.0.0.1 only) while "
                          "it simulates, paced to real time; needs the foxglove extra")
    run.add_argument("--live-port", type=int, default=8765, metavar="PORT",
                     help="port of the live server (default 8765, Foxglove's; 0: any free)")
    run.add_argument("--live-speed", type=float, default=1.0, metavar="X",
                     help="live pacing: simulated seconds per second (default 1)")
    run.set_defaults(func=_cmd_run)


def _add_replay_parser(sub: Any) -> None:
    """The ``replay`` subcommand."""
    rp = sub.add_parser("replay", help="feed a log's measurements through a controller",
                        description="Feed the measurements recorded in a log (a run's log.csv "
                                    "or directory, or a robot's CSV in the format of "
                                    "docs/replay.md) through the controller with the "
                                    "scenario's settings and the --set overrides; write "
                                    "commands.csv, events.csv (the controller's fault "
                                    "events), figures against the recorded commands, "
                                    "replay.html/.md and replay.json.")
    rp.add_argument("log", metavar="LOG", help="log CSV, or a run directory holding log.csv")
    rp.add_argument("--out", required=True, type=_out_dir, metavar="DIR",
                     help="output directory")
    rp.add_argument("--scenario", default=None, metavar="SCENARIO",
                    help="built-in scenario or TOML file giving the robot and the settings "
                         "(default: the run's scenario.json beside the log, else acrobot)")
    rp.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a scenario field, e.g. --set task.gain_ratio=0.5 "
                         "(repeatable)")
    rp.add_argument("--hold", action="store_true",
                    help="hold missing (empty or NaN) measurements from earlier rows")
    rp.add_argument("--allow-large", action="store_true",
                    help="lift the tick limit for a --period that needs more ticks")
    rp.add_argument("--period", type=float, default=None, metavar="DT",
                    help="resample the rows to controller ticks every DT seconds (implies "
                         "--hold)")
    rp.add_argument("--start-tag", default=None, metavar="X,Y,Z,QW,QX,QY,QZ",
                    help="pose of the start tag in F_w, for a log without meas_start_* columns")
    rp.add_argument("--target-tag", default=None, metavar="X,Y,Z,QW,QX,QY,QZ",
                    help="pose of the target tag in F_w, for a log without meas_target_*")
    rp.add_argument("--force", action="store_true",
                    help="overwrite an output directory that already holds a replay")
    rp.add_argument("--no-figures", action="store_true",
                    help="write commands.csv, events.csv and replay.json only")
    rp.set_defaults(func=_cmd_replay)


def _add_scenarios_parser(sub: Any) -> None:
    """The ``scenarios`` subcommand."""
    sc = sub.add_parser("scenarios", help="list the built-in scenarios",
                        description="List the built-in scenarios.")
    sc.add_argument("--doc", action="store_true",
                    help="print the reference of every scenario field (Markdown)")
    sc.set_defaults(func=_cmd_scenarios)


def _add_robots_parser(sub: Any) -> None:
    """The ``robots`` subcommand."""
    rb = sub.add_parser("robots", help="list the built-in robots (presets), their size and source",
                        description="List the robot presets a scenario's robot.preset can name, "
                                    "with their size (cables, frame extent, platform box, "
                                    "tension limits) and the source of their numbers.")
    rb.set_defaults(func=_cmd_robots)


def _add_compare_parser(sub: Any) -> None:
    """The ``compare`` subcommand."""
    cmp_ = sub.add_parser("compare", help="run several fusion laws on the same scenario and seeds",
                          description="Run the --laws on the same scenario and seeds; write "
                                      "comparison.csv (one row per law and seed), summary.md "
                                      "(median and spread per law), comparison.png and "
                                      "summary_task.law.png. Resumes "
                                      "an interrupted comparison in the same directory.")
    cmp_.add_argument("scenario", nargs="?", default="acrobot",
                      help="built-in scenario name or path to a TOML file (default: acrobot)")
    cmp_.add_argument("--laws", default=None,
                      help="comma-separated laws; the first is the reference of the ratios "
                           "(default: every law of the registry "
                           "cdprfollow.control.fusion.LAWS, in its order)")
    cmp_.add_argument("--out", required=True, type=_out_dir, metavar="DIR",
                     help="output directory")
    cmp_.add_argument("--no-figures", action="store_true", help="skip comparison.png and summary_task.law.png")
    _add_parallel_options(cmp_)
    cmp_.set_defaults(func=_cmd_compare)


def _add_sweep_parser(sub: Any) -> None:
    """The ``sweep`` subcommand."""
    sw = sub.add_parser("sweep", help="Monte Carlo over a grid of overrides and seeds",
                        description="Run the Cartesian product of the --grid values and the "
                                    "seeds; append one row per run to DIR/results.csv, then write "
                                    "summary.md (median and 5-95 % band per grid point) and "
                                    "one summary_<key>.png per grid key. Rerun the same "
                                    "command to resume: finished runs are skipped; sweep.json "
                                    "remembers the scenario and the grid, and another one in "
                                    "the same DIR is refused.")
    sw.add_argument("scenario", nargs="?", default="acrobot",
                    help="built-in scenario name or path to a TOML file (default: acrobot)")
    sw.add_argument("--grid", action="append", metavar="KEY=V1,V2,...",
                    help="a scenario field and its values, e.g. camera.error_scale=0.5,1,2 "
                         "(repeatable: the grid is the product)")
    sw.add_argument("--out", required=True, type=_out_dir, metavar="DIR",
                     help="output directory")
    sw.add_argument("--retry-failed", action="store_true",
                    help="run again the points recorded as errors")
    _add_parallel_options(sw)
    sw.set_defaults(func=_cmd_sweep)


def _add_camera_accuracy_parser(sub: Any) -> None:
    """The ``camera-accuracy`` subcommand."""
    ca = sub.add_parser("camera-accuracy",
                        help="tag pose errors of the camera models against distance and angle",
                        description="Measure the tag pose errors (bias and spread per camera "
                                    "axis, rotation) of the statistical and/or rendered camera "
                                    "over distances and viewing angles, with calibration errors "
                                    "drawn per seed; writes camera_accuracy.csv and .png.")
    ca.add_argument("scenario", nargs="?", default="acrobot",
                    help="built-in scenario name or path to a TOML file whose camera "
                         "intrinsics and errors are used (default: acrobot)")
    ca.add_argument("--out", required=True, type=_out_dir, metavar="DIR",
                     help="output directory")
    ca.add_argument("--models", default="statistical,rendered",
                    help="comma-separated: statistical, rendered (default both)")
    ca.add_argument("--distances", default="1.0,1.25,1.5", metavar="D1,D2,...",
                    help="comma-separated tag distances (m; default 1.0,1.25,1.5)")
    ca.add_argument("--angles", default="0,30,60", metavar="A1,A2,...",
                    help="comma-separated viewing angles (deg; default 0,30,60)")
    ca.add_argument("--seeds", type=int, default=8, metavar="N",
                    help="calibration draws (default 8)")
    ca.add_argument("--frames", type=int, default=4, metavar="N",
                    help="frames per draw and point (default 4)")
    ca.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a scenario field, e.g. --set camera.error_scale=2 "
                         "(repeatable)")
    ca.set_defaults(func=_cmd_camera_accuracy)


def _add_study_parser(sub: Any) -> None:
    """The ``study`` subcommand."""
    from cdprfollow.study.studies import STUDY_NAMES

    st = sub.add_parser("study", help="regenerate a study of docs/studies.md (tables, figures)",
                        description="Run a study's sweeps (parallel, resumable) and write "
                                    "DIR/NAME/tables.md (each table stamped with its seeds, "
                                    "command and commit), DIR/NAME/data.csv (the per-run "
                                    "numbers) and its figures. 'all' runs every study.")
    st.add_argument("name", choices=[*STUDY_NAMES, "all"], help="the study, or all")
    st.add_argument("--out", required=True, type=_out_dir, metavar="DIR",
                    help="output directory (each study writes DIR/NAME/)")
    st.add_argument("--seeds", type=int, default=None, metavar="N",
                    help="seeds 0 … N−1 (default: the study's documented number; 2 with "
                         "--quick)")
    st.add_argument("--quick", action="store_true",
                    help="a subset of each grid on 2 seeds, into DIR/NAME/quick (what the "
                         "tests check against the committed data)")
    st.add_argument("--workers", type=int, default=None, metavar="W",
                    help="local worker processes (default: all cores; 1: no pool)")
    st.add_argument("--publish", default=None, metavar="DOCS",
                    help="write the tables between their markers in DOCS/*.md and the README "
                         "beside DOCS, the figures into DOCS/studies/, the data into "
                         "DOCS/studies/data/")
    st.set_defaults(func=_cmd_study)


def _add_ros2_parser(sub: Any) -> None:
    """The ``ros2`` subcommand."""
    r2 = sub.add_parser("ros2", add_help=False,
                        help="run the ROS 2 controller node or simulated robot node (extra "
                             "ros2; see docs/ros2.md)",
                        description="cdpr-follow ros2 {controller,sim,lifecycle} ... "
                                    "[--ros-args ...]")
    r2.add_argument("ros2_args", nargs=argparse.REMAINDER)
    r2.set_defaults(func=_cmd_ros2)


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from cdprfollow.study.calibrate import run_calibration
    from cdprfollow.study.scenario import load_scenario

    s = load_scenario(args.scenario, args.set or (), seed=args.seed)
    log.info("calibrating %s on the simulated robot of %s, seed %d ...", args.routine, s.name,
             s.simulation.seed)
    _, lines = run_calibration(s, args.routine, args.out, gauge_height=args.gauge_height,
                               reference_height=args.reference_height, samples=args.samples,
                               fit_axis_tilt=args.axis_tilt)
    for line in lines:
        print(line)
    print(f"calibration file: {args.out} (point calibration.file of a scenario to it)")
    return 0


def _add_calibrate_parser(sub: Any) -> None:
    """The ``calibrate`` subcommand (docs/calibration.md)."""
    cal = sub.add_parser("calibrate", help="calibrate the distance sensors, the platform tag's "
                                           "mounting or the camera's world; write a file",
                         description="Run a calibration sequence on the simulated robot of a "
                                     "scenario (its seed draws the robot that is calibrated), "
                                     "fit it by "
                                     "least squares and write (or update) the calibration file "
                                     "a scenario points to with calibration.file "
                                     "(docs/calibration.md).")
    cal.add_argument("routine", choices=("sensors", "tag-mount", "camera"),
                     help="sensors: offsets (and beam tilts) over a flat reference; tag-mount: "
                          "the platform tag's mounting; camera: the camera's world (the "
                          "reference tag's pose)")
    cal.add_argument("scenario", nargs="?", default="acrobot",
                     help="built-in scenario name or path to a TOML file (default: acrobot)")
    cal.add_argument("--out", required=True, type=Path, metavar="FILE",
                     help="calibration file (JSON) to write, in a folder that exists; an existing "
                          "file keeps its other blocks")
    cal.add_argument("--gauge-height", type=float, default=None, metavar="H",
                     help="sensors: a level gauge plane of height H (m) under the sensors, its "
                          "height known to the fit (default: the scenario's floor, height "
                          "unknown)")
    cal.add_argument("--reference-height", type=float, default=None, metavar="H",
                     help="sensors: the plane's known height (m) given to the fit (default: "
                          "the gauge's; none over the floor: the common offset is then not "
                          "identifiable)")
    cal.add_argument("--axis-tilt", action="store_true",
                     help="sensors: also estimate each beam's tilt (identifiable for a laser)")
    cal.add_argument("--samples", type=int, default=10, metavar="N",
                     help="readings or frames averaged per pose (default 10)")
    cal.add_argument("--seed", type=int, default=None, help="override simulation.seed")
    cal.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario field (repeatable)")
    cal.set_defaults(func=_cmd_calibrate)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    parser = argparse.ArgumentParser(
        prog="cdpr-follow",
        description="Constant distance and orientation following of an unknown surface with a "
                    "cable-driven parallel robot (Rousseau et al., ICRA 2023): simulate, run and "
                    "study the GPM controller.",
        epilog="Results go to stdout; progress and notes to stderr (-q: none, -v: also debug "
               "lines); an error is one line 'cdpr-follow: error: …' on stderr, exit status 2.")
    parser.add_argument("--version", action="version", version=f"cdpr-follow {__version__}")
    _add_verbosity(parser, None)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_run_parser(sub)
    _add_replay_parser(sub)
    _add_scenarios_parser(sub)
    _add_robots_parser(sub)
    _add_compare_parser(sub)
    _add_sweep_parser(sub)
    _add_camera_accuracy_parser(sub)
    _add_study_parser(sub)
    _add_ros2_parser(sub)
    _add_calibrate_parser(sub)
    for name, command in sub.choices.items():
        if name != "ros2":
            _add_verbosity(command, argparse.SUPPRESS)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``cdpr-follow`` console script."""
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    i = 0
    while i < len(argv) and argv[i] in (*_QUIET, *_VERBOSE):
        i += 1
    if argv[i:i + 1] == ["ros2"]:  # its own parser (cdprfollow.ros2.cli); --ros-args go to ROS
        args = parser.parse_args(argv[:i])  # the -q / -v before it
        args = argparse.Namespace(command="ros2", func=_cmd_ros2, ros2_args=argv[i + 1:],
                                  verbosity=args.verbosity)
    else:
        args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_usage(sys.stderr)
        print(f"cdpr-follow: error: expected a command ({', '.join(_COMMANDS)}); see "
              f"cdpr-follow --help", file=sys.stderr)
        return EXIT_USAGE
    with logging_to_stderr(args.verbosity):
        return _dispatch(args)


_COMMANDS = ("run", "replay", "scenarios", "robots", "compare", "sweep", "camera-accuracy",
             "calibrate", "study", "ros2")


def _dispatch(args: argparse.Namespace) -> int:
    """Run a parsed command; every error of the project becomes one line on stderr."""
    try:
        code = int(args.func(args))
        sys.stdout.flush()  # a reader that went away shows here, not at the interpreter's exit
        return code
    except RunInterrupted as exc:
        print(f"cdpr-follow: {exc}; the log written so far and a metrics.json marked "
              f"\"interrupted\" are kept", file=sys.stderr)
        return 128 + exc.signal_number
    except CdprFollowError as exc:
        print(f"cdpr-follow: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("cdpr-follow: interrupted (the log written so far is kept)", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # stdout's reader went away (``cdpr-follow run … | head``): stop quietly, as a
        # shell tool does; what is left to print goes nowhere (no traceback at exit).
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return 128 + signal.SIGPIPE


if __name__ == "__main__":
    sys.exit(main())

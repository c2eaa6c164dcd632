"""End-to-end fuzzing of the ``cdpr-follow`` command line, in process.

Every bad input is answered by exit status 2 and one line ``cdpr-follow: error: …`` (or an
argparse usage error), never a traceback, a hang or a silent success. A committed table of
cases covers every command and every class of bad input (values, types, NaN/inf, extremes,
empty strings, nested structures, unknown keys, damaged/missing files, unusable output paths,
run limits); hypothesis then draws ``--set KEY=VALUE`` overrides from the scenario schema and
random command lines for each command.

Runs are kept short (``simulation.duration=1``, ``trajectory.start_time=0.5``,
``--no-figures``) so that the whole file costs well under a minute.
"""

from __future__ import annotations

import dataclasses
import json
import re
import signal
import typing
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cdprfollow import cli

SHORT = ("--set", "simulation.duration=1", "--set", "trajectory.start_time=0.5")
"""Overrides of a 1 s run (settling only): every run of this file is short."""
RUN = ("--no-figures", *SHORT)
"""Options of a cheap ``run``."""
SWEEP = ("--seeds", "1", "--workers", "1", *SHORT)
"""Options of a cheap ``sweep`` or ``compare`` (one seed, no process pool)."""
CAMERA = ("--models", "statistical", "--seeds", "1", "--frames", "1", "--distances", "1",
          "--angles", "0")
"""Options of a cheap ``camera-accuracy``."""

ERROR, OK, CHECK, USAGE = "error", "ok", "check", "usage"
"""Expected outcomes: exit 2 with one ``cdpr-follow: error:`` line; exit 0; exit 1 (``run
--check``); an argparse usage error (SystemExit 2)."""

HANG_SECONDS = 60
"""A case still running after this long is a hang."""

_ARGPARSE_ERROR = re.compile(r"^cdpr-follow( [a-z0-9-]+)*: error: ")
_SUSPECT = ("Traceback", "Warning:", "warnings.warn", "[[")


class _Hang(BaseException):
    """Raised by the alarm of a case that runs too long."""


def _alarm(signum, frame):  # noqa: ANN001 - a signal handler
    raise _Hang()


def invoke(argv: list[str], capsys) -> tuple[str, int | None, str]:
    """Run ``cli.main(argv)`` in process; return ``(outcome, exit code, stderr)``.

    The outcome is one of ``ok``, ``check``, ``error``, ``usage`` (as expected by the table)
    or ``traceback`` (an exception escaped ``main``, or stderr shows one, a warning, or an
    error that is not one last line), ``hang``, ``bad-exit`` (any other status).
    """
    capsys.readouterr()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(HANG_SECONDS)
    code: int | None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                code = cli.main(argv)
                usage = False
            except SystemExit as exc:  # argparse: usage errors (2), --help / --version (0)
                code = exc.code if isinstance(exc.code, int) else 2
                usage = True
            finally:
                signal.alarm(0)
    except _Hang:
        return "hang", None, capsys.readouterr().err
    except Exception as exc:  # noqa: BLE001 - this is what the fuzzing looks for
        err = capsys.readouterr().err
        return "traceback", None, f"{err}{type(exc).__name__}: {exc}"
    finally:
        signal.signal(signal.SIGALRM, previous)
    err = capsys.readouterr().err
    if caught:  # a warning reaches the user before (or instead of) a clean answer
        return "traceback", code, err + "".join(f"{w.category.__name__}: {w.message}\n"
                                               for w in caught)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if any(s in ln for ln in lines if not ln.startswith("cdpr-follow") for s in _SUSPECT):
        return "traceback", code, err
    if usage:
        if code == 0:
            return OK, code, err
        if code == 2 and lines and _ARGPARSE_ERROR.match(lines[-1]):
            return USAGE, code, err
        return "bad-exit", code, err
    if code == 2:
        errors = [ln for ln in lines if ln.startswith("cdpr-follow:")]
        if lines and lines[-1].startswith("cdpr-follow: error: ") and len(errors) == 1:
            return ERROR, code, err
        return "traceback", code, err
    return {0: OK, 1: CHECK}.get(code, "bad-exit"), code, err


# --------------------------------------------------------------------------------------------
# Files the cases point at (placeholders @name@ in the table).


def _log_with(header_edit, rows_edit=lambda rows: rows) -> typing.Callable[[str], str]:
    def edit(text: str) -> str:
        lines = text.splitlines()
        return "\n".join([header_edit(lines[0]), *rows_edit(lines[1:])]) + "\n"
    return edit


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, str]:
    """Paths of the table's placeholders, made once: a good run, damaged copies of its log,
    damaged scenario files and sweep directories, unusable output paths."""
    root = tmp_path_factory.mktemp("fuzz")
    good = root / "good"
    assert cli.main(["-q", "run", "--out", str(good), *RUN]) == 0
    log = (good / "log.csv").read_text(encoding="utf-8")
    f: dict[str, Path] = {"run": good, "log": good / "log.csv"}

    def write(name: str, data: str | bytes) -> None:
        p = root / name
        if isinstance(data, bytes):
            p.write_bytes(data)
        else:
            p.write_text(data, encoding="utf-8")
        f[name.replace(".", "_")] = p

    binary = bytes(range(256)) * 8
    write("binary.csv", binary)
    write("binary.toml", binary)
    write("empty.csv", "")
    write("empty.toml", "")
    write("header.csv", log.splitlines()[0] + "\n")
    write("truncated.csv", log[: len(log) * 2 // 3])
    write("truncated.toml", '[robot]\nmass = \n[sensors\n')
    write("unknown_key.toml", "[robot]\nmasss = 5.0\n")
    write("wrong_type.toml", '[robot]\nmass = "heavy"\n')
    write("nested.toml", "x = " + "[" * 300 + "]" * 300 + "\n")
    write("nonutf8.toml", b'name = "caf\xe9"\n')
    write("nan.toml", "[task]\ndesired_distance = nan\n")
    header = log.splitlines()[0]
    write("dup.csv", _log_with(lambda h: h + ",t", lambda rows: [r + ",0" for r in rows])(log))
    write("big_field.csv", header + "\n" + "1" * 200_000 + "\n")
    write("nan_t.csv", _log_with(lambda h: h, lambda rows: [
        "nan" + r[r.index(","):] for r in rows])(log))
    write("text_cells.csv", _log_with(lambda h: h, lambda rows: [
        r.split(",", 1)[0] + ",abc," + r.split(",", 2)[2] for r in rows])(log))
    write("not_csv.csv", "hello world\n\x00\x01\n")
    d = root / "a_dir"
    d.mkdir()
    f["dir"] = d
    dtoml = root / "dir.toml"
    dtoml.mkdir()
    f["dir_toml"] = dtoml
    f["missing"] = root / "missing"
    f["missing_toml"] = root / "missing.toml"
    write("plain_file", "not a directory\n")
    f["under_file"] = f["plain_file"] / "sub"
    f["unwritable"] = Path("/proc/cdprfollow-fuzz-out")  # refused even to root
    f["unreadable"] = Path("/proc/self/mem")  # reading it fails with EIO, even for root
    for name, content in (("null", "null"), ("list", "[1, 2]"), ("broken", '{"name": '),
                          ("unknown", '{"robot": {"masss": 1}}')):
        r = root / f"run_{name}"
        r.mkdir()
        (r / "log.csv").write_text(log, encoding="utf-8")
        (r / "scenario.json").write_text(content, encoding="utf-8")
        f[f"run_{name}"] = r
    for name, meta, results in (("bad_meta", "{not json", None),
                                ("null_meta", "null", None),
                                ("bad_results", None, bytes(range(256))),
                                ("results_only", None, "run_id,status\nx,ok\n"),
                                ("compare", None, bytes(range(256)))):
        s = root / f"sweep_{name}"
        s.mkdir()
        if meta is not None:
            (s / "sweep.json").write_text(meta, encoding="utf-8")
        if results is not None:
            p = s / ("comparison.csv" if name == "compare" else "results.csv")
            p.write_bytes(results) if isinstance(results, bytes) else p.write_text(
                results, encoding="utf-8")
        f[f"sweep_{name}"] = s
    f["compare_bad_results"] = f.pop("sweep_compare")
    f["tmp"] = root
    return {k: str(v) for k, v in f.items()}


def _expand(argv: typing.Sequence[str], files: dict[str, str], out: Path) -> list[str]:
    result = []
    for a in argv:
        a = a.replace("@out@", str(out))
        for k, v in files.items():
            a = a.replace(f"@{k}@", v)
        result.append(a)
    return result


def xfail(reason: str, *argv: str, expected: str = ERROR):
    """A table row that fails today for a reason outside this file's code (kept visible)."""
    return pytest.param(list(argv), expected, marks=pytest.mark.xfail(strict=True,
                                                                        reason=reason))


def row(expected: str, *argv: str):
    return pytest.param(list(argv), expected)


O = ("--out", "@out@")

TABLE = [
    # ---- global
    row(ERROR),
    row(USAGE, "bogus"),
    row(OK, "--version"),
    row(OK, "--help"),
    row(USAGE, "-q", "-v", "scenarios"),
    row(USAGE, "--quiet=3", "scenarios"),
    # ---- scenarios
    row(OK, "scenarios"),
    row(OK, "scenarios", "--doc"),
    row(OK, "-q", "scenarios"),
    row(USAGE, "scenarios", "extra"),
    row(USAGE, "scenarios", "--doc=yes"),
    # ---- run: the good cases
    row(OK, "run", *O, *RUN),
    row(CHECK, "run", *O, *RUN, "--check"),
    row(OK, "run", "@empty_toml@", *O, *RUN),
    row(OK, "run", *O, *RUN, "--seed", "99999999999999999999"),
    # ---- run: argparse
    row(USAGE, "run"),
    row(USAGE, "run", "--out", ""),
    row(USAGE, "run", "--out", "   "),
    row(USAGE, "run", *O, "--seed", "1.5"),
    row(USAGE, "run", *O, "--seed", "nan"),
    row(USAGE, "run", *O, "--live-port", "abc"),
    row(USAGE, "run", *O, "--live-speed", "fast"),
    row(USAGE, "run", *O, "a", "b"),
    row(USAGE, "run", *O, "--set"),
    # ---- run: seed
    row(ERROR, "run", *O, *RUN, "--seed", "-1"),
    # ---- run: --set syntax and keys
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio"),
    row(ERROR, "run", *O, *RUN, "--set", "=1"),
    row(ERROR, "run", *O, *RUN, "--set", ""),
    row(ERROR, "run", *O, *RUN, "--set", "task..gain_ratio=1"),
    row(ERROR, "run", *O, *RUN, "--set", "task.=1"),
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratioo=1"),
    row(ERROR, "run", *O, *RUN, "--set", "taskk.gain_ratio=1"),
    row(ERROR, "run", *O, *RUN, "--set", "task=1"),
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio.x=1"),
    row(ERROR, "run", *O, *RUN, "--set", "name.x=1"),
    row(ERROR, "run", *O, *RUN, "--set", "faults.kind=no_echo"),
    # ---- run: wrong types
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio=abc"),
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio="),
    row(ERROR, "run", *O, *RUN, "--set", 'task.gain_ratio=""'),
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio=[1,2]"),
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio={a=1}"),
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio=true"),
    row(ERROR, "run", *O, *RUN, "--set", "task.feedforward=1"),
    row(ERROR, "run", *O, *RUN, "--set", "task.feedforward=yes"),
    row(ERROR, "run", *O, *RUN, "--set", "simulation.seed=1.5"),
    row(ERROR, "run", *O, *RUN, "--set", "simulation.seed=true"),
    row(ERROR, "run", *O, *RUN, "--set", "name=[1]"),
    row(ERROR, "run", *O, *RUN, "--set", "initial.position=1"),
    row(ERROR, "run", *O, *RUN, "--set", "initial.position=[a,b,c]"),
    row(ERROR, "run", *O, *RUN, "--set", 'initial.position=["a","b","c"]'),
    row(ERROR, "run", *O, *RUN, "--set", "initial.position=[[0.6],[0.37],[0.25]]"),
    row(ERROR, "run", *O, *RUN, "--set", "initial.position=[0.6,0.37]"),
    row(ERROR, "run", *O, *RUN, "--set", "initial.position=[]"),
    row(ERROR, "run", *O, *RUN, "--set", "sensors.positions=[]"),
    row(ERROR, "run", *O, *RUN, "--set", "sensors.positions=[[0,0,0],[0,0,0],[0,0,0]]"),
    row(ERROR, "run", *O, *RUN, "--set", "sensors.positions=[[0,0],[1,0],[0,1]]"),
    row(ERROR, "run", *O, *RUN, "--set", "sensors.positions=[1,2,3]"),
    row(ERROR, "run", *O, *RUN, "--set", "tags.reference.xy=[0.3]"),
    row(ERROR, "run", *O, *RUN, "--set", "tags.start=1"),
    row(OK, "run", *O, *RUN, "--set", "robot={}"),  # an empty table: the defaults
    # ---- run: choices
    row(ERROR, "run", *O, *RUN, "--set", "plant.model=bogus"),
    row(ERROR, "run", *O, *RUN, "--set", "task.law=bogus"),
    row(ERROR, "run", *O, *RUN, "--set", "robot.preset=bogus"),
    row(ERROR, "run", *O, *RUN, "--set", 'robot.preset=""'),
    row(ERROR, "run", *O, *RUN, "--set", "camera.model=pinhole"),
    row(ERROR, "run", *O, *RUN, "--set", "surface.kind=sphere"),
    # ---- run: NaN, inf, extremes
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio=nan"),
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio=inf"),
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio=-inf"),
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio=-1"),
    row(ERROR, "run", *O, *RUN, "--set", "task.gain_ratio=1e308"),
    row(ERROR, "run", *O, *RUN, "--set", "task.desired_distance=nan"),
    row(ERROR, "run", *O, *RUN, "--set", "task.desired_distance=0"),
    row(ERROR, "run", *O, *RUN, "--set", "task.desired_distance=1e-300"),
    row(ERROR, "run", *O, *RUN, "--set", "robot.mass=0"),
    row(ERROR, "run", *O, *RUN, "--set", "robot.mass=-5"),
    row(ERROR, "run", *O, *RUN, "--set", "robot.mass=1e300"),
    row(ERROR, "run", *O, *RUN, "--set", "robot.tension_max=1"),
    row(ERROR, "run", *O, *RUN, "--set", "control.period=0"),
    row(ERROR, "run", *O, *RUN, "--set", "control.period=nan"),
    row(ERROR, "run", *O, *RUN, "--set", "control.period=inf"),
    row(ERROR, "run", *O, *RUN, "--set", "simulation.duration=nan"),
    row(ERROR, "run", *O, *RUN, "--set", "simulation.duration=-1"),
    row(ERROR, "run", *O, *RUN, "--set", "simulation.seed=-1"),
    row(OK, "run", *O, *RUN, "--set", "simulation.seed=" + "9" * 400),  # SeedSequence takes it
    row(ERROR, "run", *O, *RUN, "--set", "initial.position=[nan,0.37,0.25]"),
    row(ERROR, "run", *O, *RUN, "--set", "initial.position=[0.6,0.37,-1e300]"),
    row(ERROR, "run", *O, *RUN, "--set", "tags.start.xy=[1e300,0.3]"),
    row(ERROR, "run", *O, *RUN, "--set", "camera.position=[1e5,0,1]"),
    row(ERROR, "run", *O, *RUN, "--set", "camera.look_at=[-0.3,-0.6,0.85]"),
    row(ERROR, "run", *O, *RUN, "--set", "sensors.min_range=0.5"),
    row(ERROR, "run", *O, *RUN, "--set", "sensors.latency=inf"),
    # ---- run: nested structures
    row(ERROR, "run", *O, *RUN, "--set", "initial.position=" + "[" * 50 + "1" + "]" * 50),
    row(ERROR, "run", *O, *RUN, "--set", "initial.position=" + "[" * 5000 + "1" + "]" * 5000),
    row(ERROR, "run", *O, *RUN, "--set", "x=" + "{a=" * 30 + "1" + "}" * 30),
    # ---- run: faults
    row(ERROR, "run", *O, *RUN, "--set", 'faults=[{kind="bogus"}]'),
    row(ERROR, "run", *O, *RUN, "--set", 'faults=[{kind="no_echo", sensor=9}]'),
    row(ERROR, "run", *O, *RUN, "--set", 'faults=[{kind="no_echo", sensor=0}]'),
    row(ERROR, "run", *O, *RUN, "--set", 'faults=[{kind="no_echo", extra=1}]'),
    row(ERROR, "run", *O, *RUN, "--set", 'faults=[{kind="no_echo", start=5}]'),
    row(ERROR, "run", *O, *RUN, "--set", 'faults=[{kind="no_echo", start=nan}]'),
    row(ERROR, "run", *O, *RUN, "--set", 'faults=[{kind="spike", value=0}]'),
    row(ERROR, "run", *O, *RUN, "--set", 'faults=[{kind="camera_delay", value=-1}]'),
    row(ERROR, "run", *O, *RUN, "--set", "faults=[1]"),
    row(ERROR, "run", *O, *RUN, "--set", "faults={kind=1}"),
    row(ERROR, "run", *O, *RUN, "--set", "faults=[[]]"),
    row(OK, "run", *O, *RUN, "--set", 'faults=[{kind="no_echo", sensor=2, start=0.2}]'),
    # ---- run: limits
    row(ERROR, "run", *O, *RUN, "--set", "simulation.duration=1e9"),
    row(ERROR, "run", *O, *RUN, "--set", "control.period=1e-7"),
    row(ERROR, "run", *O, *RUN, "--set", "sensors.period=1e-9"),
    row(ERROR, "run", *O, *RUN, "--set", "camera.period=1e-9"),
    row(ERROR, "run", *O, *RUN, "--set", "safety.preflight_spacing=1e-9"),
    row(OK, "run", *O, *RUN, "--set", "plant.physics_period=1e-12"),  # unused by elastic
    row(ERROR, "run", *O, *RUN, "--set", "plant.model=mujoco",
        "--set", "plant.physics_period=1e-12"),
    # ---- run: scenario files
    row(ERROR, "run", "@binary_toml@", *O, *RUN),
    row(ERROR, "run", "@truncated_toml@", *O, *RUN),
    row(ERROR, "run", "@unknown_key_toml@", *O, *RUN),
    row(ERROR, "run", "@wrong_type_toml@", *O, *RUN),
    row(ERROR, "run", "@nested_toml@", *O, *RUN),
    row(ERROR, "run", "@nonutf8_toml@", *O, *RUN),
    row(ERROR, "run", "@nan_toml@", *O, *RUN),
    row(ERROR, "run", "@dir_toml@", *O, *RUN),
    row(ERROR, "run", "@dir@", *O, *RUN),
    row(ERROR, "run", "@missing_toml@", *O, *RUN),
    row(ERROR, "run", "@missing@", *O, *RUN),
    row(ERROR, "run", "@unreadable@", *O, *RUN),
    row(ERROR, "run", "", *O, *RUN),
    row(ERROR, "run", "bogus_scenario", *O, *RUN),
    # ---- run: output paths
    row(ERROR, "run", "--out", "@plain_file@", *RUN),
    row(ERROR, "run", "--out", "@under_file@", *RUN),
    row(ERROR, "run", "--out", "@unwritable@", *RUN),
    row(ERROR, "run", "--out", "@run@", *RUN),
    row(ERROR, "run", *O, *RUN, "--video", "run.txt"),
    row(ERROR, "run", *O, *RUN, "--live", "--live-port", "-1"),
    row(ERROR, "run", *O, *RUN, "--live", "--live-port", "70000"),
    row(ERROR, "run", *O, *RUN, "--live", "--live-speed", "0"),
    row(ERROR, "run", *O, *RUN, "--live", "--live-speed", "nan"),
    row(ERROR, "run", *O, *RUN, "--live", "--live-speed", "-1"),
    # ---- replay
    row(OK, "replay", "@run@", *O, "--no-figures"),
    row(OK, "replay", "@log@", *O, "--no-figures", "--hold", "--period", "0.2"),
    row(USAGE, "replay", "@run@"),
    row(USAGE, "replay", *O),
    row(USAGE, "replay", "@run@", *O, "--period", "abc"),
    row(ERROR, "replay", "@run@", *O, "--period", "0"),
    row(ERROR, "replay", "@run@", *O, "--period", "-1"),
    row(ERROR, "replay", "@run@", *O, "--period", "nan"),
    row(ERROR, "replay", "@run@", *O, "--period", "inf"),
    row(ERROR, "replay", "@run@", *O, "--period", "1e-9"),
    row(ERROR, "replay", "@run@", *O, "--period", "1e300"),
    row(ERROR, "replay", "@binary_csv@", *O),
    row(ERROR, "replay", "@empty_csv@", *O),
    row(ERROR, "replay", "@header_csv@", *O),
    row(OK, "replay", "@truncated_csv@", *O, "--no-figures"),  # the cut row is left out, noted
    row(ERROR, "replay", "@dup_csv@", *O),
    row(ERROR, "replay", "@big_field_csv@", *O),
    row(ERROR, "replay", "@nan_t_csv@", *O),
    row(ERROR, "replay", "@text_cells_csv@", *O),
    row(ERROR, "replay", "@not_csv_csv@", *O),
    row(ERROR, "replay", "@dir@", *O),
    row(ERROR, "replay", "@missing@", *O),
    row(ERROR, "replay", "@unreadable@", *O),
    row(ERROR, "replay", "", *O),
    row(ERROR, "replay", "@run_null@", *O),
    row(ERROR, "replay", "@run_list@", *O),
    row(ERROR, "replay", "@run_broken@", *O),
    row(ERROR, "replay", "@run_unknown@", *O),
    row(ERROR, "replay", "@run@", *O, "--scenario", "@binary_toml@"),
    row(ERROR, "replay", "@run@", *O, "--scenario", "bogus"),
    row(ERROR, "replay", "@run@", *O, "--set", "task.gain_ratio=nan"),
    row(ERROR, "replay", "@run@", *O, "--set", "nope"),
    row(ERROR, "replay", "@run@", *O, "--start-tag", "1,2,3"),
    row(ERROR, "replay", "@run@", *O, "--start-tag", ""),
    row(ERROR, "replay", "@run@", *O, "--start-tag", "0,0,0,0,0,0,0"),
    row(ERROR, "replay", "@run@", *O, "--target-tag", "nan,0,0,1,0,0,0"),
    row(ERROR, "replay", "@run@", *O, "--target-tag", "1e300,0,0,1,0,0,0"),
    row(ERROR, "replay", "@run@", *O, "--target-tag", "a,b,c,d,e,f,g"),
    row(ERROR, "replay", "@run@", "--out", "@plain_file@"),
    row(ERROR, "replay", "@run@", "--out", "@under_file@"),
    row(ERROR, "replay", "@run@", "--out", "@unwritable@"),
    # ---- sweep
    row(OK, "sweep", *O, *SWEEP, "--grid", "task.gain_ratio=0.5,1"),
    row(USAGE, "sweep", *O, "--seeds", "x"),
    row(USAGE, "sweep", *O, "--workers", "1.5"),
    row(USAGE, "sweep", *O, "--workers", "1", "--scheduler", "tcp://x:1"),
    row(ERROR, "sweep", *O, *SWEEP, "--seeds", "0"),
    row(ERROR, "sweep", *O, *SWEEP, "--seeds", "-3"),
    row(ERROR, "sweep", *O, *SWEEP, "--first-seed", "-1"),
    row(ERROR, "sweep", *O, *SWEEP, "--seeds", "100000000"),
    row(ERROR, "sweep", *O, *SHORT, "--seeds", "1", "--workers", "0"),
    row(ERROR, "sweep", *O, *SHORT, "--seeds", "1", "--workers", "-3"),
    row(ERROR, "sweep", *O, *SHORT, "--seeds", "1", "--scheduler", "garbage"),
    row(ERROR, "sweep", *O, *SHORT, "--seeds", "1", "--scheduler", ""),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "task.gain_ratio"),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "=1,2"),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "task.gain_ratio="),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "task.gain_ratio=1,,2"),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "task.gain_ratio=1,1"),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "task.gain_ratio=1", "--grid",
        "task.gain_ratio=2"),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "simulation.seed=1,2"),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "simulation.duration=1,2"),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "task.gain_ratioo=1,2"),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "task.gain_ratio=nan,abc"),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "initial.position=[[[1]]],[2]"),
    row(ERROR, "sweep", *O, *SWEEP, "--grid", "control.period=1e-9,1e-8"),
    row(ERROR, "sweep", *O, *SWEEP, "--set", "task.gain_ratio=-1"),
    row(ERROR, "sweep", "@binary_toml@", *O, *SWEEP),
    row(ERROR, "sweep", "@missing_toml@", *O, *SWEEP),
    row(ERROR, "sweep", "--out", "@sweep_bad_meta@", *SWEEP),
    row(ERROR, "sweep", "--out", "@sweep_null_meta@", *SWEEP),
    row(ERROR, "sweep", "--out", "@sweep_bad_results@", *SWEEP),
    row(ERROR, "sweep", "--out", "@sweep_results_only@", *SWEEP),
    row(ERROR, "sweep", "--out", "@plain_file@", *SWEEP),
    row(ERROR, "sweep", "--out", "@under_file@", *SWEEP),
    row(ERROR, "sweep", "--out", "@unwritable@", *SWEEP),
    row(ERROR, "sweep", "--out", "@run@", *SWEEP),
    # ---- compare
    row(OK, "compare", *O, *SWEEP, "--laws", "gpm,pbvs", "--no-figures"),
    row(USAGE, "compare", *O, "--first-seed", "a"),
    row(ERROR, "compare", *O, *SWEEP, "--laws", "bogus"),
    row(ERROR, "compare", *O, *SWEEP, "--laws", ""),
    row(ERROR, "compare", *O, *SWEEP, "--laws", ","),
    row(ERROR, "compare", *O, *SWEEP, "--laws", "gpm,gpm"),
    row(ERROR, "compare", *O, *SWEEP, "--seeds", "0"),
    row(ERROR, "compare", *O, *SHORT, "--seeds", "1", "--workers", "0"),
    row(ERROR, "compare", *O, *SHORT, "--seeds", "1", "--scheduler", "garbage"),
    row(ERROR, "compare", *O, *SWEEP, "--set", "task.law=gpm"),
    row(ERROR, "compare", *O, *SWEEP, "--set", "control.period=nan"),
    row(ERROR, "compare", "@nested_toml@", *O, *SWEEP),
    row(ERROR, "compare", "--out", "@plain_file@", *SWEEP),
    row(ERROR, "compare", "--out", "@unwritable@", *SWEEP),
    row(ERROR, "compare", "--out", "@compare_bad_results@", *SWEEP),
    # ---- camera-accuracy
    row(OK, "camera-accuracy", *O, *CAMERA),
    row(USAGE, "camera-accuracy", *O, "--seeds", "1.5"),
    row(USAGE, "camera-accuracy", *O, "--frames", "x"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--distances", "0"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--distances", "-1"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--distances", "nan"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--distances", "inf"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--distances", "1e300"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--distances", ""),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--distances", "1,,2"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--distances", "[1,2]"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--angles", "95"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--angles", "nan"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--angles=-1e300"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--seeds", "0"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--seeds", "-1"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--frames", "0"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--seeds", "1000000000"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--models", "pinhole"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--models", ""),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--set", "camera.error_scale=nan"),
    row(ERROR, "camera-accuracy", *O, *CAMERA, "--set", "camera.period=abc"),
    row(ERROR, "camera-accuracy", "@binary_toml@", *O, *CAMERA),
    row(ERROR, "camera-accuracy", "--out", "@plain_file@", *CAMERA),
    row(ERROR, "camera-accuracy", "--out", "@under_file@", *CAMERA),
    row(ERROR, "camera-accuracy", "--out", "@unwritable@", *CAMERA),
    # ---- ros2 (argument errors only: nothing here needs rclpy)
    row(USAGE, "ros2", "bogus"),
    row(USAGE, "ros2", "lifecycle"),
    row(USAGE, "ros2", "lifecycle", "/node"),
    row(USAGE, "ros2", "lifecycle", "/node", "explode"),
    row(USAGE, "ros2", "lifecycle", "/node", "configure", "--timeout", "abc"),
    row(USAGE, "ros2", "lifecycle", "/node", "configure", "--timeout", "nan"),
    row(USAGE, "ros2", "lifecycle", "/node", "configure", "--timeout", "-1"),
    row(USAGE, "ros2", "sim", "--seed", "x"),
    row(USAGE, "ros2", "controller", "a", "b"),
]


@pytest.mark.parametrize("argv,expected", TABLE)
def test_cli_table(argv, expected, files, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    outcome, code, err = invoke(_expand(argv, files, out), capsys)
    assert outcome == expected, (code, err[-2000:])


# --------------------------------------------------------------------------------------------
# Hypothesis: overrides drawn from the scenario schema, random command lines per command.


def _schema_keys() -> list[str]:
    """Every dotted field of the scenario (``faults`` as a whole, it is a list of tables)."""
    from cdprfollow.study.scenario import Scenario

    keys: list[str] = []

    def walk(cls: type, prefix: str) -> None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            t = hints[f.name]
            if dataclasses.is_dataclass(t):
                walk(t, f"{prefix}{f.name}.")
            else:
                keys.append(f"{prefix}{f.name}")
    walk(Scenario, "")
    return keys


KEYS = _schema_keys()
_RUN_SHAPE = ("simulation.duration", "trajectory.start_time")
"""Kept short by the base options (given after the drawn ones, so they win)."""

_numbers = st.one_of(
    st.integers(min_value=-10**30, max_value=10**30).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["1e308", "-1e308", "1e-308", "5e-324", "0", "-0.0", "1", "0.5", "2",
                     "0.001", "1e-9", "nan", "inf", "-inf", "+inf"]),
)
_scalars = st.one_of(
    _numbers,
    st.sampled_from(["true", "false", '""', '"x"', "abc", "", "[]", "{}", "{a=1}", "[[[]]]",
                     "gpm", "plane", "mujoco", "rendered", "laser", "full", "no_echo"]),
    st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12),
)
_values = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=4).map(
    lambda xs: "[" + ",".join(xs) + "]"), max_leaves=8)
_keys = st.one_of(st.sampled_from([k for k in KEYS if k not in _RUN_SHAPE]),
                  st.sampled_from(KEYS).map(lambda k: k + "x"),
                  st.sampled_from(KEYS).map(lambda k: k.rsplit(".", 1)[0]),
                  st.text(alphabet="abc._=", max_size=8))
_sets = st.lists(st.tuples(_keys, _values).map(lambda kv: f"{kv[0]}={kv[1]}"),
                 min_size=1, max_size=3)
_SLOW = ("plant.model=mujoco", "camera.model=rendered", "plant.sensor_geometry=mujoco")
"""Values that switch to the MuJoCo plant or the rendered camera: correct but slow."""

FUZZ = settings(derandomize=True, deadline=None, max_examples=60,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


def _check(argv: list[str], capsys) -> None:
    outcome, code, err = invoke(argv, capsys)
    assert outcome in (OK, CHECK, ERROR, USAGE), (argv, outcome, code, err[-2000:])


@FUZZ
@given(sets=_sets)
def test_fuzz_run_set(sets, tmp_path_factory, capsys) -> None:
    if any(s.replace(" ", "").startswith(_SLOW) for s in sets):
        return
    out = tmp_path_factory.mktemp("run")
    argv = ["-q", "run", "--out", str(out / "o"), "--no-figures"]
    for s in sets:
        argv += ["--set", s]
    _check([*argv, *SHORT], capsys)


_tokens = st.one_of(_numbers, st.sampled_from(["", "-", "--", "a", ",", "1,2", "x=y", "@run@",
                                               "@log@", "@binary_csv@", "@dir@", "@missing@",
                                               "@plain_file@", "acrobot", "gpm"]))

_OPTIONS = {
    "run": ["--seed", "--set", "--force", "--check", "--no-figures"],
    "replay": ["--scenario", "--set", "--hold", "--period", "--start-tag", "--target-tag",
               "--force", "--no-figures"],
    "sweep": ["--grid", "--seeds", "--first-seed", "--set", "--workers", "--retry-failed"],
    "compare": ["--laws", "--seeds", "--first-seed", "--set", "--workers"],
    "camera-accuracy": ["--models", "--distances", "--angles", "--seeds", "--frames", "--set"],
    "scenarios": ["--doc"],
    "ros2": ["controller", "sim", "lifecycle", "--set", "--seed", "--timeout", "--help"],
}
"""Options drawn for each command (never --allow-large, --live, --video or --scheduler: those
lift the limits, serve, render or connect, and have their own rows in the table)."""
_BASE = {
    "run": ["--no-figures", *SHORT],
    "replay": ["@run@", "--no-figures"],
    "sweep": ["--workers", "1", "--seeds", "1", *SHORT],
    "compare": ["--workers", "1", "--seeds", "1", "--no-figures", *SHORT],
    "camera-accuracy": list(CAMERA),
    "scenarios": [],
    "ros2": [],
}
"""Options given after the drawn ones, so that every command stays cheap."""


@st.composite
def _argv(draw, command: str) -> list[str]:
    argv: list[str] = []
    for _ in range(draw(st.integers(0, 4))):
        argv.append(draw(st.sampled_from(_OPTIONS[command])))
        if draw(st.booleans()):
            argv.append(draw(_tokens))
    return argv


def _no_ros2() -> None:
    from cdprfollow.ros2 import Ros2Unavailable

    raise Ros2Unavailable("the fuzzing never starts ROS 2")


@pytest.mark.parametrize("command", list(_OPTIONS))
def test_fuzz_command_lines(command, files, tmp_path_factory, capsys, monkeypatch) -> None:
    monkeypatch.setattr("cdprfollow.ros2.cli.require_ros2", _no_ros2)  # argument errors only
    @settings(FUZZ, max_examples=15 if command in ("sweep", "compare") else 30)
    @given(drawn=_argv(command))
    def check(drawn: list[str]) -> None:
        if command == "ros2" and drawn[:1] in (["controller"], ["sim"]) and "--help" not in \
                drawn:
            drawn = ["lifecycle", *drawn]  # never start a node: argument errors only
        if command == "sweep" and "--workers" in drawn:
            i = drawn.index("--workers")
            drawn = drawn[:i] + drawn[i + 2:]  # the base gives --workers 1 (no pool)
        out = tmp_path_factory.mktemp(command) / "o"
        base = [] if command in ("scenarios", "ros2") else ["--out", str(out)]
        argv = ["-q", command, *drawn, *base, *_BASE[command]]
        _check(_expand(argv, files, out), capsys)

    check()

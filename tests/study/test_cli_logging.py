"""``-q`` / ``-v``: results on stdout, progress and notes through logging on stderr."""

from __future__ import annotations

import logging
import re

import pytest

from cdprfollow import cli

SHORT = ("--no-figures", "--set", "simulation.duration=1", "--set", "trajectory.start_time=0.5")


def _run(capsys, tmp_path, *flags: str, name: str = "o") -> tuple[str, str]:
    assert cli.main([*flags, "run", "--out", str(tmp_path / name), *SHORT]) == 0
    cap = capsys.readouterr()
    return cap.out, cap.err


def test_a_default_run_shows_progress_on_stderr_and_results_on_stdout(tmp_path, capsys) -> None:
    out, err = _run(capsys, tmp_path)
    assert "running acrobot (seed 0, 1 s simulated) ..." in err
    assert "run.mcap" in err                      # the 3D-replay note
    assert "done in" in out and "final distance error" in out and "metrics:" in out
    assert "running" not in out and "control ticks" not in err   # no debug lines


@pytest.mark.parametrize("flags", [("-q",), ("--quiet",)])
def test_quiet_silences_progress_but_not_results(tmp_path, capsys, flags) -> None:
    out, err = _run(capsys, tmp_path, *flags)
    assert err == ""
    assert "done in" in out and "metrics:" in out


def test_quiet_after_the_command_too(tmp_path, capsys) -> None:
    assert cli.main(["run", "-q", "--out", str(tmp_path / "o"), *SHORT]) == 0
    assert capsys.readouterr().err == ""


def test_verbose_adds_debug_lines(tmp_path, capsys) -> None:
    out, err = _run(capsys, tmp_path, "-v")
    assert re.search(r"\d+ control ticks, ~[\d.e+-]+ MB of log", err)
    assert "output directory" in err and "running acrobot" in err
    assert "done in" in out


def test_quiet_keeps_the_one_error_line(tmp_path, capsys) -> None:
    assert cli.main(["-q", "run", "--out", str(tmp_path / "o"), "--set",
                     "task.gain_ratio=-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cdpr-follow: error: task.gain_ratio"), err


def test_quiet_and_verbose_together_are_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["-q", "-v", "scenarios"])
    assert exc.value.code == 2 and "not allowed with" in capsys.readouterr().err


def test_sweep_announces_its_start_after_validation(tmp_path, capsys) -> None:
    args = ["sweep", "--seeds", "1", "--workers", "1", "--out", str(tmp_path / "sw"),
            *SHORT[1:]]
    assert cli.main(args) == 0
    cap = capsys.readouterr()
    assert "sweep of acrobot: 1 runs (1 seeds) on 1 local worker(s) ..." in cap.err
    assert "1 runs in" in cap.out
    assert cli.main(["-q", *args]) == 0           # resumed: nothing to run
    cap = capsys.readouterr()
    assert cap.err == "" and "0 runs in" in cap.out
    assert cli.main([*args[:-4], "--set", "task.gain_ratio=-1"]) == 2  # refused: one line
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_replay_notes_are_warnings_that_quiet_keeps(tmp_path, capsys) -> None:
    _run(capsys, tmp_path, "-q", name="run")
    log = (tmp_path / "run" / "log.csv").read_text(encoding="utf-8")
    cut = tmp_path / "cut.csv"
    cut.write_text(log[: len(log) * 2 // 3], encoding="utf-8")
    assert cli.main(["-q", "replay", str(cut), "--out", str(tmp_path / "r"),
                     "--no-figures"]) == 0
    cap = capsys.readouterr()
    assert "note: the last row was cut short" in cap.err and "replayed" in cap.out


def test_logging_is_restored_after_main(tmp_path, capsys) -> None:
    logger = logging.getLogger("cdprfollow")
    before = (list(logger.handlers), logger.level, logger.propagate)
    _run(capsys, tmp_path, "-v")
    assert (list(logger.handlers), logger.level, logger.propagate) == before


def test_help_documents_quiet_and_verbose(capsys, repo_root) -> None:
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "-q, --quiet" in out and "-v, --verbose" in out
    readme = (repo_root / "README.md").read_text(encoding="utf-8")
    assert "-q" in readme and "--verbose" in readme


def test_the_library_does_not_print(repo_root) -> None:
    """Diagnostics go through logging; only the command lines print their results."""
    src = repo_root / "src" / "cdprfollow"
    allowed = {src / "cli.py", src / "ros2" / "cli.py"}
    offenders = [f"{p.relative_to(src)}:{i}" for p in sorted(src.rglob("*.py"))
                 if p not in allowed
                 for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
                 if re.search(r"(?<![\w.])print\(", line)]
    assert not offenders, offenders


def test_a_reader_that_goes_away_ends_the_command_quietly() -> None:
    """``cdpr-follow scenarios | head -0``: exit status 128 + SIGPIPE, no traceback."""
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "cdprfollow.cli", "scenarios"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # before the interpreter has even imported the package
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 128 + signal.SIGPIPE
    assert "Traceback" not in err and "Exception ignored" not in err

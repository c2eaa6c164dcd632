"""Nothing lost: a run killed with SIGINT/SIGTERM keeps its log and says it was interrupted;
final files are written atomically."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cdprfollow import cli
from cdprfollow.errors import RunInterrupted
from cdprfollow.files import atomic_path, write_text_atomic
from cdprfollow.study import rundir
from cdprfollow.study.rundir import LOCK_NAME
from cdprfollow.study.files import events_csv, read_events_csv
from cdprfollow.study.log import read_csv_log
from cdprfollow.control.monitoring import FaultEvent


def _temporaries(out: Path) -> list[str]:
    """Hidden files left in a run directory, but its lock (which stays, by design)."""
    return [p.name for p in out.iterdir() if p.name.startswith(".") and p.name != LOCK_NAME]


SHORT = ["--set", "simulation.duration=6", "--set", "trajectory.start_time=4"]


def _signal_in(monkeypatch, target: object, name: str, sig: signal.Signals) -> None:
    """Replace ``target.name`` by a wrapper that sends ``sig`` to this process first."""
    original = getattr(target, name)

    def wrapper(*args, **kwargs):
        os.kill(os.getpid(), sig)
        return original(*args, **kwargs)

    monkeypatch.setattr(target, name, wrapper)


@pytest.mark.parametrize("phase,target,name", [
    ("loop", "cdprfollow.study.experiment", "simulate_loop"),
    ("metrics", "cdprfollow.study.experiment", "compute_metrics"),
    ("mcap", "cdprfollow.viz.foxglove_log", "run_mcap"),
    ("figures", "cdprfollow.study.experiment", "draw_figures"),
    ("report", "cdprfollow.study.experiment", "write_report"),
])
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_in_any_phase_leaves_an_interrupted_metrics_json(
        tmp_path: Path, monkeypatch, capsys, phase: str, target: str, name: str,
        sig: signal.Signals) -> None:
    """The interrupted-run contract (docs/faults.md) holds in every phase of a run."""
    import importlib

    _signal_in(monkeypatch, importlib.import_module(target), name, sig)
    out = tmp_path / "run"
    code = cli.main(["run", "--out", str(out), *SHORT])
    err = capsys.readouterr().err
    assert code == 128 + sig, err
    assert "Traceback" not in err and f"interrupted by {sig.name}" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is True and metrics["phase"] == phase
    assert metrics["signal"] == sig.name and metrics["passed"] is False
    assert read_csv_log(out / "log.csv")["t"].size == metrics["ticks"]
    assert not _temporaries(out)


def test_a_forced_run_that_is_interrupted_never_keeps_the_old_metrics(
        tmp_path: Path, monkeypatch, capsys) -> None:
    out = tmp_path / "run"
    assert cli.main(["run", "--out", str(out), "--no-figures", *SHORT]) == 0
    (out / "old-figure.png").write_bytes(b"old")
    _signal_in(monkeypatch, __import__("cdprfollow.study.experiment").study.experiment,
               "simulate_loop", signal.SIGTERM)
    assert cli.main(["run", "--out", str(out), "--force", *SHORT]) == 143
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is True          # the new run's, not the old one's
    assert not (out / "old-figure.png").exists()   # the old run was cleared first
    assert not (out / "scenario.json").exists()    # written after the loop: not yet


def test_a_killed_runs_temporaries_are_cleaned_by_the_next_run(tmp_path: Path) -> None:
    out = tmp_path / "run"
    staging = out / ".staging"
    staging.mkdir(parents=True)
    (staging / ".run-abc.mcap").write_bytes(b"half")   # what a SIGKILL leaves
    assert cli.main(["run", "--out", str(out), "--no-figures", *SHORT]) == 0
    assert not _temporaries(out) and (out / "metrics.json").exists()


def test_a_second_run_into_a_busy_directory_is_refused(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    with rundir.locked(out):
        code = cli.main(["run", "--out", str(out), "--no-figures", *SHORT])
        err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "another cdpr-follow process" in err[0]
    assert not (out / "log.csv").exists()


def test_an_interrupted_sweep_keeps_whole_rows_and_resumes(tmp_path: Path) -> None:
    from cdprfollow.study.sweep import load_results, run_sweep

    out = tmp_path / "sw"
    args = dict(overrides=("simulation.duration=6", "trajectory.start_time=4"), workers=1)

    def kill_after_first(point, row):
        os.kill(os.getpid(), signal.SIGTERM)

    with pytest.raises(RunInterrupted):
        run_sweep("acrobot", {}, [0, 1, 2], out, on_row=kill_after_first, **args)
    rows = load_results(out / "results.csv")
    assert [r["status"] for r in rows] == ["ok"]
    summary = run_sweep("acrobot", {}, [0, 1, 2], out, **args)
    assert (summary.skipped, summary.ran) == (1, 2)
    assert len(load_results(out / "results.csv")) == 3


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_killed_run_keeps_a_readable_log(tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "run"
    # a long run on the slowest plant, so that it is still running when the signal comes
    proc = subprocess.Popen(
        [sys.executable, "-m", "cdprfollow.cli", "run", "--out", str(out), "--no-figures",
         "--set", "simulation.duration=600"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = out / "log.csv"
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:  # wait until rows reach the disk
        if log.exists() and log.stat().st_size > 20_000:
            break
        time.sleep(0.05)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig
    assert f"interrupted by {sig.name}" in stderr
    assert "Traceback" not in stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is True and metrics["signal"] == sig.name
    data = read_csv_log(log)
    assert data["t"].size == metrics["ticks"] > 10
    assert data["t"][-1] == pytest.approx(metrics["simulated_time_s"])
    assert (out / "events.csv").exists()
    assert not _temporaries(out)


def test_a_signal_during_a_flush_does_not_write_its_rows_twice(tmp_path: Path) -> None:
    """SIGTERM arriving right after a flush's rows reach the file, before the log has
    counted them: the log's last flush (its close) must not write them again."""
    from cdprfollow.study.build import build_experiment
    from cdprfollow.study.experiment import simulate
    from cdprfollow.study.log import RunLog
    from cdprfollow.study.scenario import load_scenario
    from cdprfollow.study.signals import interruptible

    s = load_scenario("acrobot", ["simulation.duration=2", "trajectory.start_time=1"])
    exp = build_experiment(s)
    path = tmp_path / "log.csv"
    log = RunLog.for_world(exp.world, path, flush_every=5)
    assert log._file is not None
    real = log._file

    class SignalAfterWrite:
        """The log's file; the first write that carries rows is followed by SIGTERM."""

        def __init__(self) -> None:
            self.fired = False

        def write(self, text: str) -> int:
            n = real.write(text)
            if text and not self.fired:
                self.fired = True
                os.kill(os.getpid(), signal.SIGTERM)
            return n

        def __getattr__(self, name: str):
            return getattr(real, name)

    wrapper = SignalAfterWrite()
    log._file = wrapper  # type: ignore[assignment]
    with pytest.raises(RunInterrupted), interruptible():
        simulate(exp.world, exp.controller, s.simulation.duration, exp.rates, log)
    assert wrapper.fired
    log._file = real
    log.close()
    data = read_csv_log(path)
    assert data["t"].size == len(log.array()) >= 5
    assert np.all(np.diff(data["t"]) > 0)


def test_atomic_write_replaces_or_keeps(tmp_path: Path) -> None:
    path = tmp_path / "metrics.json"
    write_text_atomic(path, "old")
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed while writing")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]
    write_text_atomic(path, "new")
    assert path.read_text() == "new"


def test_event_log_round_trip(tmp_path: Path) -> None:
    events = [FaultEvent(12.2, "sensor 2", "excluded", "sensor 2: no valid reading, excluded"),
              FaultEvent(14.0, "camera mp", "stale", 'with "quotes", and commas')]
    path = tmp_path / "events.csv"
    path.write_text(events_csv(events))
    back = read_events_csv(path)
    assert [(e.source, e.kind, e.message) for e in back] == [(e.source, e.kind, e.message)
                                                            for e in events]
    assert back[0].time == pytest.approx(12.2)



def test_temporaries_are_written_in_the_staging_folder(tmp_path: Path) -> None:
    """A process killed mid-write (SIGKILL) leaves its temporary in ``.staging/``, which the
    next run empties, never beside the outputs."""
    (tmp_path / ".staging").mkdir()
    with atomic_path(tmp_path / "fig.png") as tmp:
        assert tmp.parent == tmp_path / ".staging" and tmp.suffix == ".png"
        tmp.write_bytes(b"png")
    assert (tmp_path / "fig.png").read_bytes() == b"png"
    assert list((tmp_path / ".staging").iterdir()) == []
    (tmp_path / ".staging").rmdir()
    with atomic_path(tmp_path / "y.json") as tmp3:   # no staging folder: beside the file
        assert tmp3.parent == tmp_path
        tmp3.write_text("{}")


def test_a_run_writes_its_temporaries_in_staging(tmp_path: Path, monkeypatch) -> None:
    import cdprfollow.viz.foxglove_log as fl

    seen = []
    original = fl.run_mcap

    def spy(scene, columns, out_dir, metadata):
        seen.append((out_dir / ".staging").is_dir())
        return original(scene, columns, out_dir, metadata)

    monkeypatch.setattr(fl, "run_mcap", spy)
    assert cli.main(["run", "--out", str(tmp_path / "run"), "--no-figures", *SHORT]) == 0
    assert seen == [True] and not (tmp_path / "run" / ".staging").exists()


def test_deferred_signals_wait_for_the_block_even_with_other_threads() -> None:
    """A SIGTERM sent to the process while another thread runs (which the kernel may pick to
    deliver it) is raised only after the deferred block, once."""
    import threading

    from cdprfollow.study.signals import deferred, interruptible

    stop = threading.Event()
    worker = threading.Thread(target=stop.wait, daemon=True)
    worker.start()
    done = []
    try:
        with pytest.raises(RunInterrupted), interruptible():
            with deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)
                done.append("block")
            done.append("after")
    finally:
        stop.set()
        worker.join()
    assert done == ["block"]

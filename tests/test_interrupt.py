"""Nothing lost: a run killed with SIGINT/SIGTERM keeps its log and says it was interrupted;
final files are written atomically."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cdprfollow.files import atomic_path, write_text_atomic
from cdprfollow.study.files import events_csv, read_events_csv
from cdprfollow.study.log import read_csv_log
from cdprfollow.control.monitoring import FaultEvent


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
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files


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


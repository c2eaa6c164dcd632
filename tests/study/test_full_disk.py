"""A full disk (ENOSPC) ends the run with one line (exit 2), a metrics.json marked failed when
it can still be written, and a log.csv that holds only whole rows."""

from __future__ import annotations

import builtins
import errno
import json
from pathlib import Path

import numpy as np
import pytest

from cdprfollow.cli import main
from cdprfollow.errors import CdprFollowError
from cdprfollow.study import experiment
from cdprfollow.study import log as log_module
from cdprfollow.study.log import read_csv_log

SHORT = ["--set", "simulation.duration=14"]


class _FullDisk:
    """A text file that takes ``limit`` characters, then fails with ENOSPC mid-write."""

    def __init__(self, f, limit: int) -> None:
        self._f, self._left = f, limit

    def write(self, text: str) -> int:
        if len(text) > self._left:
            self._f.write(text[:self._left])  # half a row reaches the disk
            self._f.flush()
            self._left = 0
            raise OSError(errno.ENOSPC, "No space left on device")
        self._left -= len(text)
        return self._f.write(text)

    def __getattr__(self, name):
        return getattr(self._f, name)


@pytest.fixture
def full_disk_after(monkeypatch):
    def install(limit: int) -> None:
        def fake_open(path, mode="r", *args, **kwargs):
            f = builtins.open(path, mode, *args, **kwargs)
            return _FullDisk(f, limit) if "w" in mode and str(path).endswith("log.csv") else f
        monkeypatch.setattr(log_module, "open", fake_open, raising=False)
    return install


def test_enospc_while_writing_log_csv(tmp_path: Path, capsys, full_disk_after) -> None:
    full_disk_after(150_000)  # the header and a few flushes of 60 rows, then half a row
    out = tmp_path / "run"
    assert main(["-q", "run", "--out", str(out), "--no-figures", *SHORT]) == 2  # -q: errors only
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "cannot write the log (No space left on device)" in err and "log.csv" in err
    m = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert m["passed"] is False and "No space left" in m["failed"] and m["phase"] == "loop"
    text = (out / "log.csv").read_text(encoding="utf-8")
    assert text.endswith("\n")  # cut back to the last whole row
    cols = read_csv_log(out / "log.csv")
    assert cols["t"].size > 0 and np.isfinite(cols["t"]).all()


def test_enospc_while_writing_another_output(tmp_path: Path, capsys, monkeypatch) -> None:
    def no_space(path, text):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(experiment, "write_text_atomic", no_space)
    out = tmp_path / "run"
    assert main(["-q", "run", "--out", str(out), "--no-figures", *SHORT]) == 2  # -q: errors only
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err and "events" in err
    m = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert m["passed"] is False and m["phase"] == "events"


def _write_log(tmp_path: Path) -> Path:
    out = tmp_path / "ok"
    assert main(["run", "--out", str(out), "--no-figures", "--set",
                 "simulation.duration=3", "--set", "trajectory.start_time=1"]) == 0
    return out / "log.csv"


def test_a_cut_last_row_is_left_out_and_a_cut_inner_row_refused(tmp_path: Path) -> None:
    path = _write_log(tmp_path)
    whole = read_csv_log(path)
    text = path.read_text(encoding="utf-8")
    rows = text.splitlines()
    cut = tmp_path / "cut.csv"
    cut.write_text(text[:-len(rows[-1]) // 2 - 1], encoding="utf-8")  # no final newline
    assert read_csv_log(cut)["t"].size == whole["t"].size - 1
    cut.write_text("\n".join(rows[:-1] + [rows[-1][:40]]) + "\n", encoding="utf-8")
    assert read_csv_log(cut)["t"].size == whole["t"].size - 1
    cut.write_text("\n".join(rows[:3] + [rows[3][:40]] + rows[4:]) + "\n", encoding="utf-8")
    with pytest.raises(CdprFollowError, match="line 4 has .* fields"):
        read_csv_log(cut)

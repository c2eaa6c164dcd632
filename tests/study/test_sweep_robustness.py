"""Sweeps that meet damaged files, a second writer, a changed scenario and a killed parent."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from cdprfollow import cli
from cdprfollow.errors import OutputError
from cdprfollow.study import rundir, sweep
from cdprfollow.study.sweep import SweepError, run_sweep

SHORT = ("simulation.duration=6", "trajectory.start_time=4")


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_error_rows_first_do_not_lock_in_a_short_header(tmp_path, monkeypatch) -> None:
    """A first invocation that wrote only error rows: later ok rows keep every metric."""
    out = tmp_path / "sw"
    grid = {"camera.error_scale": ["0", "1"]}
    real = sweep.run_point
    monkeypatch.setattr(sweep, "run_point",
                        lambda data: {"status": "error", "error": "ModelError: broken"})
    run_sweep("acrobot", grid, [0], out, overrides=SHORT, workers=1)
    assert [r["status"] for r in _rows(out / "results.csv")] == ["error", "error"]
    monkeypatch.setattr(sweep, "run_point", real)
    summary = run_sweep("acrobot", grid, [0], out, overrides=SHORT, workers=1,
                        retry_failed=True)
    assert summary.ran == 2
    rows = _rows(out / "results.csv")
    assert sorted(r["run_id"] for r in rows) == ["camera.error_scale=0;seed=0",
                                                 "camera.error_scale=1;seed=0"]
    for r in rows:
        assert r["status"] == "ok" and float(r["final_distance_error_mm"]) == \
            pytest.approx(float(r["final_distance_error_mm"]))
        assert r["simulated_time_s"] == "6.0"


def test_an_edited_scenario_file_is_another_sweep(tmp_path) -> None:
    """Resume compares the scenario's content, not its path."""
    from importlib import resources

    text = (resources.files("cdprfollow.study") / "scenarios" / "acrobot.toml").read_text(
        encoding="utf-8")
    toml = tmp_path / "mine.toml"
    toml.write_text(text, encoding="utf-8")
    out = tmp_path / "sw"
    run_sweep(str(toml), {}, [0], out, overrides=SHORT, workers=1)
    run_sweep(str(toml), {}, [0], out, overrides=SHORT, workers=1)  # same content: resumes
    edited = text.replace("gain_ratio = 1.0", "gain_ratio = 0.5")
    assert edited != text
    toml.write_text(edited, encoding="utf-8")
    with pytest.raises(SweepError, match="content of the scenario file"):
        run_sweep(str(toml), {}, [0], out, overrides=SHORT, workers=1)


def test_a_changed_override_content_is_refused(tmp_path) -> None:
    out = tmp_path / "sw"
    run_sweep("acrobot", {}, [0], out, overrides=SHORT, workers=1)
    with pytest.raises(SweepError, match="another"):
        run_sweep("acrobot", {}, [0], out, overrides=(*SHORT, "camera.error_scale=2"),
                  workers=1)


@pytest.mark.parametrize("name,content,match", [
    ("sweep.json", b"{not json", "damaged"),
    ("sweep.json", b"null", "no sweep description"),
    ("sweep.json", b"[1, 2]", "no sweep description"),
    ("results.csv", b"\xff\xfe\x00binary\x00\n", "not a results CSV"),
    ("results.csv", b"a,b\n1,2\n", "not a results CSV"),
])
def test_damaged_sweep_files_are_one_line_errors(tmp_path, capsys, name, content,
                                                 match) -> None:
    out = tmp_path / "sw"
    run_sweep("acrobot", {}, [0], out, overrides=SHORT, workers=1)
    (out / name).write_bytes(content)
    with pytest.raises(SweepError, match=match):
        run_sweep("acrobot", {}, [0], out, overrides=SHORT, workers=1)
    code = cli.main(["sweep", "--seeds", "1", "--workers", "1", "--out", str(out),
                     *[a for o in SHORT for a in ("--set", o)]])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("cdpr-follow: error:"), err


def test_a_row_with_too_many_cells_is_refused(tmp_path) -> None:
    out = tmp_path / "sw"
    run_sweep("acrobot", {}, [0], out, overrides=SHORT, workers=1)
    with (out / "results.csv").open("a", encoding="utf-8") as fh:
        fh.write("x," * 200 + "\n")
    with pytest.raises(SweepError, match="line 3"):
        run_sweep("acrobot", {}, [0], out, overrides=SHORT, workers=1)


@pytest.mark.parametrize("workers", [0, -3])
def test_workers_must_be_positive(tmp_path, capsys, workers) -> None:
    with pytest.raises(SweepError, match="--workers"):
        run_sweep("acrobot", {}, [0], tmp_path / "a", overrides=SHORT, workers=workers)
    code = cli.main(["sweep", "--seeds", "1", "--workers", str(workers), "--out",
                     str(tmp_path / "b")])
    assert code == 2 and "--workers" in capsys.readouterr().err


def test_a_garbage_scheduler_address_is_one_line_error(tmp_path, capsys) -> None:
    pytest.importorskip("distributed")
    code = cli.main(["sweep", "--seeds", "1", "--scheduler", "garbage", "--out",
                     str(tmp_path / "sw"), *[a for o in SHORT for a in ("--set", o)]])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--scheduler garbage" in err[0], err


def test_a_second_writer_is_refused_with_one_line(tmp_path, capsys) -> None:
    out = tmp_path / "sw"
    with rundir.locked(out):
        with pytest.raises(OutputError, match=f"pid {os.getpid()}"):
            run_sweep("acrobot", {}, [0], out, overrides=SHORT, workers=1)
        code = cli.main(["sweep", "--seeds", "1", "--workers", "1", "--out", str(out),
                         *[a for o in SHORT for a in ("--set", o)]])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and "another cdpr-follow process" in err[0]
    assert not (out / "results.csv").exists()
    run_sweep("acrobot", {}, [0], out, overrides=SHORT, workers=1)  # free again
    assert len(_rows(out / "results.csv")) == 1


def _children(pid: int) -> set[int]:
    kids = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid:
            kids.add(int(entry.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_pool_workers_end_with_a_killed_parent(tmp_path, sig) -> None:
    """SIGKILL (or an unhandled SIGTERM) of the sweep's process leaves no worker behind."""
    code = textwrap.dedent(f"""
        from cdprfollow.study.sweep import run_sweep
        run_sweep("acrobot", {{}}, list(range(40)), {str(tmp_path / 'sw')!r},
                  overrides=("simulation.duration=30",), workers=2)
    """)
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        workers: set[int] = set()
        while time.monotonic() < deadline and len(workers) < 2:
            workers = _children(parent.pid)
            time.sleep(0.1)
        assert len(workers) >= 2, "the pool did not start"
        os.kill(parent.pid, sig)
        parent.wait(timeout=30)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        left = [w for w in workers if _alive(w)]
        for w in left:
            os.kill(w, signal.SIGKILL)
        assert not left, f"workers {left} outlived their parent"
    finally:
        if parent.poll() is None:
            parent.kill()

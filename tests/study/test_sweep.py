"""Sweeps: grid parsing, local and Dask execution, appended results and resume."""

from __future__ import annotations

import csv
import json

import pytest

from cdprfollow import cli
from cdprfollow.errors import ScenarioError
from cdprfollow.study.sweep import (SweepError, grid_points, load_results, parse_grid, run_sweep,
                              seeds_from)

SHORT = ("simulation.duration=10", "trajectory.start_time=6")


def _rows(path):
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_parse_grid_and_points() -> None:
    grid = parse_grid(["camera.error_scale=0.5,1,2", "initial.rpy_deg=[0,0,5],[0,0,10]"])
    assert grid == {"camera.error_scale": ["0.5", "1", "2"],
                    "initial.rpy_deg": ["[0,0,5]", "[0,0,10]"]}
    points = grid_points(grid, [0, 1])
    assert len(points) == 3 * 2 * 2
    assert len({p.run_id for p in points}) == len(points)
    assert points[0].run_id == "camera.error_scale=0.5;initial.rpy_deg=[0,0,5];seed=0"
    for bad in (["nokey"], ["a=1,,2"], ["a=1,1"], ["a=1", "a=2"]):
        with pytest.raises(SweepError):
            parse_grid(bad)
    with pytest.raises(SweepError):
        seeds_from(0)


def test_bad_grid_value_stops_before_running(tmp_path) -> None:
    with pytest.raises(ScenarioError, match="camera.error_scale"):
        run_sweep("acrobot", {"camera.error_scale": ["1", "-2"]}, [0], tmp_path, overrides=SHORT,
                  workers=1)
    assert not (tmp_path / "results.csv").exists()
    assert not (tmp_path / "sweep.json").exists()
    assert cli.main(["sweep", "--grid", "task.nope=1", "--seeds", "1", "--out",
                     str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_sweep_appends_and_resumes(tmp_path) -> None:
    out = tmp_path / "sw"
    grid = {"camera.error_scale": ["0", "1"]}
    seen = []

    def interrupt(point, row):
        seen.append(row["run_id"])
        raise KeyboardInterrupt

    # interrupted after the first run: that row is on disk
    with pytest.raises(KeyboardInterrupt):
        run_sweep("acrobot", grid, [0, 1], out, overrides=SHORT, workers=1, on_row=interrupt)
    rows = _rows(out / "results.csv")
    assert [r["run_id"] for r in rows] == seen
    assert rows[0]["status"] == "ok"
    # resume: the three others run, the first is skipped
    sw = run_sweep("acrobot", grid, [0, 1], out, overrides=SHORT, workers=1)
    assert (sw.total, sw.skipped, sw.ran, sw.failed) == (4, 1, 3, 0)
    rows = load_results(out / "results.csv", text_columns=("camera.error_scale",))
    assert sorted(r["run_id"] for r in rows) == sorted(p.run_id for p in grid_points(grid, [0, 1]))
    for r in rows:
        assert r["status"] == "ok"
        assert r["simulated_time_s"] == 10.0
        assert r["abs_final_distance_error_mm"] == abs(r["final_distance_error_mm"])
        assert r["seed"] == r["simulation.seed"] if "simulation.seed" in r else True
    # same seed and scale, same numbers; a perfect camera differs from the default one
    by_id = {r["run_id"]: r for r in rows}
    assert by_id["camera.error_scale=0;seed=0"]["vision_position_error_mm"] < \
        by_id["camera.error_scale=1;seed=0"]["vision_position_error_mm"]
    # nothing left to do
    again = run_sweep("acrobot", grid, [0, 1], out, overrides=SHORT, workers=1)
    assert again.ran == 0 and again.skipped == 4
    # a process killed while writing leaves half a line: it is cut and that run redone
    text = (out / "results.csv").read_text()
    (out / "results.csv").write_text(text[: text.rstrip("\n").rfind("\n") + 1] + "task.law")
    redo = run_sweep("acrobot", grid, [0, 1], out, overrides=SHORT, workers=1)
    assert redo.ran == 1 and redo.skipped == 3
    assert len(_rows(out / "results.csv")) == 4
    # another grid in the same directory is refused
    with pytest.raises(SweepError, match="another scenario or grid"):
        run_sweep("acrobot", {"camera.error_scale": ["2"]}, [0], out, overrides=SHORT, workers=1)
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["grid"] == grid


def test_sweep_local_pool_matches_serial(tmp_path) -> None:
    grid = {"task.gain_ratio": ["0.5", "1"]}
    a = run_sweep("acrobot", grid, [2], tmp_path / "a", overrides=SHORT, workers=1)
    b = run_sweep("acrobot", grid, [2], tmp_path / "b", overrides=SHORT, workers=2)
    assert a.ran == b.ran == 2
    ra = {r["run_id"]: r for r in load_results(a.path)}
    rb = {r["run_id"]: r for r in load_results(b.path)}
    assert ra.keys() == rb.keys()
    for k in ra:
        assert ra[k]["final_distance_error_mm"] == rb[k]["final_distance_error_mm"]


def test_sweep_on_a_dask_cluster(tmp_path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp", host="127.0.0.1", scheduler_port=0,
                                  dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1")
        out = tmp_path / "dask"
        code = cli.main(["sweep", "--grid", "task.gain_ratio=0.5,1", "--seeds", "1",
                         "--out", str(out), "--scheduler", address,
                         *[a for kv in SHORT for a in ("--set", kv)]])
        assert code == 0
        rows = load_results(out / "results.csv")
        assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
        # the same runs locally give the same numbers
        local = run_sweep("acrobot", {"task.gain_ratio": ["0.5", "1"]}, [0], tmp_path / "loc",
                          overrides=SHORT, workers=1)
        lr = {r["run_id"]: r for r in load_results(local.path)}
        for r in rows:
            assert r["final_distance_error_mm"] == lr[r["run_id"]]["final_distance_error_mm"]
        # resume through the cluster: nothing to do
        sw = run_sweep("acrobot", {"task.gain_ratio": ["0.5", "1"]}, [0], out, overrides=SHORT,
                       scheduler=address)
        assert sw.ran == 0 and sw.skipped == 2


def test_unreachable_scheduler_is_one_line_error(tmp_path, capsys, monkeypatch) -> None:
    pytest.importorskip("distributed")
    monkeypatch.setattr("cdprfollow.study.sweep.CONNECT_TIMEOUT", "0.5s")
    code = cli.main(["sweep", "--grid", "task.gain_ratio=1", "--seeds", "1", "--out",
                     str(tmp_path / "x"), "--scheduler", "tcp://127.0.0.1:1",
                     *[a for kv in SHORT for a in ("--set", kv)]])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot connect" in err[0]


def test_progress_line_on_a_terminal_only(monkeypatch) -> None:
    """The bar follows stderr (where it is drawn): ``sweep … > file`` still shows it."""
    import io
    import sys

    from cdprfollow.study.sweep import _progress

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setattr(sys, "stdout", io.StringIO())       # stdout redirected to a file
    tty = Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    bar = _progress(4, 1, "sweep")
    bar.update(1)
    bar.update(1, failed=True)
    bar.close()
    assert "3/4 runs, 1 failed" in tty.getvalue() and tty.getvalue().endswith("\n")
    monkeypatch.setenv("CI", "true")
    quiet = Tty()
    monkeypatch.setattr(sys, "stderr", quiet)
    bar = _progress(4, 0, "sweep")
    bar.update(1)
    bar.close()
    monkeypatch.delenv("CI")
    piped = io.StringIO()                                   # stderr not a terminal
    monkeypatch.setattr(sys, "stderr", piped)
    bar = _progress(4, 0, "sweep")
    bar.update(1)
    bar.close()
    assert quiet.getvalue() == "" and piped.getvalue() == ""


def test_pool_workers_inherit_the_run_modules_and_use_one_blas_thread(tmp_path) -> None:
    """A forked worker finds the run's modules already imported (not a second of imports in
    each worker's first run), the parent's objects frozen out of its garbage collections (no
    copy of their pages) and runs on one BLAS thread (no W × cores threads)."""
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent(f"""
        import gc, json, sys
        from threadpoolctl import threadpool_info
        import cdprfollow.study.sweep as sw
        assert "cdprfollow.study.experiment" not in sys.modules
        def probe(data):
            return {{"status": "ok", "error": "",
                    "preloaded": "cdprfollow.study.experiment" in sys.modules,
                    "frozen": gc.get_freeze_count() > 0,
                    "blas": max(i["num_threads"] for i in threadpool_info()
                                if i["user_api"] == "blas")}}
        sw.run_point = probe
        rows = []
        sw.run_sweep("acrobot", {{}}, [0, 1], {str(tmp_path / 'sw')!r}, workers=2,
                     on_row=lambda p, row: rows.append(row))
        print(json.dumps([[r["preloaded"], r["frozen"], r["blas"]] for r in rows]))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    assert json.loads(out.strip().splitlines()[-1]) == [[True, True, 1], [True, True, 1]]

"""Replay: a log's measurements fed through the same controller again."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from cdprfollow.cli import main
from cdprfollow.errors import ScenarioError
from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.replay import hold_last, parse_pose, read_log, run_replay
from cdprfollow.study.scenario import load_scenario

OVERRIDES = ["simulation.duration=14", "trajectory.start_time=4"]

# Reproduction tolerance. The controller's state (held distances, the plan, the previous
# command of the acceleration limit, the tension model and its refresh times, the FK warm
# start, the input monitor) is a deterministic function of the measurement sequence, and the
# log stores every input: times, distances and positions as exact decimal reprs, but the tag
# rotations as unit quaternions. The round trip matrix → quaternion → matrix moves each
# rotation entry by a few ulps (~1e-16); through Â⁺, the pose task and the tension task's
# forward kinematics that gives command differences of ~1e-11 m/s over a run (measured:
# 8e-12 to 2e-11 m/s). 1e-9 m/s — 1e-8 of the 0.1 m/s velocity limit — bounds it with a
# margin of ~50 and is far below any change of gain (≥ 1e-3 m/s).
REPRODUCTION_TOL = 1e-9


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay_run")
    run_experiment(load_scenario("acrobot", OVERRIDES), out, make_figures=False)
    return out


@pytest.fixture(scope="module")
def same(run_dir):
    return run_replay(run_dir)


def test_replay_of_our_log_reproduces_the_commands(same) -> None:
    assert same.log.commands is not None
    diff = np.abs(same.commands - same.log.commands)
    assert diff.max() <= REPRODUCTION_TOL, diff.max()
    assert np.abs(same.log.commands).max() > 0.01  # the commands are not trivially zero
    assert {"hold", "path"} <= set(same.phase)
    np.testing.assert_allclose(same.e1, same.log.e1, atol=1e-12, equal_nan=True)
    assert same.summary["max_abs_difference_m_s"] <= REPRODUCTION_TOL


def test_another_gain_changes_the_commands(run_dir, same) -> None:
    other = run_replay(run_dir, overrides=["task.gain_ratio=0.5"])
    assert other.summary["gain_ratio"] == 0.5
    assert np.abs(other.commands - same.commands).max() > 1e-3
    # the distances are the same measurements: e1 does not depend on the gains
    np.testing.assert_allclose(other.e1, same.e1, atol=1e-12, equal_nan=True)


def test_cli_replay_writes_commands_figures_and_report(run_dir, tmp_path, capsys) -> None:
    out = tmp_path / "rp"
    assert main(["replay", str(run_dir / "log.csv"), "--out", str(out),
                 "--set", "task.settling_time=2.0"]) == 0
    printed = capsys.readouterr().out
    assert "against the recorded commands" in printed
    for name in ("commands.csv", "events.csv", "replay.json", "replay.md", "replay.html",
                 "replay_commands.png", "replay_e1.png", "replay_e2.png"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "replay.json").read_text())
    assert summary["overrides"] == ["task.settling_time=2.0"]
    assert summary["max_abs_difference_m_s"] > 1e-3  # a faster λ1 commands otherwise
    with open(out / "commands.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header[:3] == ["t", "phase", "u_1"] and "recorded_u_8" in header
    html = (out / "replay.html").read_text()
    assert "data:image/png;base64," in html and "http" not in html
    # a second replay into the same directory needs --force
    assert main(["replay", str(run_dir), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err


def _write_user_csv(path, run_dir, step: int = 1, drop_every: int = 0) -> dict:
    """A robot's CSV: only time, distances d_i and the platform tag's pose, as docs/replay.md
    documents (taken from our log)."""
    log = read_log(run_dir, 3, 8)
    mp = log.tags["mp"]
    from scipy.spatial.transform import Rotation

    rows = []
    for k in range(0, log.t.size, step):
        if np.all(np.isfinite(mp[k])):
            q = Rotation.from_matrix(mp[k][:3, :3]).as_quat()
            pose = list(mp[k][:3, 3]) + [q[3], q[0], q[1], q[2]]
        else:
            pose = [""] * 7
        d = ["" if drop_every and k % drop_every == 1 else repr(float(v))
             for v in log.distances[k]]
        rows.append([repr(float(log.t[k]))] + d
                    + [repr(float(v)) if v != "" else "" for v in pose])
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", "d_1", "d_2", "d_3", "mp_x", "mp_y", "mp_z", "mp_qw", "mp_qx",
                    "mp_qy", "mp_qz"])
        w.writerows(rows)
    return {"t": log.t}


def _first_seen(run_dir, name: str) -> np.ndarray:
    poses = read_log(run_dir, 3, 8).tags[name]
    return poses[np.flatnonzero(np.all(np.isfinite(poses), axis=(1, 2)))[0]]


def _pose_text(pose: np.ndarray) -> str:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(pose[:3, :3]).as_quat()
    return ",".join(repr(float(v)) for v in [*pose[:3, 3], w, x, y, z])


def test_a_users_minimal_csv_replays(run_dir, tmp_path, same) -> None:
    path = tmp_path / "robot.csv"
    _write_user_csv(path, run_dir)
    # the tags as the camera first saw them, given apart from the CSV
    tags = {k: _first_seen(run_dir, k) for k in ("start", "target")}
    res = run_replay(path, scenario="acrobot", overrides=OVERRIDES, tag_poses=tags)
    assert res.log.commands is None and res.summary["recorded_commands"] is False
    assert "start tag: not in the log, as given" in res.summary["notes"]
    assert {"hold", "path"} <= set(res.phase)
    assert np.all(np.isfinite(res.commands))
    np.testing.assert_allclose(res.e1, same.e1, atol=1e-12, equal_nan=True)
    # the same from the command line
    out = tmp_path / "rp"
    assert main(["replay", str(path), "--out", str(out), "--no-figures",
                 "--start-tag", _pose_text(tags["start"]),
                 "--target-tag", _pose_text(tags["target"]),
                 "--set", OVERRIDES[0], "--set", OVERRIDES[1]]) == 0
    summary = json.loads((out / "replay.json").read_text())
    assert "target tag: not in the log, as given" in summary["notes"]
    assert summary["phases"].get("path", 0) > 0
    # without any tag: the scenario's target, and no start tag
    res = run_replay(path, scenario="acrobot", overrides=OVERRIDES)
    assert any("scenario's tags.target" in n for n in res.summary["notes"])
    assert np.all(np.isfinite(res.commands))


def test_resampling_and_holding(run_dir, tmp_path, same) -> None:
    # rows at 0.2 s with gaps in the distances: resampled to the 0.1 s control period
    path = tmp_path / "sparse.csv"
    _write_user_csv(path, run_dir, step=2, drop_every=5)
    tags = {k: _first_seen(run_dir, k) for k in ("start", "target")}
    res = run_replay(path, scenario="acrobot", overrides=OVERRIDES, period=0.1, tag_poses=tags)
    assert res.t.size == same.t.size
    np.testing.assert_allclose(res.t, same.t, atol=1e-9)
    assert np.all(np.isfinite(res.commands))
    assert any("resampled" in n for n in res.summary["notes"])
    held = hold_last(np.array([[1.0, np.nan], [np.nan, 2.0], [np.nan, np.nan]]))
    np.testing.assert_array_equal(held, [[1.0, np.nan], [1.0, 2.0], [1.0, 2.0]])


def test_bad_inputs_are_one_line_errors(tmp_path, run_dir) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("t,d_1,d_2,d_3\n0.0,0.2,0.2,0.2\n")
    with pytest.raises(ScenarioError, match="missing column.*meas_mp_x"):
        run_replay(path)
    path.write_text("t,d_1,d_2,d_3,mp_x,mp_y,mp_z,mp_qw,mp_qx,mp_qy,mp_qz\n"
                    "0.0,0.2,0.2,oops,0,0,0,1,0,0,0\n")
    with pytest.raises(ScenarioError, match="row 2, column 'd_3'"):
        run_replay(path)
    with pytest.raises(ScenarioError, match="no such file"):
        run_replay(tmp_path / "none.csv")
    with pytest.raises(ScenarioError, match="7 numbers"):
        parse_pose("1,2,3", "--target-tag")
    np.testing.assert_allclose(parse_pose("1,2,3,1,0,0,0", "--target-tag")[:3, 3], [1, 2, 3])


def _our_log_text(run_dir) -> str:
    return (run_dir / "log.csv").read_text(encoding="utf-8")


@pytest.mark.parametrize("content,match", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", "not a CSV text file"),
    (b"t,s_1\n0.0,\x00\n", "expected a number"),
    (b"t,s_1\n0.0," + b"1" * (200 * 1024) + b"\n", "not a readable CSV"),
])
def test_binary_or_oversized_csvs_are_one_line_errors(tmp_path, capsys, content,
                                                      match) -> None:
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    with pytest.raises(ScenarioError, match=match):
        run_replay(path)
    assert main(["replay", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]


def test_a_truncated_last_row_is_left_out_with_a_note(run_dir, tmp_path, same) -> None:
    text = _our_log_text(run_dir)
    cut = text[:text.rstrip("\n").rfind("\n") + 1] + text.rstrip("\n").rsplit("\n", 1)[1][:30]
    (tmp_path / "log.csv").write_text(cut, encoding="utf-8")
    (tmp_path / "scenario.json").write_text((run_dir / "scenario.json").read_text())
    res = run_replay(tmp_path / "log.csv")
    assert res.commands.shape[0] == same.commands.shape[0] - 1
    assert any("cut short" in n for n in res.log.notes)


def test_duplicate_columns_and_ragged_rows_are_refused(tmp_path) -> None:
    path = tmp_path / "dup.csv"
    path.write_text("t,s_1,s_1\n0.0,0.2,0.2\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match="appears twice"):
        run_replay(path)
    path.write_text("t,s_1,s_2\n0.0,0.2\n0.1,0.2,0.2\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match="row 2 has 2 cells"):
        run_replay(path)


def test_a_log_of_more_sensors_than_the_scenario_is_refused(run_dir, tmp_path) -> None:
    text = _our_log_text(run_dir).splitlines()
    header = text[0].split(",")
    i = header.index("s_3")
    rows = [",".join(r.split(",")[:i + 1] + [r.split(",")[i]] + r.split(",")[i + 1:])
            for r in text[1:]]
    header.insert(i + 1, "s_4")
    (tmp_path / "log.csv").write_text("\n".join([",".join(header), *rows]) + "\n",
                                      encoding="utf-8")
    with pytest.raises(ScenarioError, match="4 distance column"):
        run_replay(tmp_path / "log.csv", scenario="acrobot")


@pytest.mark.parametrize("content", ["null", "[1, 2]", "3"])
def test_a_scenario_json_that_is_not_a_scenario(run_dir, tmp_path, content) -> None:
    (tmp_path / "log.csv").write_text(_our_log_text(run_dir), encoding="utf-8")
    (tmp_path / "scenario.json").write_text(content, encoding="utf-8")
    with pytest.raises(ScenarioError, match="expected a scenario"):
        run_replay(tmp_path / "log.csv")


def test_replay_out_into_an_unwritable_place_and_a_huge_period(run_dir, tmp_path,
                                                               capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x", encoding="utf-8")
    assert main(["replay", str(run_dir), "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0]
    assert main(["replay", str(run_dir), "--out", str(tmp_path / "r"), "--period",
                 "1e-9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--allow-large" in err[0]

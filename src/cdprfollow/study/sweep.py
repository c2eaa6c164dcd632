"""Monte Carlo sweeps: the Cartesian product of a grid of scenario overrides and seeds.

``cdpr-follow sweep [SCENARIO] --grid KEY=V1,V2,... [--grid ...] --seeds N --out DIR`` runs
every combination of the grid values with every seed (0 … N−1, or from ``--first-seed``):
locally on a process pool (all cores by default, ``--workers W``), or on an existing Dask
distributed cluster (``--scheduler ADDRESS``, needs the ``sweep`` extra).

Every run is one :func:`cdprfollow.study.experiment.run_experiment` in memory; its row —
``run_id``, the grid values, ``seed``, ``status`` (``ok`` or ``error``), ``error`` and every
metric of ``metrics.json`` flattened (``vision_offset_mm.0``, ``checks.tensions``, …) plus
the extra ground-truth metrics of :func:`extra_metrics` — is appended to ``results.csv`` as
soon as it is done and flushed. Rerunning the same command resumes: rows already in the file
(``ok`` or ``error``: a failing run fails again; ``--retry-failed`` runs them anew) are
skipped. The file remembers its grid (``sweep.json``): resuming with another scenario or grid
in the same directory is refused.

Every point is built and validated in the parent process before anything runs, so a bad key
or value stops the sweep at once with one line (exit status 2); a run that fails later (a
numerical failure, a non-feasible pose) is recorded as an ``error`` row and the sweep goes on.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cdprfollow.errors import CdprFollowError
from cdprfollow.files import write_text_atomic

CONNECT_TIMEOUT = "10s"
"""How long ``--scheduler`` waits for the Dask scheduler to answer."""


class SweepError(CdprFollowError, ValueError):
    """A sweep's arguments or output directory are inconsistent."""


# -- one run ---------------------------------------------------------------------------------


def flatten(metrics: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested dicts and lists to ``a.b`` / ``a.0`` keys (scalar values only)."""
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif isinstance(v, (list, tuple)):
            out.update(flatten({str(i): x for i, x in enumerate(v)}, key + "."))
        elif isinstance(v, (np.floating, np.integer, np.bool_)):
            out[key] = v.item()
        else:
            out[key] = v
    return out


def extra_metrics(result: Any) -> dict[str, float]:
    """Ground-truth metrics of the main task that metrics.json does not give directly.

    * ``abs_final_distance_error_mm`` — |final_distance_error_mm|;
    * ``true_rms_after_settling_mm`` — RMS of the true distance error (mean of the true beams
      minus s*) from the end of the first settling (or the path start) to the end of the run:
      crease transient included;
    * ``true_rms_steady_mm`` — the same over the last 5 s;
    * ``max_true_transient_mm`` — largest |true distance error| after settling.
    """
    log, m = result.log, result.metrics
    t = log["t"]
    err = log["dist_err"] * 1e3
    e1 = log["e1"]
    active = np.isfinite(e1).all(axis=1) if e1.size else np.zeros_like(t, dtype=bool)
    t_start = float(t[int(np.argmax(active))]) if active.any() else float(t[0])
    settle = m.get("settling_time_s", math.nan)
    path_start = result.experiment.scenario.trajectory.start_time
    t_settled = t_start + settle if math.isfinite(settle) else path_start
    t_settled = min(t_settled, path_start)
    after = (t >= t_settled) & np.isfinite(err)
    steady = (t >= t[-1] - 5.0) & np.isfinite(err)

    def rms(sel: np.ndarray) -> float:
        return float(np.sqrt(np.mean(err[sel] ** 2))) if sel.any() else math.nan

    return {
        "abs_final_distance_error_mm": abs(float(m["final_distance_error_mm"])),
        "true_rms_after_settling_mm": rms(after),
        "true_rms_steady_mm": rms(steady),
        "max_true_transient_mm": float(np.max(np.abs(err[after]))) if after.any() else math.nan,
    }


def run_point(scenario_data: dict[str, Any]) -> dict[str, Any]:
    """Run one validated scenario (as :meth:`Scenario.to_dict`) and return its metric row.

    Never raises for a failing run: the row then has ``status="error"`` and the message.
    Runs in worker processes (local pool or Dask workers).
    """
    from cdprfollow.study.experiment import run_experiment
    from cdprfollow.study.scenario import scenario_from_dict

    try:
        with warnings.catch_warnings():
            # degenerate runs (a platform that lost every reading) give all-NaN slices
            warnings.simplefilter("ignore", RuntimeWarning)
            result = run_experiment(scenario_from_dict(scenario_data))
            row = flatten(result.metrics)
        row.update(extra_metrics(result))
        row["status"] = "ok"
        row["error"] = ""
        return row
    except Exception as exc:  # noqa: BLE001 — recorded in the row, the sweep goes on
        where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        loc = f" ({Path(where.filename).name}:{where.lineno})" if where else ""
        return {"status": "error", "error": f"{type(exc).__name__}: {exc}{loc}".replace("\n", " ")}


# -- the grid --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Point:
    """One run of a sweep: grid values (as written on the command line) and a seed."""

    values: tuple[tuple[str, str], ...]
    seed: int

    @property
    def run_id(self) -> str:
        """Stable identifier, e.g. ``task.law=gpm;camera.error_scale=2;seed=3``."""
        return ";".join([f"{k}={v}" for k, v in self.values] + [f"seed={self.seed}"])

    @property
    def overrides(self) -> list[str]:
        """The ``KEY=VALUE`` overrides of this point."""
        return [f"{k}={v}" for k, v in self.values]


def parse_grid(specs: Sequence[str]) -> dict[str, list[str]]:
    """``["KEY=V1,V2", ...]`` → ``{KEY: [V1, V2]}`` (values kept as text, TOML-parsed later).

    A comma inside brackets belongs to a list value: ``initial.rpy_deg=[0,0,5],[0,0,10]``.
    """
    grid: dict[str, list[str]] = {}
    for spec in specs:
        if "=" not in spec:
            raise SweepError(f"--grid {spec!r}: expected KEY=V1,V2,..., e.g. "
                             f"camera.error_scale=0.5,1,2")
        key, text = spec.split("=", 1)
        key = key.strip()
        if not key:
            raise SweepError(f"--grid {spec!r}: the key is empty")
        if key in grid:
            raise SweepError(f"--grid {key}: given twice; list all its values in one --grid")
        values, depth, cur = [], 0, ""
        for ch in text:
            if ch in "[{":
                depth += 1
            elif ch in "]}":
                depth -= 1
            if ch == "," and depth == 0:
                values.append(cur.strip())
                cur = ""
            else:
                cur += ch
        values.append(cur.strip())
        if any(v == "" for v in values):
            raise SweepError(f"--grid {spec!r}: empty value in the list")
        if len(set(values)) != len(values):
            raise SweepError(f"--grid {spec!r}: repeated values")
        grid[key] = values
    return grid


def grid_points(grid: dict[str, list[str]], seeds: Sequence[int]) -> list[Point]:
    """Cartesian product of the grid values, then the seeds (the seed varies fastest)."""
    keys = list(grid)
    points = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        for seed in seeds:
            points.append(Point(tuple(zip(keys, combo)), int(seed)))
    return points


# -- results file ----------------------------------------------------------------------------


def read_rows(path: Path) -> list[dict[str, str]]:
    """Rows of a results CSV (empty list if it does not exist)."""
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _drop_partial_line(path: Path) -> None:
    """Cut a last line left unfinished by a killed process (every row ends with a newline)."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


class _ResultsWriter:
    """Appends rows to the results CSV, one flushed line per run.

    The header is fixed by the first successful run (metric keys are the same for every
    run); error rows that arrive before it are held back until then.
    """

    def __init__(self, path: Path, grid_keys: list[str]) -> None:
        self.path = path
        self.grid_keys = grid_keys
        self.header: list[str] | None = None
        if path.exists() and path.stat().st_size > 0:
            _drop_partial_line(path)
            with path.open(newline="", encoding="utf-8") as fh:
                self.header = next(csv.reader(fh), None)
        self._pending: list[dict[str, Any]] = []

    def write(self, row: dict[str, Any]) -> None:
        if self.header is None:
            if row.get("status") != "ok":
                self._pending.append(row)
                return
            lead = ["run_id", *self.grid_keys, "seed", "status", "error"]
            self.header = lead + sorted(k for k in row if k not in lead)
            with self.path.open("w", newline="", encoding="utf-8") as fh:
                csv.writer(fh).writerow(self.header)
            pending, self._pending = self._pending, []
            for r in pending:
                self._append(r)
        self._append(row)

    def _append(self, row: dict[str, Any]) -> None:
        assert self.header is not None
        with self.path.open("a", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=self.header, extrasaction="ignore")
            w.writerow({k: _cell(v) for k, v in row.items()})
            fh.flush()

    def close(self) -> None:
        if self._pending:
            if self.header is None:
                self.header = ["run_id", *self.grid_keys, "seed", "status", "error"]
                with self.path.open("w", newline="", encoding="utf-8") as fh:
                    csv.writer(fh).writerow(self.header)
            pending, self._pending = self._pending, []
            for r in pending:
                self._append(r)


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else repr(v))
    if isinstance(v, bool):
        return str(v).lower()
    return "" if v is None else v


# -- executors -------------------------------------------------------------------------------


class _Progress:
    """One self-rewriting status line on stderr: done/total, failures, elapsed, remaining."""

    def __init__(self, total: int, initial: int, label: str, enabled: bool) -> None:
        self.total, self.done, self.label, self.enabled = total, initial, label, enabled
        self.failed = 0
        self._initial = initial
        self._start = time.perf_counter()
        self._width = 0
        self._draw()

    def update(self, n: int = 1, failed: bool = False) -> None:
        self.done += n
        self.failed += int(failed)
        self._draw()

    def _draw(self) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self._start
        ran = self.done - self._initial
        left = elapsed / ran * (self.total - self.done) if ran > 0 else math.nan
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(round(24 * frac))
        text = (f"{self.label}: [{bar:<24}] {self.done}/{self.total} runs"
                + (f", {self.failed} failed" if self.failed else "")
                + f", {_clock(elapsed)} elapsed"
                + (f", ~{_clock(left)} left" if math.isfinite(left) else ""))
        sys.stderr.write("\r" + text + " " * max(0, self._width - len(text)))
        sys.stderr.flush()
        self._width = len(text)

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _clock(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _progress(total: int, initial: int, label: str) -> _Progress:
    """A progress line on a terminal; silent when stdout is not a TTY or CI is set."""
    quiet = (not sys.stdout.isatty()) or os.environ.get("CI", "").lower() in ("1", "true", "yes")
    return _Progress(total, initial, label, enabled=not quiet)


def _run_local(jobs: list[tuple[Point, dict[str, Any]]], workers: int
               ) -> Iterator[tuple[Point, dict[str, Any]]]:
    if workers <= 1 or len(jobs) <= 1:
        for point, data in jobs:
            yield point, run_point(data)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_point, data): point for point, data in jobs}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def _run_dask(jobs: list[tuple[Point, dict[str, Any]]], address: str
              ) -> Iterator[tuple[Point, dict[str, Any]]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise SweepError("--scheduler needs Dask distributed: pip install "
                         "'cdpr-follow[sweep]'") from None
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise SweepError(f"--scheduler {address}: cannot connect ({exc})") from None
    try:
        futures = {}
        for point, data in jobs:
            fut = client.submit(run_point, data, key=f"cdpr-follow-{point.run_id}-{time.time_ns()}",
                                pure=False)
            futures[fut] = point
        for fut in as_completed(list(futures)):
            point = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 — a lost worker, a serialisation error
                row = {"status": "error", "error": f"{type(exc).__name__}: {exc}"}
            yield point, row
    finally:
        client.close()


# -- the sweep -------------------------------------------------------------------------------


@dataclass
class SweepSummary:
    """What a sweep did."""

    path: Path
    total: int
    skipped: int
    ran: int
    failed: int
    wall_time_s: float


def run_sweep(scenario: str, grid: dict[str, list[str]], seeds: Sequence[int], out: Path, *,
              overrides: Sequence[str] = (), workers: int | None = None,
              scheduler: str | None = None, results_name: str = "results.csv",
              retry_failed: bool = False, label: str = "sweep",
              on_row: Callable[[Point, dict[str, Any]], None] | None = None) -> SweepSummary:
    """Run (or resume) a sweep and append each run's row to ``out / results_name``.

    Args:
        scenario: built-in scenario name or TOML path.
        grid: ``{dotted key: [value texts]}`` (see :func:`parse_grid`).
        seeds: seeds of every grid point.
        out: output directory (created).
        overrides: ``KEY=VALUE`` applied to every run before the grid values.
        workers: local processes (None: all cores; 1: in this process).
        scheduler: address of a Dask scheduler (``tcp://host:port``); replaces the pool.
        results_name: file name of the results CSV.
        retry_failed: run again the points whose row says ``error``.
        label: progress-bar label.
        on_row: called with each finished point and its row.

    Raises:
        ScenarioError, SweepError: on a bad grid, override or output directory (before any
            run).
    """
    from cdprfollow.study.scenario import load_scenario

    if not seeds:
        raise SweepError("--seeds: expected at least one seed")
    overlap = set(grid) & {o.split("=", 1)[0].strip() for o in overrides}
    if overlap:
        raise SweepError(f"--set and --grid both give {', '.join(sorted(overlap))}")
    if "simulation.seed" in grid:
        raise SweepError("--grid simulation.seed: use --seeds (and --first-seed) instead")
    points = grid_points(grid, seeds)
    ids = [p.run_id for p in points]
    if len(set(ids)) != len(ids):
        raise SweepError("the grid has repeated points")
    # build and validate every point before anything is written or run
    scenarios = {p.run_id: load_scenario(scenario, [*overrides, *p.overrides], seed=p.seed)
                 for p in points}
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    meta = {"scenario": str(scenario), "overrides": list(overrides), "grid": grid}
    meta_path = out / (Path(results_name).stem + ".json" if results_name != "results.csv"
                       else "sweep.json")
    path = out / results_name
    if path.exists() and meta_path.exists():
        old = json.loads(meta_path.read_text(encoding="utf-8"))
        if {k: old.get(k) for k in meta} != meta:
            raise SweepError(f"--out {out}: holds a sweep of another scenario or grid "
                             f"({old.get('scenario')}, {old.get('grid')}); choose another "
                             f"directory")
    elif path.exists() and path.stat().st_size > 0:
        raise SweepError(f"--out {out}: {results_name} exists without {meta_path.name}; "
                         f"choose another directory")
    write_text_atomic(meta_path, json.dumps(meta, indent=2) + "\n")

    if path.exists():
        _drop_partial_line(path)
    done: dict[str, str] = {}
    for row in read_rows(path):
        done[row.get("run_id", "")] = row.get("status", "")
    skip = {rid for rid, st in done.items() if st == "ok" or (st == "error" and not retry_failed)}

    jobs = []
    for p in points:
        if p.run_id in skip:
            continue
        jobs.append((p, scenarios[p.run_id].to_dict()))

    writer = _ResultsWriter(path, list(grid))
    bar = _progress(len(points), len(points) - len(jobs), label)
    start = time.perf_counter()
    failed = 0
    try:
        if not jobs:
            pass
        elif scheduler:
            rows = _run_dask(jobs, scheduler)
        else:
            rows = _run_local(jobs, workers if workers is not None else (os.cpu_count() or 1))
        for point, row in (rows if jobs else ()):
            full = {"run_id": point.run_id, **dict(point.values), "seed": point.seed, **row}
            writer.write(full)
            failed += row.get("status") != "ok"
            bar.update(1, failed=row.get("status") != "ok")
            if on_row is not None:
                on_row(point, full)
    finally:
        writer.close()
        bar.close()
    return SweepSummary(path, len(points), len(points) - len(jobs), len(jobs), failed,
                        time.perf_counter() - start)


def seeds_from(n: int, first: int = 0) -> list[int]:
    """``--seeds N --first-seed F`` → [F, …, F+N−1]."""
    if n < 1:
        raise SweepError(f"--seeds: expected at least 1, got {n}")
    if first < 0:
        raise SweepError(f"--first-seed: expected ≥ 0, got {first}")
    return list(range(first, first + n))


def load_results(path: Path, text_columns: Sequence[str] = ()) -> list[dict[str, Any]]:
    """Rows of a results CSV with numbers parsed (``nan`` kept); ``run_id``, ``status``,
    ``error`` and ``text_columns`` (e.g. the grid keys) stay text."""
    keep = {"run_id", "status", "error", *text_columns}
    rows = []
    for row in read_rows(Path(path)):
        parsed: dict[str, Any] = {}
        for k, v in row.items():
            parsed[k] = v if k in keep else _parse_cell(v)
        rows.append(parsed)
    return rows


def _parse_cell(v: str | None) -> Any:
    if v is None or v == "":
        return v
    if v in ("true", "false", "True", "False"):
        return v.lower() == "true"
    try:
        return float(v)
    except ValueError:
        return v

"""Monte Carlo sweeps: the Cartesian product of a grid of scenario overrides and seeds.

``cdpr-follow sweep [SCENARIO] --grid KEY=V1,V2,... [--grid ...] --seeds N --out DIR`` runs
every combination of the grid values with every seed (0 … N−1, or from ``--first-seed``):
locally on a process pool (all cores by default, ``--workers W``), or on an existing Dask
distributed cluster (``--scheduler ADDRESS``, needs the ``sweep`` extra).

Every run is one :func:`cdprfollow.study.experiment.run_experiment` in memory; its row —
``run_id``, the grid values, ``seed``, ``status`` (``ok`` or ``error``), ``error`` and every
metric of ``metrics.json`` flattened (``vision_offset_mm.0``, ``checks.tensions``, …) plus
the extra ground-truth metrics of :func:`extra_metrics` — is appended to ``results.csv`` as
soon as it is done and flushed. At the end, ``summary.md`` and one ``summary_<key>.png`` per
grid key give the median and the 5–95 % band over the seeds of each outcome metric
(:func:`write_sweep_summary`, :mod:`cdprfollow.study.sweep_summary`). Rerunning the same command resumes: rows already in the file
(``ok`` or ``error``: a failing run fails again; ``--retry-failed`` runs them anew) are
skipped. The file remembers its grid (``sweep.json``): resuming with another scenario or grid
in the same directory is refused.

Every point is built and validated in the parent process before anything runs, so a bad key
or value stops the sweep at once with one line (exit status 2); a run that fails later (a
numerical failure, a non-feasible pose) is recorded as an ``error`` row and the sweep goes on.
"""

from __future__ import annotations

import csv
import gc
import hashlib
import io
import itertools
import json
import logging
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

from cdprfollow.errors import CdprFollowError, ScenarioError
from cdprfollow.files import write_text_atomic
from cdprfollow.study import budget, rundir
from cdprfollow.study.signals import interruptible

_log = logging.getLogger(__name__)

CONNECT_TIMEOUT = "10s"
"""How long ``--scheduler`` waits for the Dask scheduler to answer."""

DASK_RETRIES = 2
"""How many times a Dask run whose worker was lost is submitted again."""

MAX_RUNS = 100_000
"""Most runs (grid points × seeds) one sweep or comparison takes: about a CPU-week of the
default scenario. A larger study is several sweeps (``--first-seed``) into other directories."""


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
    """Rows of a results CSV (empty list if it does not exist).

    Raises:
        SweepError: the file is not a results CSV (not UTF-8 text, no ``run_id`` column, a row
            with more cells than the header).
    """
    return _read_table(Path(path))[1]


def _read_table(path: Path) -> tuple[list[str] | None, list[dict[str, str]]]:
    """(header, rows) of a results CSV, validated; (None, []) for a missing or empty file."""
    if not path.exists() or path.stat().st_size == 0:
        return None, []
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            body = list(reader)
    except (UnicodeDecodeError, csv.Error) as exc:
        raise SweepError(f"{path}: not a results CSV ({exc}); move it away or choose another "
                         f"directory") from None
    if not header or "run_id" not in header or "status" not in header:
        raise SweepError(f"{path}: not a results CSV (its header has no run_id/status "
                         f"column); move it away or choose another directory")
    rows = []
    for number, cells in enumerate(body, start=2):
        if not cells:
            continue
        if len(cells) != len(header):
            raise SweepError(f"{path}, line {number}: {len(cells)} cells for {len(header)} "
                             f"columns; the file is damaged (move it away to start anew)")
        rows.append(dict(zip(header, cells)))
    return header, rows


def _drop_partial_line(path: Path) -> None:
    """Cut a last line left unfinished by a killed process (every row ends with a newline)."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


class _ResultsWriter:
    """Writes each run's row to the results CSV as soon as it is done.

    A row is appended (one flushed line) when the header already has its columns and its run
    id is new. Otherwise — the first row, an ``ok`` row after error rows only (which carry
    five columns), a point run again by ``--retry-failed`` — the whole file is rewritten
    atomically with the union of the columns and the run's old row replaced, so no metric is
    dropped and no run id appears twice.
    """

    def __init__(self, path: Path, grid_keys: list[str]) -> None:
        self.path = path
        self.lead = ["run_id", *grid_keys, "seed", "status", "error"]
        self.header, self.rows = _read_table(path)
        self._ids = {r.get("run_id") for r in self.rows}  # a row's check is O(1), not O(rows)

    def write(self, row: dict[str, Any]) -> None:
        cells = {k: _cell(v) for k, v in row.items()}
        known = self.header is not None and cells.keys() <= set(self.header)
        fresh = cells["run_id"] not in self._ids
        self._ids.add(cells["run_id"])
        if known and fresh:
            assert self.header is not None
            self.rows.append(cells)
            with self.path.open("a", newline="", encoding="utf-8") as fh:
                csv.DictWriter(fh, fieldnames=self.header, restval="").writerow(cells)
                fh.flush()
            return
        self.rows = [r for r in self.rows if r.get("run_id") != cells["run_id"]] + [cells]
        columns = set().union(*self.rows) | set(self.header or ())
        self.header = self.lead + sorted(columns - set(self.lead))
        text = io.StringIO()
        w = csv.DictWriter(text, fieldnames=self.header, restval="")
        w.writeheader()
        w.writerows(self.rows)
        write_text_atomic(self.path, text.getvalue())

    def close(self) -> None:
        """Nothing is held back: every row is on disk when :meth:`write` returns."""


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else repr(v))
    if isinstance(v, bool):
        return str(v).lower()
    return "" if v is None else v


# -- executors -------------------------------------------------------------------------------


class _Progress:
    """The progress bar of a sweep on stderr: done/total, failures, elapsed, remaining.

    Drawn by tqdm (a dependency); where tqdm cannot be imported, one self-rewriting line of
    the same content.
    """

    def __init__(self, total: int, initial: int, label: str, enabled: bool) -> None:
        self.total, self.done, self.label, self.enabled = total, initial, label, enabled
        self.failed = 0
        self._initial = initial
        self._start = time.perf_counter()
        self._width = 0
        self._tqdm: Any = None
        if enabled:
            try:
                import importlib

                tqdm = importlib.import_module("tqdm").tqdm
            except ImportError:
                pass
            else:
                self._tqdm = tqdm(total=total, initial=initial, desc=label, file=sys.stderr,
                                  unit="run", dynamic_ncols=True, leave=True,
                                  bar_format="{desc}: {percentage:3.0f}%|{bar:24}| "
                                             "{n_fmt}/{total_fmt} runs{postfix}, {elapsed} "
                                             "elapsed, ~{remaining} left")
        self._draw()

    def update(self, n: int = 1, failed: bool = False) -> None:
        self.done += n
        self.failed += int(failed)
        if self._tqdm is not None:
            if failed:
                self._tqdm.set_postfix_str(f"{self.failed} failed", refresh=False)
            self._tqdm.update(n)
            return
        self._draw()

    def _draw(self) -> None:
        if not self.enabled or self._tqdm is not None:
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
        if self._tqdm is not None:
            self._tqdm.close()  # leaves the last state and a newline
        elif self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _clock(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _progress(total: int, initial: int, label: str) -> _Progress:
    """A progress bar on stderr whenever stderr is a terminal (whatever stdout is); silent
    otherwise, when CI is set or under ``cdpr-follow -q`` (the ``cdprfollow`` logger set above
    INFO)."""
    quiet = (not sys.stderr.isatty()) or os.environ.get("CI", "").lower() in ("1", "true", "yes") \
        or logging.getLogger("cdprfollow").level > logging.INFO  # cdpr-follow -q
    return _Progress(total, initial, label, enabled=not quiet)


WORKER_BLAS_THREADS = 1
"""BLAS threads of each pool worker. A run works on tiny matrices (its loop already runs on
one BLAS thread); W workers with one BLAS thread per core each would put W × cores threads
on the machine's cores during a run's build and metrics."""


def _init_worker(parent: int) -> None:
    """Pool worker initializer: one BLAS thread (:data:`WORKER_BLAS_THREADS`), and
    :func:`_watch_parent`."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=WORKER_BLAS_THREADS, user_api="blas")  # for the worker's life
    _watch_parent(parent)


def _watch_parent(parent: int, period: float = 0.5) -> None:
    """The pool worker obeys its parent, and ends when the parent is gone.

    A worker is forked from a sweep that turns SIGINT/SIGTERM into ``RunInterrupted``; it
    takes back the default SIGTERM (so that the pool's ``terminate`` ends it at once, wherever
    it is) and ignores SIGINT (a Ctrl-C reaches the whole process group; the sweep decides).
    A pool's workers are not killed with the sweep's process (SIGKILL cannot be caught): each
    worker polls its parent id and exits when it changes (the worker was re-parented).
    """
    import signal
    import threading

    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(period)

    threading.Thread(target=watch, name="cdpr-follow-parent-watch", daemon=True).start()


def _indexed_run(job: tuple[int, dict[str, Any]]) -> tuple[int, dict[str, Any]]:
    """``(i, run_point(data))``: a pool task that says which job it was."""
    i, data = job
    return i, run_point(data)


def _run_local(jobs: list[tuple[Point, dict[str, Any]]], workers: int
               ) -> Iterator[tuple[Point, dict[str, Any]]]:
    """Each job's row, in the order they finish, on a pool of ``workers`` processes.

    An interrupted sweep (SIGINT/SIGTERM, or the caller closing this generator) terminates
    the pool at once: :meth:`multiprocessing.pool.Pool.terminate` stops the workers and its
    queues without waiting for them, and each worker also ends by itself when the sweep's
    process is gone (:func:`_watch_parent`, for a SIGKILL). The workers are forked after the
    run's modules are imported here, with the parent's objects frozen (:func:`gc.freeze`),
    and run on one BLAS thread each (:func:`_init_worker`).
    """
    if workers <= 1 or len(jobs) <= 1:
        for point, data in jobs:
            yield point, run_point(data)
        return
    import multiprocessing

    # what a run imports (about a second of CPU): once here, shared by the forked workers,
    # rather than once in each worker's first run
    import cdprfollow.study.experiment  # noqa: F401

    # the parent's objects out of the workers' garbage collections: a full collection in a
    # worker would otherwise write to every one of them, copying their pages (≈ 20 MB more
    # private memory per worker, and its page faults in the first run)
    gc.freeze()
    try:
        pool = multiprocessing.Pool(processes=min(workers, len(jobs)),
                                    initializer=_init_worker, initargs=(os.getpid(),))
    finally:
        gc.unfreeze()
    try:
        tasks = [(i, data) for i, (_, data) in enumerate(jobs)]
        for i, row in pool.imap_unordered(_indexed_run, tasks):
            yield jobs[i][0], row
    except BaseException:
        pool.terminate()
        pool.join()
        raise
    pool.close()
    pool.join()


def _connect_dask(address: str) -> Any:
    """A Dask ``Client`` of the scheduler at ``address``.

    Raises:
        SweepError: Dask distributed is not installed, or the scheduler does not answer.
    """
    try:
        from distributed import Client
    except ImportError:
        raise SweepError("--scheduler needs Dask distributed: pip install "
                         "'cdpr-follow[sweep]'") from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT)
    except Exception as exc:  # noqa: BLE001 — a bad address or an unreachable scheduler
        raise SweepError(f"--scheduler {address}: cannot connect "
                         f"({type(exc).__name__}: {exc})".replace("\n", " ")) from None


def _run_dask(jobs: list[tuple[Point, dict[str, Any]]], client: Any
              ) -> Iterator[tuple[Point, dict[str, Any]]]:
    """Run the jobs on the cluster of ``client`` (closed at the end)."""
    from distributed import as_completed

    try:
        futures = {}
        for point, data in jobs:
            # a worker lost mid-run is retried elsewhere instead of giving an error row
            fut = client.submit(run_point, data, key=f"cdpr-follow-{point.run_id}-{time.time_ns()}",
                                pure=False, retries=DASK_RETRIES)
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
              on_row: Callable[[Point, dict[str, Any]], None] | None = None,
              announce: str | None = None) -> SweepSummary:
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
        announce: a progress line logged (INFO) once every point is validated, the directory
            checked and the scheduler reached, just before the first run: whatever refuses
            the sweep is then the only line the user sees.

    Raises:
        ScenarioError, SweepError: on a bad grid, override or output directory (before any
            run).
    """
    from cdprfollow.study.scenario import load_scenario

    if not seeds:
        raise SweepError("--seeds: expected at least one seed")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise SweepError(f"--workers: expected at least 1, got {workers}")
    if scheduler is not None and not str(scheduler).strip():
        raise SweepError("--scheduler: expected an address such as tcp://127.0.0.1:8786")
    overlap = set(grid) & {o.split("=", 1)[0].strip() for o in overrides}
    if overlap:
        raise SweepError(f"--set and --grid both give {', '.join(sorted(overlap))}")
    if "simulation.seed" in grid:
        raise SweepError("--grid simulation.seed: use --seeds (and --first-seed) instead")
    check_size(grid, len(seeds))
    points = grid_points(grid, seeds)
    ids = [p.run_id for p in points]
    if len(set(ids)) != len(ids):
        raise SweepError("the grid has repeated points")
    # build and validate every point (fields and run limits) before anything is written or run
    scenarios = {}
    for p in points:
        s = load_scenario(scenario, [*overrides, *p.overrides], seed=p.seed)
        try:
            budget.check(s)
        except ScenarioError as exc:
            raise SweepError(f"{p.run_id}: {str(exc).replace(' or pass --allow-large', '')}") \
                from None
        scenarios[p.run_id] = s
    meta = {"scenario": str(scenario), "overrides": list(overrides), "grid": grid,
            "scenario_sha256": _scenario_digest(load_scenario(scenario, list(overrides)))}
    with rundir.locked(Path(out)) as out_dir:
        path = _check_sweep_dir(out_dir, results_name, meta)
        done = {row.get("run_id", ""): row.get("status", "") for row in read_rows(path)}
        skip = {rid for rid, st in done.items()
                if st == "ok" or (st == "error" and not retry_failed)}
        jobs = [(p, scenarios[p.run_id].to_dict()) for p in points if p.run_id not in skip]
        client = _connect_dask(scheduler) if jobs and scheduler else None
        if announce:
            _log.info(announce)
        _log.debug(f"{path}: {len(points) - len(jobs)} of {len(points)} runs already done")
        writer = _ResultsWriter(path, list(grid))
        bar = _progress(len(points), len(points) - len(jobs), label)
        start = time.perf_counter()
        failed = 0
        # SIGINT/SIGTERM raise RunInterrupted: the rows on disk are whole, the pool is
        # stopped, and the same command resumes
        with interruptible():
            try:
                rows: Iterator[tuple[Point, dict[str, Any]]] = iter(())
                if client is not None:
                    rows = _run_dask(jobs, client)
                elif jobs:
                    rows = _run_local(jobs, workers if workers is not None
                                      else (os.cpu_count() or 1))
                for point, row in rows:
                    full = {"run_id": point.run_id, **dict(point.values), "seed": point.seed,
                            **row}
                    writer.write(full)
                    _log.debug(f"{point.run_id}: {row.get('status')}"
                               + (f" ({row.get('error')})" if row.get("error") else ""))
                    failed += row.get("status") != "ok"
                    bar.update(1, failed=row.get("status") != "ok")
                    if on_row is not None:
                        on_row(point, full)
            finally:
                close = getattr(rows, "close", None)
                if close is not None:
                    close()  # an interrupted sweep stops its pool now, not at exit
                writer.close()
                bar.close()
                if client is not None:
                    client.close()  # also when the generator never started
    return SweepSummary(path, len(points), len(points) - len(jobs), len(jobs), failed,
                        time.perf_counter() - start)


def write_sweep_summary(summary: SweepSummary, scenario: str, grid: dict[str, list[str]],
                        seeds: Sequence[int], metrics: Sequence[tuple[str, str]],
                        overrides: Sequence[str] = (), figures: bool = True
                        ) -> tuple[Path, list[Path]]:
    """``summary.md`` and one figure per grid key beside a sweep's results (the median and
    the 5–95 % band over ``seeds`` of each of ``metrics``, ``(column, label)`` pairs such as
    :data:`cdprfollow.study.compare.SUMMARY_METRICS`)."""
    from cdprfollow.study import sweep_summary

    wanted = {float(x) for x in seeds}
    rows = [r for r in load_results(summary.path, text_columns=list(grid))
            if r.get("seed") in wanted]
    return sweep_summary.write_summary(summary.path.parent, f"Sweep of `{scenario}`", rows,
                                       grid, metrics, seeds, overrides, figures=figures)


def _scenario_digest(s: Any) -> str:
    """SHA-256 of a scenario's content (its validated fields, seed left out).

    Resuming compares content, not the scenario's name or path: an edited TOML file under
    the same name is another sweep.
    """
    data = s.to_dict()
    data.get("simulation", {}).pop("seed", None)
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def _check_sweep_dir(out: Path, results_name: str, meta: dict[str, Any]) -> Path:
    """The results path in ``out``, after checking that ``out`` holds no other sweep.

    Writes ``sweep.json`` (the sweep's identity) when the directory holds none.

    Raises:
        SweepError: another scenario, scenario content, override or grid; a results file
            without its ``sweep.json``; a damaged ``sweep.json``.
    """
    meta_path = out / (Path(results_name).stem + ".json" if results_name != "results.csv"
                       else "sweep.json")
    path = out / results_name
    if rundir.holds_run(out):
        raise SweepError(f"--out {out}: holds a run ({rundir.MARKER_NAME}); choose another "
                         f"directory")
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise SweepError(f"--out {out}: {meta_path.name} is damaged ({exc}); move the "
                             f"directory away or choose another") from None
        if not isinstance(old, dict):
            raise SweepError(f"--out {out}: {meta_path.name} holds no sweep description; "
                             f"move the directory away or choose another")
        if path.exists() and {k: old.get(k) for k in meta} != meta:
            what = "content of the scenario file" if all(
                old.get(k) == meta[k] for k in meta if k != "scenario_sha256") \
                else "scenario or grid"
            raise SweepError(f"--out {out}: holds a sweep of another {what} "
                             f"({old.get('scenario')}, {old.get('grid')}); choose another "
                             f"directory")
    elif path.exists() and path.stat().st_size > 0:
        raise SweepError(f"--out {out}: {results_name} exists without {meta_path.name}; "
                         f"choose another directory")
    write_text_atomic(meta_path, json.dumps(meta, indent=2) + "\n")
    if path.exists():
        _drop_partial_line(path)  # a row cut by a killed process is run again
    return path


def check_size(grid: dict[str, list[str]], n_seeds: int) -> int:
    """The number of runs of ``grid`` × ``n_seeds`` seeds, within :data:`MAX_RUNS`.

    Raises:
        SweepError: more runs than :data:`MAX_RUNS`.
    """
    n = n_seeds * math.prod(len(v) for v in grid.values())
    if n > MAX_RUNS:
        raise SweepError(f"--grid and --seeds give {n:.3g} runs, more than the limit of "
                         f"{MAX_RUNS:,} per sweep; split the study (--first-seed, other --out)")
    return n


def seeds_from(n: int, first: int = 0) -> list[int]:
    """``--seeds N --first-seed F`` → [F, …, F+N−1].

    Raises:
        SweepError: N < 1, N over :data:`MAX_RUNS`, or F < 0.
    """
    if n < 1:
        raise SweepError(f"--seeds: expected at least 1, got {n}")
    if n > MAX_RUNS:
        raise SweepError(f"--seeds: expected at most {MAX_RUNS:,} (the runs of one sweep), "
                         f"got {n}")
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

"""Sweeps without overhead: the sweep engine against in-process runs, and its scaling.

Three measurements of the default scenario (``acrobot``), ``RUNS`` seeds each, in the same
process, interleaved ``REPS`` times (in-process, one worker, two workers, again …) so that
each sees the same machine load, the best of each kept:

* in-process: ``run_experiment(load_scenario("acrobot", seed=s))`` one after the other (the
  scenario's loading and the run's metrics included, as a sweep's run has them);
* ``run_sweep(..., workers=1)``: the whole call (validation of every point, the runs, each
  row's extra metrics, ``results.csv``) over the number of runs; target ≤ 1.15× the
  in-process run;
* ``run_sweep(..., workers=2)``: its speed-up over one worker (target ≥ 1.8×; on a machine
  whose two cores are busy with other work this cannot be met and says so little).

The two-worker speed-up is split in two, from the times at which the rows reach the parent
(``run_sweep``'s ``on_row``):

* the **steady state** (the target): the time per run once every worker has delivered its
  first row — (last row − W-th row) / (RUNS − W) for W workers — one worker's over two
  workers'. This is a long sweep's throughput, which is what a study of hundreds of runs
  gets;
* the **fixed cost per sweep**: the whole sweep's wall time minus RUNS × its steady time
  per run (the parent's validation of every point before anything runs, the pool's start
  and stop, each worker's first run — imports, copy-on-write of the forked memory — and the
  last round's imbalance), in seconds and in runs; and the whole sweep's speed-up
  (information), which this fixed cost lowers the more the fewer the runs.

``RUNS = 8`` (it was 4): with 4 runs, two workers run two rounds and the steady state would
rest on one interval; 8 runs give three rounds after the first, and amortise the fixed cost
over twice as many runs in the whole-sweep ratio. The two-worker sweep was measured once
against the best of two one-worker sweeps, which biased the speed-up down; now each of the
three measurements is the best of ``REPS`` = 3 alike (three, not two: on a shared 2-core
machine one disturbed repetition in two is common). The steady time per run is the best
over the repetitions; the fixed cost is that of the sweep with the least wall time (its
own steady time subtracted, so the two parts add up to that sweep's wall time; a
disturbed repetition can make it come out negative, which then says the measurement is
noise, not the engine).

Memory per worker: the peak resident set of the pool's worker processes
(``getrusage(RUSAGE_CHILDREN)``, the largest child), most of it pages shared with the parent
that forked it; on Linux also a worker's proportional set size (PSS, the shared pages split
between the processes that share them) and its private memory, the largest seen on any row
(``/proc/PID/smaps_rollup`` of the live workers); and of this process after the one-worker
sweep, which runs in it. As information, the CPU time per run of the two-worker sweep (its
process and its workers) over an in-process run's: the engine's own cost, which a busy
machine does not hide the way it hides the wall-clock speed-up; and the parent's own CPU
time per run during it. Last, the cores the two-worker sweep got (its CPU time over its wall
time) and the load average when the measurements began: two workers cannot run 1.8× as
fast as one on less than 1.8 cores, so when that row is lower, the speed-up rows measure
the machine's other work, not the engine.
"""

from __future__ import annotations

import multiprocessing
import os
import resource
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.scenario import load_scenario
from cdprfollow.study.sweep import run_sweep

RUNS = 8
REPS = 3
TARGET_OVERHEAD = 1.15
TARGET_SCALING = 1.8


def _cpu_s(who: int | None = None) -> float:
    """CPU time (s) of this process and of its finished children (or of ``who`` only)."""
    total = 0.0
    for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN) if who is None else (who,):
        r = resource.getrusage(w)
        total += r.ru_utime + r.ru_stime
    return total


def _in_process(seeds: list[int]) -> tuple[float, float]:
    """(wall s, CPU s) per run."""
    start, cpu = time.perf_counter(), _cpu_s()
    for seed in seeds:
        run_experiment(load_scenario("acrobot", seed=seed), make_figures=False)
    return (time.perf_counter() - start) / len(seeds), (_cpu_s() - cpu) / len(seeds)


@dataclass
class _Sweep:
    """One sweep's times (s) and its workers' memory (MB)."""

    workers: int
    wall: float = 0.0
    cpu: float = 0.0                    # the sweep's process and its workers
    parent_cpu: float = 0.0
    rows: list[float] = field(default_factory=list)   # when each row reached the parent
    pss_mb: float = 0.0
    private_mb: float = 0.0

    @property
    def steady(self) -> float:
        """Wall time per run once every worker has delivered its first row."""
        w = min(self.workers, len(self.rows) - 1)
        return (self.rows[-1] - self.rows[w - 1]) / (len(self.rows) - w)

    @property
    def fixed(self) -> float:
        """The sweep's wall time beyond its runs at the steady rate."""
        return self.wall - len(self.rows) * self.steady


def _smaps_mb(pid: int) -> tuple[float, float]:
    """(PSS, private) MB of a live process (Linux), or (0, 0)."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return 0.0, 0.0
    kb = {}
    for line in text.splitlines()[1:]:
        parts = line.split()
        if len(parts) >= 2 and parts[1].isdigit():
            kb[parts[0].rstrip(":")] = int(parts[1])
    return kb.get("Pss", 0) / 1024.0, \
        (kb.get("Private_Clean", 0) + kb.get("Private_Dirty", 0)) / 1024.0


def _sweep(seeds: list[int], workers: int) -> _Sweep:
    out = _Sweep(workers)

    def on_row(point: Any, row: dict[str, Any]) -> None:
        out.rows.append(time.perf_counter() - start)
        for child in multiprocessing.active_children():
            pss, private = _smaps_mb(child.pid or 0)
            out.pss_mb, out.private_mb = max(out.pss_mb, pss), max(out.private_mb, private)

    with tempfile.TemporaryDirectory() as tmp:
        start, cpu, own = time.perf_counter(), _cpu_s(), _cpu_s(resource.RUSAGE_SELF)
        summary = run_sweep("acrobot", {}, seeds, Path(tmp) / "sweep", workers=workers,
                            on_row=on_row)
        out.wall = time.perf_counter() - start
        out.cpu, out.parent_cpu = _cpu_s() - cpu, _cpu_s(resource.RUSAGE_SELF) - own
    if summary.failed:
        raise AssertionError(f"{summary.failed} sweep run(s) failed")
    return out


def _max_rss_mb(who: int) -> float:
    return resource.getrusage(who).ru_maxrss / 1024.0            # Linux: kB


def run() -> list[dict]:
    seeds = list(range(RUNS))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    _in_process(seeds[:1])                                           # warm up
    single: list[tuple[float, float]] = []
    one: list[_Sweep] = []
    two: list[_Sweep] = []
    for _ in range(REPS):
        single.append(_in_process(seeds))
        one.append(_sweep(seeds, 1))
        two.append(_sweep(seeds, 2))
    rss_self = _max_rss_mb(resource.RUSAGE_SELF)
    rss_worker = _max_rss_mb(resource.RUSAGE_CHILDREN)
    t_single, c_single = min(single)
    s_one, s_two = min(one, key=lambda s: s.wall), min(two, key=lambda s: s.wall)
    t_one, t_two = s_one.wall / RUNS, s_two.wall / RUNS
    steady_one, steady_two = min(s.steady for s in one), min(s.steady for s in two)
    fixed_two, steady_best = s_two.fixed, s_two.steady
    overhead = t_one / t_single
    scaling = steady_one / steady_two
    pss = max(s.pss_mb for s in two)
    private = max(s.private_mb for s in two)
    memory = (f", PSS {pss:.0f} MB, private {private:.0f} MB" if pss else "")
    return [
        {"name": f"sweep, 1 worker, per run ({RUNS} runs; ratio = sweep / in-process run)",
         "median_us": t_one * 1e6, "ref_median_us": t_single * 1e6, "ratio": overhead,
         "target": f"≤ {TARGET_OVERHEAD:g}× an in-process run",
         "pass": overhead <= TARGET_OVERHEAD},
        {"name": "sweep, 2 workers against 1, steady state per run (ratio = speed-up)",
         "median_us": steady_two * 1e6, "ref_median_us": steady_one * 1e6, "ratio": scaling,
         "target": f"≥ {TARGET_SCALING:g}× one worker", "pass": scaling >= TARGET_SCALING},
        {"name": "sweep, 2 workers: fixed cost per sweep (ratio = in runs at the 2-worker "
                 "steady rate; information)",
         "median_us": fixed_two * 1e6, "ref_median_us": steady_best * 1e6,
         "ratio": fixed_two / steady_best, "target": "", "pass": None},
        {"name": f"sweep, 2 workers against 1, whole sweep of {RUNS} runs, fixed cost "
                 f"included (ratio = speed-up; information)",
         "median_us": t_two * 1e6, "ref_median_us": t_one * 1e6, "ratio": t_one / t_two,
         "target": "", "pass": None},
        {"name": "sweep, 1 worker: CPU time per run over an in-process run's (information)",
         "median_us": s_one.cpu / RUNS * 1e6, "ref_median_us": c_single * 1e6,
         "ratio": s_one.cpu / RUNS / c_single, "target": "", "pass": None},
        {"name": "sweep, 2 workers: CPU time per run (sweep and workers) over an in-process "
                 "run's (information)",
         "median_us": s_two.cpu / RUNS * 1e6, "ref_median_us": c_single * 1e6,
         "ratio": s_two.cpu / RUNS / c_single, "target": "", "pass": None},
        {"name": "sweep, 2 workers: the parent's own CPU time per run over an in-process "
                 "run's (information)",
         "median_us": s_two.parent_cpu / RUNS * 1e6, "ref_median_us": c_single * 1e6,
         "ratio": s_two.parent_cpu / RUNS / c_single, "target": "", "pass": None},
        {"name": f"sweep, 2 workers: cores it got, CPU over wall time (information; load "
                 f"average {load:.1f} when the sweeps began)",
         "median_us": None, "ref_median_us": None, "ratio": s_two.cpu / s_two.wall,
         "target": "", "pass": None},
        {"name": f"sweep memory: a pool worker's peak RSS {rss_worker:.0f} MB{memory}; "
                 f"the one-worker (in-process) sweep's peak RSS {rss_self:.0f} MB", "pass": None},
    ]


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from run import format_table

    print(format_table(run()))

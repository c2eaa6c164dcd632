"""Compare fusion laws on the same scenario and seeds (``cdpr-follow compare``).

``cdpr-follow compare [SCENARIO] --laws gpm,pbvs,ivw --seeds 5 --out DIR`` is a sweep over
``task.law`` (:mod:`cdprfollow.study.sweep`, so it runs in parallel, resumes, and can use a Dask
cluster) that writes:

* ``comparison.csv`` — one row per law and seed: every metric of ``metrics.json`` (flattened)
  plus the ground-truth extras of :func:`cdprfollow.study.sweep.extra_metrics`;
* ``summary.md`` — per law, the median, the 5–95 % band and the spread (min–max over seeds)
  of the main metrics, and the ratio of each law's median main-task error to the first law's;
* ``comparison.png`` — every seed's value per law, medians marked;
* ``summary_task.law.png`` — each metric of ``summary.md`` per law: median and 5–95 % band
  over the seeds (:mod:`cdprfollow.study.sweep_summary`, as a sweep draws each grid axis).

Main-task error = the *true* |final_distance_error_mm| (true beams on the true surface, no
noise, no calibration offset), not what the sensors read.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cdprfollow.control.fusion import LAW_NAMES
from cdprfollow.files import write_text_atomic
from cdprfollow.study import sweep_summary
from cdprfollow.study.sweep import SweepError, SweepSummary, load_results, run_sweep

SUMMARY_METRICS: tuple[tuple[str, str], ...] = (
    ("abs_final_distance_error_mm", "final |distance error| (true), mm"),
    ("true_rms_after_settling_mm", "RMS true distance error after settling, mm"),
    ("true_rms_steady_mm", "RMS true distance error, last 5 s, mm"),
    ("max_true_transient_mm", "max true |distance error| after settling (crease), mm"),
    ("max_transient_mm", "max measured |e1| after settling, mm"),
    ("reconvergence_time_s", "reconvergence after the crease, s"),
    ("final_orientation_error_deg", "final orientation error (true), °"),
    ("final_position_error_mm", "final tangential position error (true), mm"),
    ("tension_min_n", "lowest cable tension, N"),
    ("motion.true.mean.rms_mm", "mean-of-beams deviation while moving, RMS (true, above the "
                                "floor), mm"),
    ("motion.true.mean.max_mm", "mean-of-beams deviation while moving, max (true), mm"),
    ("motion.true.max_beam_mm", "worst beam's deviation while moving, max (true), mm"),
    ("motion.tilt.off_creases.rms_deg", "tilt deviation off the creases, RMS (true), °"),
    ("surface_map.shape_rms_mm", "surface map shape error after registration, RMS, mm"),
)
"""(column, label) of the metrics in ``summary.md``."""


def parse_laws(text: str) -> list[str]:
    """``"gpm,pbvs"`` → ``["gpm", "pbvs"]``, checked against the known laws."""
    laws = [x.strip() for x in text.split(",") if x.strip()]
    if not laws:
        raise SweepError("--laws: expected a comma-separated list, e.g. gpm,pbvs,ivw")
    bad = [x for x in laws if x not in LAW_NAMES]
    if bad:
        raise SweepError(f"--laws: unknown law {bad[0]!r}; expected some of "
                         f"{', '.join(LAW_NAMES)}")
    if len(set(laws)) != len(laws):
        raise SweepError(f"--laws {text!r}: a law is listed twice")
    return laws


@dataclass
class LawStats:
    """Per-law statistics of one metric over the seeds."""

    median: float
    lo: float
    hi: float
    q25: float
    q75: float
    n: int
    p5: float = math.nan
    p95: float = math.nan


def stats(values: Sequence[float]) -> LawStats:
    """Median, min, max, quartiles and 5 % / 95 % percentiles of the finite values."""
    v = np.asarray([x for x in values if isinstance(x, (int, float)) and math.isfinite(x)],
                   dtype=float)
    if v.size == 0:
        nan = math.nan
        return LawStats(nan, nan, nan, nan, nan, 0)
    p5, q25, med, q75, p95 = np.percentile(v, [5, 25, 50, 75, 95])
    return LawStats(float(med), float(v.min()), float(v.max()), float(q25), float(q75), v.size,
                    float(p5), float(p95))


def summarise(rows: list[dict[str, Any]], laws: Sequence[str]
              ) -> dict[str, dict[str, LawStats]]:
    """``{law: {metric: LawStats}}`` over the ``ok`` rows of ``comparison.csv``."""
    out: dict[str, dict[str, LawStats]] = {}
    for law in laws:
        sel = [r for r in rows if r.get("task.law") == law and r.get("status") == "ok"]
        out[law] = {key: stats([r.get(key, math.nan) for r in sel]) for key, _ in SUMMARY_METRICS}
        frac = (sum(1 for r in sel if r.get("completed") is True) / len(sel)) if sel else math.nan
        out[law]["completed"] = LawStats(frac, frac, frac, frac, frac, len(sel))
    return out


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return "–"
    a = abs(x)
    return f"{x:.3g}" if a < 1000 else f"{x:.0f}"


def summary_markdown(scenario: str, summary: dict[str, dict[str, LawStats]],
                     seeds: Sequence[int], overrides: Sequence[str] = ()) -> str:
    """The Markdown summary table (median, 5–95 % band, min–max over seeds) and the error
    ratios."""
    laws = list(summary)
    lines = [f"# Comparison of fusion laws on `{scenario}`", ""]
    lines.append(f"Seeds {seeds[0]}–{seeds[-1]} ({len(seeds)} runs per law)"
                 + (f", overrides: {', '.join(f'`{o}`' for o in overrides)}" if overrides else "")
                 + ". Each cell: median [5 % – 95 %] (min – max) over the seeds. Distance "
                   "errors are true (ground truth), not measured.")
    lines.append("")
    lines.append("| metric | " + " | ".join(f"`{law}`" for law in laws) + " |")
    lines.append("|---|" + "---|" * len(laws))
    for key, label in SUMMARY_METRICS:
        cells = []
        for law in laws:
            st = summary[law][key]
            cells.append(f"{_fmt(st.median)} [{_fmt(st.p5)} – {_fmt(st.p95)}] "
                         f"({_fmt(st.lo)} – {_fmt(st.hi)})" if st.n else "–")
        lines.append(f"| {label.replace('|', chr(92) + '|')} | " + " | ".join(cells) + " |")
    cells = [f"{summary[law]['completed'].median:.0%}" if summary[law]["completed"].n else "–"
             for law in laws]
    lines.append("| runs completed (path done, reconverged) | " + " | ".join(cells) + " |")
    ref = laws[0]
    ref_med = summary[ref]["abs_final_distance_error_mm"].median
    lines.append("")
    lines.append(f"Median main-task error relative to `{ref}` "
                 f"({_fmt(ref_med)} mm):")
    lines.append("")
    for law in laws[1:]:
        med = summary[law]["abs_final_distance_error_mm"].median
        ratio = med / ref_med if ref_med > 0 else math.inf
        lines.append(f"* `{law}`: {_fmt(med)} mm, {ratio:.2f}× `{ref}`")
    return "\n".join(lines) + "\n"


def comparison_figure(rows: list[dict[str, Any]], laws: Sequence[str], path: Path,
                      title: str = "") -> None:
    """Strip plots of four metrics per law (every seed a dot, the median a bar), on
    logarithmic axes with plain tick labels."""
    from cdprfollow.study import figures

    plt = figures.plt
    panels = (("abs_final_distance_error_mm", "final |distance error| (true)", "mm"),
              ("true_rms_after_settling_mm", "RMS true distance error after settling", "mm"),
              ("max_true_transient_mm", "max true |distance error| after settling", "mm"),
              ("final_orientation_error_deg", "final orientation error (true)", "deg"))
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    x = np.arange(len(laws))
    for ax, (key, label, unit) in zip(axes.flat, panels):
        drawn = False
        for i, law in enumerate(laws):
            v = np.array([r.get(key, math.nan) for r in rows
                          if r.get("task.law") == law and r.get("status") == "ok"], dtype=float)
            v = v[np.isfinite(v) & (v > 0)]
            if v.size == 0:
                continue
            jitter = (np.arange(v.size) - (v.size - 1) / 2) * (0.3 / max(v.size, 1))
            ax.plot(i + jitter, v, "o", ms=4, alpha=0.7, color=f"C{i}",
                    label="one seed" if i == 0 else None)
            ax.hlines(np.median(v), i - 0.3, i + 0.3, color="k", lw=2,
                      label="median" if i == 0 else None)
            drawn = True
        ax.set_xticks(x, laws)
        if len(laws) > 4:  # long names side by side overlap: slant them
            ax.tick_params(axis="x", labelrotation=25)
            for t in ax.get_xticklabels():
                t.set_horizontalalignment("right")
        ax.set_xlim(-0.6, len(laws) - 0.4)
        ax.set_xlabel("fusion law (task.law)")
        ax.set_ylabel(f"{unit} (log scale)", fontsize=9)
        ax.set_title(label, fontsize=10)
        if drawn:
            ax.set_yscale("log")
            figures.plain_log_ticks(ax)
        ax.grid(True, which="both", alpha=0.3)
    axes.flat[0].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    figures.save(fig, path, dpi=110, tight=False)


@dataclass
class ComparisonResult:
    """What :func:`run_compare` produced."""

    sweep: SweepSummary
    summary: dict[str, dict[str, LawStats]]
    markdown: str
    csv_path: Path
    summary_path: Path
    figure_path: Path
    band_figure_path: Path | None = None


def run_compare(scenario: str, laws: Sequence[str], seeds: Sequence[int], out: Path, *,
                overrides: Sequence[str] = (), workers: int | None = None,
                scheduler: str | None = None, figure: bool = True,
                announce: str | None = None) -> ComparisonResult:
    """Run every law on the same scenario and seeds; write the CSV, summary and figure.

    ``announce`` is logged just before the first run (:func:`cdprfollow.study.sweep.run_sweep`).
    """
    out = Path(out)
    if any(o.split("=", 1)[0].strip() == "task.law" for o in overrides):
        raise SweepError("--set task.law: the laws are given by --laws")
    sw = run_sweep(scenario, {"task.law": list(laws)}, seeds, out, overrides=overrides,
                   workers=workers, scheduler=scheduler, results_name="comparison.csv",
                   label="compare", announce=announce)
    wanted = {float(x) for x in seeds}
    rows = [r for r in load_results(sw.path, text_columns=("task.law",))
            if r.get("seed") in wanted]
    summary = summarise(rows, laws)
    md = summary_markdown(scenario, summary, list(seeds), overrides)
    summary_path = out / "summary.md"
    write_text_atomic(summary_path, md)
    fig_path = out / "comparison.png"
    band_path = None
    if figure:
        comparison_figure(rows, laws, fig_path, title=f"{scenario}: {len(seeds)} seeds per law")
        band_path = sweep_summary.axis_figure(
            rows, {"task.law": list(laws)}, "task.law", SUMMARY_METRICS,
            out / sweep_summary.figure_name("task.law"),
            title=f"{scenario}: median and 5–95 % band over {len(seeds)} seeds per law")
    return ComparisonResult(sw, summary, md, sw.path, summary_path, fig_path, band_path)

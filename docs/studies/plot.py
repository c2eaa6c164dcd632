"""Figures and tables of docs/studies.md from the sweeps' results.csv files.

Usage (after the sweeps of docs/studies.md, which write runs/studies/*/results.csv):

    .venv/bin/python docs/studies/plot.py runs/studies docs/studies

Draws study1_robustness.png, study2_curvature.png, study2_crease.png and
study3_larger_robot.png (from docs/studies/larger_robot.py's outputs) into the second directory and prints
the Markdown tables quoted in docs/studies.md (study 2: runs/studies/curvature/R*/, written
by docs/studies/curvature.sh).
"""

from __future__ import annotations

import math
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cdprfollow.study.sweep import load_results, read_rows  # noqa: E402

LAW_STYLE = {"gpm": ("C0", "o"), "ivw": ("C3", "s"), "pbvs": ("C2", "^"),
             "gpm-full": ("C4", "D"), "gpm-classic": ("C1", "v")}


def _num(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def grouped(rows, keys, x_key, metric):
    """{group tuple: {x: [values over seeds]}} (error rows give NaN), plus failures."""
    out: dict = defaultdict(lambda: defaultdict(list))
    fails: dict = defaultdict(lambda: defaultdict(int))
    for r in rows:
        g = tuple(r[k] for k in keys)
        x = _num(r[x_key]) if x_key != "sensors.positions" else baseline(r[x_key])
        ok = r["status"] == "ok"
        out[g][x].append(_num(r.get(metric)) if ok else math.nan)
        if not ok or r.get("completed") is not True:
            fails[g][x] += 1
    return out, fails


def baseline(text: str) -> float:
    """Sensor baseline (m): the radius of the first sensor from the centre."""
    import json

    pts = np.asarray(json.loads(text), dtype=float)
    return float(np.linalg.norm(pts[0, :2]))


def line(ax, data, fails, label, color, marker, ls="-", scale=1.0):
    xs = sorted(data)
    med = [np.nanmedian(data[x]) if np.isfinite(data[x]).any() else math.nan for x in xs]
    lo = [np.nanmin(data[x]) if np.isfinite(data[x]).any() else math.nan for x in xs]
    hi = [np.nanmax(data[x]) if np.isfinite(data[x]).any() else math.nan for x in xs]
    xs_s = np.asarray(xs) * scale
    ax.plot(xs_s, med, ls=ls, marker=marker, color=color, label=label, ms=5)
    ax.fill_between(xs_s, lo, hi, color=color, alpha=0.15)
    for x, xv, m in zip(xs, xs_s, med):
        if fails[x]:
            ax.plot([xv], [m if np.isfinite(m) else np.nanmax(hi)], "x", color="k", ms=9, mew=2)


def study1(root: Path, out: Path) -> None:
    panels = (("camera", "camera.error_scale", "camera error scale (× the paper's camera)", 1.0),
              ("calibration", "sensors.calibration_std", "distance calibration σ (mm)", 1e3),
              ("model", "robot.errors.exit_point_std", "exit-point error σ (mm)", 1e3),
              ("stiffness", "robot.stiffness", "cable EA (kN)", 1e-3))
    metrics = (("abs_final_distance_error_mm", "final |distance error| (true), mm"),
               ("max_true_transient_mm", "max true |distance error|\nafter settling, mm"),
               ("final_orientation_error_deg", "final orientation error\n(true), °"),
               ("tension_min_n", "lowest true cable tension, N\n(dotted: 2 N margin)"))
    fig, axes = plt.subplots(len(metrics), len(panels), figsize=(15, 13), constrained_layout=True)
    for j, (name, key, xlabel, scale) in enumerate(panels):
        path = root / name / "results.csv"
        if not path.exists():
            continue
        rows = load_results(path, text_columns=("task.law", key))
        for i, (metric, ylabel) in enumerate(metrics):
            ax = axes[i, j]
            data, fails = grouped(rows, ["task.law"], key, metric)
            for (law,), d in sorted(data.items()):
                c, mk = LAW_STYLE.get(law, ("k", "."))
                line(ax, d, fails[(law,)], law, c, mk, scale=scale)
            if metric == "tension_min_n":
                ax.axhline(2.0, color="k", ls=":", lw=1)
            else:
                ax.set_yscale("log")
            if metric == "final_orientation_error_deg":
                ax.set_ylim(bottom=0.3)
            if key == "robot.stiffness":
                ax.set_xscale("log")
            ax.grid(True, which="both", alpha=0.3)
            if i == len(metrics) - 1:
                ax.set_xlabel(xlabel)
            if j == 0:
                ax.set_ylabel(ylabel)
            if i == 0 and j == 0:
                ax.legend(fontsize=8)
    fig.suptitle("Study 1 — robustness (median over 3 seeds, band min–max; × = a run not "
                 "completed: path not done, not reconverged, or failed)")
    fig.savefig(out / "study1_robustness.png", dpi=100)
    plt.close(fig)


def study2(root: Path, out: Path) -> None:
    paths = sorted((root / "curvature").glob("*/results.csv"))
    if not paths:
        return
    rows = [r for p in paths
            for r in load_results(p, text_columns=("task.law", "sensors.kind",
                                                   "sensors.positions", "surface.radius"))]
    metrics = (("max_true_transient_mm", "max true |distance error| after settling, mm"),
               ("abs_final_distance_error_mm", "final |distance error| (true), mm"),
               ("final_orientation_error_deg", "final orientation error (true), °"))
    kinds = ("ultrasonic", "laser")
    fig, axes = plt.subplots(len(metrics), 2, figsize=(12, 11), constrained_layout=True,
                             sharey="row")
    for j, kind in enumerate(kinds):
        sel = [r for r in rows if r["sensors.kind"] == kind]
        for i, (metric, ylabel) in enumerate(metrics):
            ax = axes[i, j]
            data, fails = grouped(sel, ["task.law", "sensors.positions"], "surface.radius",
                                  metric)
            for (law, pos), d in sorted(data.items(), key=lambda kv: (kv[0][0],
                                                                      baseline(kv[0][1]))):
                b = baseline(pos)
                color = {0.035: "C0", 0.07: "C1", 0.1: "C2"}.get(round(b, 3), "k")
                line(ax, d, fails[(law, pos)], f"{law}, baseline {b * 1e3:.0f} mm", color,
                     "o" if law == "gpm" else "D", ls="-" if law == "gpm" else "--")
            ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
            if i == 0:
                ax.set_title(f"{kind} sensors")
            if i == len(metrics) - 1:
                ax.set_xlabel("panel radius R (m)")
            ax.set_xscale("log")
            if j == 0:
                ax.set_ylabel(ylabel)
            if i == 0 and j == 1:
                ax.legend(fontsize=8)
    fig.suptitle("Study 2 — curvature: panel radius against the sensor baseline (median of 2 "
                 "seeds; × = a run not completed)")
    fig.savefig(out / "study2_curvature.png", dpi=100)
    plt.close(fig)


def study2_crease(root: Path, out: Path) -> None:
    path = root / "crease" / "results.csv"
    if not path.exists():
        return
    rows = load_results(path, text_columns=("task.law", "sensors.kind",
                                            "surface.crease_slope_deg"))
    metrics = (("max_true_transient_mm", "max true |distance error|\nafter settling, mm"),
               ("reconvergence_time_s", "reconvergence after\nthe crease, s"),
               ("tension_min_n", "lowest true cable tension, N"))
    fig, axes = plt.subplots(len(metrics), 2, figsize=(11, 9), constrained_layout=True,
                             sharey="row")
    for j, kind in enumerate(("ultrasonic", "laser")):
        sel = [r for r in rows if r["sensors.kind"] == kind]
        for i, (metric, ylabel) in enumerate(metrics):
            ax = axes[i, j]
            data, fails = grouped(sel, ["task.law"], "surface.crease_slope_deg", metric)
            for (law,), d in sorted(data.items()):
                c, mk = LAW_STYLE.get(law, ("k", "."))
                line(ax, d, fails[(law,)], law, c, mk)
            if metric != "tension_min_n":
                ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
            if i == 0:
                ax.set_title(f"{kind} sensors")
                if j == 1:
                    ax.legend(fontsize=8)
            if i == len(metrics) - 1:
                ax.set_xlabel("panel slope at the crease (°)")
            if j == 0:
                ax.set_ylabel(ylabel)
    fig.suptitle("Study 2b — the crease: slope between floor and panel (R = 0.9 m; median of "
                 "2 seeds; × = a run not completed)")
    fig.savefig(out / "study2_crease.png", dpi=100)
    plt.close(fig)


def study3(root: Path, out: Path) -> None:
    """Robot scale k = 1 (the default comparison, seeds 0–4), 2, 3 (larger_robot.py)."""
    sources = {1.0: root / "compare" / "comparison.csv",
               2.0: root / "larger_k2" / "comparison.csv",
               3.0: root / "larger_k3" / "comparison.csv"}
    if not all(p.exists() for p in sources.values()):
        return
    rows = []
    for k, p in sources.items():
        for r in load_results(p, text_columns=("task.law",)):
            if r["seed"] < 5:
                r["scale"] = k
                rows.append(r)
    metrics = (("abs_final_distance_error_mm", "final |distance error| (true), mm"),
               ("max_true_transient_mm", "max true |distance error| after settling, mm"),
               ("final_position_error_mm", "final tangential position error (true), mm"))
    fig, axes = plt.subplots(1, len(metrics), figsize=(15, 4.5), constrained_layout=True)
    for ax, (metric, label) in zip(axes, metrics):
        data, fails = grouped(rows, ["task.law"], "scale", metric)
        for (law,), d in sorted(data.items()):
            if law not in ("gpm", "ivw", "pbvs", "gpm-full"):
                continue
            c, mk = LAW_STYLE.get(law, ("k", "."))
            line(ax, d, fails[(law,)], law, c, mk)
        ax.set_yscale("log")
        ax.set_xticks([1, 2, 3], ["1 (ACROBOT)", "2", "3"])
        ax.set_xlabel("robot and scene scale k")
        ax.set_title(label, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Study 3 — a larger robot (same platform, sensors and camera; median of "
                 "seeds 0–4; × = a run not completed)")
    fig.savefig(out / "study3_larger_robot.png", dpi=100)
    plt.close(fig)


def table(path: Path, key: str, metrics, laws=None) -> str:
    rows = load_results(path, text_columns=("task.law", key))
    laws = laws or sorted({r["task.law"] for r in rows})
    xs = sorted({r[key] for r in rows}, key=_num)
    lines = [f"| {key} | law | " + " | ".join(m for m, _ in metrics) + " | completed |",
             "|---|---|" + "---|" * (len(metrics) + 1)]
    for x in xs:
        for law in laws:
            sel = [r for r in rows if r[key] == x and r["task.law"] == law]
            ok = [r for r in sel if r["status"] == "ok"]
            cells = []
            for m, fmt in metrics:
                v = [_num(r.get(m)) for r in ok]
                v = [a for a in v if math.isfinite(a)]
                cells.append(format(float(np.median(v)), fmt) if v else "–")
            done = sum(1 for r in ok if r.get("completed") is True)
            lines.append(f"| {x} | {law} | " + " | ".join(cells) + f" | {done}/{len(sel)} |")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    root = Path(argv[1]) if len(argv) > 1 else Path("runs/studies")
    out = Path(argv[2]) if len(argv) > 2 else Path("docs/studies")
    out.mkdir(parents=True, exist_ok=True)
    study1(root, out)
    study2(root, out)
    study2_crease(root, out)
    study3(root, out)
    m = (("abs_final_distance_error_mm", ".2f"), ("true_rms_after_settling_mm", ".2f"),
         ("max_true_transient_mm", ".1f"), ("final_orientation_error_deg", ".2f"),
         ("tension_min_n", ".1f"))
    for name, key in (("camera", "camera.error_scale"), ("calibration", "sensors.calibration_std"),
                      ("model", "robot.errors.exit_point_std"), ("stiffness", "robot.stiffness")):
        p = root / name / "results.csv"
        if p.exists():
            print(f"\n### {name}\n")
            print(table(p, key, m))
    paths = sorted((root / "curvature").glob("*/results.csv"))
    if paths:
        print("\n### curvature\n")
        print(curvature_table(paths))
    p = root / "crease" / "results.csv"
    if p.exists():
        print("\n### crease\n")
        rows = load_results(p, text_columns=("task.law", "sensors.kind",
                                             "surface.crease_slope_deg"))
        for kind in ("ultrasonic", "laser"):
            sub = root / f".crease_{kind}.csv"
            keep = [r for r in read_rows(p) if r["sensors.kind"] == kind]
            if keep:
                import csv

                with sub.open("w", newline="") as fh:
                    w = csv.DictWriter(fh, fieldnames=list(keep[0]))
                    w.writeheader()
                    w.writerows(keep)
                print(f"\n{kind}:\n")
                print(table(sub, "surface.crease_slope_deg", m + (("reconvergence_time_s", ".2f"),)))
                sub.unlink()
        del rows
    return 0


def curvature_table(paths) -> str:
    rows = [r for p in paths
            for r in load_results(p, text_columns=("task.law", "sensors.kind",
                                                   "sensors.positions", "surface.radius"))]
    groups: dict = defaultdict(list)
    for r in rows:
        groups[(r["sensors.kind"], r["task.law"], round(baseline(r["sensors.positions"]) * 1e3),
                _num(r["surface.radius"]))].append(r)
    lines = ["| sensors | law | baseline (mm) | R (m) | max true transient (mm) | final abs. "
             "error (mm) | final orientation (°) | completed |", "|---|---|---|---|---|---|---|---|"]
    for k in sorted(groups, key=lambda k: (k[0], k[1], k[2], -k[3])):
        rs = groups[k]
        ok = [r for r in rs if r["status"] == "ok"]

        def med(m):
            v = [_num(r.get(m)) for r in ok]
            v = [a for a in v if math.isfinite(a)]
            return f"{np.median(v):.2f}" if v else "–"
        done = sum(1 for r in ok if r.get("completed") is True)
        lines.append(f"| {k[0]} | {k[1]} | {k[2]} | {k[3]:g} | {med('max_true_transient_mm')} | "
                     f"{med('abs_final_distance_error_mm')} | "
                     f"{med('final_orientation_error_deg')} | {done}/{len(rs)} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv))

"""Draw docs/img/architecture.png: the package's layers and the data flow of one tick.

Run from the repository root: ``python docs/img/architecture.py`` (needs matplotlib).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

OUT = Path(__file__).with_suffix(".png")

BELIEF = "#dbe9f6"
TRUTH = "#fbe3d6"
STUDY = "#e4f2df"
PLAIN = "#eeeeee"

# (folder, what it holds, colour), lowest layer first
LAYERS = [
    ("errors", "typed errors", PLAIN),
    ("files", "atomic writes", PLAIN),
    ("model/", "spatial · cdpr · statics · tensions · robots", PLAIN),
    ("control/", "BELIEF: tasks · laws · batch · limits · baselines\n"
                 "monitoring · preflight · trajectory · controller", BELIEF),
    ("sim/", "TRUTH: world · surfaces · faults · perturb\nplants/ · sensors/", TRUTH),
    ("viz/", "foxglove_log · live · video", PLAIN),
    ("study/", "scenario · build · experiment · log · metrics\n"
               "report · figures · replay · sweep · compare", STUDY),
    ("ros2/", "controller node · simulated robot node", PLAIN),
    ("cli", "cdpr-follow", PLAIN),
]


def box(ax, x, y, w, h, text, colour, size=10, weight="normal"):
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.01,rounding_size=0.015",
                                fc=colour, ec="#333333", lw=1.0))
    ax.text(x + w / 2, y + h / 2, text, ha="center", va="center", fontsize=size,
            weight=weight, linespacing=1.3)


def arrow(ax, start, end, text="", offset=(0.0, 0.0), rad=0.0):
    ax.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=14, lw=1.3,
                                 color="#333333", connectionstyle=f"arc3,rad={rad}"))
    if text:
        mx = (start[0] + end[0]) / 2 + offset[0]
        my = (start[1] + end[1]) / 2 + offset[1]
        ax.text(mx, my, text, ha="center", va="center", fontsize=9, style="italic",
                color="#222222")


def draw_layers(ax):
    ax.set_title("Layers: a folder imports only itself and those below it",
                 fontsize=12, weight="bold")
    h, gap = 0.085, 0.018
    for i, (name, what, colour) in enumerate(LAYERS):
        y = 0.03 + i * (h + gap)
        box(ax, 0.02, y, 0.22, h, name, colour, size=11, weight="bold")
        box(ax, 0.26, y, 0.70, h, what, colour, size=9)
    ax.annotate("", xy=(0.005, 0.03), xytext=(0.005, 0.97),
                arrowprops=dict(arrowstyle="-|>", lw=1.5, color="#333333"))
    ax.text(-0.012, 0.5, "imports go down", rotation=90, ha="center", va="center", fontsize=9,
            style="italic")
    ax.text(0.5, -0.02, "control/ never imports sim/: belief never imports truth",
            ha="center", va="top", fontsize=10, weight="bold", color="#8b1a1a")


def draw_tick(ax):
    ax.set_title("One tick (control period 0.1 s)", fontsize=12, weight="bold")
    box(ax, 0.02, 0.84, 0.96, 0.13,
        "World (sim/, truth): plant (true robot, state) · surface · tags · faults",
        TRUTH, size=10, weight="bold")
    box(ax, 0.02, 0.64, 0.30, 0.12, "distance sensors\nbeams · noise · offsets\n80 ms",
        TRUTH, size=9)
    box(ax, 0.36, 0.64, 0.30, 0.12, "camera\nbiased tag poses\n30 fps", TRUTH, size=9)
    box(ax, 0.02, 0.48, 0.64, 0.10,
        "Measurements: time · distances · tags · tensions · cable lengths · stamps",
        PLAIN, size=9)
    box(ax, 0.02, 0.05, 0.64, 0.37, "", BELIEF)
    ax.text(0.34, 0.395, "controller (control/, belief)", ha="center", va="center",
            fontsize=10, weight="bold")
    steps = [("ingest", "check inputs, bounded ages"),
             ("plan", "line from the measured start, pre-flight"),
             ("phase", "waiting · hold · path · arrived · degraded · fault"),
             ("command", "tasks (e, J) → law → tension task → limits")]
    for i, (name, what) in enumerate(steps):
        y = 0.30 - i * 0.075
        box(ax, 0.04, y + 0.005, 0.14, 0.05, name, "#ffffff", size=9, weight="bold")
        ax.text(0.20, y + 0.03, what, ha="left", va="center", fontsize=8.5)
    box(ax, 0.74, 0.48, 0.24, 0.28, "plant\nkinematic · elastic · mujoco\n\nmoves by $\\dot{l}$",
        TRUTH, size=9)
    box(ax, 0.74, 0.05, 0.24, 0.33,
        "recorder\nstudy/log.py::RunLog\n\nlog.csv · events.csv\nmetrics · figures\n"
        "report · run.mcap", STUDY, size=9)
    arrow(ax, (0.17, 0.84), (0.17, 0.76), "true pose,\nsurface", offset=(0.11, 0.0))
    arrow(ax, (0.51, 0.84), (0.51, 0.76), "true tag\nposes", offset=(0.10, 0.0))
    arrow(ax, (0.17, 0.64), (0.17, 0.58))
    arrow(ax, (0.51, 0.64), (0.51, 0.58))
    arrow(ax, (0.34, 0.48), (0.34, 0.42), "sampled, delayed, held", offset=(0.2, 0.0))
    arrow(ax, (0.66, 0.20), (0.80, 0.48), "cable velocities\n$\\dot{l}$ (m/s)",
          offset=(-0.065, 0.02))
    arrow(ax, (0.86, 0.76), (0.86, 0.84), "new true state", offset=(-0.0, 0.0))
    arrow(ax, (0.92, 0.48), (0.92, 0.38), "truth\nsnapshot", offset=(0.0, 0.0))
    arrow(ax, (0.66, 0.10), (0.74, 0.10), "output", offset=(0.0, 0.03))


def main() -> None:
    fig, (left, right) = plt.subplots(1, 2, figsize=(16, 7.5),
                                      gridspec_kw={"width_ratios": [1.0, 1.25]})
    for ax in (left, right):
        ax.set_xlim(0, 1)
        ax.set_ylim(-0.05, 1.0)
        ax.axis("off")
    draw_layers(left)
    draw_tick(right)
    fig.tight_layout()
    fig.savefig(OUT, dpi=110)
    print(OUT)


if __name__ == "__main__":
    main()

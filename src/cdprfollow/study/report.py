"""The run report: this run's numbers next to the paper's, with the figures.

Writes ``report.md`` (figures linked) and ``report.html`` (one self-contained file, figures
embedded).
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cdprfollow.files import write_text_atomic
from cdprfollow.study.metrics import PAPER


@dataclass(frozen=True)
class Check:
    """One outcome check of the experiment: a name, the rule, whether it holds and, for a
    failed check that knows it, why (one line)."""

    name: str
    rule: str
    passed: bool
    reason: str = ""
    applicable: bool = True
    """False: the check does not apply to this scenario (shown "n/a", counted as passed)."""


def outcome_checks(m: dict[str, Any], designed_settling: float) -> list[Check]:
    """The experiment's acceptance checks, evaluated on a run's metrics."""
    def ok(x: Any) -> bool:
        return isinstance(x, (int, float)) and math.isfinite(x)

    st = m["settling_time_s"]
    fde = m["final_distance_error_mm"]
    checks = [
        Check("settling time", f"2.5 s ≤ τ ≤ 4.5 s (designed {designed_settling:g} s, paper 3.4 s)",
              ok(st) and 2.5 <= st <= 4.5),
        Check("reconvergence after the crease", "≤ 4 s",
              ok(m["reconvergence_time_s"]) and m["reconvergence_time_s"] <= 4.0
              and m["reconverged"])
        if m.get("has_crease", True) else
        Check("reconvergence after the crease", "≤ 4 s (the planned path crosses no crease)",
              True, applicable=False),
        Check("final distance error", "|e_dist| ≤ 3 mm",
              ok(fde) and abs(fde) <= 3.0),
        Check("distance error vs sensing floor", "||e_dist| − floor| ≤ 1 mm",
              ok(fde) and abs(abs(fde) - m["distance_floor_mm"]) <= 1.0),
        Check("orientation vs sensing floor", "|error − floor| ≤ 0.5°",
              ok(m["final_orientation_error_deg"])
              and abs(m["final_orientation_error_deg"] - m["orientation_floor_deg"]) <= 0.5),
        Check("tensions", f"within [t_min + margin, t_max] = [{m['tension_band_n'][0]:g}, "
              f"{m['tension_band_n'][1]:g}] N",
              (not ok(m["tension_min_n"]))
              or (m["tension_min_n"] >= m["tension_band_n"][0]
                  and m["tension_max_n"] <= m["tension_band_n"][1])),
        Check("completed", "the path ran to its end", bool(m["completed"]),
              "" if m["completed"] else completion_failure(m)),
    ]
    if m.get("accuracy_ratio_gated", True):
        # a ratio of two random draws: gated on the default run only (any other seed, camera
        # or scenario reports it in the table, unjudged: a better camera must not fail)
        checks.insert(6, Check("accuracy ratio", "vision error / distance error ≥ 15 "
                               "(paper: > 15; gated on the default run only)",
                               ok(m["accuracy_ratio"]) and m["accuracy_ratio"] >= 15.0))
    # No check on the wall time: it measures the machine, not the run (a busy laptop would
    # fail a correct run). The real-time factor is reported as information; speed is what
    # ``make bench`` measures, against references.
    return checks


def completion_failure(m: dict[str, Any]) -> str:
    """Why the path did not run to its end, in one line, from a run's metrics."""
    refused = m.get("path_refused")
    if refused:
        return f"the path never started: {refused}"
    if m.get("interrupted"):
        return "the run was interrupted"
    return "the platform did not arrive at the target before the run ended"


def check_reasons(checks: list[Check]) -> dict[str, str]:
    """``{name: reason}`` of the failed checks that say why (``metrics.json``)."""
    return {c.name: c.reason for c in checks if not c.passed and c.reason}


def _result(c: Check) -> str:
    """A check's result cell: ``pass``, ``n/a``, or ``FAIL`` with its reason."""
    if not c.applicable:
        return "n/a"
    if c.passed:
        return "pass"
    return f"FAIL: {c.reason}" if c.reason else "FAIL"


def all_passed(checks: list[Check]) -> bool:
    """Whether every outcome check holds (``metrics.json``'s ``passed``)."""
    return all(c.passed for c in checks)


def speed_line(m: dict[str, Any]) -> str:
    """The run's simulated time, wall time and real-time factor: information, not a check."""
    def num(key: str) -> float:
        v = m.get(key)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) \
            else float("nan")

    return (f"{num('simulated_time_s'):.1f} s simulated in {num('wall_time_s'):.2f} s of wall "
            f"time (real-time factor {num('real_time_factor'):.0f}×; information, not an "
            f"outcome check: it depends on the machine's load; make bench measures speed)")


def _fmt(x: Any, nd: int = 2) -> str:
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (list, tuple)):
        return "(" + ", ".join(_fmt(v, nd) for v in x) + ")"
    if isinstance(x, float):
        return "—" if not math.isfinite(x) else f"{x:.{nd}f}"
    return str(x)


def comparison_rows(m: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    """(quantity, this run, paper, note) rows of the side-by-side table."""
    p = PAPER
    s_star = m.get("desired_distance_mm", 200.0)
    crease = m.get("has_crease", True)
    rows = [
        ("settling time on the plane (s)", _fmt(m["settling_time_s"]), _fmt(p["settling_time_s"]),
         f"designed in (λ1 chosen for it); band {m['settling_band_mm']:.1f} mm "
         + (f"({m['settling_band']:.0%} of the initial error)"
            if m["settling_band_mm"] > m.get("settling_floor_mm", 0.0) else
            f"(the readings' noise floor, 4σ; {m['settling_band']:.0%} of the initial error "
            f"would be narrower)")),
        ("final distance error e_dist (mm)", _fmt(m["final_distance_error_mm"]),
         _fmt(p["final_distance_error_mm"]),
         "the sensing floor (any law that zeroes e1 ends there); truth, mean of beams − s*"),
        ("sensing floor of e_dist (mm)", _fmt(m["distance_floor_mm"]), "—",
         "from this run's calibration offsets"),
        ("final orientation error (deg)", _fmt(m["final_orientation_error_deg"]), "—",
         f"the sensing floor, {m['orientation_floor_deg']:.2f}°"),
        ("vision position error e_p (mm), eq. 25", _fmt(m["vision_position_error_mm"]),
         _fmt(p["vision_position_error_mm"]),
         "camera vs truth in F_t; the camera model's errors are chosen to match the paper's"),
        ("vision offsets x, y, z (mm)", _fmt(m["vision_offset_mm"], 0), "(35, 50, 36)",
         "paper: norm 71 mm but e_p = 50 mm"),
        ("accuracy ratio e_p / e_dist", _fmt(m["accuracy_ratio"], 1), "> 15",
         "a ratio of the two rows above; one draw (docs/studies.md: its distribution)"),
        ("camera z of the platform at the end (mm)", _fmt(m["camera_final_z_mm"], 0),
         _fmt(p["camera_final_z_mm"], 0), f"true s* = {s_star:g} mm"),
        ("camera x, y at the end (mm)",
         _fmt(m["camera_final_position_mm"][:2], 1), "±10", ""),
        ("true tangential position error (mm)", _fmt(m["final_position_error_mm"], 1), "—",
         "not measured in the paper"),
    ]
    if crease:
        rows += [
            ("max transient at the crease (mm)", _fmt(m["max_transient_mm"]), "—",
             "measured; Fig. 6"),
            ("reconvergence after the crease (s)", _fmt(m["reconvergence_time_s"]), "—",
             "measured"),
        ]
    rows += [
        ("e1 back under 1 mm for good at (s)", _fmt(m["e1_converged_time_s"], 1),
         f"{p['e1_converged_time_s']:g}", "paper: t ≥ 17 s"),
        ("steady RMS of e1 (mm)", _fmt(m["steady_rms_mm"], 3), "—", "last 5 s"),
        ("tensions min / max (N)", f"{_fmt(m['tension_min_n'], 1)} / {_fmt(m['tension_max_n'], 1)}",
         "0–80 (limits)", ""),
    ]
    return rows


FIGURES = [
    ("fig6_distance_error.png", "Fig. 6 — distance error e1 measured by the sensors"),
    ("fig7a_vision_position.png", "Fig. 7a — platform position in F_t, camera"),
    ("fig7b_vision_rotation.png", "Fig. 7b — platform θu in F_t, camera"),
    ("fig8_ground_truth.png", "Fig. 8 — ground truth against the camera"),
    ("pose_error.png", "The camera's pose error over time: camera minus truth"),
    ("trajectory_3d.png", "The run in 3D: surface, path and platform"),
    ("side_view.png", "Side view of the path over the surface"),
    ("truth.png", "True distance and parallelism"),
    ("tensions.png", "Cable tensions"),
    ("swing.png", "Swing of the platform (dynamic plant)"),
    ("camera_frame.png", "The rendered camera's last frame, with the detected tags"),
    ("safety.png", "Safety: phases, distance sensors in use, camera age and fault events"),
]


def _md_cell(text: str) -> str:
    """Escape the pipes of a Markdown table cell."""
    return text.replace("|", "\\|")


def write_report(out_dir: Path, scenario_name: str, metrics: dict[str, Any],
                 designed_settling: float, notes: list[str] | None = None) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` into ``out_dir``; return their paths."""
    rows = comparison_rows(metrics)
    checks = outcome_checks(metrics, designed_settling)
    md = [f"# cdpr-follow run: {scenario_name}", "",
          f"Seed {metrics.get('seed', '?')}, {speed_line(metrics)}.", "",
          "## This run next to the paper", "",
          "| quantity | this run | paper | note |", "|---|---|---|---|"]
    md += [f"| {_md_cell(a)} | {_md_cell(b)} | {_md_cell(c)} | {_md_cell(d)} |"
           for a, b, c, d in rows]
    motion = motion_tables(metrics)
    md += tables_markdown(motion)
    md += ["", "## Outcome checks", "", "| check | rule | result |", "|---|---|---|"]
    md += [f"| {c.name} | {_md_cell(c.rule)} | "
           f"{_result(c) if c.passed else _md_cell('**' + _result(c) + '**')} |"
           for c in checks]
    unavailable = metrics.get("unavailable") or {}
    if unavailable:
        md += ["", "Not computed (its checks fail): "
               + "; ".join(f"`{k}`: {v}" for k, v in unavailable.items()) + "."]
    if notes:
        md += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    md += ["", "## Figures", ""]
    md += [f"### {title}\n\n![{title}]({name})\n" for name, title in FIGURES
           if (out_dir / name).exists()]
    md_path = out_dir / "report.md"
    write_text_atomic(md_path, "\n".join(md) + "\n")

    n_pass = sum(c.passed for c in checks)
    cards = [
        ("settling time", f"{_fmt(metrics['settling_time_s'])} s", "paper 3.4 s"),
        ("final distance error", f"{_fmt(metrics['final_distance_error_mm'])} mm",
         f"floor {_fmt(metrics['distance_floor_mm'])} mm, paper 3 mm"),
        ("vision error e_p", f"{_fmt(metrics['vision_position_error_mm'], 1)} mm",
         "paper 50 mm"),
        *motion_cards(metrics),
        ("outcome checks", f"{n_pass} / {len(checks)} pass",
         "all pass" if n_pass == len(checks) else
         "failed: " + ", ".join(c.name for c in checks if not c.passed)),
    ]
    check_rows = "".join(
        f"<tr><td>{html.escape(c.name)}</td><td>{html.escape(c.rule)}</td>"
        f"<td class={('pass' if c.applicable else 'na') if c.passed else 'fail'}>"
        f"{html.escape(_result(c))}</td></tr>"
        for c in checks)
    body = [
        f"<p class=lead>{html.escape(md[2])}</p>",
        html_cards(cards, ok=n_pass == len(checks)),
        "<h2>This run next to the paper</h2>",
        html_table(["quantity", "this run", "paper", "note"], rows),
        *tables_html(motion),
        "<h2>Outcome checks</h2>",
        "<table><thead><tr><th>check</th><th>rule</th><th>result</th></tr></thead>"
        f"<tbody>{check_rows}</tbody></table>",
    ]
    if unavailable:
        body.append("<p>Not computed (its checks fail): " + "; ".join(
            f"<code>{html.escape(k)}</code>: {html.escape(v)}" for k, v in unavailable.items())
            + ".</p>")
    if notes:
        body.append("<h2>Notes</h2><ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in notes)
                    + "</ul>")
    figs = [f"<figure>{img_tag(out_dir / name)}<figcaption>{html.escape(title)}</figcaption>"
            f"</figure>" for name, title in FIGURES if (out_dir / name).exists()]
    if figs:
        body.append("<h2>Figures</h2><div class=figures>" + "".join(figs) + "</div>")
    page = html_page(f"cdpr-follow run: {scenario_name}", "\n".join(body))
    html_path = out_dir / "report.html"
    write_text_atomic(html_path, page)
    return md_path, html_path


# -- HTML rendering (one self-contained file: inline CSS, figures as data URIs) ---------------

CSS = """
:root { --ink: #1d2329; --muted: #5b6770; --line: #d9dee3; --band: #f5f7f9;
        --ok: #17703a; --bad: #b3261e; --accent: #1f5f99; }
* { box-sizing: border-box; }
body { font: 15px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
       color: var(--ink); max-width: 72rem; margin: 0 auto; padding: 1.5rem 2rem 3rem; }
header { border-bottom: 3px solid var(--accent); margin-bottom: 1.2rem; }
h1 { font-size: 1.6rem; margin: 0 0 0.4rem; }
h2 { font-size: 1.15rem; margin: 2rem 0 0.6rem; padding-bottom: 0.2rem;
     border-bottom: 1px solid var(--line); }
.lead { color: var(--muted); margin-top: 0; }
.cards { display: grid; grid-template-columns: repeat(auto-fit, minmax(14rem, 1fr));
         gap: 0.8rem; margin: 1rem 0; }
.card { border: 1px solid var(--line); border-left: 5px solid var(--accent);
        border-radius: 6px; padding: 0.6rem 0.9rem; background: var(--band); }
.card.ok { border-left-color: var(--ok); } .card.bad { border-left-color: var(--bad); }
.card .label { font-size: 0.8rem; text-transform: uppercase; letter-spacing: 0.04em;
               color: var(--muted); }
.card .value { font-size: 1.45rem; font-weight: 650; }
.card .sub { font-size: 0.85rem; color: var(--muted); }
table { border-collapse: collapse; width: 100%; font-size: 0.92rem; margin: 0.4rem 0; }
th, td { border-bottom: 1px solid var(--line); padding: 0.35rem 0.6rem; text-align: left;
         vertical-align: top; }
th { background: var(--band); font-weight: 600; }
tbody tr:nth-child(even) td { background: #fafbfc; }
td.pass { color: var(--ok); font-weight: 650; } td.na { color: var(--muted); } td.fail { color: var(--bad); font-weight: 700; }
ul { padding-left: 1.3rem; } li { margin: 0.25rem 0; }
.figures { display: grid; grid-template-columns: repeat(auto-fit, minmax(32rem, 1fr));
           gap: 1rem; }
figure { margin: 0; border: 1px solid var(--line); border-radius: 6px; padding: 0.5rem;
         background: #fff; }
figure img { width: 100%; height: auto; display: block; }
figcaption { color: var(--muted); font-size: 0.88rem; margin-top: 0.3rem; }
footer { margin-top: 2.5rem; color: var(--muted); font-size: 0.8rem; }
"""


def img_tag(path: Path) -> str:
    """An ``<img>`` with the PNG embedded as a base64 data URI."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(Path(path).name)}" src="data:image/png;base64,{data}">'


def html_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A table with a header row; every cell is escaped."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def html_cards(cards: list[tuple[str, str, str]], ok: bool | None = None) -> str:
    """Headline numbers as cards: (label, value, sub-line); the last card is coloured by
    ``ok`` (green when true, red when false)."""
    out = []
    for i, (label, value, sub) in enumerate(cards):
        cls = "card"
        if ok is not None and i == len(cards) - 1:
            cls += " ok" if ok else " bad"
        out.append(f"<div class='{cls}'><div class=label>{html.escape(label)}</div>"
                   f"<div class=value>{html.escape(value)}</div>"
                   f"<div class=sub>{html.escape(sub)}</div></div>")
    return "<div class=cards>" + "".join(out) + "</div>"


def html_page(title: str, body: str) -> str:
    """A whole self-contained HTML page: inline CSS, no external resource."""
    from cdprfollow import __version__

    return (f"<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>\n"
            f"<header><h1>{html.escape(title)}</h1></header>\n{body}\n"
            f"<footer>cdpr-follow {html.escape(__version__)} — Rousseau, Pedemonte, Caro, "
            f"Chaumette, ICRA 2023</footer>\n</body></html>\n")


# -- while moving, and the surface it measured ------------------------------------------------

@dataclass(frozen=True)
class Table:
    """A titled table of the report (rendered to Markdown and to HTML alike)."""

    title: str
    intro: str
    header: tuple[str, ...]
    rows: Sequence[Sequence[str]]


def _get(m: Any, *keys: str) -> Any:
    """``m[k0][k1]…`` or NaN when a key is missing."""
    for k in keys:
        if not isinstance(m, dict) or k not in m:
            return math.nan
        m = m[k]
    return m


def motion_tables(m: dict[str, Any]) -> list[Table]:
    """The report's tables of the error while the platform moves (``motion`` of
    ``metrics.json``) and of the surface map (``surface_map``); none without them."""
    mo = m.get("motion") or {}
    tables = []
    if mo:
        def pair(key: str, nd: int = 2) -> str:
            return (f"{_fmt(_get(mo, 'true', *key.split('.')), nd)} / "
                    f"{_fmt(_get(mo, 'measured', *key.split('.')), nd)}")

        crease = bool(m.get("has_crease", False))
        tilt = _get(mo, "tilt", "off_creases") if crease else _get(mo, "tilt")
        rows: list[tuple[str, ...]] = [
            ("mean of beams: RMS deviation (mm)", pair("mean.rms_mm"), "—",
             "the platform's stand-off error while the path runs"),
            ("mean of beams: max deviation (mm)", pair("mean.max_mm"), "—",
             "Fig. 6: peaks at the crease, not quantified" if crease else "Fig. 6"),
            ("worst beam: max deviation (mm)", pair("max_beam_mm"), "—",
             "the leading beam, at a crease" if crease else ""),
            ("mean of beams: time above 1 mm / 3 mm (s)",
             f"{_fmt(_get(mo, 'true', 'mean', 'time_above_1mm_s'), 1)} / "
             f"{_fmt(_get(mo, 'true', 'mean', 'time_above_3mm_s'), 1)}", "—",
             f"true; of {_fmt(_get(mo, 'path_duration_s'), 1)} s on the path"),
            ("tilt deviation off the creases: RMS / max (°)" if crease else
             "tilt deviation: RMS / max (°)",
             f"{_fmt(_get(tilt, 'rms_deg'))} / {_fmt(_get(tilt, 'max_deg'))}", "—",
             f"true, against the plane of the noiseless readings (at rest "
             f"{_fmt(_get(mo, 'tilt', 'floor_deg'))}° from the surface's normal)"),
        ]
        if crease:
            rows.append(("tilt deviation at the creases: RMS / max (°)",
                         f"{_fmt(_get(mo, 'tilt', 'at_creases', 'rms_deg'))} / "
                         f"{_fmt(_get(mo, 'tilt', 'at_creases', 'max_deg'))}", "—",
                         "true; the readings straddle the crease there"))
        tables.append(Table(
            "While moving, above this run's floor",
            "Deviations from the run's own floor while the path runs: true (true beams on "
            "the true surface, each against s* minus its calibration offset) / measured (the "
            "readings against s*). The paper reports the final error only (docs/experiment.md).",
            ("quantity", "this run (true / measured)", "paper", "note"), rows))
        seg_rows: list[tuple[str, ...]] = []
        for seg, duration in (_get(mo, "segments") or {}).items():
            mean = _get(mo, "true", "mean", "segments", seg)
            beams = [v["segments"][seg]["max_mm"] for k, v in mo["true"].items()
                     if k.startswith("beam_") and seg in v.get("segments", {})]
            worst = max((b for b in beams if isinstance(b, float) and math.isfinite(b)),
                        default=math.nan)
            seg_rows.append((str(seg), _fmt(duration, 1), _fmt(_get(mean, "rms_mm")),
                             _fmt(_get(mean, "max_mm")), _fmt(worst)))
        if seg_rows:
            tables.append(Table(
                "Per segment of the path",
                "Segments the surface defines along the path (true pose; docs/experiment.md): "
                "true deviations from the floor.",
                ("segment", "duration (s)", "mean RMS (mm)", "mean max (mm)",
                 "worst beam max (mm)"), seg_rows))
    sm = m.get("surface_map") or {}
    if sm:
        map_rows: list[tuple[str, ...]] = [
            ("points", str(sm.get("points", 0)), "one per accepted reading"),
            ("shape error after rigid registration: RMS / max (mm)",
             f"{_fmt(sm.get('shape_rms_mm', math.nan))} / "
             f"{_fmt(sm.get('shape_max_mm', math.nan))}",
             "goal ≤ 1 mm RMS; point-to-surface distances"),
            ("absolute placement error: RMS / max (mm)",
             f"{_fmt(sm.get('placement_rms_mm', math.nan), 1)} / "
             f"{_fmt(sm.get('placement_max_mm', math.nan), 1)}",
             "inherits the camera's error (the anchoring)"),
            ("mean placement offset x, y, z (mm)",
             _fmt(sm.get("placement_offset_mm", [math.nan] * 3), 1), ""),
            ("coverage strip: width × length (mm)",
             f"{_fmt(sm.get('strip_width_mm', math.nan), 0)} × "
             f"{_fmt(sm.get('strip_length_mm', math.nan), 0)}", "across × along the path"),
        ]
        if sm.get("unavailable"):
            map_rows.append(("not computed", str(sm["unavailable"]), ""))
        tables.append(Table(
            "The surface it measured (surface_points.ply)",
            "The readings laid out in F_w from the winch encoders' forward kinematics, "
            "anchored by the camera (cdprfollow.control.surface_map).",
            ("quantity", "this run", "note"), map_rows))
    return tables


def motion_cards(m: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Headline cards of the error while moving (true, above the floor); none without it."""
    mo = m.get("motion") or {}
    if not mo:
        return []
    return [("while moving (mean of beams)",
             f"{_fmt(_get(mo, 'true', 'mean', 'rms_mm'))} mm RMS",
             f"max {_fmt(_get(mo, 'true', 'mean', 'max_mm'))} mm above the floor; "
             f"worst beam {_fmt(_get(mo, 'true', 'max_beam_mm'))} mm")]


def tables_markdown(tables: list[Table]) -> list[str]:
    """Markdown lines of :func:`motion_tables`."""
    md: list[str] = []
    for tb in tables:
        md += ["", f"## {tb.title}", "", tb.intro, "",
               "| " + " | ".join(tb.header) + " |", "|" + "---|" * len(tb.header)]
        md += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in tb.rows]
    return md


def tables_html(tables: list[Table]) -> list[str]:
    """HTML blocks of :func:`motion_tables`."""
    out = []
    for tb in tables:
        out += [f"<h2>{html.escape(tb.title)}</h2>", f"<p>{html.escape(tb.intro)}</p>",
                html_table(tb.header, tb.rows)]
    return out

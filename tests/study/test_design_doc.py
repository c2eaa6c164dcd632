"""docs/design.md: every ``docs/design.md §N`` citation lands on a section that exists and
says what the citing text relies on, and every relative link of the page resolves."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DESIGN = ROOT / "docs" / "design.md"

CITATION = re.compile(r"design\.md\s*§\s*(\d+)")
HEADING = re.compile(r"^## (\d+)\. (.+)$", re.MULTILINE)
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")

SECTIONS = {
    1: "Frames and conventions",
    2: "The equations, with the care points",
    3: "Reference data",
    4: "Architecture",
    5: "Models",
    6: "Testing habits",
}
"""The numbering the package's citations rely on."""

REQUIRED = {
    1: ["z_p points down", "diag(1, −1, −1)", "(v, ω)", "θu"],
    2: ["wrong sign", "[0 0 −1 −y_i x_i 0]", "s_i n_S", "L_ω ≈ I₃", "L_θu",
        "10³–10¹⁴", "σ ≈ 2.0 mm", "self-stress"],
    3: ["CASPR", "(0.095, 0.040, 1.165)", "0.18 × 0.18 × 0.15", "cables 1, 3, 5, 7",
        "chosen"],
    4: ["belief never imports truth", "errors  <  files  <  model  <  control  <  sim  <  viz"
        "  <  study  <  ros2  <  cli", "img/architecture.png", "Module → concept"],
    5: ["mounting", "cancels exactly", "nearest echo"],
    6: ["finite differences", "cannot see the truth"],
}
"""Phrases each section must keep: what the citing docstrings and docs rely on."""


def _sections(text: str) -> dict[int, str]:
    """Section number → its text (heading included), from ``## N. Title`` headings."""
    marks = list(HEADING.finditer(text))
    return {int(m.group(1)): text[m.start():(marks[i + 1].start() if i + 1 < len(marks)
                                              else len(text))]
            for i, m in enumerate(marks)}


def _citing_files() -> list[Path]:
    files = [ROOT / "README.md"]
    for folder in ("src", "docs", "tests"):
        files += sorted(p for p in (ROOT / folder).rglob("*")
                        if p.suffix in (".py", ".md", ".toml") and p.is_file())
    return [p for p in files if p.resolve() != Path(__file__).resolve()]


def citations() -> list[tuple[str, int]]:
    """``(file:line, N)`` for every ``docs/design.md §N`` in src/, docs/, tests/, README.md."""
    found = []
    for path in _citing_files():
        for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for m in CITATION.finditer(line):
                found.append((f"{path.relative_to(ROOT)}:{lineno}", int(m.group(1))))
    return found


def broken_links(text: str, base: Path) -> list[str]:
    """Relative link targets of a markdown text that are not files or folders under ROOT."""
    bad = []
    for m in LINK.finditer(text):
        target = m.group(1)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # URLs, mailto:, anchors within the page
        path = (base / target.split("#", 1)[0]).resolve()
        if not path.exists() or ROOT not in path.parents:
            bad.append(target)
    return bad


def test_sections_are_numbered_as_cited() -> None:
    sections = _sections(DESIGN.read_text(encoding="utf-8"))
    titles = {n: HEADING.search(body).group(2) for n, body in sections.items()}
    assert titles == SECTIONS


def test_every_citation_names_an_existing_section() -> None:
    found = citations()
    assert len(found) >= 20, f"only {len(found)} citations found: is the pattern still right?"
    sections = _sections(DESIGN.read_text(encoding="utf-8"))
    missing = [f"{where} cites §{n}" for where, n in found if n not in sections]
    assert missing == [], "citations of sections docs/design.md does not have: " + \
        "; ".join(missing)


@pytest.mark.parametrize("number", sorted(REQUIRED))
def test_each_section_says_what_its_citations_rely_on(number: int) -> None:
    body = _sections(DESIGN.read_text(encoding="utf-8")).get(number, "")
    absent = [phrase for phrase in REQUIRED[number] if phrase not in body]
    assert absent == [], f"docs/design.md §{number} no longer says: {absent}"


def test_every_relative_link_resolves() -> None:
    text = DESIGN.read_text(encoding="utf-8")
    assert LINK.search(text), "no link found: is the pattern still right?"
    assert broken_links(text, DESIGN.parent) == []


def test_the_checkers_catch_a_bad_citation_and_a_bad_link(tmp_path: Path) -> None:
    """The checkers themselves: a missing section and a dangling link are found."""
    text = "## 1. One\nsee [a](nowhere.md) and [b](design.md) and [c](https://x.org/y)\n"
    assert _sections(text).keys() == {1}
    assert broken_links(text, DESIGN.parent) == ["nowhere.md"]
    assert [int(m.group(1)) for m in CITATION.finditer("(docs/design.md §7, over)")] == [7]

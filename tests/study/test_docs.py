"""The scenario reference in docs/ is generated from the schema: it must not drift."""

from __future__ import annotations

from pathlib import Path

from cdprfollow.study.scenario import scenario_reference

DOC = Path(__file__).resolve().parents[2] / "docs" / "scenario.md"


def test_scenario_reference_is_up_to_date() -> None:
    text = DOC.read_text(encoding="utf-8")
    assert scenario_reference() in text, (
        "docs/scenario.md is out of date: regenerate the table with "
        "`cdpr-follow scenarios --doc`")


def test_run_limits_table_is_up_to_date() -> None:
    from cdprfollow.study.budget import limits_reference

    assert limits_reference() in DOC.read_text(encoding="utf-8"), (
        "docs/scenario.md's run limits are out of date: paste "
        "cdprfollow.study.budget.limits_reference()")

"""The scenario reference (``docs/scenario.md``), generated from the schema's metadata."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Literal

from cdprfollow.study.scenario.loading import load_scenario
from cdprfollow.study.scenario.schema import Scenario, _type_name


def _rows(cls: type, prefix: str, instance: Any) -> list[tuple[str, str, str, str, str]]:
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        path = f"{prefix}{f.name}"
        value = getattr(instance, f.name)
        hint = hints[f.name]
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):  # a section
            rows.extend(_rows(hint, path + ".", value))
            continue
        meta = f.metadata
        item = typing.get_args(hint)
        if (typing.get_origin(hint) is list and item and isinstance(item[0], type)
                and dataclasses.is_dataclass(item[0])):  # a list of sections
            rows.append((path, str(value), "-", meta.get("provenance", ""), meta.get("doc", "")))
            rows.extend(_rows(item[0], path + "[].", item[0]()))
            continue
        if isinstance(value, float):
            shown = f"{value:.6g}"
        elif isinstance(value, bool):
            shown = str(value).lower()
        else:
            shown = str(value)
        rows.append((path, shown, meta.get("unit", "-"), meta.get("provenance", ""),
                     meta.get("doc", "") + (f" ({_type_name(hint)})"
                                            if typing.get_origin(hint) is Literal else "")))
    return rows


def scenario_reference(scenario: Scenario | None = None) -> str:
    """Markdown reference of every field: default, unit, provenance, meaning."""
    s = scenario if scenario is not None else load_scenario("acrobot")
    lines = [
        "| field | default (acrobot) | unit | provenance | meaning |",
        "|---|---|---|---|---|",
    ]
    for path, value, unit, prov, doc in _rows(Scenario, "", s):
        if path in ("name", "description"):
            continue
        lines.append(f"| `{path}` | `{value}` | {unit} | {prov} | {doc} |")
    return "\n".join(lines)

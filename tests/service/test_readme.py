"""The README's configuration table lists every setting, with its real default."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from service.settings import Settings

README = Path(__file__).resolve().parents[2] / "README.md"
ROW = re.compile(r"^\|\s*`(ROOMREC_[A-Z0-9_]+)`\s*\|\s*`([^`]*)`\s*\|\s*(.*?)\s*\|\s*$")


def rendered_default(value: Any) -> str:
    """How the table writes a default: ``unset`` for None, lower-case booleans, 300 for 300.0."""
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


def configuration_table() -> dict[str, tuple[str, str]]:
    """``ROOMREC_*`` variable -> (default, meaning), from the README's Configuration section."""
    text = README.read_text()
    section = text.split("\n## Configuration", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        m = ROW.match(line)
        if m:
            rows[m.group(1)] = (m.group(2), m.group(3))
    return rows


def expected_rows() -> dict[str, str]:
    return {
        f"ROOMREC_{name.upper()}": rendered_default(field.default)
        for name, field in Settings.model_fields.items()
    }


def test_every_setting_is_in_the_readme_table_with_its_default() -> None:
    table = configuration_table()
    expected = expected_rows()
    missing = [
        f"| `{var}` | `{default}` | {Settings.model_fields[var[8:].lower()].description} |"
        for var, default in expected.items()
        if var not in table
    ]
    assert not missing, "add these rows to the README's Configuration table:\n" + "\n".join(missing)
    wrong = {var: (table[var][0], default) for var, default in expected.items()}
    wrong = {var: pair for var, pair in wrong.items() if pair[0] != pair[1]}
    assert not wrong, f"README default != Settings default (README, real): {wrong}"
    assert all(meaning for _, meaning in table.values())


def test_the_readme_table_lists_no_setting_that_does_not_exist() -> None:
    unknown = sorted(set(configuration_table()) - set(expected_rows()))
    assert not unknown, f"remove these rows from the README (no such setting): {unknown}"

"""What the shipped code imports is installed by `make install` (the main dependencies)."""

from __future__ import annotations

import ast
import importlib.metadata as md
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("roomrec_core", "service", "roomrec_eval")


def _imported_modules() -> set[str]:
    names: set[str] = set()
    for package in SHIPPED:
        for path in (ROOT / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
                if isinstance(node, ast.Import):
                    names.update(a.name.split(".")[0] for a in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - set(SHIPPED) - {"__future__"}


def _distribution(requirement: str) -> str:
    name = re.split(r"[\s<>=!~\[;(]", requirement.strip(), maxsplit=1)[0]
    return name.lower().replace("_", "-")


def _installed_with(roots: set[str]) -> set[str]:
    """The distributions ``roots`` install: themselves and what they require (no extras)."""
    seen: set[str] = set()
    todo = list(roots)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        try:
            reqs = md.requires(name) or []
        except md.PackageNotFoundError:
            continue
        todo += [_distribution(r) for r in reqs if "extra ==" not in r]
    return seen


def test_every_third_party_import_of_the_shipped_code_is_installed_by_make_install() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    installed = _installed_with({_distribution(r) for r in project["dependencies"]})
    # the postgres and open3d extras are imported only where they are asked for
    extras = {"psycopg", "open3d"}
    of_module = md.packages_distributions()
    missing = {
        module: dists
        for module in sorted(_imported_modules())
        if not (dists := {d.lower().replace("_", "-") for d in of_module.get(module, [module])})
        & (installed | extras)
    }
    assert not missing, (
        f"imported by roomrec_core/service/roomrec_eval, not installed by make install: {missing}"
    )

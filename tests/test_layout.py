"""Guards of the layout (parsed with ``ast``, nothing imported): arrows point down only,
modules and functions stay short."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("roomrec_core", "service", "roomrec_eval", "roomrec_client")
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
LONG_FUNCTIONS_ALLOWED = {
    "roomrec_core/kernels.py",  # numba kernels: one loop nest each
    "migrations/versions/0001_initial.py",  # the initial schema
}
# Modules and functions over the limit that are waiting to be split: none.
MODULES_NOT_YET_SPLIT: set[str] = set()
FUNCTIONS_NOT_YET_SPLIT: set[str] = set()


def _modules(*packages: str) -> Iterator[Path]:
    for package in packages:
        yield from sorted((ROOT / package).rglob("*.py"))


def _name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _is_module(name: str) -> bool:
    path = ROOT.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _imports(path: Path, *, in_functions: bool = True) -> Iterator[tuple[str, int]]:
    """``(absolute module name, line)`` of every import in the module (relative ones
    resolved); with ``in_functions=False``, not those inside function bodies."""
    tree = ast.parse(path.read_text(), filename=str(path))
    skip: set[int] = set()
    if not in_functions:
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                skip |= {id(n) for n in ast.walk(node) if n is not node}
    package = _name(path) if path.name == "__init__.py" else _name(path).rpartition(".")[0]
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            yield module, node.lineno
            for alias in node.names:  # ``from service import store`` imports service.store
                if _is_module(f"{module}.{alias.name}"):
                    yield f"{module}.{alias.name}", node.lineno


def _offending(paths: Iterator[Path], banned: tuple[str, ...], **kw: bool) -> list[str]:
    return [
        f"{p.relative_to(ROOT)}:{line} imports {module}"
        for p in paths
        for module, line in _imports(p, **kw)
        if any(module == b or module.startswith(b + ".") for b in banned)
    ]


def test_the_core_imports_neither_the_service_nor_the_evaluation() -> None:
    assert _offending(_modules("roomrec_core"), ("service", "roomrec_eval")) == []


def test_the_evaluation_does_not_import_the_service() -> None:
    """It drives the daemon over HTTP only (``python -m service.cli serve`` in a child)."""
    assert _offending(_modules("roomrec_eval"), ("service",)) == []


def test_the_service_does_not_import_the_evaluation() -> None:
    """Except the ``roomrec eval`` sub-commands, mounted lazily by ``service/cli.py``."""
    cli = ROOT / "service" / "cli.py"
    others = (p for p in _modules("service") if p != cli)
    assert _offending(others, ("roomrec_eval",)) == []
    assert _offending(iter([cli]), ("roomrec_eval",), in_functions=False) == []


def test_routes_use_only_the_store_facade() -> None:
    paths = _modules("service/api/routes")
    bad = [
        f"{p.relative_to(ROOT)}:{line} imports {module}"
        for p in paths
        for module, line in _imports(p)
        if module.startswith("service.store.")
    ]
    assert bad == []


def test_the_store_imports_nothing_above_it() -> None:
    banned = ("service.api", "service.pipeline", "service.jobs", "service.workers")
    assert _offending(_modules("service/store"), banned) == []


@pytest.mark.parametrize("path", list(_modules("service")), ids=lambda p: _name(p))
def test_no_service_module_is_over_the_limit(path: Path) -> None:
    if str(path.relative_to(ROOT)) in MODULES_NOT_YET_SPLIT:
        pytest.skip("TODO(issue 8): split by its owner")
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_MODULE_LINES, f"{lines} lines; split it by what its parts are about"


def _long_functions(path: Path) -> Iterator[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            assert node.end_lineno is not None
            length = node.end_lineno - node.lineno + 1
            where = f"{path.relative_to(ROOT)}:{node.name}"
            if length > MAX_FUNCTION_LINES and where not in FUNCTIONS_NOT_YET_SPLIT:
                yield f"{where} ({length} lines, line {node.lineno})"


def test_no_function_is_over_the_limit() -> None:
    paths = _modules(*PACKAGES, "migrations")
    kept = (p for p in paths if str(p.relative_to(ROOT)) not in LONG_FUNCTIONS_ALLOWED)
    assert [f for p in kept for f in _long_functions(p)] == []

"""Shared fixtures: where the real data lives."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_CARMEN = REPO.parent / "shared" / "data" / "carmen"
COMMITTED_INTEL = REPO / "examples" / "intel-corrected.log.gz"


def carmen_log_path(name: str, shared: Path = SHARED_CARMEN) -> Path | None:
    """The ``NAME-corrected.log.gz`` of a building, or None when it is not here.

    The four real logs are read from ``shared`` (``../shared/data/carmen``); the intel log is
    also committed (``examples/``), and that copy serves when ``shared`` lacks it.
    """
    path = shared / f"{name}-corrected.log.gz"
    if path.is_file():
        return path
    if name == "intel" and COMMITTED_INTEL.is_file():
        return COMMITTED_INTEL
    return None


@pytest.fixture(scope="session")
def carmen_log() -> Callable[[str], Path]:
    """``carmen_log(name)``: a real log by building name; skips when it is absent.

    ``intel`` never skips (the committed copy, see :func:`carmen_log_path`); ``aces``,
    ``csail`` and ``freiburg-101`` skip when ``../shared`` is absent.
    """

    def log(name: str) -> Path:
        path = carmen_log_path(name)
        if path is None:
            pytest.skip(f"real log {name}-corrected.log.gz not found at {SHARED_CARMEN}")
        return path

    return log


@pytest.fixture(scope="session")
def intel_log(carmen_log: Callable[[str], Path]) -> Path:
    """The intel log: from ``../shared`` when present, else the committed ``examples/`` copy."""
    return carmen_log("intel")


def _module_fixture_scoped(item: pytest.Item) -> bool:
    """Whether ``item`` uses a fixture built once per module (or class, or package)."""
    info = getattr(item, "_fixtureinfo", None)
    defs = info.name2fixturedefs.values() if info is not None else []
    return any(d[-1].scope in ("module", "class", "package") for d in defs if d)


def _unique_node_ids(items: list[pytest.Item]) -> None:
    """Give the tests that share a node id ``<parent>::<name>`` instead, and refuse to run
    if some still do: xdist's scheduler of groups keys the tests by node id and would run
    such tests once (schemathesis 4 gives each operation's test its function's id under
    pytest 9; the operation is in the test's name)."""
    counts = Counter(item.nodeid for item in items)
    for item in items:
        if counts[item.nodeid] > 1 and item.parent is not None:
            item._id = item.parent.id.child(item.name)  # pytest 9: a node id is its _id
    shared = sorted(n for n, c in Counter(item.nodeid for item in items).items() if c > 1)
    if shared:
        raise pytest.UsageError(f"tests share a node id (xdist would run one): {shared[:3]}")


@pytest.hookimpl(wrapper=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> Iterator[None]:
    """Group and order the tests for ``make test`` (``pytest -n 2 --dist loadgroup``).

    - Tests that share a node id get their own (see :func:`_unique_node_ids`).
    - A test that uses a fixture built once per module runs on the same worker as the other
      tests of its module (one ``xdist_group`` per module, marked before xdist reads the
      marks): the fixture is built once.
    - Then, once pytest has ordered the tests by fixture, the modules that have a slow test
      (``@pytest.mark.slow``) go first, each module's tests together and in their order: the
      long tests start early on the workers and the short ones fill in at the end, instead
      of one long test running last on its own.
    """
    _unique_node_ids(items)
    for item in items:
        module = getattr(item, "module", None)
        if module is not None and _module_fixture_scoped(item):
            item.add_marker(pytest.mark.xdist_group(module.__name__))
    yield
    slow_modules = {getattr(i, "module", None) for i in items if i.get_closest_marker("slow")}
    order = {id(item): n for n, item in enumerate(items)}
    items.sort(key=lambda i: (getattr(i, "module", None) not in slow_modules, order[id(i)]))

"""Run every benchmark module in turn: ``python -m bench [name ...]``."""

from __future__ import annotations

import importlib
import sys

MODULES = [
    "bench.core_match",
    "bench.core_lost",
    "bench.campus",
    "bench.stereo",
    "bench.service",
    "bench.service_lost",
    "bench.tracking",
    "bench.warmup",
    "bench.bag_import",
    "bench.dashboard_lists",
    "bench.dashboard",
]


def main(argv: list[str]) -> int:
    wanted = [m for m in MODULES if not argv or m.split(".")[-1] in argv]
    for name in wanted:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            print(f"== {name}: not present, skipped", flush=True)
            continue
        print(f"== {name}", flush=True)
        module.main()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

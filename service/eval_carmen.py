"""``roomrec eval carmen LOG``: recognition quality on a real Carmen log."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser("carmen", help="evaluate on a Carmen log")
    p.add_argument("log", help="path to a *-corrected.log(.gz)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    raise SystemExit("not implemented yet")
